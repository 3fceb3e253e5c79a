"""The shipped campaign (configs/sweeps/paper-robustness.yaml) is a spec of the contract's form
whose every varied key reaches the scenario it names and changes what it should.

The dotted keys are set here by hand, as the spec format defines them (a value set in the
scenario's YAML mapping, mappings created on the way), and validated by the scenario loader.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import pytest
import yaml

from quadii.cli import CONTROLLER_PAIRS
from quadii.sim.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "configs" / "sweeps" / "paper-robustness.yaml"
TOP_LEVEL = {"scenario", "controllers", "seeds", "duration_s", "vary", "sample"}


def _spec() -> dict[str, Any]:
    spec = yaml.safe_load(SPEC.read_text(encoding="utf-8"))
    assert isinstance(spec, dict)
    return spec


def _scenario_with(tmp_path: Path, values: dict[str, object]) -> Scenario:
    spec = _spec()
    source = ROOT / "configs" / "scenarios" / f"{spec['scenario']}.yaml"
    raw = yaml.safe_load(source.read_text(encoding="utf-8"))
    for ref in ("vehicle", "controller"):
        raw[ref] = str((source.parent / raw[ref]).resolve())
    for key, value in values.items():
        node = raw
        *path, last = key.split(".")
        for part in path:
            node = node.setdefault(part, {})
        node[last] = value
    out = tmp_path / "scenario.yaml"
    out.write_text(yaml.safe_dump(raw), encoding="utf-8")
    return load_scenario(out, duration_s=float(spec["duration_s"]))


def test_the_campaign_has_the_issues_axes() -> None:
    spec = _spec()
    assert set(spec) <= TOP_LEVEL
    assert spec["controllers"] == ["ii", "nominal"] and all(c in CONTROLLER_PAIRS for c in spec["controllers"])
    assert spec["seeds"] == 10
    vary = spec["vary"]
    assert list(vary)[:2] == ["true_vehicle.mass_kg.scale", "true_vehicle.thrust_coefficient.scale"]
    ranges = {k: (min(v), max(v)) for k, v in vary.items()}
    assert ranges["true_vehicle.mass_kg.scale"] == (0.8, 1.8)
    assert ranges["true_vehicle.thrust_coefficient.scale"] == (0.7, 1.1)
    assert ranges["disturbance.gust_torque.gain"] == (0.0, 5.0)
    assert ranges["disturbance.fan_gain"] == (0.0, 1.0)
    assert ranges["sensing.delay_s"] == (0.0, 0.05)
    scenario = load_scenario(ROOT / "configs" / "scenarios" / f"{spec['scenario']}.yaml")
    fan_on = min(f.t_on_s for f in scenario.disturbance.fans)
    assert spec["duration_s"] > fan_on + scenario.score_after_s / 2, "the campaign must fly into the fan"
    runs = math.prod(len(v) for v in vary.values()) * len(spec["controllers"]) * spec["seeds"]
    assert f"{runs:,} runs" in SPEC.read_text(encoding="utf-8"), "the spec's comment states the run count"


@pytest.mark.parametrize("corner", list(itertools.product((0, -1), repeat=2)))
def test_every_key_reaches_the_scenario(tmp_path: Path, corner: tuple[int, int]) -> None:
    vary = _spec()["vary"]
    keys = list(vary)
    low = {k: vary[k][0] for k in keys}
    high = {k: vary[k][-1] for k in keys}
    mixed = {k: (low if i % 2 == corner[0] else high)[k] for i, k in enumerate(keys)}
    mixed["true_vehicle.mass_kg.scale"] = vary["true_vehicle.mass_kg.scale"][corner[1]]
    a = _scenario_with(tmp_path, mixed)
    nominal = a.nominal
    assert a.true.mass_kg == pytest.approx(nominal.mass_kg * mixed["true_vehicle.mass_kg.scale"])
    assert a.true.thrust_coefficient == pytest.approx(
        nominal.thrust_coefficient * mixed["true_vehicle.thrust_coefficient.scale"])
    assert a.sensing.delay_s == mixed["sensing.delay_s"]
    base = load_scenario(ROOT / "configs" / "scenarios" / "paper-case2-realistic.yaml").disturbance.table()
    table = a.disturbance.table()
    assert list(table.torque_terms[:, 1]) == pytest.approx(
        list(base.torque_terms[:, 1] * mixed["disturbance.gust_torque.gain"]))
    fan_gain = mixed["disturbance.fan_gain"]
    assert list(table.fans[:, 2:].ravel()) == pytest.approx(list(base.fans[:, 2:].ravel() * fan_gain))
