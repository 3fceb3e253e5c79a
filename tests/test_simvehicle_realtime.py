"""The simulated vehicle in real time: its link is read every few steps, its telemetry leaves on time.

In real time :class:`SimVehicleRunner` waits for the wall time of a step, reads what arrived,
sends that step's telemetry, then runs it and the rest of its chunk (at most
``realtime_chunk_steps`` steps, never past the next step with telemetry due) in one call. These
tests drive it on a simulated wall clock (the link's waits advance it), so they are exact and
take no real time:

* with nothing arriving, the chunked loop sends and simulates exactly what the step-by-step loop
  (``realtime_chunk_steps=1``) does;
* every datagram with telemetry leaves at its step's wall time, never before;
* a setpoint is applied at the first chunk boundary after it arrived: within one chunk;
* ``quadii sim --read-every`` refuses a chunk of no steps.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from link.codec import MavlinkCodec
from link.messages import Message, Received, SetAttitudeTarget
from link.transport import Transport
from quadii.sim.scenario import load_scenario
from quadii.sim.world import SimulatedWorld
from quadii.simvehicle.autopilot import SimAutopilot, SimVehicleConfig
from quadii.simvehicle.runner import REALTIME_CHUNK_STEPS, SimVehicleRunner
from quadii.types import AttitudeThrustSetpoint

SCENARIO = Path(__file__).resolve().parents[1] / "configs" / "scenarios" / "paper-case1-realistic.yaml"
GROUND = (255, 190)
WALL0 = 100.0           # the simulated wall clock's start, s


class _SimulatedLink(Transport):
    """A link on a simulated wall clock: waiting advances the clock; datagrams arrive at set times.

    Records every datagram the vehicle sends with the clock and the vehicle's step at that moment.
    """

    def __init__(self, autopilot: SimAutopilot, arrivals: list[tuple[float, bytes]] | None = None) -> None:
        super().__init__("simulated link")
        self.now = WALL0
        self.autopilot = autopilot
        self.arrivals = sorted(arrivals or [], key=lambda a: a[0])
        self.ground = MavlinkCodec(*GROUND)
        self.sent: list[tuple[float, int, list[str]]] = []     # (wall s, vehicle step, message reprs)

    def clock(self) -> float:
        return self.now

    def fileno(self) -> int | None:
        return None

    def _send(self, data: bytes) -> bool:
        names = [repr(rx.message) for rx in self.ground.feed(data)]
        self.sent.append((self.now, self.autopilot.world.steps, names))
        return True

    def _recv(self, timeout: float) -> bytes:
        if self.arrivals and self.arrivals[0][0] <= self.now + timeout:
            at, data = self.arrivals.pop(0)
            self.now = max(self.now, at)
            return data
        self.now += timeout
        return b""

    def _close(self) -> None:
        pass


def _flying_autopilot() -> SimAutopilot:
    """Motors on with a setpoint: the attitude loop runs and its 50 Hz streams are on."""
    ap = SimAutopilot(SimulatedWorld(load_scenario(SCENARIO)), SimVehicleConfig())
    ap.world.motors_enabled = True
    ap.world.onboard.set_setpoint(AttitudeThrustSetpoint(0.0, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.8, 0.0))
    return ap


def _run(chunk: int, arrivals: list[tuple[float, bytes]] | None = None,
         duration_s: float = 1.5) -> tuple[SimVehicleRunner, _SimulatedLink]:
    ap = _flying_autopilot()
    link = _SimulatedLink(ap, arrivals)
    runner = SimVehicleRunner(link, ap, clock=link.clock, realtime_chunk_steps=chunk)
    runner.run(duration_s=duration_s)
    return runner, link


def test_chunked_real_time_sends_and_simulates_what_step_by_step_does() -> None:
    step_by_step, one_link = _run(1)
    chunked, chunk_link = _run(REALTIME_CHUNK_STEPS)
    assert REALTIME_CHUNK_STEPS > 1
    assert chunked.autopilot.world.state.position[2] > 0.05          # it flew (thrust 0.8)
    assert chunked.autopilot.world.steps == step_by_step.autopilot.world.steps == 1500
    # the same datagrams, with the same messages, at the same steps and wall times
    assert chunk_link.sent == one_link.sent
    assert sum(1 for _, _, names in chunk_link.sent for n in names if n.startswith("LocalPosition")) >= 140
    assert chunked.autopilot.world.state == step_by_step.autopilot.world.state
    assert chunked.autopilot._used_mah == step_by_step.autopilot._used_mah
    assert chunked.stats.behind_s == 0.0


def test_telemetry_leaves_at_its_steps_wall_time_not_before() -> None:
    runner, link = _run(REALTIME_CHUNK_STEPS)
    dt = runner.autopilot.world.dt
    with_position = [(wall, step) for wall, step, names in link.sent
                     if any(n.startswith("LocalPosition") for n in names)]
    assert len(with_position) >= 140
    for wall, step in with_position:
        assert step % 10 == 0, step                         # 100 Hz: steps 0, 10, 20, ...
        due = WALL0 + step * dt
        # not before its time; after it by at most the link's wait granularity (exact here)
        assert due - 1e-9 <= wall <= due + 1e-6, (step, wall - due)


def _setpoint_frame(thrust: float) -> bytes:
    ground = MavlinkCodec(*GROUND)
    return ground.encode(SetAttitudeTarget(t=0.0, target_system=1, target_component=1,
                                           attitude=(1.0, 0.0, 0.0, 0.0), body_rates=(0.0, 0.0, 0.0),
                                           thrust=thrust, type_mask=0))


@pytest.mark.parametrize("chunk", [1, REALTIME_CHUNK_STEPS])
def test_a_setpoint_is_applied_within_one_chunk_of_its_arrival(chunk: int) -> None:
    # arrivals off the step grid and at every phase of a chunk and of the 10-step telemetry grid
    offsets = [0.1003, 0.2117, 0.3251, 0.4389, 0.5005, 0.6098, 0.7142, 0.8276, 0.9331, 1.0004]
    arrivals = [(WALL0 + off, _setpoint_frame(0.5 + 0.01 * i)) for i, off in enumerate(offsets)]
    ap = _flying_autopilot()
    link = _SimulatedLink(ap, arrivals)
    applied: list[tuple[float, int]] = []          # (thrust, step at which the vehicle handled it)
    handle = ap.handle

    def recording_handle(rx: Received) -> list[Message]:
        if isinstance(rx.message, SetAttitudeTarget):
            applied.append((rx.message.thrust, ap.world.steps))
        return handle(rx)

    ap.handle = recording_handle  # type: ignore[method-assign]
    runner = SimVehicleRunner(link, ap, clock=link.clock, realtime_chunk_steps=chunk)
    runner.run(duration_s=1.2)
    assert [round(thrust, 6) for thrust, _ in applied] == [round(0.5 + 0.01 * i, 6) for i in range(len(offsets))]
    dt = ap.world.dt
    for (_, step), off in zip(applied, offsets, strict=True):
        # handled before the step it arrived during (or the next one) is integrated: the first
        # step whose wall time is at or after the arrival, at most one chunk on
        late = WALL0 + step * dt - (WALL0 + off)
        assert -1e-9 <= late < chunk * dt + 1e-9, (off, step, late)
    assert ap.counters.setpoints_accepted == len(offsets)


def test_chunk_size_must_be_a_positive_number_of_steps() -> None:
    ap = _flying_autopilot()
    link = _SimulatedLink(ap)
    with pytest.raises(ValueError, match="realtime_chunk_steps"):
        SimVehicleRunner(link, ap, clock=link.clock, realtime_chunk_steps=0)


@pytest.mark.integration
def test_sim_read_every_zero_is_a_one_line_error() -> None:
    res = subprocess.run([sys.executable, "-m", "quadii.cli", "sim", "--connect", "udpin:127.0.0.1:0",
                          "--read-every", "0", "--duration", "0.1"], cwd=SCENARIO.parents[2], capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 2, res
    assert "--read-every 0" in res.stderr and "Traceback" not in res.stderr, res.stderr


class _PausingLink(_SimulatedLink):
    """The simulated link, with the vehicle's process paused once (a busy machine's scheduler):
    at ``pause_at`` (wall s from the start) the clock jumps ``pause_s`` while nothing runs."""

    def __init__(self, autopilot: SimAutopilot, pause_at: float, pause_s: float) -> None:
        super().__init__(autopilot)
        self.pause_at, self.pause_s = WALL0 + pause_at, pause_s

    def _recv(self, timeout: float) -> bytes:
        if self.pause_s and self.now >= self.pause_at:
            self.now += self.pause_s
            self.pause_s = 0.0
        return super()._recv(timeout)


def _lags_after_a_pause(pause_s: float) -> tuple[SimVehicleRunner, list[float]]:
    """Each LOCAL_POSITION_NED datagram's lag behind its step's wall time (s), after a pause at 0.5 s."""
    ap = _flying_autopilot()
    link = _PausingLink(ap, 0.5, pause_s)
    runner = SimVehicleRunner(link, ap, clock=link.clock)
    runner.run(duration_s=1.5)
    dt = ap.world.dt
    return runner, [wall - (WALL0 + step * dt) for wall, step, names in link.sent
                    if wall > link.pause_at and any(n.startswith("LocalPosition") for n in names)]


@pytest.mark.parametrize("pause_s", [0.08, 0.2])
def test_a_pause_of_the_process_is_caught_up_and_the_vehicle_clock_keeps_real_time(pause_s: float) -> None:
    """The steps due during the pause run at once and their telemetry leaves late (what a real
    vehicle's link would show after a pause of the ground), then the clock is on time again: it
    never slipped, so the ground's TIMESYNC offset stays right."""
    runner, lags = _lags_after_a_pause(pause_s)
    assert runner.stats.behind_s == 0.0
    due_in_pause = round(pause_s * 100)                      # 100 Hz samples due while paused
    assert max(lags) == pytest.approx(pause_s, abs=0.011)     # the first one waited the whole pause
    assert all(abs(lag) < 1e-6 for lag in lags[due_in_pause + 1:])   # then on time again
    assert runner.autopilot.world.steps == 1500


def test_a_pause_longer_than_the_catch_up_limit_slips_the_clock_and_says_so() -> None:
    runner, lags = _lags_after_a_pause(0.4)
    assert runner.stats.behind_s == pytest.approx(0.4, abs=0.011)
    assert all(abs(lag - lags[-1]) < 1e-6 for lag in lags[2:])   # from then on behind by the same
    assert lags[-1] == pytest.approx(0.4, abs=0.011)
