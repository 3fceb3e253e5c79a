"""Malformed scenario and vehicle files: a ConfigError that names the key and what was expected."""

from __future__ import annotations

from pathlib import Path

import pytest

from quadii.cli import main
from quadii.errors import ConfigError
from quadii.model.params import load_vehicle
from quadii.sim.scenario import load_scenario

from .conftest import CONFIGS, SCENARIOS

VEHICLE = (CONFIGS / "vehicles" / "paper-table1.yaml").read_text()


def _vehicle(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "v.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("edit,key,expected", [
    (lambda t: t.replace("mass_kg: 0.0337", "mass_kg: -1.0"), "mass_kg", "> 0"),
    (lambda t: t.replace("mass_kg: 0.0337", "mass_kg: heavy"), "mass_kg", "a number"),
    (lambda t: t.replace("mass_kg: 0.0337              # m\n", ""), "mass_kg", "missing"),
    (lambda t: t.replace("inertia_kgm2: [1.5e-5, 1.5e-5, 2.7e-5]", "inertia_kgm2: [1.5e-5, 1.5e-5]"),
     "inertia_kgm2", "a list of 3 numbers"),
    (lambda t: t + "mas_kg: 0.03\n", "mas_kg", "unknown key"),
    (lambda t: t.replace("omega_max_radps: 833.33", "omega_max_radps: .nan"), "motor.omega_max_radps",
     "a number"),
    (lambda t: t.replace("configuration: x", "configuration: plus"), "configuration", "'x'"),
])
def test_bad_vehicle_names_key(tmp_path: Path, edit, key: str, expected: str) -> None:  # type: ignore[no-untyped-def]
    path = _vehicle(tmp_path, edit(VEHICLE))
    with pytest.raises(ConfigError) as info:
        load_vehicle(path)
    msg = str(info.value)
    assert key in msg and expected in msg and str(path) in msg


def test_numbers_without_a_dot_are_numbers(tmp_path: Path) -> None:
    # YAML 1.1 reads 1e-7 as a string; a parameter file must still load
    v = load_vehicle(_vehicle(tmp_path, VEHICLE.replace("1.0e-7", "1e-7")))
    assert v.rotor_inertia_kgm2 == 1e-7


def _scenario(tmp_path: Path, text: str) -> Path:
    text = text.replace("../vehicles/", f"{CONFIGS}/vehicles/").replace(
        "../controllers/", f"{CONFIGS}/controllers/")
    p = tmp_path / "s.yaml"
    p.write_text(text)
    return p


CASE1 = (SCENARIOS / "paper-case1.yaml").read_text()


@pytest.mark.parametrize("edit,key,expected", [
    (lambda t: t.replace("kind: two_sine", "kind: spiral"), "kind", "two_sine"),
    (lambda t: t.replace("duration_s: 60.0", "duration_s: -5"), "duration_s", "> 0"),
    (lambda t: t.replace("duration_s: 60.0", "duration_s: [1, 2]"), "duration_s", "a number"),
    (lambda t: t + "true_vehicle:\n  mass_kg: {scale: -2}\n", "true_vehicle.mass_kg.scale", "> 0"),
    (lambda t: t + "true_vehicle:\n  mass: 1\n", "true_vehicle.mass", "unknown key"),
    (lambda t: t + "rates:\n  position_hz: 300\n", "rates.position_hz", "divides"),
    (lambda t: t + "sensing:\n  delay_s: fast\n", "sensing.delay_s", "a number"),
    (lambda t: t.replace("vehicle: ../vehicles/paper-table1.yaml", "vehicle: nope.yaml"), "nope.yaml",
     "not found"),
    (lambda t: t + "disturbance:\n  fans:\n    - {t_on_s: 5, t_off_s: 2}\n", "t_off_s", "after"),
])
def test_bad_scenario_names_key(tmp_path: Path, edit, key: str, expected: str) -> None:  # type: ignore[no-untyped-def]
    path = _scenario(tmp_path, edit(CASE1))
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert key in msg and expected in msg


def test_cli_bad_scenario_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _scenario(tmp_path, CASE1.replace("mass", "mass").replace("kind: two_sine", "kind: 7"))
    assert main(["simulate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "kind" in err and "Traceback" not in err


def test_cli_missing_file_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "/nonexistent/scenario.yaml"]) == 2
    assert "file not found" in capsys.readouterr().err


def test_malformed_yaml_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text("name: [unclosed\n")
    assert main(["simulate", str(p)]) == 2
    assert "not valid YAML" in capsys.readouterr().err
