"""Fuzzing the simulated vehicle's receiver (:meth:`SimAutopilot.handle`) with hypothesis.

A :class:`SimAutopilot` around the paper-case1 world, flying OFFBOARD (snapshotted once
from a real in-process flight with the ground's :class:`FlightDirector` over encoded
MAVLink bytes), gets random decoded frames interleaved with physics steps (``tick``):
SET_ATTITUDE_TARGET with NaN / inf / huge / non-unit quaternions, thrust outside 0..1,
wrong targets and random type masks (plus valid ones, so it keeps flying); COMMAND_LONG
with random ids and NaN / huge parameters; PARAM_SET with NaN / huge values; heartbeats,
parameter requests and TIMESYNC. The properties:

* nothing raises;
* a malformed setpoint (non-finite or non-unit quaternion, attitude ignored, non-finite
  rates, used thrust outside 0..1 or non-finite, wrong target system) never reaches the
  onboard loop (``world.onboard.setpoint`` is the very same object afterwards) and is
  counted in ``counters.setpoints_rejected``; a well-formed one is counted as accepted and,
  in OFFBOARD, applied exactly;
* every COMMAND_LONG to this system (or broadcast) gets exactly one COMMAND_ACK, with the
  command id and the sender as target, unless the command is configured as ignored (none);
  one to another system gets none;
* parameters stay finite and within their ranges, whatever PARAM_SET says;
* the onboard setpoint, the world state and every telemetry value sent stay finite.

A regression test at the end for the bug this fuzzing found (fixed in 56d76d6):
SET_MESSAGE_INTERVAL with a NaN interval raised out of ``handle``.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from link.codec import MavlinkCodec, message_id_of
from link.messages import (
    AttitudeTargetMask,
    CommandAck,
    CommandLong,
    Heartbeat,
    Message,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    Received,
    SetAttitudeTarget,
    SetMode,
    Timesync,
)
from quadii.control.gains import load_controller_config
from quadii.ground.config import GroundConfig
from quadii.ground.flight import FlightDirector, Phase
from quadii.model.params import load_vehicle
from quadii.sim.scenario import load_scenario
from quadii.sim.world import SimulatedWorld
from quadii.simvehicle.autopilot import SimAutopilot, SimVehicleConfig
from quadii.simvehicle.params import ardupilot_parameter_specs, gains_from_params, parameter_specs
from quadii.trajectory import named_trajectory

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
SCENARIO = CONFIGS / "scenarios" / "paper-case1.yaml"
VEHICLE_ID = 1


# ------------------------------------------------------------ an in-process flight

class InProcessFlight:
    """The ground's FlightDirector and the simulated vehicle exchanging encoded MAVLink 2
    bytes through two codecs, in one thread, the ground's wall clock stepping with the
    vehicle's physics (the shape of a lockstep ``quadii fly --sim``).

    ``ground_sent`` collects every message the director sends (the ground fuzz checks them).
    """

    def __init__(self, director: FlightDirector, autopilot: SimAutopilot, wall: float = 1000.0) -> None:
        self.director = director
        self.autopilot = autopilot
        self.wall = wall
        cfg = director.config
        self.ground_codec = MavlinkCodec(cfg.system_id, cfg.component_id)
        self.vehicle_codec = MavlinkCodec(autopilot.config.system_id, autopilot.config.component_id)
        self.ground_sent: list[Message] = []

    @classmethod
    def start(cls) -> InProcessFlight:
        scenario = load_scenario(SCENARIO)
        director = FlightDirector(GroundConfig(), load_vehicle(CONFIGS / "vehicles" / "paper-table1.yaml"),
                                  load_controller_config(CONFIGS / "controllers" / "paper-section5.yaml"),
                                  named_trajectory("paper-case1"))
        return cls(director, SimAutopilot(SimulatedWorld(scenario)))

    def clone(self) -> InProcessFlight:
        """An independent copy (codecs are rebuilt: pymavlink's structs cannot be copied)."""
        director, autopilot = copy.deepcopy((self.director, self.autopilot))
        return InProcessFlight(director, autopilot, self.wall)

    def from_ground(self, messages: list[Message]) -> None:
        for m in messages:
            self.ground_sent.append(m)
            for rx in self.vehicle_codec.feed(self.ground_codec.encode(m)):
                self.from_vehicle(self.autopilot.handle(rx))

    def from_vehicle(self, messages: list[Message]) -> None:
        for m in messages:
            for rx in self.ground_codec.feed(self.vehicle_codec.encode(m)):
                self.from_ground(self.director.on_frame(rx, self.wall))

    def poll(self) -> None:
        """The ground's timers at the current wall time."""
        self.from_ground(self.director.poll(self.wall))

    def step(self) -> None:
        """One physics step: the ground's poll, the vehicle's telemetry and its step."""
        self.poll()
        self.from_vehicle(self.autopilot.telemetry_now())
        self.from_vehicle(self.autopilot.step())
        self.wall += self.autopilot.world.dt

    def fly_until(self, phase: Phase, max_steps: int = 20_000) -> InProcessFlight:
        for _ in range(max_steps):
            if self.director.phase is phase:
                return self
            self.step()
        raise AssertionError(f"flight never reached {phase}: {[e.text for e in self.director.events]}")


_SNAPSHOTS: dict[Phase, InProcessFlight] = {}
#: the phases :func:`snapshot` offers, in flight order
SNAPSHOT_PHASES = (Phase.STREAM, Phase.ARM, Phase.OFFBOARD, Phase.TAKEOFF, Phase.TRAJECTORY, Phase.LAND,
                   Phase.DISARM)


def snapshot(phase: Phase = Phase.TRAJECTORY) -> InProcessFlight:
    """A copy of one flight just after it entered ``phase`` (one flight per test session:
    streaming, arming, offboard, take-off, trajectory, then an operator abort: land, disarm)."""
    if not _SNAPSHOTS:
        flight = InProcessFlight.start()
        for p in SNAPSHOT_PHASES[:5]:
            _SNAPSHOTS[p] = flight.fly_until(p).clone()
        flight.director.abort(flight.wall, "fuzz snapshot: land")
        for _ in range(300):            # well into the descent
            flight.step()
        _SNAPSHOTS[Phase.LAND] = flight.fly_until(Phase.LAND).clone()
        _SNAPSHOTS[Phase.DISARM] = flight.fly_until(Phase.DISARM).clone()
    return _SNAPSHOTS[phase].clone()


def flying() -> InProcessFlight:
    """A copy of the flight in its TRAJECTORY phase (the vehicle armed, OFFBOARD, hovering 1 m up)."""
    return snapshot(Phase.TRAJECTORY)


# ------------------------------------------------------------------------- values

F32_MAX = 3.4028234663852886e38
SPECIAL = [math.nan, math.inf, -math.inf, F32_MAX, -F32_MAX, 1e30, -1e30, 0.0, -0.0, 1e-45]
ANY_FLOAT = st.one_of(st.sampled_from(SPECIAL), st.floats(width=32), st.floats(-2.0, 2.0))


def _nonfinite(message: object) -> bool:
    values: list[Any] = []
    for f in dataclasses.fields(message):  # type: ignore[arg-type]
        v = getattr(message, f.name)
        values += list(v) if isinstance(v, tuple) else [v]
    return any(isinstance(v, float) and not math.isfinite(v) for v in values)


def received(message: Message, sysid: int = 255, compid: int = 190) -> Received:
    """A decoded frame as the codec delivers it (``nonfinite`` set honestly)."""
    return Received(message, sysid, compid, 0, message_id_of(message), 2, False, None, b"", _nonfinite(message))


@st.composite
def unit_quaternion(draw: st.DrawFn) -> tuple[float, float, float, float]:
    q = draw(st.tuples(*[st.floats(-1.0, 1.0)] * 4))
    n = math.sqrt(sum(v * v for v in q))
    if n < 1e-3:
        return (1.0, 0.0, 0.0, 0.0)
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


@st.composite
def any_quaternion(draw: st.DrawFn) -> tuple[float, float, float, float]:
    kind = draw(st.sampled_from(["unit", "level", "scaled", "special", "zero"]))
    if kind == "unit":
        return draw(unit_quaternion())
    if kind == "level":
        return (1.0, 0.0, 0.0, 0.0)
    if kind == "scaled":       # clearly not unit (the vehicle accepts |q| within 1e-3 of 1)
        q = draw(unit_quaternion())
        s = draw(st.one_of(st.floats(0.0, 0.99), st.floats(1.01, 1e30)))
        return (q[0] * s, q[1] * s, q[2] * s, q[3] * s)
    if kind == "special":
        q = list(draw(unit_quaternion()))
        q[draw(st.integers(0, 3))] = draw(st.sampled_from([math.nan, math.inf, -math.inf, F32_MAX]))
        return (q[0], q[1], q[2], q[3])
    return (0.0, 0.0, 0.0, 0.0)


RATES = st.one_of(st.just((0.0, 0.0, 0.0)), st.tuples(*[st.floats(-5.0, 5.0)] * 3),
                  st.tuples(ANY_FLOAT, ANY_FLOAT, ANY_FLOAT))
THRUST = st.one_of(st.floats(0.0, 1.0), st.floats(0.4, 0.6), st.sampled_from([*SPECIAL, -0.01, 1.01, 1.0, 2.0]))
TYPE_MASK = st.one_of(st.sampled_from([0, 7, 64, 128, 71, 255]), st.integers(0, 255))
TARGET = st.one_of(st.just(VEHICLE_ID), st.sampled_from([0, 2, 255]), st.integers(0, 255))


@st.composite
def hover_setpoint(draw: st.DrawFn) -> SetAttitudeTarget:
    """A valid setpoint close to hover (keeps the vehicle flying between the fuzz)."""
    yaw = draw(st.floats(-0.2, 0.2))
    return SetAttitudeTarget(t=0.0, target_system=VEHICLE_ID, target_component=1,
                             attitude=(math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)),
                             thrust=draw(st.floats(0.44, 0.52)), type_mask=draw(st.sampled_from([0, 7])))


SETPOINT = st.builds(SetAttitudeTarget, t=st.floats(0.0, 100.0), target_system=TARGET,
                     target_component=st.integers(0, 255), attitude=any_quaternion(), body_rates=RATES,
                     thrust=THRUST, type_mask=TYPE_MASK)

#: the commands the vehicle implements, and a few it does not
COMMAND_IDS = st.one_of(st.sampled_from([400, 176, 21, 511, 512, 520]),
                        st.sampled_from([400, 176, 21, 511, 512, 520, 0, 16, 22, 246, 65535]),
                        st.integers(0, 65535))
PARAM = st.one_of(st.sampled_from([1.0, 0.0, 21196.0, 6.0, 4.0, 3.0, 32.0, 31.0, 148.0, 1.0e4]),
                  st.sampled_from([*SPECIAL, -1.0, 2989.0, 242.0, 245.0, 1.0e6, 5000.0, 2.0, 8.0]),
                  st.floats(width=32))


def _command(command: int, target: int, params: list[float]) -> CommandLong:
    return CommandLong(target, 1, command, 0, *params)


#: the commands a ground station really sends (arm, force disarm, land, modes, rates, requests)
REAL_COMMANDS = [
    (400, [1.0]), (400, [0.0]), (400, [0.0, 21196.0]), (400, [1.0, 21196.0]), (21, []),
    (176, [1.0, 6.0]), (176, [1.0, 3.0]), (176, [1.0, 4.0, 6.0]), (176, [1.0, 4.0, 3.0]), (176, [0.0, 6.0]),
    (176, [1.0, 9.0]), (511, [32.0, 1e4]), (511, [31.0, -1.0]), (511, [245.0, 0.0]), (511, [1.0, 1e6]),
    (512, [148.0]), (512, [0.0]), (512, [242.0]), (512, [83.0]), (520, [1.0]),
]
COMMAND = st.one_of(
    st.builds(_command, COMMAND_IDS, TARGET, st.lists(PARAM, min_size=7, max_size=7)),
    st.sampled_from(REAL_COMMANDS).map(lambda c: _command(c[0], VEHICLE_ID, [*c[1], *[math.nan] * (7 - len(c[1]))])),
)
PARAM_NAMES = ["COM_OF_LOSS_T", "MPC_LAND_SPEED", "COM_DISARM_LAND", "COM_DISARM_PRFLT", "QII_LAMBDA_R",
               "QII_KS_P", "QII_LOMEGA_Y", "QII_GAMETA_R", "QII_SIGETA_P", "QII_EPS", "NOPE", ""]
PARAM_SET = st.builds(ParamSet, TARGET, st.integers(0, 255), st.one_of(st.sampled_from(PARAM_NAMES),
                                                                      st.text(max_size=16)),
                      st.one_of(st.sampled_from(SPECIAL), st.floats(width=32), st.floats(-1.0, 100.0)),
                      st.integers(0, 255))
OTHER = st.one_of(
    st.builds(Heartbeat, st.sampled_from([6, 2, 0, 18]), st.integers(0, 255), st.integers(0, 255),
              st.integers(0, 2**32 - 1), st.integers(0, 255)),
    st.builds(ParamRequestList, TARGET, st.integers(0, 255)),
    st.builds(ParamRequestRead, TARGET, st.integers(0, 255), st.sampled_from(PARAM_NAMES),
              st.integers(-(2**15), 2**15 - 1)),
    st.builds(Timesync, st.integers(-(2**63), 2**63 - 1), st.integers(-(2**63), 2**63 - 1)),
)
SENDER = st.one_of(st.just((255, 190)), st.tuples(st.integers(1, 255), st.integers(0, 255)))

OP = st.one_of(
    st.tuples(st.just("tick"), st.one_of(st.integers(1, 20), st.integers(1, 400))),
    st.tuples(st.just("frame"), hover_setpoint(), st.just((255, 190))),
    st.tuples(st.just("frame"), SETPOINT, SENDER),
    st.tuples(st.just("frame"), COMMAND, SENDER),
    st.tuples(st.just("frame"), PARAM_SET, SENDER),
    st.tuples(st.just("frame"), OTHER, SENDER),
)


# ----------------------------------------------------------------------- oracles

def setpoint_problem(m: SetAttitudeTarget) -> bool:
    """True when the setpoint must not be applied (the contract, written independently)."""
    q = m.attitude
    if m.target_system != VEHICLE_ID or not all(math.isfinite(v) for v in q):
        return True
    if abs(math.sqrt(sum(v * v for v in q)) - 1.0) > 1e-3:
        return True
    if m.type_mask & AttitudeTargetMask.ATTITUDE_IGNORE or not all(math.isfinite(v) for v in m.body_rates):
        return True
    thrust_used = not m.type_mask & AttitudeTargetMask.THROTTLE_IGNORE
    return thrust_used and not (math.isfinite(m.thrust) and 0.0 <= m.thrust <= 1.0)


def assert_vehicle_sane(ap: SimAutopilot) -> None:
    world = ap.world
    assert world.state.is_finite(), world.state
    sp = world.onboard.setpoint
    if sp is not None:
        assert all(math.isfinite(v) for v in (*sp.attitude, *sp.body_rates, sp.thrust, sp.collective)), sp
        assert abs(math.sqrt(sum(v * v for v in sp.attitude)) - 1.0) <= 1e-3, sp
        assert 0.0 <= sp.thrust <= 1.0, sp
    specs = parameter_specs(world.onboard.gains, ap.config.offboard_timeout_s)
    assert sorted(ap.params) == sorted(s.name for s in specs)
    for spec in specs:
        value = ap.params[spec.name]
        assert math.isfinite(value) and spec.minimum <= value <= spec.maximum, (spec.name, value)
    # the onboard attitude loop flies with the gains the parameters say
    assert gains_from_params(ap.params, world.onboard.gains) == world.onboard.gains


def assert_outputs_sane(out: list[Message]) -> None:
    """What the vehicle sends: finite numbers only, and encodable."""
    codec = MavlinkCodec(1, 1)
    for m in out:
        assert not _nonfinite(m), m
        codec.encode(m)


def check_frame(ap: SimAutopilot, m: Message, sender: tuple[int, int], ignored: frozenset[int]) -> list[Message]:
    """Hand one frame to the vehicle and check what it did."""
    before_sp = ap.world.onboard.setpoint
    accepted, rejected = ap.counters.setpoints_accepted, ap.counters.setpoints_rejected_total
    flying_offboard = ap.in_offboard and ap.armed and not ap.failsafe
    out = ap.handle(received(m, *sender))
    acks = [r for r in out if isinstance(r, CommandAck)]
    if isinstance(m, SetAttitudeTarget):
        assert not acks
        if setpoint_problem(m):
            assert ap.world.onboard.setpoint is before_sp, (m, ap.world.onboard.setpoint)
            assert ap.counters.setpoints_rejected_total == rejected + 1
            assert ap.counters.setpoints_accepted == accepted
        else:
            assert ap.counters.setpoints_accepted == accepted + 1
            assert ap.counters.setpoints_rejected_total == rejected
            sp = ap.world.onboard.setpoint
            if flying_offboard:
                assert sp is not None and sp.attitude == m.attitude and sp.t == ap.t
                ignore = (AttitudeTargetMask.BODY_ROLL_RATE_IGNORE, AttitudeTargetMask.BODY_PITCH_RATE_IGNORE,
                          AttitudeTargetMask.BODY_YAW_RATE_IGNORE)
                assert sp.body_rates == tuple(0.0 if m.type_mask & bit else r
                                              for bit, r in zip(ignore, m.body_rates, strict=True))
                if not m.type_mask & AttitudeTargetMask.THROTTLE_IGNORE:
                    assert sp.thrust == m.thrust
            else:
                assert sp is before_sp
    elif isinstance(m, CommandLong):
        if m.target_system in (0, VEHICLE_ID) and m.command not in ignored:
            assert len(acks) == 1, (m, out)
            ack = acks[0]
            assert (ack.command, ack.target_system, ack.target_component) == (m.command, *sender)
            assert 0 <= ack.result <= 8
        else:
            assert acks == [], (m, out)
    else:
        assert not acks
    if isinstance(m, ParamSet) and m.target_system in (0, VEHICLE_ID) and m.param_id in ap.params:
        values = [r for r in out if isinstance(r, ParamValue)]
        assert len(values) == 1 and values[0].param_id == m.param_id
        assert values[0].value == ap.params[m.param_id]
        spec = {s.name: s for s in parameter_specs(ap.world.onboard.gains, 0.5)}[m.param_id]
        if math.isfinite(m.value) and spec.minimum <= m.value <= spec.maximum:
            assert ap.params[m.param_id] == m.value
    return out


def run_ops(ap: SimAutopilot, ops: list[tuple[Any, ...]], ignored: frozenset[int] = frozenset()) -> None:
    for op in ops:
        if op[0] == "tick":
            for _ in range(op[1]):
                assert_outputs_sane(ap.tick())
        else:
            _, m, sender = op
            assert_outputs_sane(check_frame(ap, m, sender, ignored))
        assert_vehicle_sane(ap)


# ---------------------------------------------------------------------- properties

@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.lists(OP, min_size=1, max_size=40))
def test_random_frames_in_flight_never_raise_nor_reach_the_attitude_loop(ops: list[tuple[Any, ...]]) -> None:
    ap = flying().autopilot
    assert ap.in_offboard and ap.armed
    run_ops(ap, ops)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.frozensets(st.sampled_from([400, 176, 21, 511, 512, 520, 4242])),
       st.lists(OP, min_size=1, max_size=25))
def test_ignored_commands_get_no_ack_all_others_exactly_one(ignored: frozenset[int],
                                                            ops: list[tuple[Any, ...]]) -> None:
    ap = flying().autopilot
    ap.config = dataclasses.replace(ap.config, ignore_commands=ignored)
    run_ops(ap, ops, ignored)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.one_of(SETPOINT, COMMAND, PARAM_SET, OTHER), min_size=1, max_size=30))
def test_random_frames_on_the_ground_disarmed(messages: list[Message]) -> None:
    """A fresh vehicle on the ground (not armed, POSCTL): the same contract."""
    ap = SimAutopilot(SimulatedWorld(_scenario()))
    for m in messages:
        assert_outputs_sane(check_frame(ap, m, (255, 190), frozenset()))
        assert_outputs_sane(ap.tick())
        assert_vehicle_sane(ap)


_SCENARIO_CACHE: list[Any] = []


def _scenario() -> Any:
    if not _SCENARIO_CACHE:
        _SCENARIO_CACHE.append(load_scenario(SCENARIO))
    return _SCENARIO_CACHE[0]


# ------------------------------------------- regression of the bug found (fixed in 56d76d6)

@pytest.mark.parametrize("interval", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("msg_id", [0.0, 31.0, 32.0, 83.0, 245.0])
def test_set_message_interval_with_a_non_finite_interval_is_acked_not_raised(msg_id: float, interval: float) -> None:
    """Was: SET_MESSAGE_INTERVAL (511) with interval NaN computed 1e6 / NaN and round(NaN) raised
    ValueError out of handle(), with no COMMAND_ACK."""
    ap = SimAutopilot(SimulatedWorld(_scenario()))
    out = ap.handle(received(CommandLong(1, 1, 511, 0, msg_id, interval)))
    assert [type(m) for m in out].count(CommandAck) == 1
    assert_vehicle_sane(ap)
    assert_outputs_sane(out + ap.tick())


# ------------------------------------------------------------- the ArduPilot personality

AP_PARAM_NAMES = ["GUID_OPTIONS", "GUID_TIMEOUT", "WPNAV_SPEED_UP", "WPNAV_SPEED_DN", "LAND_SPEED",
                  "DISARM_DELAY", "FS_GCS_ENABLE", "FS_GCS_TIMEOUT", "PSC_POSZ_P", "PSC_VELZ_P", "PSC_VELZ_I",
                  "QII_EPS", "COM_OF_LOSS_T", "NOPE"]
AP_PARAM_SET = st.builds(ParamSet, TARGET, st.integers(0, 255), st.sampled_from(AP_PARAM_NAMES),
                         st.one_of(st.sampled_from([*SPECIAL, 8.0, 0.0, 1.0, 3.0, 9.5]), st.floats(width=32)),
                         st.integers(0, 255))
AP_SET_MODE = st.builds(SetMode, TARGET, st.sampled_from([0, 1, 129, 255]),
                        st.one_of(st.sampled_from([0, 2, 4, 5, 9, 20, 99]), st.integers(0, 2**32 - 1)))
AP_MODES = st.sampled_from([(176, [1.0, m]) for m in (0.0, 2.0, 4.0, 5.0, 9.0, 20.0, 99.0, math.nan)])
AP_OP = st.one_of(
    st.tuples(st.just("tick"), st.integers(1, 400)),
    st.tuples(st.just("frame"), hover_setpoint(), st.just((255, 190))),
    st.tuples(st.just("frame"), SETPOINT, SENDER),
    st.tuples(st.just("frame"), st.one_of(COMMAND, AP_MODES.map(
        lambda c: _command(c[0], VEHICLE_ID, [*c[1], *[math.nan] * (7 - len(c[1]))]))), SENDER),
    st.tuples(st.just("frame"), AP_PARAM_SET, SENDER),
    st.tuples(st.just("frame"), AP_SET_MODE, SENDER),
)


def ardupilot_flying() -> SimAutopilot:
    """An ArduPilot-personality vehicle armed in GUIDED_NOGPS, 0.5 m up (climb-rate thrust)."""
    ap = SimAutopilot(SimulatedWorld(_scenario()), SimVehicleConfig(autopilot="ardupilot"))
    ap.handle(received(CommandLong(1, 1, 176, 0, 1.0, 20.0)))
    ap.handle(received(CommandLong(1, 1, 400, 0, 1.0)))
    while ap.world.state.position[2] < 0.5:
        ap.handle(received(SetAttitudeTarget(t=ap.t, target_system=1, target_component=1, type_mask=7,
                                             attitude=(1.0, 0.0, 0.0, 0.0), body_rates=(0.0, 0.0, 0.0),
                                             thrust=0.75)))
        for _ in range(20):
            ap.tick()
    return ap


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.lists(AP_OP, min_size=1, max_size=30))
def test_random_frames_against_the_ardupilot_personality(ops: list[tuple[Any, ...]]) -> None:
    """Nothing raises; every COMMAND_LONG / SET_MODE to it gets one COMMAND_ACK (SET_MODE's with
    command 11); what reaches the attitude loop is finite, unit and within 0..1; parameters stay
    in range; everything sent is finite and encodable."""
    ap = ardupilot_flying()
    specs = {s.name: s for s in ardupilot_parameter_specs(ap.world.onboard.gains)}
    for op in ops:
        if op[0] == "tick":
            for _ in range(op[1]):
                assert_outputs_sane(ap.tick())
        else:
            _, m, sender = op
            out = ap.handle(received(m, *sender))
            assert_outputs_sane(out)
            acks = [r for r in out if isinstance(r, CommandAck)]
            if isinstance(m, (CommandLong, SetMode)) and m.target_system in (0, VEHICLE_ID):
                assert len(acks) == 1, (m, out)
                assert acks[0].command == (11 if isinstance(m, SetMode) else m.command)
            else:
                assert acks == [], (m, out)
        world = ap.world
        assert world.state.is_finite(), world.state
        sp = world.onboard.setpoint
        if sp is not None:
            assert all(math.isfinite(v) for v in (*sp.attitude, *sp.body_rates, sp.thrust, sp.collective)), sp
            assert abs(math.sqrt(sum(v * v for v in sp.attitude)) - 1.0) <= 1e-3 and 0.0 <= sp.thrust <= 1.0, sp
        assert sorted(ap.params) == sorted(specs)
        for name, spec in specs.items():
            assert math.isfinite(ap.params[name]) and spec.minimum <= ap.params[name] <= spec.maximum
