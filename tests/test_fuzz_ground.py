"""Fuzzing the ground's receiver (:meth:`FlightDirector.on_frame` / :meth:`poll`) with hypothesis.

A real flight (paper case 1: the ground's FlightDirector with ``GroundConfig()`` against
the in-process simulated vehicle, over encoded MAVLink 2 bytes) is flown once to its
TRAJECTORY phase and snapshotted. Each example continues a copy of it while injecting,
through the same ground codec, LOCAL_POSITION_NED and ATTITUDE_QUATERNION with NaN / inf /
float32-extreme / negative values, timestamps going backwards, repeated or jumping ahead,
frames from other system ids, random COMMAND_ACKs, STATUSTEXTs, SYS_STATUS,
EXTENDED_SYS_STATE, HEARTBEATs and TIMESYNCs, and stretches of silence (stale telemetry).
The properties:

* nothing escapes ``on_frame`` / ``poll`` (and everything the director sends encodes);
* every SET_ATTITUDE_TARGET the director sends is addressed to the vehicle and has a finite
  unit quaternion (|q| within 1e-6 of 1), finite body rates, and a thrust within
  [thrust_min, thrust_max] of the controller configuration, or exactly 0 (idle);
* every position sample is accounted for exactly once: non-finite or not newer than the last
  one accepted -> ``stats.telemetry_rejected``; farther than ``max_position_jump_m`` from the
  prediction, while setpoints stream -> ``stats.telemetry_glitches`` (until it stays: accepted after
  ``glitch_accept_after`` of them); else used (``telemetry_samples``, ``last_state``);
  a non-finite ATTITUDE_QUATERNION is not used either;
* every frame from another system id is counted in ``stats.foreign_frames`` and changes
  nothing else.

Regression tests at the end for the bugs this fuzzing found (fixed in 56d76d6 and 5aacbec):
stale-descent setpoints outside the thrust limits and past the uint32 time range; position
outliers outside the geofence flying the vehicle out of it.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from link.codec import MavlinkCodec
from link.messages import (
    AttitudeQuaternion,
    CommandAck,
    ExtendedSysState,
    Heartbeat,
    LocalPosition,
    Message,
    SetAttitudeTarget,
    StatusText,
    SysStatus,
    Timesync,
)
from quadii.ground.flight import FlightDirector, Phase

from .test_fuzz_vehicle import F32_MAX, RATES, SNAPSHOT_PHASES, InProcessFlight, any_quaternion, flying, snapshot

VEHICLE = (1, 1)

# ------------------------------------------------------------------------ values

F32 = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, F32_MAX, -F32_MAX, 1e30, -1e30, 0.0, -0.0]),
                st.floats(width=32))
NEAR = st.floats(-2.0, 2.0)
VEC3 = st.one_of(st.tuples(NEAR, NEAR, NEAR), st.tuples(F32, F32, F32), st.tuples(NEAR, F32, NEAR))
MAX_MS = 2**32 - 1
#: a timestamp relative to the last accepted one (ms: backwards, equal, just after, far ahead)
#: or absolute (anything in the uint32 range of time_boot_ms)
TIME = st.one_of(
    st.tuples(st.just("rel"), st.sampled_from([-1000, -10, -1, 0, 0, 1, 10, 20])),
    st.tuples(st.just("rel"), st.integers(-60_000, 60_000)),
    st.tuples(st.just("abs"), st.sampled_from([0, 1, MAX_MS])),
    st.tuples(st.just("abs"), st.integers(0, MAX_MS)),
)
SENDER = st.one_of(st.just(VEHICLE), st.just(VEHICLE), st.tuples(st.just(1), st.integers(0, 255)),
                   st.tuples(st.integers(2, 255), st.integers(0, 255)), st.just((255, 190)))
U8 = st.integers(0, 255)

OTHER = st.one_of(
    st.builds(CommandAck, st.one_of(st.sampled_from([400, 176, 511, 512]), st.integers(0, 65535)), U8, U8,
              st.integers(-(2**31), 2**31 - 1), st.sampled_from([0, 255]) | U8, st.sampled_from([0, 190]) | U8),
    st.builds(StatusText, U8, st.text(max_size=50).filter(lambda t: len(t.encode()) <= 50),
              st.integers(0, 2**16 - 1), U8),
    st.builds(SysStatus, battery_voltage=st.one_of(st.none(), st.floats(0.0, 65.0)),
              battery_remaining=st.one_of(st.none(), st.integers(0, 100))),
    st.builds(ExtendedSysState, U8, U8),
    st.builds(Heartbeat, st.sampled_from([2, 6, 0]), st.sampled_from([12, 3, 8, 0]), U8,
              st.sampled_from([6 << 16, 3 << 16, (4 << 16) | (6 << 24), 0]) | st.integers(0, 2**32 - 1), U8),
    st.builds(Timesync, st.integers(-(2**63), 2**63 - 1), st.integers(-(2**63), 2**63 - 1)),
)

OPS: dict[str, st.SearchStrategy[tuple[Any, ...]]] = {
    "sim": st.tuples(st.just("sim"), st.one_of(st.integers(1, 20), st.integers(1, 300))),
    "position": st.tuples(st.just("position"), TIME, VEC3, VEC3, SENDER),
    "attitude": st.tuples(st.just("attitude"), TIME, any_quaternion(), RATES, SENDER),
    "other": st.tuples(st.just("other"), OTHER, SENDER),
    "silence": st.tuples(st.just("silence"), st.one_of(st.floats(0.01, 0.4), st.floats(0.01, 1.5))),
}
#: flying on between the fuzz three times as often as falling silent
OP = st.sampled_from(["sim"] * 3 + ["position"] * 3 + ["attitude", "other", "other", "silence"]).flatmap(
    OPS.__getitem__)


# ----------------------------------------------------------------------- checks

def assert_setpoints_sane(director: FlightDirector, sent: list[Message]) -> None:
    limits = director.controller_config.setpoint
    assert director.vehicle is not None
    for m in sent:
        if not isinstance(m, SetAttitudeTarget):
            continue
        lo, hi = limits.thrust_min, limits.thrust_max
        q = m.attitude
        assert all(math.isfinite(v) for v in q), m
        assert abs(math.sqrt(sum(v * v for v in q)) - 1.0) <= 1e-6, m
        assert all(math.isfinite(v) for v in m.body_rates), m
        assert math.isfinite(m.thrust), m
        assert m.thrust == 0.0 or lo - 1e-12 <= m.thrust <= hi + 1e-12, (
            m, director.phase, [e.text for e in director.events[-5:]])
        assert (m.target_system, m.target_component) == director.vehicle


def _ms(director: FlightDirector, spec: tuple[str, int]) -> int:
    kind, value = spec
    if kind == "abs":
        return value
    base = round(director.last_state.t * 1000) if director.last_state else 0
    return min(max(base + value, 0), MAX_MS)


class Injector:
    """Frames from any (sysid, compid), encoded by that sender's codec and decoded by the
    flight's own ground codec, then handed to the director like the runner does."""

    def __init__(self, flight: InProcessFlight) -> None:
        self.flight = flight
        self.codecs: dict[tuple[int, int], MavlinkCodec] = {}

    def inject(self, message: Message, sender: tuple[int, int]) -> None:
        f, d = self.flight, self.flight.director
        codec = self.codecs.setdefault(sender, MavlinkCodec(*sender))
        for rx in f.ground_codec.feed(codec.encode(message)):
            before = telemetry_counts(d)
            last = d.last_state
            last_attitude = d.last_attitude
            streaming = d.last_setpoint is not None
            rejections_before = dict(d.rejections)
            out = d.on_frame(rx, f.wall)
            after = telemetry_counts(d)
            delta = tuple(a - b for a, b in zip(after, before, strict=True))
            if rx.sysid != VEHICLE[0]:
                assert delta == (0, 0, 0, 1)
                assert not any(isinstance(m, SetAttitudeTarget) for m in out)
            elif isinstance(rx.message, LocalPosition):
                m = rx.message
                assert rx.nonfinite == (not all(math.isfinite(v) for v in (*m.position, *m.velocity)))
                why = {k: n - rejections_before.get(k, 0) for k, n in d.rejections.items()
                       if n != rejections_before.get(k, 0)}
                if rx.nonfinite or (last is not None and m.t <= last.t):
                    assert delta == (0, 1, 0, 0), (m, last)
                    assert d.last_state is last
                elif why == {"vehicle clock": 1}:
                    # stamped off the vehicle's clock (TIMESYNC, or faster than the wall clock allows)
                    assert delta == (0, 1, 0, 0) and d.last_state is last, (m, last)
                elif why == {"position and velocity disagree": 1}:
                    assert delta == (0, 0, 1, 0) and d.last_state is last, (m, last)
                elif not d.telemetry_trusted:
                    # the stream is untrusted: the ground flies blind, on no new sample (the gate
                    # still judges them: one may be older than the gate's own latest)
                    assert delta in ((0, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0)) and d.last_state is last, delta
                else:
                    # the glitch filter: a sample far from where the last one predicts is held back
                    # (while setpoints stream: the last one is repeated meanwhile)
                    jump = 0.0
                    if last is not None and m.t - last.t <= 0.5 and streaming:
                        dt = m.t - last.t
                        jump = math.dist(m.position, [last.position[i] + last.velocity[i] * dt for i in range(3)])
                    if delta == (0, 0, 1, 0):
                        assert jump > d.config.max_position_jump_m and d.last_state is last, (m, last)
                    else:
                        assert delta == (1, 0, 0, 0), (m, last, delta)
                        assert d.last_state is not None and d.last_state.t == m.t
                        # a jump is believed only after glitch_accept_after rejections of it
                        assert jump <= d.config.max_position_jump_m or after[2] >= d.config.glitch_accept_after
            elif isinstance(rx.message, AttitudeQuaternion) and rx.nonfinite:
                assert d.last_attitude == last_attitude
            f.from_ground(out)


def telemetry_counts(d: FlightDirector) -> tuple[int, int, int, int]:
    s = d.stats
    return (s.telemetry_samples, s.telemetry_rejected, s.telemetry_glitches, s.foreign_frames)


def run_ops(flight: InProcessFlight, ops: list[tuple[Any, ...]]) -> None:
    d = flight.director
    injector = Injector(flight)
    for op in ops:
        kind = op[0]
        if kind == "sim":
            for _ in range(op[1]):
                flight.step()
        elif kind == "position":
            _, t, position, velocity, sender = op
            injector.inject(LocalPosition(_ms(d, t) / 1000.0, position, velocity), sender)
        elif kind == "attitude":
            _, t, attitude, rates, sender = op
            injector.inject(AttitudeQuaternion(_ms(d, t) / 1000.0, attitude, rates), sender)
        elif kind == "other":
            injector.inject(op[1], op[2])
        else:
            # the vehicle falls silent (the ground keeps polling every 10 ms), then resumes
            end = flight.wall + op[1]
            while flight.wall < end:
                flight.poll()
                flight.wall += 0.01
        assert_setpoints_sane(d, flight.ground_sent)
        flight.ground_sent.clear()


# ------------------------------------------------------------------------ properties

@pytest.mark.integration
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.sampled_from([Phase.TRAJECTORY, *SNAPSHOT_PHASES, Phase.TRAJECTORY, Phase.LAND]),
       st.lists(OP, min_size=3, max_size=40))
def test_random_telemetry_in_flight_never_raises_and_setpoints_stay_valid(phase: Phase,
                                                                          ops: list[tuple[Any, ...]]) -> None:
    flight = snapshot(phase)
    assert flight.director.phase is phase
    run_ops(flight, ops)


def test_the_snapshot_flight_is_clean() -> None:
    """The unfuzzed flight: nothing rejected, nothing foreign, setpoints valid all along."""
    flight = flying()
    d = flight.director
    assert (d.stats.telemetry_rejected, d.stats.foreign_frames) == (0, 0)
    assert d.stats.setpoints_sent > 100
    run_ops(flight, [("sim", 500)])
    assert d.phase is Phase.TRAJECTORY and not d.record.failsafes


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_position_is_rejected_and_counted(value: float) -> None:
    flight = flying()
    d = flight.director
    before = (d.stats.telemetry_rejected, d.last_state)
    Injector(flight).inject(LocalPosition(d.last_state.t + 0.001 if d.last_state else 0.0, (value, 0.0, 1.0),
                                          (0.0, 0.0, 0.0)), VEHICLE)
    assert d.stats.telemetry_rejected == before[0] + 1 and d.last_state is before[1]


# ------------------------------------ regressions of the bugs found (fixed in 56d76d6, 5aacbec)

def test_stale_descent_setpoints_stay_encodable_near_the_end_of_time_boot_ms() -> None:
    """Was: the stale-descent setpoint was stamped last vehicle time + silence, unbounded; near the
    end of the uint32 time_boot_ms range (49.7 days) it could not be encoded (EncodeError out of
    GroundRunner.run)."""
    flight = flying()
    d = flight.director
    Injector(flight).inject(LocalPosition((2**32 - 1) / 1000.0, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0)), VEHICLE)
    codec = MavlinkCodec(255, 190)
    for k in range(100):                       # one second without telemetry: stale descent
        for m in d.poll(flight.wall + 0.01 * k):
            codec.encode(m)
    assert d.stats.stale_descent_setpoints > 0


def test_stale_descent_thrust_stays_within_the_controller_limits() -> None:
    """Was: the stale-descent thrust (0.9 x the hover thrust of the m/b estimate) was clamped to
    [0, 1], not [thrust_min, thrust_max]: up to full throttle with the estimate near its 3x bound."""
    flight = flying()
    d = flight.director
    assert d.last_state is not None
    # one position sample 0.589 s later, 1 m lower: the I&I m/b estimate rises to 2.22 x nominal
    t = round((d.last_state.t + 0.589) * 1000) / 1000
    Injector(flight).inject(LocalPosition(t, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), VEHICLE)
    polled: list[Message] = []
    for k in range(100):                       # then one second without telemetry: stale descent
        polled += d.poll(flight.wall + 0.01 * k)
    assert d.stats.stale_descent_setpoints > 0
    assert_setpoints_sane(d, polled)


def _fly_after_outliers(samples: int) -> None:
    """``samples`` position samples 10 m off (x = 10, outside the 3 m fence), then 6 s of flight:
    the vehicle must stay within the geofence (0.5 m of slack)."""
    flight = flying()
    d = flight.director
    injector = Injector(flight)
    for _ in range(samples):
        assert d.last_state is not None
        t = round((d.last_state.t + 0.001) * 1000) / 1000
        injector.inject(LocalPosition(t, (10.0, 0.0, 1.0), (0.0, 0.0, 0.0)), VEHICLE)
    lo, hi = d.config.geofence_min_m, d.config.geofence_max_m
    for _ in range(6000):
        flight.step()
        p = flight.autopilot.world.state.position
        assert all(lo[i] - 0.5 <= p[i] <= hi[i] + 0.5 for i in range(3)), (p, d.phase)


@pytest.mark.parametrize("samples", [1, 2, 5, 7, 8, 20])
def test_position_outliers_outside_the_geofence_do_not_fly_the_vehicle_out_of_it(samples: int) -> None:
    """Was: one position sample outside the geofence (a glitch) fired the geofence failsafe and the
    landing was planned from it: the vehicle, at x = 0, flew 10 m out and landed there (56d76d6:
    glitch filter, geofence after 3 samples); 8 or more samples in a row still did (5aacbec: fault
    landings hold the measured horizontal position)."""
    _fly_after_outliers(samples)
