"""Flying through latency in-process (quadii simulate): predictor, gain scaling, their configuration.

The closed loop of :mod:`quadii.sim.closed_loop` with the realistic case 1 (m/b 1.53x nominal,
30 ms motor lag, noise) and delays each way (``sensing.delay_s`` down, ``latency.uplink_s``
up, ``latency.jitter_s``); deterministic for the seed. Thresholds from benchmarks/bench_delay.py
(docs/latency.md), with margin.
"""

from __future__ import annotations

from dataclasses import replace

import pytest
import yaml

from quadii.configio import ConfigNode
from quadii.control.gains import PositionGains, controller_config_from_config, delay_scaled_gains
from quadii.errors import ConfigError
from quadii.sim.closed_loop import ClosedLoopSim, SimResult
from quadii.sim.scenario import Scenario, load_scenario

from .conftest import CONFIGS

pytestmark = pytest.mark.integration     # each flight is 1-3 s of wall time

REALISTIC = CONFIGS / "scenarios" / "paper-case1-realistic.yaml"


def _fly(sc: Scenario, down: float, up: float, jitter: float, predictor: bool = True) -> SimResult:
    return ClosedLoopSim(sc.with_predictor(predictor).with_latency(down, up, jitter)).run()


@pytest.fixture(scope="module")
def case1() -> Scenario:
    return load_scenario(REALISTIC, duration_s=40.0)


def test_50ms_each_way_diverges_without_the_predictor_and_flies_with_it(case1: Scenario) -> None:
    off = _fly(case1, 0.05, 0.05, 0.01, predictor=False)
    on = _fly(case1, 0.05, 0.05, 0.01)
    base = _fly(case1, 0.0, 0.0, 0.0)
    assert off.diverged or max(off.rms_error_m) > 0.2        # the loop as it was: runs away
    assert not on.diverged
    assert max(on.rms_error_m[:2]) <= 0.02                    # the bar: xy RMS <= 2 cm
    assert max(on.rms_error_m[:2]) <= max(base.rms_error_m[:2]) + 0.015   # +1.5 cm at most
    assert abs(on.mb_estimate / on.mb_true - 1.0) < 0.05     # the estimate did not run away


@pytest.mark.parametrize(("down", "up", "jitter"), [(0.03, 0.03, 0.005), (0.01, 0.08, 0.005)])
def test_30ms_and_asymmetric_fly_through(case1: Scenario, down: float, up: float, jitter: float) -> None:
    r = _fly(case1, down, up, jitter)
    assert not r.diverged
    assert max(r.rms_error_m[:2]) <= 0.015


def test_100ms_each_way_within_5cm(case1: Scenario) -> None:
    r = _fly(case1, 0.1, 0.1, 0.01)
    assert not r.diverged
    assert sum(v * v for v in r.rms_error_m) ** 0.5 <= 0.05


def test_zero_delay_unchanged_by_the_predictor(case1: Scenario) -> None:
    """No delay: nothing to predict, the same flight bit for bit."""
    on, off = _fly(case1, 0.0, 0.0, 0.0), _fly(case1, 0.0, 0.0, 0.0, predictor=False)
    assert on.rms_error_m == off.rms_error_m and on.mb_estimate == off.mb_estimate


def test_delay_scaled_gains() -> None:
    g = PositionGains()
    assert delay_scaled_gains(g, 0.0) is g
    assert delay_scaled_gains(g, 0.2) is g                    # k_D z 20 x 0.2 s = 4.0: the paper's gains
    s = delay_scaled_gains(g, 0.4)                            # kappa_z = 4 / (20 x 0.4) = 0.5
    assert s.k_D == pytest.approx((4.0, 4.0, 10.0))
    assert s.k_P == pytest.approx((4.0, 4.0, 12.5))
    assert s.k_I == pytest.approx((2.0, 2.0, 3.75))
    assert s.gamma_2 == g.gamma_2                             # the adaptation is not touched
    assert delay_scaled_gains(replace(g, delay_scaling=0.0), 0.3).k_D == g.k_D


def test_200ms_each_way_needs_the_gain_scaling(case1: Scenario) -> None:
    """Beyond the paper's gains' margin: 200 ms each way diverges with them, and flies with the
    delay-scaled ones (kappa_z = 0.5 for the 0.4 s round trip)."""
    sc = load_scenario(REALISTIC, duration_s=60.0)
    unscaled = replace(sc, controller=replace(sc.controller, position=replace(sc.controller.position,
                                                                              delay_scaling=0.0)))
    lost = _fly(unscaled, 0.2, 0.2, 0.01)
    assert lost.diverged or max(lost.rms_error_m) > 0.3
    sim = ClosedLoopSim(sc.with_latency(0.2, 0.2, 0.01))
    assert sim.step.gains.k_D[2] == pytest.approx(10.0) and sim.step.gains.k_D[:2] == (4.0, 4.0)
    r = _fly(sc, 0.2, 0.2, 0.01)
    assert not r.diverged and max(r.rms_error_m[:2]) <= 0.03


def test_predictor_config_errors_name_the_key() -> None:
    def load(text: str) -> object:
        return controller_config_from_config(ConfigNode(yaml.safe_load(text), "test.yaml"))

    c = load("predictor: {horizon_s: 0.08, enabled: false}")
    assert c.predictor.horizon_s == 0.08 and not c.predictor.enabled    # type: ignore[attr-defined]
    for bad, key in (("predictor: {horizon_s: fast}", "horizon_s"), ("predictor: {lag_s: -1}", "lag_s"),
                     ("predictor: {horizon_s: 0.9}", "horizon_s"), ("predictor: {lag: 0.1}", "lag"),
                     ("position: {delay_scaling: -1}", "delay_scaling")):
        with pytest.raises(ConfigError, match=key):
            load(bad)
