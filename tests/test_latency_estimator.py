"""The delay estimator (quadii/ground/latency.py): jitter, outliers, clock jumps, asymmetry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadii.errors import ConfigError
from quadii.ground.latency import DelayEstimator


class Link:
    """A simulated link: downlink/uplink delays per packet, the vehicle clock = ground + offset."""

    def __init__(self, down: float, up: float, jitter: float, seed: int = 0, sensing: float = 0.0) -> None:
        self.down, self.up, self.jitter, self.sensing = down, up, jitter, sensing
        self.rng = np.random.default_rng(seed)
        self.offset = 50.0

    def draw(self, base: float) -> float:
        return max(0.0, base + self.rng.uniform(-self.jitter, self.jitter))

    def timesync(self, est: DelayEstimator, now: float, extra_up: float = 0.0) -> None:
        """An exchange answered at ground time now: (RTT, offset) as TIMESYNC computes them."""
        up, down = self.draw(self.up) + extra_up, self.draw(self.down)
        ts1 = now - up - down
        tc1 = ts1 + up + self.offset              # the vehicle's clock when it answered
        est.on_timesync(now - ts1, (2.0 * tc1 - ts1 - now) / 2.0)


def _fly(link: Link, est: DelayEstimator, n: int, t0: float = 0.0,
         late: dict[int, float] | None = None) -> list[tuple[float, float, float | None]]:
    """n telemetry samples at 100 Hz: (true sample delay, horizon_s, sample_age_s) for each."""
    out = []
    for k in range(n):
        now = t0 + 0.01 * k
        if k % 25 == 0:
            link.timesync(est, now)
        d = link.sensing + link.draw(link.down) + (late or {}).get(k, 0.0)
        e = est.on_sample(now - d + link.offset, now)
        out.append((d, e.horizon_s, e.sample_age_s))
    return out


def test_nothing_known_before_timesync() -> None:
    est = DelayEstimator()
    e = est.on_sample(12.0, 3.0)
    assert e.horizon_s == 0.0 and e.sample_age_s is None and e.uplink_s is None and e.rtt_s is None


def test_jitter_each_samples_own_delay_plus_the_typical_uplink() -> None:
    """+-10 ms of jitter each way: the horizon follows each sample's real downlink delay (it is
    measured) plus the median uplink; its error is only the uplink's unknowable jitter share."""
    link = Link(down=0.03, up=0.03, jitter=0.01, seed=1)
    est = DelayEstimator()
    rows = _fly(link, est, 1000)[60:]
    errors = [h - (d + 0.03) for d, h, _ in rows]
    assert abs(float(np.median(errors))) < 0.003
    assert float(np.percentile(np.abs(errors), 95)) < 0.008
    # the per-sample part is real: horizons spread like the downlink's jitter (not a constant)
    assert float(np.std([h for _, h, _ in rows])) > 0.004
    ages = [a for _, _, a in rows if a is not None]
    assert abs(float(np.median(ages)) - 0.03) < 0.004


def test_outliers_do_not_move_the_estimates() -> None:
    """Late samples (scheduling pauses) and late TIMESYNC answers: the median RTT stays, a late
    sample's extra delay is used but capped, the others are not affected."""
    link = Link(down=0.02, up=0.02, jitter=0.002, seed=2)
    est = DelayEstimator(max_extra_s=0.2)
    late = {k: 0.5 for k in range(100, 1000, 37)}          # 0.5 s pauses, ~3 % of samples
    out = []
    for k in range(1000):
        now = 0.01 * k
        if k % 25 == 0:
            link.timesync(est, now, extra_up=0.4 if k % 75 == 0 else 0.0)   # a third of them late
        d = link.draw(link.down) + late.get(k, 0.0)
        out.append((k, d, est.on_sample(now - d + link.offset, now)))
    rtt = est.rtt_s
    assert rtt is not None and abs(rtt - 0.04) < 0.005
    # from a full RTT window on (9 exchanges, 2.25 s: before it, 2 of 4 answers were late)
    normal = [e.horizon_s - (d + 0.02) for k, d, e in out[250:] if k not in late]
    assert max(abs(x) for x in normal) < 0.008
    for k, _, e in out[250:]:
        if k in late:
            assert e.horizon_s == pytest.approx(rtt + 0.2, abs=0.01)    # capped at max_extra_s
    assert est.clock_jumps == 0                               # isolated outliers are not a jump


@pytest.mark.parametrize("step", [+2.0, -0.5])
def test_clock_jump_recovers_with_timesync(step: float) -> None:
    """The vehicle's clock steps: its samples' ages jump, and so do the TIMESYNC offsets. A sample
    that looks younger than possible gets the typical age; one that looks older is capped; once
    two exchanges show the new offset (0.25 s apart here) every horizon is exact again."""
    link = Link(down=0.03, up=0.03, jitter=0.0)
    est = DelayEstimator()
    _fly(link, est, 300)
    link.offset += step
    rows = _fly(link, est, 300, t0=3.0)                       # exchanges at samples 0, 25, ...
    for d, h, _ in rows[:26]:
        assert 0.0 <= h <= d + 0.03 + abs(step) + 1e-6
        if step > 0:
            assert h == pytest.approx(d + 0.03, abs=1e-6)    # "impossible" ages: the typical one
    for d, h, a in rows[26:]:
        assert h == pytest.approx(d + 0.03, abs=1e-6)
        assert a == pytest.approx(d, abs=1e-6)
    assert est.clock_jumps == 1


def test_delay_change_is_followed_and_sensing_delay_counted() -> None:
    """The vehicle's own sensing delay (20 ms, which TIMESYNC never sees) is in each sample's age;
    a link that becomes 60 ms slower each way is followed at once for the sample's part."""
    link = Link(down=0.01, up=0.01, jitter=0.0, sensing=0.02)
    est = DelayEstimator()
    rows = _fly(link, est, 300)
    assert rows[-1][1] == pytest.approx(0.02 + 0.01 + 0.01, abs=1e-6)
    link.down += 0.06
    link.up += 0.06
    rows = _fly(link, est, 400, t0=3.0)
    # the sample's own age is right from the first slow sample; the uplink part follows the
    # RTT median (5 of 9 exchanges: 1.25 s)
    for d, h, a in rows[1:]:
        assert a == pytest.approx(d, abs=1e-6)
        assert d + 0.01 - 1e-6 <= h <= d + 0.07 + 1e-6
    assert rows[-1][1] == pytest.approx(0.02 + 0.07 + 0.07, abs=1e-6)


def test_asymmetric_link_gives_the_right_sum() -> None:
    """80 ms up, 10 ms down: TIMESYNC cannot split them (age and uplink come out 45/45), but their
    sum, which is when the setpoint acts counted from the sample, is right."""
    link = Link(down=0.01, up=0.08, jitter=0.0)
    est = DelayEstimator()
    _fly(link, est, 200)
    e = est.last
    assert e.horizon_s == pytest.approx(0.09, abs=1e-6)
    assert e.sample_age_s == pytest.approx(0.045, abs=1e-6)
    assert e.uplink_s == pytest.approx(0.045, abs=1e-6)


def test_untrusted_inputs_are_ignored_and_bad_settings_refused() -> None:
    est = DelayEstimator()
    est.on_timesync(math.nan, 0.0)
    est.on_timesync(-0.01, 0.0)
    est.on_timesync(math.inf, 0.0)
    assert est.rtt_s is None
    est.on_timesync(0.04, 1.0)
    before = est.last
    assert est.on_sample(math.nan, 3.0) is before
    with pytest.raises(ConfigError, match="window"):
        DelayEstimator(window=1)
    with pytest.raises(ConfigError, match="low_quantile"):
        DelayEstimator(low_quantile=0.7)


def test_a_vehicle_clock_not_in_real_time_turns_prediction_off() -> None:
    """Lockstep: the vehicle's time runs 5x the ground's; ground-clock delays mean nothing there."""
    est = DelayEstimator()
    for k in range(600):
        now = 0.002 * k                                # 500 Hz of samples on the ground's clock
        if k % 100 == 0:
            est.on_timesync(0.003, 0.0)
        e = est.on_sample(0.01 * k, now)               # vehicle time: 10 ms per sample
    assert not est.realtime and e.horizon_s == 0.0 and e.sample_age_s is None
    # the same lockstep clock slowed to about the ground's rate (a flood on the link): it stays off
    for k in range(600, 1200):
        now = 1.2 + 0.01 * (k - 600)
        if k % 100 == 0:
            est.on_timesync(0.003, 0.0)
        e = est.on_sample(0.01 * k, now)
    assert not est.realtime and e.horizon_s == 0.0
    link = Link(down=0.03, up=0.03, jitter=0.01, seed=3)   # a real link: stays on, pauses included
    est = DelayEstimator()
    _fly(link, est, 300, late={150: 0.3})
    assert est.realtime and est.last.horizon_s > 0.0


def _lockstep_near_real_time(est: DelayEstimator) -> list[float]:
    """A lockstep vehicle on a busy machine: about the ground's rate (1 s of samples in 1.1 s),
    but its clock stalls 0.5 s at every TIMESYNC exchange it answers; the horizons returned."""
    horizons, t_v, now = [], 0.0, 0.0
    for k in range(300):
        if k % 25 == 0:
            est.on_timesync(0.002, t_v - now)
            now += 0.5                                 # the vehicle waits; the ground's clock runs on
        t_v += 0.01
        now += 0.011
        horizons.append(est.on_sample(t_v, now).horizon_s)
    return horizons


def test_a_lockstep_clock_near_real_time_fools_the_rate_check_but_not_the_lockstep_flag() -> None:
    """The rate check alone predicts over ages that are the stalls' sum (seen in a suite run: 2 s,
    the state predicted 0.35 s ahead at take-off); told the clock waits, the estimator never predicts."""
    fooled = _lockstep_near_real_time(DelayEstimator())
    assert max(fooled) > 0.3
    told = DelayEstimator()
    told.vehicle_clock_waits()
    assert set(_lockstep_near_real_time(told)) == {0.0} and not told.realtime


def test_a_small_clock_slip_is_followed_within_two_exchanges() -> None:
    """A simulated vehicle that fell 80 ms behind real time (its clock slips, its link does not
    change): the ages look 80 ms longer until two TIMESYNC exchanges show the new offset; without
    the queueing-aware check the fastest old exchange kept the old offset for the whole window."""
    link = Link(down=0.05, up=0.05, jitter=0.005, seed=4)
    est = DelayEstimator()
    _fly(link, est, 300)
    link.offset -= 0.08
    rows = _fly(link, est, 300, t0=3.0)                       # exchanges at samples 0, 25, 50, ...
    assert est.clock_jumps == 1
    assert all(abs(h - (d + 0.05)) < 0.015 for d, h, _ in rows[60:])
