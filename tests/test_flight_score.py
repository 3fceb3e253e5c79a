"""The director's tracking score: running RMS/max in constant memory, equal to the sample formula."""

from __future__ import annotations

import math
import random

import pytest

from quadii.ground.config import GroundConfig
from quadii.ground.flight import FlightDirector, TrackingScore
from quadii.trajectory import named_trajectory
from tests.mavlink_harness import default_parts


def _director() -> FlightDirector:
    nominal, controller = default_parts()
    return FlightDirector(GroundConfig(), nominal, controller, named_trajectory("paper-case1"))


def test_running_score_equals_the_sample_formula() -> None:
    rng = random.Random(7)
    samples = [(rng.gauss(0, 0.01), rng.gauss(0, 0.02), rng.uniform(-0.05, 0.05)) for _ in range(5000)]
    score = TrackingScore()
    for e in samples:
        score.add(e)
    for i in range(3):
        col = [e[i] for e in samples]
        assert score.rms()[i] == pytest.approx(math.sqrt(sum(v * v for v in col) / len(col)), rel=1e-12)
        assert score.max()[i] == max(abs(v) for v in col)
    assert all(math.isnan(v) for v in TrackingScore().rms() + TrackingScore().max())


def test_director_scores_from_score_after_s_and_keeps_no_samples_by_default() -> None:
    d = _director()
    d.record.trajectory_t0 = 100.0
    for k in range(3000):                       # 30 s at 100 Hz, error 1 cm in x from t0 + 10 s
        t = 100.0 + 0.01 * k
        err = 0.01 if t - 100.0 >= 10.0 else 1.0
        d.record.add_sample(t, (err, 0.0, 0.0), (0.0, 0.0, 0.0), d.score_after_s)
    s = d.summary()
    assert s["rms_error_m"] == pytest.approx([0.01, 0.0, 0.0])      # type: ignore[comparison-overlap]
    assert d.record.errors == [] and d.record.references == []      # memory stays flat
    assert d.record.trajectory_steps == 3000 and d.record.score.count == 2000
    with pytest.raises(ValueError, match="keep_samples"):
        d.summary(score_after_s=3.0)


def test_other_score_window_from_kept_samples() -> None:
    d = _director()
    d.record.keep_samples = True
    d.record.trajectory_t0 = 0.0
    for k in range(1000):
        d.record.add_sample(0.01 * k, (0.02 if k >= 300 else 0.5, 0.0, 0.0), (0.0, 0.0, 0.0), d.score_after_s)
    assert len(d.record.errors) == 1000
    assert d.summary(score_after_s=3.0)["rms_error_m"][0] == pytest.approx(0.02)  # type: ignore[index]
