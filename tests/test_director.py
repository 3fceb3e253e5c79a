"""The flight director on scripted frames and a fake clock (no sockets): its parts and its exits.

The vehicle is :class:`tests.scripted_vehicle.ScriptedPx4`, a third party's PX4-like behaviour,
not quadii's simulator.
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from link.messages import Heartbeat, LocalPosition, Message
from quadii.errors import ProtocolError
from quadii.ground.config import GroundConfig
from quadii.ground.failsafes import (
    PERIODIC,
    Action,
    FailsafeKind,
    FlightContext,
    NoLiftOff,
    blind_descent_bound_s,
    first_fired,
)
from quadii.ground.flight import FlightDirector, Outcome, Phase
from quadii.ground.flight_state import FlightState
from quadii.ground.phases import TRANSITIONS, Trigger, next_phase
from quadii.trajectory import Hover

from .mavlink_harness import default_parts
from .scripted_vehicle import ScriptedPx4, fly_scripted

FAST = GroundConfig(heartbeat_timeout_s=3.0, mode_timeout_s=2.0, command_timeout_s=0.3, command_tries=2,
                    trajectory_duration_s=4.0, disarm_timeout_s=6.0)


def _director(config: GroundConfig = FAST) -> FlightDirector:
    nominal, controller = default_parts()
    return FlightDirector(config, nominal, controller, Hover((0.0, 0.0, 1.0)))


def _texts(director: FlightDirector) -> list[str]:
    return [f"{e.kind}: {e.text}" for e in director.take_events()]


# ---------------------------------------------------------------------------- the phase table
def test_every_armed_phase_can_only_end_through_disarm_or_a_failure() -> None:
    armed = (Phase.ARM, Phase.OFFBOARD, Phase.TAKEOFF, Phase.TRAJECTORY, Phase.LAND, Phase.DISARM)
    for (phase, trigger), target in TRANSITIONS.items():
        if phase in armed and target is Phase.DONE:
            assert phase is Phase.DISARM and trigger is Trigger.DISARMED, (phase, trigger)


def test_an_illegal_phase_change_raises() -> None:
    assert next_phase(Phase.LAND, Trigger.TOUCHDOWN) is Phase.DISARM
    with pytest.raises(ProtocolError, match="no phase change from 'trajectory' on 'disarmed'"):
        next_phase(Phase.TRAJECTORY, Trigger.DISARMED)
    with pytest.raises(ProtocolError):
        next_phase(Phase.OFFBOARD, Trigger.ENDED)       # armed: ending needs a disarm first


# ---------------------------------------------------------------------------- failsafe priority
def _ctx(**kw: object) -> FlightContext:
    base: dict[str, object] = dict(now=100.0, phase=Phase.TRAJECTORY, state=FlightState(), config=FAST,
                                   last_frame_wall=99.9, last_telemetry_wall=99.9, position=(0.0, 0.0, 1.0),
                                   height_at_blind=None, landed=False, untrusted=False, rtt_problem="",
                                   left_offboard=False, mode_name="OFFBOARD")
    base.update(kw)
    return FlightContext(**base)  # type: ignore[arg-type]


def test_losing_the_vehicle_beats_stale_telemetry_and_latency() -> None:
    ctx = _ctx(last_frame_wall=80.0, last_telemetry_wall=80.0, rtt_problem="slow")
    fired = first_fired(PERIODIC, ctx)
    assert fired is not None and fired.kind is FailsafeKind.VEHICLE_LOST and fired.action is Action.END


def test_stale_telemetry_beats_latency() -> None:
    fired = first_fired(PERIODIC, _ctx(last_telemetry_wall=99.0, rtt_problem="slow"))
    assert fired is not None and fired.kind is FailsafeKind.TELEMETRY_STALE and fired.action is Action.BLIND_DESCENT


def test_blind_descent_bound_grows_with_height_and_is_capped() -> None:
    low, high = blind_descent_bound_s(0.2, FAST), blind_descent_bound_s(2.0, FAST)
    assert 2.0 < low < high <= FAST.blind_descent_max_s
    assert blind_descent_bound_s(1000.0, FAST) == FAST.blind_descent_max_s


# ---------------------------------------------------------------------------- exits after arming
def test_offboard_never_shown_is_disarmed_and_confirmed_before_ending() -> None:
    """#12.1: a PX4-like vehicle ACKs OFFBOARD but never shows it: quadii disarms it, then exits 6."""
    director, vehicle = _director(), ScriptedPx4(never_offboard=True)
    fly_scripted(director, vehicle, max_s=60.0)
    texts = _texts(director)
    assert director.outcome is Outcome.REFUSED and int(director.outcome) == 6, texts
    assert any("offboard mode failed" in t for t in texts), texts
    assert vehicle.disarm_requests >= 1 and not vehicle.armed, vehicle.commands
    assert director.phase is Phase.DONE and director.summary()["armed_at_end"] is False


def test_a_disarm_never_confirmed_ends_left_armed_in_one_line() -> None:
    director, vehicle = _director(), ScriptedPx4(never_offboard=True, refuse_disarm=True)
    fly_scripted(director, vehicle, max_s=60.0)
    texts = _texts(director)
    assert director.outcome is Outcome.LEFT_ARMED and int(director.outcome) == 10, texts
    assert vehicle.armed
    assert sum("still ARMED" in t for t in texts if t.startswith("error")) >= 1, texts


def test_a_completed_hover_lands_and_disarms() -> None:
    """The scripted vehicle does not move: take-off never climbs, but every phase is visited."""
    director, vehicle = _director(replace(FAST, land_timeout_s=3.0)), ScriptedPx4()
    fly_scripted(director, vehicle, max_s=90.0)
    phases = [p for p, _, _ in director.record.phases]
    assert phases[:6] == ["connect", "preflight", "stream", "arm", "offboard", "takeoff"], phases
    assert phases[-2:] == ["disarm", "done"], phases
    assert not vehicle.armed


def test_a_vehicle_that_never_lifts_off_is_landed_and_disarmed_not_reported_completed() -> None:
    """Too heavy or too weak for the thrust limit, the vehicle sat on the ground through the take-off:
    the no-lift-off failsafe lands it (exit 7) one second after the take-off's end, instead of
    flying the trajectory with the motors at the limit and reporting a completed flight."""
    director, vehicle = _director(), ScriptedPx4()           # it never moves: z = 0, the climb is 1 m
    fly_scripted(director, vehicle, max_s=90.0)
    texts = _texts(director)
    assert director.outcome is Outcome.FAILSAFE_LANDED and int(director.outcome) == 7, texts
    phases = [p for p, _, _ in director.record.phases]
    assert phases[5:] == ["takeoff", "trajectory", "land", "disarm", "done"], phases   # 1 s into it
    assert [k for k, _, _ in director.record.failsafes] == ["no_liftoff"], texts
    said = "no_liftoff: climbed 0.00 m of 1.00 m in the 3.0 s since the take-off began: the vehicle is too heavy"
    assert any(said in t for t in texts), texts
    fired_at = next(t for k, _, t in director.record.failsafes)
    takeoff_at = next(t for p, _, t in director.record.phases if p == "takeoff")
    assert fired_at is not None and takeoff_at is not None
    assert 2.0 + 1.0 <= fired_at - takeoff_at <= 2.0 + 1.0 + 0.05     # the 2 s climb, the 1 s grace
    assert not vehicle.armed and director.summary()["armed_at_end"] is False


def test_the_no_liftoff_check_waits_for_the_take_off_and_its_grace() -> None:
    state = FlightState(plan_t0=10.0, takeoff_s=2.0)
    state.begin_climb(0.0, 1.0)
    low = (0.0, 0.0, 0.3)
    check = NoLiftOff()
    assert check.check(_ctx(phase=Phase.TAKEOFF, state=state, position=low, vehicle_t=12.9)) is None
    fired = check.check(_ctx(phase=Phase.TRAJECTORY, state=state, position=low, vehicle_t=13.0))
    assert fired is not None and fired.kind is FailsafeKind.NO_LIFTOFF and fired.action is Action.LAND_HERE
    state.note_height(0.5)                                   # half the climb: lifted off, latched
    state.note_height(0.0)
    assert check.check(_ctx(phase=Phase.TRAJECTORY, state=state, position=low, vehicle_t=20.0)) is None
    level = FlightState(plan_t0=10.0, takeoff_s=2.0)
    level.begin_climb(1.0, 1.0)                              # already at the start's height: nothing to climb
    level.note_height(1.0)
    assert check.check(_ctx(phase=Phase.TRAJECTORY, state=level, position=(0.0, 0.0, 1.0), vehicle_t=20.0)) is None


# ---------------------------------------------------------------------------- the vehicle's clock
def _spoof_at(when: float, t_stamp: float) -> object:
    sent = [False]

    def inject(t: float) -> list[Message] | None:
        if t >= when and not sent[0]:
            sent[0] = True
            return [LocalPosition(t=t_stamp, position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0))]
        return None
    return inject


def test_one_sample_stamped_far_ahead_is_rejected_and_never_becomes_the_reference() -> None:
    """#12.2: time_boot_ms = 4e9 from the vehicle's system id, after TIMESYNC has answered."""
    director, vehicle = _director(), ScriptedPx4(never_offboard=True)
    fly_scripted(director, vehicle, max_s=60.0, before_tick=_spoof_at(1.5, 4e6))  # type: ignore[arg-type]
    assert director.rejections["vehicle clock"] == 1
    assert director.last_state is not None and director.last_state.t < 100.0
    assert director.record.phases[2][0] == "stream", director.record.phases     # the preflight still passed


def test_a_sample_far_ahead_before_timesync_is_rejected_by_the_wall_clock() -> None:
    director, vehicle = _director(), ScriptedPx4(never_offboard=True)
    # 0.2 s in: positions flow, TIMESYNC has not answered yet (the vehicle is found at the first HEARTBEAT)
    fly_scripted(director, vehicle, max_s=60.0, before_tick=_spoof_at(0.03, 4e6))  # type: ignore[arg-type]
    assert director.rejections["vehicle clock"] == 1
    assert director.last_state is not None and director.last_state.t < 100.0


# ---------------------------------------------------------------------------- the operator
def test_an_interrupt_while_waiting_for_the_vehicle_ends_130_and_says_nothing_was_armed() -> None:
    director = _director()
    director.poll(0.0)
    director.abort(0.5, "operator interrupt (Ctrl-C / SIGTERM)")
    assert director.finished and director.outcome is Outcome.INTERRUPTED and int(director.outcome) == 130
    assert any("nothing was armed" in t for t in _texts(director))


def test_positions_before_the_first_heartbeat_and_an_interrupt_do_not_crash() -> None:
    """#13: Ctrl-C about 1 s into ``fly --connect`` with positions but no HEARTBEAT yet."""
    director = _director()
    vehicle = ScriptedPx4(silent={Heartbeat})
    fly_scripted(director, vehicle, max_s=1.0)
    assert director.vehicle is None and director.last_state is None
    director.abort(1.0, "operator interrupt (Ctrl-C / SIGTERM)")
    assert director.outcome is Outcome.INTERRUPTED


def test_the_kill_switch_says_where_the_motors_were_killed() -> None:
    director, vehicle = _director(replace(FAST, trajectory_duration_s=30.0)), ScriptedPx4()
    vehicle.position = (0.0, 0.0, 1.0)
    vehicle.on_ground = False

    def kill_in_trajectory(t: float) -> list[Message] | None:
        if director.phase is Phase.TRAJECTORY and not director.state.killed:
            director.kill(t)
        return None
    fly_scripted(director, vehicle, max_s=60.0, before_tick=kill_in_trajectory)
    texts = _texts(director)
    assert director.outcome is Outcome.KILLED, texts
    assert any("motors killed in the air at 1.0 m" in t for t in texts), texts
    assert not vehicle.armed


def test_a_check_only_flight_runs_the_preflight_and_never_arms() -> None:
    director, vehicle = _director(), ScriptedPx4()
    director.check_only = True
    fly_scripted(director, vehicle, max_s=30.0)
    assert director.outcome is Outcome.COMPLETED and director.phase is Phase.DONE
    assert [p for p, _, _ in director.record.phases] == ["connect", "preflight", "done"]
    assert not any(cmd == 400 for _, cmd, _ in vehicle.commands)      # no arm request at all
    director, vehicle = _director(replace(FAST, battery_min_v=4.2)), ScriptedPx4()
    director.check_only = True
    fly_scripted(director, vehicle, max_s=30.0)
    assert director.outcome is Outcome.PREFLIGHT_FAILED
    assert any("battery 4.00 V below 4.20 V" in t for t in _texts(director))


def test_finding_the_vehicle_is_said_once() -> None:
    """#13: 'vehicle found' and 'vehicle 1/1 found, profile px4' printed the same news twice."""
    director, vehicle = _director(), ScriptedPx4()
    director.check_only = True
    fly_scripted(director, vehicle, max_s=30.0)
    found = [t for t in _texts(director) if "found" in t]
    assert found == ["info: vehicle 1/1 found, profile px4"], found
