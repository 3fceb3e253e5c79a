"""The position gate and the vehicle clock on their own: scripted samples, a fake clock."""

from __future__ import annotations

from link.timesync import TimesyncSample
from quadii.ground.telemetry_gate import GateLimits, PositionGate, Rejection, VehicleClock


def _sync(clock: VehicleClock, now: float, vehicle_t: float, rtt: float = 0.002) -> None:
    clock.add(TimesyncSample(t=now, rtt_ns=round(rtt * 1e9), offset_ns=(vehicle_t - now) * 1e9, over_threshold=False))


def _real_time_clock(offset: float = 100.0, until: float = 3.0) -> VehicleClock:
    clock = VehicleClock()
    now = 0.0
    while now <= until:
        _sync(clock, now, now + offset)
        now += 0.25
    return clock


def test_a_real_time_clock_is_recognised_and_predicted() -> None:
    clock = _real_time_clock()
    assert clock.real_time and not clock.free_running
    pred = clock.predict(3.1)
    assert pred is not None and abs(pred - 103.1) < 1e-9


def test_a_lockstep_clock_is_latched_free_running() -> None:
    clock = VehicleClock()
    for k in range(12):
        _sync(clock, 0.25 * k, 2.5 * k)            # ten times real time
    assert clock.free_running and not clock.real_time
    for k in range(12, 30):                        # back to real time: still free running (latched)
        _sync(clock, 0.25 * k, 30.0 + 0.25 * k)
    assert not clock.real_time
    assert clock.rate_bound() >= 2.0


def test_samples_far_from_the_clock_are_rejected_both_ways() -> None:
    gate = PositionGate(GateLimits(), _real_time_clock())
    p = (0.0, 0.0, 1.0)
    v = (0.0, 0.0, 0.0)
    assert gate.judge(103.0, p, v, 3.0, predicting=True).rejected is None
    ahead = gate.judge(4_000_000.0, p, v, 3.01, predicting=True)
    assert ahead.rejected is Rejection.CLOCK and "TIMESYNC" in ahead.message
    behind = gate.judge(103.005 - 2.0, p, v, 3.02, predicting=True)
    assert behind.rejected is Rejection.CLOCK       # the clock is judged before the order
    assert gate.judge(102.99, p, v, 3.03, predicting=True).rejected is Rejection.OLD
    # after a silence: a sample 2 s behind the clock but newer than the last one is still off the clock
    late = gate.judge(103.5, p, v, 6.0, predicting=True)
    assert late.rejected is Rejection.CLOCK
    assert gate.judge(106.0, p, v, 6.0, predicting=True).rejected is None


def test_without_timesync_the_wall_clock_bounds_a_jump_ahead() -> None:
    gate = PositionGate(GateLimits(), VehicleClock())
    p, v = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    assert gate.judge(1.0, p, v, 10.0, predicting=False).rejected is None
    assert gate.judge(4e6, p, v, 10.01, predicting=False).rejected is Rejection.CLOCK
    assert gate.judge(1.01, p, v, 10.02, predicting=False).rejected is None
    assert gate.last_time == 1.01


def test_a_drift_the_velocity_does_not_explain_is_rejected() -> None:
    """A stream that moves 1 m/s while reporting zero velocity (a spoofer's) fails the consistency check."""
    gate = PositionGate(GateLimits(), VehicleClock())
    rejected = []
    for k in range(100):
        t = 0.01 * k
        r = gate.judge(t, (1.0 * t, 0.0, 1.0), (0.0, 0.0, 0.0), t, predicting=True).rejected
        rejected.append(r)
    assert Rejection.INCONSISTENT in rejected
    first = rejected.index(Rejection.INCONSISTENT)
    assert first * 0.01 < 0.5      # caught within half a second (0.15 m of drift unexplained)


def test_a_consistent_stream_is_never_rejected() -> None:
    gate = PositionGate(GateLimits(), VehicleClock())
    for k in range(500):
        t = 0.01 * k
        r = gate.judge(t, (0.5 * t, 0.2 * t, 1.0), (0.5, 0.2, 0.0), t, predicting=True)
        assert r.rejected is None and not r.untrusted


def test_too_many_rejections_make_the_stream_untrusted() -> None:
    gate = PositionGate(GateLimits(max_rejected_fraction=0.3), VehicleClock())
    p, v = (0.0, 0.0, 1.0), (0.0, 0.0, 0.0)
    untrusted = False
    for k in range(200):
        t = 0.01 * k
        gate.judge(t, p, v, t, predicting=True)
        if k % 2:      # every other sample a duplicate of the last one (a second stream's)
            untrusted = gate.judge(t, p, v, t, predicting=True).untrusted or untrusted
    assert untrusted and gate.untrusted


def test_a_second_stream_interleaved_with_the_vehicles_makes_it_untrusted() -> None:
    """A spoofer stamping its samples just after the vehicle's: every sample is newer than the last
    and close to it, but twice as many arrive per vehicle second as the vehicle sends."""
    gate = PositionGate(GateLimits(), VehicleClock())
    p, v = (0.0, 0.0, 1.0), (0.0, 0.0, 0.0)
    for k in range(100):                         # the vehicle alone, 100 Hz
        assert not gate.judge(0.01 * k, p, v, 0.01 * k, predicting=True).untrusted
    verdicts = []
    for k in range(100, 140):                    # and a second stream 2 ms behind each of its samples
        t = 0.01 * k
        verdicts.append(gate.judge(t, p, v, t, predicting=True))
        verdicts.append(gate.judge(t + 0.002, p, v, t + 0.002, predicting=True))
    flagged = [i for i, r in enumerate(verdicts) if r.untrusted]
    assert flagged and flagged[0] < 40, flagged[:3]          # within 0.2 s of the second stream
    assert "second position stream" in verdicts[flagged[0]].message


def test_lost_samples_do_not_look_like_a_second_stream() -> None:
    gate = PositionGate(GateLimits(), VehicleClock())
    p, v = (0.0, 0.0, 1.0), (0.0, 0.0, 0.0)
    t = 0.0
    for k in range(400):
        t += 0.01 * (3 if k % 4 == 0 else 1)     # a lossy link: gaps, never closer than the vehicle sends
        assert not gate.judge(t, p, v, t, predicting=True).untrusted
