"""The batched engine (quadii.sweep.engine, quadii.sim.batch) against ``quadii simulate``.

The compiled batch runs the laws' own functions over records; these tests hold it to
ClosedLoopSim bit for bit (every field of the score but the wall time), whatever the batch
around a run, and check that what it does not lay out falls back to ClosedLoopSim itself.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from quadii.configio import find_config
from quadii.model.disturbances import Fan
from quadii.sim.closed_loop import ClosedLoopSim
from quadii.sim.scenario import Scenario, load_scenario
from quadii.sweep import engine

#: the sweep's compiled loop is built before these tests (conftest's sweep_compiled)
pytestmark = pytest.mark.usefixtures("sweep_compiled")

# past 10.24 s: the sensor's noise blocks (1024 ground samples) are refilled once in the run
DURATION_S = 11.0


def _scenario(name: str, law: str = "ii", seed: int | None = None, duration_s: float = DURATION_S) -> Scenario:
    sc = load_scenario(find_config(name, "scenarios", "scenario"), duration_s=duration_s, seed=seed)
    # scored from 1 s: every run below has finite scores to compare
    return dataclasses.replace(sc.with_laws(law, "do" if law == "ii" else "nominal"), score_after_s=1.0)


def _same(a: engine.RunScore, b: engine.RunScore) -> bool:
    """Equal in every number but the machine's (wall time, clock stamps); NaN equals NaN."""
    def numbers(s: engine.RunScore) -> tuple[object, ...]:
        return (*s.rms_error_m, *s.max_error_m, s.mb_estimate, s.mb_true, s.sim_seconds, s.vehicle_steps,
                s.diverged, s.diverged_reason)

    x, y = numbers(a), numbers(b)
    assert not any(isinstance(v, float) and math.isnan(v) for v in x[:6]), f"NaN scores compare nothing: {a}"
    return all(p == q or (p != p and q != q) for p, q in zip(x, y, strict=True))


def _simulate(sc: Scenario) -> engine.RunScore:
    """What ``quadii simulate`` computes, as a RunScore (ClosedLoopSim itself)."""
    r = ClosedLoopSim(sc).run()
    return engine.RunScore(r.rms_error_m, r.max_error_m, r.mb_estimate, r.mb_true, r.sim_seconds,
                           round(r.sim_seconds * sc.rates.physics_hz), r.diverged, r.diverged_reason, 0.0)


def test_nan_scores_do_not_pass_as_equal() -> None:
    nan3 = (math.nan, math.nan, math.nan)
    a = engine.RunScore(nan3, nan3, 1.0, 1.0, 1.0, 1, False, "", 0.0)
    with pytest.raises(AssertionError, match="NaN scores"):
        _same(a, a)


CASES = [
    ("paper-case1", "ii"), ("paper-case1", "nominal"),
    ("paper-case2-realistic", "ii"), ("paper-case2-realistic", "nominal"),   # delay, noise, predictor
    ("paper-case1-realistic", "ii"),
]


def test_every_case_is_laid_out_and_equals_simulate_bit_for_bit() -> None:
    scenarios = [_scenario(name, law) for name, law in CASES]
    compiled = engine._run_compiled(scenarios)
    assert all(s is not None for s in compiled), "a case fell back to the one-by-one run"
    for (name, law), sc, got in zip(CASES, scenarios, compiled, strict=True):
        assert got is not None
        want = _simulate(sc)
        assert _same(got, want), f"{name} {law}: batched {got} != simulate {want}"
        assert not got.diverged and got.rms_error_m[0] < 0.2      # flying (the take-off is scored too)


def test_the_px4_attitude_law_and_a_fixed_horizon_are_laid_out_too() -> None:
    sc = _scenario("paper-case2-realistic").with_laws("ii", "px4")
    c = sc.controller
    fixed = dataclasses.replace(sc, controller=dataclasses.replace(
        c, predictor=dataclasses.replace(c.predictor, horizon_s=0.03)))
    off = sc.with_predictor(False)
    scenarios = [sc, fixed, off]
    compiled = engine._run_compiled(scenarios)
    for s, got in zip(scenarios, compiled, strict=True):
        assert got is not None and _same(got, _simulate(s))


def test_a_runs_numbers_do_not_depend_on_its_batch() -> None:
    runs = [_scenario("paper-case2-realistic", law, seed) for law in ("ii", "nominal") for seed in (0, 1)]
    alone = [engine.run_batch([sc])[0] for sc in runs]
    together = engine.run_batch(runs)
    backwards = engine.run_batch(runs[::-1])[::-1]
    for a, b, c in zip(alone, together, backwards, strict=True):
        assert _same(a, b) and _same(a, c)
    assert alone[0] != alone[1], "two seeds gave the same numbers: the seed does not reach the run"


@pytest.mark.parametrize(("kick", "reason"), [
    (Fan(1.0, 3.0, (5e-2, 0.0, 0.0), (0.0, 0.0, 0.0)), "tilt"),       # far beyond the rotors' torque
    (Fan(1.0, 3.0, (0.0, 0.0, 0.0), (2.0, 0.0, 0.0)), "position error"),   # 60 m/s^2 sideways
])
def test_a_divergence_is_reported_as_simulate_reports_it(kick: Fan, reason: str) -> None:
    sc = _scenario("paper-case1", duration_s=4.0)
    sc = dataclasses.replace(sc, disturbance=dataclasses.replace(sc.disturbance, fans=(kick,)))
    got = engine._run_compiled([sc])[0]
    want = _simulate(sc)
    assert want.diverged and want.diverged_reason.startswith(reason)
    assert got is not None and _same(got, want)
    assert got.sim_seconds < 4.0


def test_a_link_with_uplink_delay_runs_one_by_one_and_still_equals_simulate() -> None:
    sc = _scenario("paper-case1", duration_s=3.0).with_latency(0.02, 0.02, 0.005)
    assert not engine.batchable(sc)
    got = engine.run_batch([sc])[0]
    assert _same(got, _simulate(sc))


def test_a_target_time_other_than_the_sampled_one_stops_the_world_and_falls_back(
        monkeypatch: pytest.MonkeyPatch) -> None:
    sc = _scenario("paper-case2-realistic", duration_s=3.0)
    real = engine._target_times

    def shifted(sim: ClosedLoopSim, n_ticks: int) -> list[float]:
        return [t + 1e-6 for t in real(sim, n_ticks)]

    monkeypatch.setattr(engine, "_target_times", shifted)
    monkeypatch.setattr(engine, "_REFERENCES", {})     # an earlier test's grid of this scenario is not used
    assert engine._run_compiled([sc]) == [None]
    got = engine.run_batch([sc])[0]
    assert _same(got, _simulate(sc))


def test_a_law_error_is_a_diverged_run_with_the_error_as_reason() -> None:
    sc = _scenario("paper-case1", duration_s=2.0)
    bad = dataclasses.replace(sc, initial=dataclasses.replace(sc.initial, position=(float("nan"), 0.0, 1.0)))
    got = engine.run_batch([bad])[0]
    assert got.diverged
    assert got.diverged_reason
