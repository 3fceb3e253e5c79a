"""The closed loop meets the issue's tracking figures (realistic scenarios, scored after 10 s)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from quadii.sim.closed_loop import ClosedLoopSim, SimResult
from quadii.sim.scenario import load_scenario

from .conftest import SCENARIOS


def _run(name: str, laws: tuple[str, str] | None = None, **kw: object) -> SimResult:
    sc = load_scenario(SCENARIOS / f"{name}.yaml", **kw)  # type: ignore[arg-type]
    if laws:
        sc = sc.with_laws(*laws)
    return ClosedLoopSim(sc).run()


def test_case1_realistic_tracking_and_mb_estimate() -> None:
    r = _run("paper-case1-realistic")
    assert not r.diverged
    x, y, _ = r.rms_error_m
    assert x <= 0.01 and y <= 0.01                   # x/y RMS <= 1 cm
    assert r.max_error_m[0] <= 0.03 and r.max_error_m[1] <= 0.03   # max <= 3 cm
    # z max <= 1.2 cm: 1.1 cm at t = 10 s, the start of scoring, with the state predictor on (the
    # default: it rolls the 20 ms-old samples forward with the m/b estimate still converging);
    # 0.96 cm with it off
    assert r.max_error_m[2] <= 0.012
    # the vehicle is 30 % heavier with a 15 % weaker thrust factor: m/b is 1.53x nominal,
    # the estimate starts at 1.155e5 (44 % low) and ends within 5 % of the truth
    assert r.mb_true == pytest.approx(1.53 * 1.348e5, rel=0.01)
    assert abs(r.mb_estimate / r.mb_true - 1.0) < 0.05


def test_case1_ideal_is_better_than_realistic() -> None:
    r = _run("paper-case1")
    assert max(r.rms_error_m) < 0.005
    assert abs(r.mb_estimate / r.mb_true - 1.0) < 0.01


def test_case2_realistic_ii_do_beats_nominal_in_the_fan() -> None:
    ii = _run("paper-case2-realistic", ("ii", "do"))
    nom = _run("paper-case2-realistic", ("nominal", "nominal"))
    assert not ii.diverged and not nom.diverged
    rms_ii = math.hypot(*ii.rms_error_m)
    rms_nom = math.hypot(*nom.rms_error_m)
    assert max(nom.max_error_m[:2]) > 0.03          # the fan makes nominal control drift by cm
    assert rms_ii <= 0.5 * rms_nom, f"I&I+DO {100 * rms_ii:.2f} cm vs nominal {100 * rms_nom:.2f} cm"


def test_one_metre_step_at_t0_does_not_diverge(tmp_path: Path) -> None:
    """Realistic case 1 with the trajectory NOT starting from the vehicle's state:
    the vehicle sits on the ground and the reference is 1 m above it at t = 0."""
    text = (SCENARIOS / "paper-case1-realistic.yaml").read_text()
    text = text.replace("start_from_state: true", "start_from_state: false")
    text = text.replace("../vehicles/", f"{SCENARIOS.parent}/vehicles/")
    text = text.replace("../controllers/", f"{SCENARIOS.parent}/controllers/")
    path = tmp_path / "step.yaml"
    path.write_text(text)
    r = ClosedLoopSim(load_scenario(path, duration_s=30.0)).run()
    assert not r.diverged, r.diverged_reason
    assert max(r.rms_error_m) < 0.02
    lo, hi = 0.5 * 1.348e5, 3.0 * 1.348e5
    mb = r.trace["mb_estimate"]
    assert np.nanmin(mb) >= lo - 1e-6 and np.nanmax(mb) <= hi + 1e-6   # the bounds held the estimate
    assert abs(r.mb_estimate / r.mb_true - 1.0) < 0.1


def test_same_seed_same_result_different_seed_differs() -> None:
    a = _run("paper-case1-realistic", duration_s=12.0)
    b = _run("paper-case1-realistic", duration_s=12.0)
    c = _run("paper-case1-realistic", duration_s=12.0, seed=7)
    assert a.rms_error_m == b.rms_error_m and a.mb_estimate == b.mb_estimate
    assert a.rms_error_m != c.rms_error_m
