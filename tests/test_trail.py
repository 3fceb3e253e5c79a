"""The recent path kept for ``/vehicle/path``: 10 Hz samples over the last 10 s, published at 1 Hz."""

from __future__ import annotations

import itertools
import math

import pytest

from quadii.flightlog.trail import Trail

Q = (1.0, 0.0, 0.0, 0.0)


def test_the_trail_keeps_the_last_span_at_the_sample_rate_and_publishes_at_its_rate() -> None:
    trail = Trail(span_s=10.0, sample_period_s=0.1, publish_period_s=1.0)
    published = [k for k in range(3000) if trail.add(k * 0.01, (k * 0.01, 0.0, 1.0), Q)]   # 30 s at 100 Hz
    assert published[:3] == [0, 100, 200] and len(published) == 30
    poses = trail.poses()
    assert 99 <= len(poses) <= 101
    xs = [p[0] for p, _ in poses]
    assert xs == sorted(xs) and xs[-1] == pytest.approx(29.99, abs=0.11) and xs[0] >= xs[-1] - 10.0 - 1e-9
    gaps = [b - a for a, b in itertools.pairwise(xs)]
    assert all(g == pytest.approx(0.1, abs=0.011) for g in gaps)


def test_non_finite_samples_are_not_kept_and_a_clock_reset_starts_over() -> None:
    trail = Trail()
    trail.add(50.0, (1.0, 2.0, 3.0), Q)
    assert not trail.add(math.nan, (0.0, 0.0, 0.0), Q) and not trail.add(51.0, (math.inf, 0.0, 0.0), Q)
    assert len(trail.poses()) == 1
    assert trail.add(0.5, (9.0, 9.0, 9.0), Q)          # the vehicle rebooted: a new path, published at once
    assert [p for p, _ in trail.poses()] == [(9.0, 9.0, 9.0)]


def test_bad_periods_are_refused() -> None:
    with pytest.raises(ValueError, match="sample_period_s"):
        Trail(span_s=1.0, sample_period_s=2.0)
