"""The lockstep fast path of the simulated vehicle sends and simulates exactly what step-by-step does.

The runner's lockstep loop asks :meth:`SimAutopilot.telemetry_parts` (two parts, the second
sent in its own datagram) and runs the steps between telemetry frames in one
:meth:`SimAutopilot.advance` call. Against the plain loop (``telemetry_now`` + ``step`` every
step, the same answers at the same steps) it must give the same messages at the same steps, the
same states bit for bit and the same battery, across heartbeats, a mode change, a stream rate
that breaks the 10-step grid, and a status text raised inside a skipped stretch.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable
from pathlib import Path

import pytest

from link.codec import MavlinkCodec
from link.messages import (
    CommandLong,
    Heartbeat,
    LocalPosition,
    MavCmd,
    Message,
    Received,
    SetAttitudeTarget,
)
from link.transport import Transport
from quadii.sim.scenario import load_scenario
from quadii.sim.world import SimulatedWorld
from quadii.simvehicle.autopilot import (
    ANSWER_STAMP_MATCHES,
    DEFERRABLE_STREAMS,
    MSG_ATTITUDE_TARGET,
    OFFBOARD,
    SimAutopilot,
    SimVehicleConfig,
)
from quadii.simvehicle.runner import SimVehicleRunner
from quadii.types import AttitudeThrustSetpoint

SCENARIO = Path(__file__).resolve().parents[1] / "configs" / "scenarios" / "paper-case1-realistic.yaml"
GROUND = (255, 190)


def _rx(message: Message, msg_id: int) -> Received:
    return Received(message=message, sysid=GROUND[0], compid=GROUND[1], seq=0, msg_id=msg_id,
                    mavlink_version=2, signed=False, link_id=None, raw=b"")


def _command(command: int, *params: float) -> Received:
    p = list(params) + [0.0] * (7 - len(params))
    return _rx(CommandLong(1, 1, command, 0, *p), 76)


def _answer(lp: LocalPosition) -> Received:
    """A climb-and-hold answer (P loop on height) so the vehicle really flies."""
    thrust = min(0.95, max(0.05, 0.75 + 0.3 * (1.0 - lp.position[2]) - 0.2 * lp.velocity[2]))
    return _rx(SetAttitudeTarget(t=lp.t, target_system=1, target_component=1, attitude=(1.0, 0.0, 0.0, 0.0),
                                 body_rates=(0.0, 0.0, 0.0), thrust=thrust, type_mask=0), 82)


#: commands the ground sends, by vehicle step: arm; OFFBOARD after > 1 s of setpoints; ATTITUDE_TARGET
#: at 30 Hz (every 33 steps: off the 10-step grid) and back to its default; a disarm refused in the air
#: (its STATUSTEXT comes out of the next step)
COMMANDS: dict[int, Received] = {
    50: _command(MavCmd.COMPONENT_ARM_DISARM, 1.0),
    1300: _command(MavCmd.DO_SET_MODE, 1.0, float(OFFBOARD[0]), float(OFFBOARD[1])),
    1700: _command(511, float(MSG_ATTITUDE_TARGET), 1e6 / 30.0),
    2100: _command(511, float(MSG_ATTITUDE_TARGET), 0.0),
    2430: _command(MavCmd.COMPONENT_ARM_DISARM, 0.0),
}
STEPS = 3200


#: the same as ArduPilot: GUIDED_NOGPS (the answers' thrust is a climb rate there), a refused disarm
ARDUPILOT_COMMANDS: dict[int, Received] = {
    50: _command(MavCmd.COMPONENT_ARM_DISARM, 1.0),
    1300: _command(MavCmd.DO_SET_MODE, 1.0, 20.0),
    1700: _command(511, float(MSG_ATTITUDE_TARGET), 1e6 / 30.0),
    2100: _command(511, float(MSG_ATTITUDE_TARGET), 0.0),
    2430: _command(MavCmd.COMPONENT_ARM_DISARM, 0.0),
}


def _autopilot(start_step: int = 0, autopilot: str = "px4") -> SimAutopilot:
    ap = SimAutopilot(SimulatedWorld(load_scenario(SCENARIO)), SimVehicleConfig(autopilot=autopilot))
    ap.advance(start_step)
    return ap


def _commands(ap: SimAutopilot) -> dict[int, Received]:
    return ARDUPILOT_COMMANDS if ap.personality.ardupilot else COMMANDS


def _react(ap: SimAutopilot, telemetry: list[Message], out: list[tuple[int, Message]]) -> None:
    """The ground: answer the position frame (as the runner does, before the step is integrated)."""
    k = ap.world.steps
    commands = _commands(ap)
    if k in commands:
        out += [(k, m) for m in ap.handle(commands[k])]
    for m in telemetry:
        if isinstance(m, LocalPosition):
            out += [(k, r) for r in ap.handle(_answer(m))]


def _step_by_step(ap: SimAutopilot) -> list[tuple[int, Message]]:
    out: list[tuple[int, Message]] = []
    while ap.world.steps < STEPS:
        k = ap.world.steps
        telemetry = ap.telemetry_now()
        out += [(k, m) for m in telemetry]
        _react(ap, telemetry, out)
        out += [(k, m) for m in ap.step()]
    return out


def _fast_path(ap: SimAutopilot) -> list[tuple[int, Message]]:
    out: list[tuple[int, Message]] = []
    while ap.world.steps < STEPS:
        k = ap.world.steps
        first, deferrable = ap.telemetry_parts()
        out += [(k, m) for m in first + deferrable]
        _react(ap, first, out)
        raised = ap.step()
        quiet = min(ap.quiet_steps(), STEPS - ap.world.steps)
        if k + 1 in _commands(ap):  # the ground's commands arrive with an answer: a telemetry step
            quiet = 0
        raised += ap.advance(quiet)
        out += [(k, m) for m in raised]
    return out


def _key(item: tuple[int, Message]) -> tuple[int, str]:
    return item[0], repr(item[1])


def test_fast_path_sends_and_simulates_what_step_by_step_does() -> None:
    # started at step 3: the heartbeats (1 Hz from the first telemetry) fall between the 10-step frames
    one, fast = _autopilot(3), _autopilot(3)
    reference, got = _step_by_step(one), _fast_path(fast)
    assert one.armed and one.in_offboard and one.world.state.position[2] > 0.5     # it really flew
    assert any("Disarming denied" in repr(m) for _, m in reference)
    # status texts raised inside a stretch come out with the stretch, not with their own step:
    # compare the messages in order, and their steps within the stretch that raised them
    assert [repr(m) for _, m in reference] == [repr(m) for _, m in got]
    for (k1, m1), (k2, _) in zip(reference, got, strict=True):
        assert k2 <= k1 < k2 + 10, (k1, k2, m1)
    assert one.world.steps == fast.world.steps == STEPS
    assert one.world.state == fast.world.state
    assert one.world.telemetry() == fast.world.telemetry()
    assert one._used_mah == fast._used_mah       # battery drain per step, same sums in the same order


def test_fast_path_is_step_by_step_as_ardupilot_too() -> None:
    """The altitude loop of GUIDED_NOGPS runs at the supervision steps: running the quiet steps in one
    call changes nothing there either."""
    one, fast = _autopilot(3, "ardupilot"), _autopilot(3, "ardupilot")
    reference, got = _step_by_step(one), _fast_path(fast)
    assert one.armed and one.in_offboard and one.world.state.position[2] > 0.5     # it flew, climb-rate thrust
    assert any("Arming motors" in repr(m) for _, m in reference)
    assert [repr(m) for _, m in reference] == [repr(m) for _, m in got]
    assert one.world.state == fast.world.state and one._used_mah == fast._used_mah


def test_telemetry_parts_put_the_position_frame_last_and_the_deferrable_streams_after_it() -> None:
    ap = _autopilot()
    ap.advance(2000)                          # step 2000: every stream is due (HOME_POSITION at 0.5 Hz too)
    first, later = ap.telemetry_parts()
    assert isinstance(first[-1], LocalPosition)
    assert {type(m).__name__ for m in first} == {
        "Heartbeat", "AttitudeQuaternion", "Attitude", "SysStatus", "ExtendedSysState", "LocalPosition"}
    # (ATTITUDE_TARGET and DEBUG_VECT only once the attitude loop has a setpoint; disarmed: none)
    assert {type(m).__name__ for m in later} == {"HomePosition", "GlobalPosition", "GpsRaw"}   # gnss: true
    assert MSG_ATTITUDE_TARGET in DEFERRABLE_STREAMS


def test_quiet_steps_stop_before_the_heartbeat_and_the_next_telemetry_frame() -> None:
    ap = _autopilot(3)
    assert isinstance(ap.telemetry_now()[0], Heartbeat)      # step 3: the first one; the next at 1.003 s
    assert ap.quiet_steps() == 7              # 3..9: this step has nothing left either
    ap.step()
    assert ap.quiet_steps() == 6              # steps 4..9; 10 is on the 100 Hz grid
    ap.advance(996)
    assert ap.world.steps == 1000 and ap.quiet_steps() == 0
    assert not any(isinstance(m, Heartbeat) for m in ap.telemetry_now())
    ap.step()
    assert ap.quiet_steps() == 2              # 1001, 1002; the heartbeat is due at step 1003
    ap.advance(2)
    assert isinstance(ap.telemetry_now()[0], Heartbeat)
    with pytest.raises(ValueError, match="advance"):
        ap.advance(-1)


class _Recorder(Transport):
    """Collects the vehicle's datagrams and answers each position frame at once."""

    def __init__(self) -> None:
        super().__init__("recorder")
        self.ground = MavlinkCodec(*GROUND)
        self.datagrams: list[list[str]] = []
        self.messages: list[str] = []
        self._answer = b""

    def fileno(self) -> int | None:
        return None

    def _send(self, data: bytes) -> bool:
        rxs = self.ground.feed(data)
        self.datagrams.append([type(rx.message).__name__ for rx in rxs])
        self.messages += [repr(rx.message) for rx in rxs]
        for rx in rxs:
            if isinstance(rx.message, LocalPosition):
                self._answer = self.ground.encode(_answer(rx.message).message)
        return True

    def _recv(self, timeout: float) -> bytes:
        data, self._answer = self._answer, b""
        return data

    def _close(self) -> None:
        pass


def test_lockstep_runner_sends_the_position_frame_alone_then_the_rest() -> None:
    transport = _Recorder()
    ap = _autopilot()
    world = ap.world
    # the attitude loop running with a setpoint: ATTITUDE_TARGET and DEBUG_VECT stream (at 50 Hz)
    world.motors_enabled = True
    world.onboard.set_setpoint(AttitudeThrustSetpoint(0.0, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.3, 0.0))
    runner = SimVehicleRunner(transport, ap, lockstep=True, clock=_fake_clock())
    runner.run(duration_s=0.5)
    assert runner.stats.lockstep_timeouts == 0 and runner.stats.lockstep_waits >= 40
    locked = transport.datagrams[5:]           # lockstep engages at the first answer
    deferrable = {"AttitudeTarget", "DisturbanceEstimate", "AdaptiveBoundEstimate", "HomePosition", "GlobalPosition",
                  "GpsRaw"}
    with_position = [d for d in locked if "LocalPosition" in d]
    assert len(with_position) >= 40
    for names in with_position:                # the frame the ground answers ends its datagram ...
        assert names[-1] == "LocalPosition" and not deferrable.intersection(names), names
    rest = [d for d in locked if deferrable.intersection(d)]
    assert len(rest) >= 20                     # ... and the 50 Hz streams follow in their own
    for prev, names in itertools.pairwise(locked):
        if deferrable.intersection(names):
            assert prev[-1] == "LocalPosition"


def _fake_clock() -> Callable[[], float]:
    t = [0.0]

    def clock() -> float:
        t[0] += 1e-6
        return t[0]
    return clock


def _fly_runner(pipeline: bool) -> tuple[SimVehicleRunner, _Recorder]:
    """Arm, stream for 1.3 s, OFFBOARD, climb for 1.7 s: the lockstep runner against an instant ground."""
    transport = _Recorder()
    ap = _autopilot()
    runner = SimVehicleRunner(transport, ap, lockstep=True, clock=_fake_clock(), pipeline=pipeline)
    ap.handle(COMMANDS[50])
    runner.run(duration_s=1.3)
    ap.handle(COMMANDS[1300])
    runner.run(duration_s=1.7)
    return runner, transport


def test_pipeline_sends_the_same_messages_and_flies_the_same_flight() -> None:
    plain, plain_link = _fly_runner(pipeline=False)
    piped, piped_link = _fly_runner(pipeline=True)
    assert piped.autopilot.in_offboard and piped.autopilot.world.state.position[2] > 0.3     # it flew
    assert plain.stats.frames_ahead == 0
    assert piped.stats.frames_ahead > 200          # most 100 Hz frames went out ahead
    assert piped.stats.lockstep_timeouts == plain.stats.lockstep_timeouts == 0
    # the same messages in the same order (the datagrams are cut differently), the same flight
    assert piped_link.messages == plain_link.messages
    assert piped.autopilot.world.state == plain.autopilot.world.state
    assert piped.autopilot._used_mah == plain.autopilot._used_mah


def test_nothing_goes_ahead_without_a_sensor_delay_covering_the_frame_period() -> None:
    ap = _autopilot()
    ap.advance(101)                    # after a 100 Hz frame (step 100); the next is step 110
    ap.telemetry_now()                 # (the first heartbeat: the next one is due at 1.101 s)
    assert ap.quiet_steps() == 9
    assert ap.telemetry_ahead(9)       # 20 ms delay: step 110's sample (of 90 ms) is recorded already
    ap.advance(9)
    first, _ = ap.telemetry_parts()
    assert not any(isinstance(m, LocalPosition) for m in first)      # it is not sent twice
    sc = load_scenario(SCENARIO)
    short_delay = dataclasses.replace(sc, sensing=dataclasses.replace(sc.sensing, delay_s=0.009))
    short = SimAutopilot(SimulatedWorld(short_delay))
    short.advance(101)
    short.telemetry_now()
    assert short.quiet_steps() == 9
    assert short.telemetry_ahead(9) is None      # 9 ms: the sample of step 110 is not recorded yet
    assert short.telemetry_ahead(0) is None


def _position_frame(ap: SimAutopilot) -> LocalPosition:
    """Step the vehicle to its next LOCAL_POSITION_NED frame (it then awaits the answer)."""
    while True:
        frame = next((m for m in ap.telemetry_now() if isinstance(m, LocalPosition)), None)
        if frame is not None:
            return frame
        ap.step()


def _setpoint_stamped(t: float) -> Received:
    return _rx(SetAttitudeTarget(t=t, target_system=1, target_component=1, attitude=(1.0, 0.0, 0.0, 0.0),
                                 body_rates=(0.0, 0.0, 0.0), thrust=0.5, type_mask=0), 82)


def _answer_frames(ap: SimAutopilot, n: int) -> LocalPosition:
    """Answer ``n`` position frames with setpoints stamped with their times; the last frame."""
    for _ in range(n):
        frame = _position_frame(ap)
        ap.handle(_setpoint_stamped(frame.t))
        assert not ap.awaiting_answer
        ap.step()
    return frame


def test_a_duplicate_or_late_setpoint_does_not_answer_the_next_frame() -> None:
    """A ground that stamps setpoints with the telemetry time: only the setpoint of that time answers."""
    ap = _autopilot()
    first = _answer_frames(ap, ANSWER_STAMP_MATCHES)      # the vehicle learns that the stamps match
    second = _position_frame(ap)
    assert second.t > first.t and ap.awaiting_answer
    ap.handle(_setpoint_stamped(first.t))         # the previous answer again (duplicated by the link)
    assert ap.awaiting_answer
    ap.handle(_setpoint_stamped(second.t - 0.0005))   # time_boot_ms rounding: still this frame's answer
    assert not ap.awaiting_answer
    ap.step()
    third = _position_frame(ap)
    ap.handle(_setpoint_stamped(third.t + 0.05))  # stamped later than the frame: answers it
    assert not ap.awaiting_answer


def test_a_backlog_before_the_stamps_are_learned_is_worked_off() -> None:
    """The ground stalls before its first setpoint (a long preflight check) while the vehicle,
    timed out, sends frame after frame; then it answers its receive queue in order, one answer
    per frame, as the lockstep runner sees it: each answer taken lets the vehicle step on and
    send its next frame to the back of the queue. Were every answer taken, the queue would stay
    40 frames (0.4 s) deep for the rest of the flight; the answers carry the times of frames
    the vehicle sent, it learns the stamping from them and the ground catches up."""
    ap = _autopilot()
    queue: list[LocalPosition] = []
    for _ in range(40):                        # 0.4 s of unanswered frames
        queue.append(_position_frame(ap))
        ap.step()
    sent = len(queue)
    while queue:
        ap.handle(_setpoint_stamped(queue.pop(0).t))
        if not ap.awaiting_answer and not queue:
            break                              # the newest frame is answered: caught up
        if not ap.awaiting_answer:             # answered: the vehicle steps on to its next frame
            ap.step()
            queue.append(_position_frame(ap))
            sent += 1
            assert sent < 200, "the ground never catches up with the vehicle"
    # each answer taken before the stamps were learned (at the ANSWER_STAMP_MATCHES-th) cost a frame
    assert sent == 40 + ANSWER_STAMP_MATCHES - 1


def test_a_ground_on_its_own_clock_still_answers_every_frame() -> None:
    """MAVSDK/QGroundControl stamp setpoints with their own clock: any setpoint answers."""
    ap = _autopilot()
    for _ in range(100):                  # 1 s of frames
        frame = _position_frame(ap)
        assert ap.awaiting_answer
        ap.handle(_setpoint_stamped(frame.t - 0.5034))   # a clock half a second behind the vehicle's
        assert not ap.awaiting_answer
        ap.step()
