"""The disturbance gains (``gust_torque.gain``, ``force.gain``, ``fan_gain``) scale the table.

A sweep varies a disturbance's strength through these keys instead of retyping every
amplitude, so each gain must give exactly the table of the hand-scaled file: bias and
amplitudes (and fan torques and forces) multiplied, frequencies, phases, axes and fan
windows untouched, and random phases drawn as without the gain.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from quadii.configio import ConfigNode
from quadii.errors import ConfigError
from quadii.model.disturbances import DisturbanceModel, DisturbanceTable, disturbance_from_config
from quadii.sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]

BASE: dict[str, Any] = {
    "gust_torque": {
        "bias_nm": [1.0e-6, -2.0e-6, 3.0e-7],
        "components": [
            {"axis": 0, "amplitude_nm": 2.0e-5, "omega_radps": 1.3, "phase_rad": 0.0},
            {"axis": 1, "amplitude_nm": 2.0e-5, "omega_radps": 2.1, "phase_rad": 1.0},
            {"axis": 2, "amplitude_nm": 1.0e-6, "omega_radps": 0.7, "phase_rad": 2.0},
        ],
    },
    "force": {
        "bias_n": [0.01, 0.0, -0.002],
        "components": [{"axis": 1, "amplitude_n": 0.03, "omega_radps": 0.4, "phase_rad": 0.5}],
    },
    "fans": [
        {"t_on_s": 33.0, "t_off_s": 60.0, "torque_nm": [3.0e-4, -3.0e-4, 0.0], "force_n": [0.0, 0.02, 0.0]},
        {"t_on_s": 5.0, "t_off_s": 6.0, "torque_nm": [0.0, 1.0e-4, 0.0]},
    ],
}


def _model(mapping: dict[str, Any], seed: int = 3) -> DisturbanceModel:
    return disturbance_from_config(ConfigNode(mapping, "test.yaml", "disturbance"), np.random.default_rng(seed))


def _assert_tables_equal(a: DisturbanceTable, b: DisturbanceTable) -> None:
    for name, x, y in zip(a._fields, a, b, strict=True):
        np.testing.assert_array_equal(x, y, err_msg=name)


def _hand_scaled(gust: float, force: float, fan: float) -> dict[str, Any]:
    """BASE with every scaled value multiplied here, key by key, as a user would retype it."""
    m = copy.deepcopy(BASE)
    m["gust_torque"]["bias_nm"] = [v * gust for v in m["gust_torque"]["bias_nm"]]
    for c in m["gust_torque"]["components"]:
        c["amplitude_nm"] *= gust
    m["force"]["bias_n"] = [v * force for v in m["force"]["bias_n"]]
    for c in m["force"]["components"]:
        c["amplitude_n"] *= force
    for f in m["fans"]:
        f["torque_nm"] = [v * fan for v in f["torque_nm"]]
        f["force_n"] = [v * fan for v in f.get("force_n", [0.0, 0.0, 0.0])]
    return m


def _with_gains(gust: float, force: float, fan: float) -> dict[str, Any]:
    m = copy.deepcopy(BASE)
    m["gust_torque"]["gain"] = gust
    m["force"]["gain"] = force
    m["fan_gain"] = fan
    return m


@pytest.mark.parametrize(("gust", "force", "fan"), [(3.0, 0.5, 0.0), (0.0, 2.5, 1.7), (5.0, 0.0, 1.0)])
def test_the_scaled_table_equals_the_hand_scaled_one(gust: float, force: float, fan: float) -> None:
    scaled = _model(_with_gains(gust, force, fan)).table()
    _assert_tables_equal(scaled, _model(_hand_scaled(gust, force, fan)).table())
    plain = _model(BASE).table()
    assert not np.array_equal(scaled.torque_terms, plain.torque_terms) or gust == 1.0   # the gain did act


def test_unit_gains_are_the_default() -> None:
    _assert_tables_equal(_model(_with_gains(1.0, 1.0, 1.0)).table(), _model(BASE).table())


def test_the_scaled_model_evaluates_scaled() -> None:
    """What the world reads (evaluate = the compiled disturbance_at) scales with the gains."""
    plain, scaled = _model(BASE), _model(_with_gains(2.0, 4.0, 0.5))
    for t in (0.3, 5.5, 40.0):                       # gusts only, the short fan, the long fan
        (tq0, f0), (tq1, f1) = plain.evaluate(t), scaled.evaluate(t)
        gusts_tq, _ = _model(_with_gains(1.0, 1.0, 0.0)).evaluate(t)
        _, gusts_f = _model(_with_gains(1.0, 1.0, 0.0)).evaluate(t)
        for i in range(3):
            fan_tq, fan_f = tq0[i] - gusts_tq[i], f0[i] - gusts_f[i]
            assert tq1[i] == pytest.approx(2.0 * gusts_tq[i] + 0.5 * fan_tq, rel=1e-12, abs=1e-18)
            assert f1[i] == pytest.approx(4.0 * gusts_f[i] + 0.5 * fan_f, rel=1e-12, abs=1e-15)


def test_random_phases_do_not_depend_on_the_gain() -> None:
    m = copy.deepcopy(BASE)
    m["gust_torque"]["random_phases"] = True
    for c in m["gust_torque"]["components"]:
        del c["phase_rad"]
    scaled = copy.deepcopy(m)
    scaled["gust_torque"]["gain"] = 4.0
    a, b = _model(m, seed=11).table(), _model(scaled, seed=11).table()
    np.testing.assert_array_equal(a.torque_terms[:, 3], b.torque_terms[:, 3])
    np.testing.assert_array_equal(a.torque_terms[:, 1] * 4.0, b.torque_terms[:, 1])


def test_a_zero_fan_gain_leaves_no_fan_push() -> None:
    model = _model(_with_gains(1.0, 1.0, 0.0))
    assert model.fan_windows == [(33.0, 60.0), (5.0, 6.0)]         # the windows stay
    assert not model.table().fans[:, 2:].any()


@pytest.mark.parametrize(("key", "where"), [("gust_torque", "disturbance.gust_torque.gain"),
                                            ("force", "disturbance.force.gain"),
                                            ("fan_gain", "disturbance.fan_gain")])
def test_a_negative_gain_is_a_one_line_error(key: str, where: str) -> None:
    m = copy.deepcopy(BASE)
    if key == "fan_gain":
        m["fan_gain"] = -0.5
    else:
        m[key]["gain"] = -0.5
    with pytest.raises(ConfigError) as err:
        _model(m)
    text = str(err.value)
    assert "\n" not in text
    assert where in text and "-0.5" in text and ">= 0" in text, text


@pytest.mark.parametrize("bad", ["strong", float("nan"), True])
def test_a_gain_that_is_not_a_number_is_rejected(bad: object) -> None:
    m = copy.deepcopy(BASE)
    m["fan_gain"] = bad
    with pytest.raises(ConfigError, match=r"disturbance\.fan_gain = "):
        _model(m)


def test_a_scenario_file_reads_the_gains(tmp_path: Path) -> None:
    """Through load_scenario, as a sweep's dotted keys reach it (a gain with no gusts: a new mapping)."""
    raw = yaml.safe_load((ROOT / "configs" / "scenarios" / "paper-case2-realistic.yaml").read_text())
    for name in ("vehicle", "controller"):
        raw[name] = str((ROOT / "configs" / "scenarios" / raw[name]).resolve())
    base_path = tmp_path / "base.yaml"
    base_path.write_text(yaml.safe_dump(raw))
    raw["disturbance"]["gust_torque"]["gain"] = 3.0
    raw["disturbance"]["fan_gain"] = 0.0
    raw["disturbance"]["force"] = {"gain": 2.0}
    gained_path = tmp_path / "gained.yaml"
    gained_path.write_text(yaml.safe_dump(raw))
    base = load_scenario(base_path).disturbance.table()
    gained = load_scenario(gained_path).disturbance.table()
    np.testing.assert_array_equal(gained.torque_terms[:, 1], base.torque_terms[:, 1] * 3.0)
    np.testing.assert_array_equal(gained.torque_terms[:, [0, 2, 3]], base.torque_terms[:, [0, 2, 3]])
    assert not gained.fans[:, 2:].any() and base.fans[:, 2:].any()
