"""Fuzzing the config loaders with hypothesis: random mutations of the shipped YAML files.

Files: ``configs/vehicles/paper-table1.yaml`` (:func:`load_vehicle`),
``configs/controllers/paper-section5.yaml`` (:func:`load_controller_config`),
``configs/ground.yaml`` (:func:`load_ground_config`) and the scenarios
``paper-case1.yaml`` (also with its trajectory replaced by each file of
``configs/trajectories``) and ``paper-case2-realistic.yaml`` (:func:`load_scenario`; copied
into a temporary directory with its file references made absolute, the waypoint files
copied next to it).

Mutations: drop a key, set a key (or a list item) to another type or value (string, list,
mapping, null, bool, NaN, inf, negative, huge, numeric string...), add an unknown key,
insert a YAML syntax error, truncate the text, insert random bytes (broken UTF-8 too). The
properties:

* loading raises :class:`quadii.errors.ConfigError` or succeeds, never any other exception;
* a ConfigError names the mutated file and, when a key was mutated, that key (every name on
  its path, e.g. ``true_vehicle`` and ``mass_kg``);
* an unknown key and broken YAML are always errors;
* values that are still valid load fine: a float nudged by 0.1 %, a number written as a
  string, an integral float written as an int, the file re-serialised as is.

Bugs found (regression tests at the end): extreme trajectory numbers (huge, or tiny but
positive) crashed the trajectory builders or gave an error that did not name the key (now
every trajectory number has physical bounds, :mod:`quadii.trajectory.limits`); a waypoint
``file:`` with a NUL raised ValueError and a missing one was not traced to the scenario and
key; a bare-list waypoint took no numeric strings. Regression tests for what 56d76d6 fixed:
the scenario's ``vehicle:`` / ``controller:`` references (missing file, NUL).
"""

from __future__ import annotations

import copy
import math
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from quadii.control.gains import load_controller_config
from quadii.errors import ConfigError
from quadii.ground.config import load_ground_config
from quadii.model.params import load_vehicle
from quadii.sim.scenario import load_scenario

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
TRAJECTORIES = sorted((CONFIGS / "trajectories").glob("*.yaml"))

Path_ = tuple[str | int, ...]


def _scenario(name: str, trajectory: Path | None = None) -> dict[str, Any]:
    data = yaml.safe_load((CONFIGS / "scenarios" / name).read_text())
    for key in ("vehicle", "controller"):
        data[key] = str((CONFIGS / "scenarios" / data[key]).resolve())
    if trajectory is not None:
        data["trajectory"] = yaml.safe_load(trajectory.read_text())
    return data


#: name -> (loader, the parsed shipped file with absolute references)
BASES: dict[str, tuple[Callable[[Path], object], dict[str, Any]]] = {
    "vehicle": (load_vehicle, yaml.safe_load((CONFIGS / "vehicles" / "paper-table1.yaml").read_text())),
    "controller": (load_controller_config,
                   yaml.safe_load((CONFIGS / "controllers" / "paper-section5.yaml").read_text())),
    "ground": (load_ground_config, yaml.safe_load((CONFIGS / "ground.yaml").read_text())),
    "case1": (load_scenario, _scenario("paper-case1.yaml")),
    "case2-realistic": (load_scenario, _scenario("paper-case2-realistic.yaml")),
    **{f"case1-{t.stem}": (load_scenario, _scenario("paper-case1.yaml", t)) for t in TRAJECTORIES},
}


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("fuzz_config")
    shutil.copytree(CONFIGS / "trajectories" / "paths", d / "paths")   # waypoint files, relative refs
    return d


# -------------------------------------------------------------------------- helpers

def all_paths(node: object, prefix: Path_ = ()) -> Iterator[Path_]:
    """Every key and list item below ``node``."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield (*prefix, k)
            yield from all_paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield (*prefix, i)
            yield from all_paths(v, (*prefix, i))


def _get(node: Any, path: Path_) -> Any:
    for p in path:
        node = node[p]
    return node


PATHS = {name: list(all_paths(data)) for name, (_, data) in BASES.items()}
MAPPINGS = {name: [(), *[p for p in PATHS[name] if isinstance(_get(data, p), dict)]]
            for name, (_, data) in BASES.items()}
FLOAT_PATHS = {name: [p for p in PATHS[name] if type(_get(data, p)) is float] for name, (_, data) in BASES.items()}


def key_names(path: Path_) -> list[str]:
    return [str(p) for p in path if not isinstance(p, int)]


def write(workdir: Path, name: str, text: str | bytes) -> Path:
    path = workdir / f"{name}.yaml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def load(name: str, path: Path) -> ConfigError | None:
    """None if it loads; the ConfigError if not. Any other exception fails the test."""
    try:
        BASES[name][0](path)
    except ConfigError as err:
        return err
    return None


def assert_names(err: ConfigError, path: Path, name: str, key: Path_ | None) -> None:
    """The message names the file, and every key on the mutated path (but ``scale``, the
    override operator of ``true_vehicle``: the error names the key it scales)."""
    msg = str(err)
    assert str(path) in msg, msg
    if key is not None:
        missing = [k for k in key_names(key) if k not in msg and k != "scale"]
        assert not missing, (name, key, msg)


# -------------------------------------------------------------------------- values

SPECIAL_VALUES = ["abc", "", [1, 2], [], {"a": 1}, {}, None, True, False, math.nan, math.inf, -math.inf,
                  -1, -1.5, 0, 0.0, 1, 1e308, -1e308, 10**30, -(10**30), 5e-324, "1e-7", "nan", "-inf",
                  "1e999", "0x10", [math.nan, 1, 2], [1, 2, 3], [[1]], {"scale": 2.0}, {"scale": -1}, "yes"]
SCALARS = st.one_of(st.none(), st.booleans(), st.integers(-(10**20), 10**20), st.floats(), st.text(max_size=12))
VALUE = st.one_of(
    st.sampled_from(SPECIAL_VALUES),
    SCALARS,
    st.lists(SCALARS, max_size=4),
    st.dictionaries(st.text(max_size=6), SCALARS, max_size=3),
)
NEW_KEY = st.one_of(st.text("abcdefghijklmnopqrstuvwxyz_0123456789", min_size=1, max_size=12).map("x_".__add__),
                    st.integers(-5, 5))


@st.composite
def key_mutation(draw: st.DrawFn) -> tuple[str, dict[str, Any], Path_, str]:
    """(base name, mutated mapping, the mutated key path, kind)."""
    name = draw(st.sampled_from(sorted(BASES)))
    data = copy.deepcopy(BASES[name][1])
    kind = draw(st.sampled_from(["drop", "set", "set", "add"]))
    if kind == "add":
        where = draw(st.sampled_from(MAPPINGS[name]))
        target = _get(data, where)
        key = draw(NEW_KEY.filter(lambda k: k not in target))
        target[key] = draw(VALUE)
        return name, data, (*where, key), kind
    path = draw(st.sampled_from(PATHS[name]))
    parent = _get(data, path[:-1])
    if kind == "drop":
        del parent[path[-1]]
    else:
        parent[path[-1]] = draw(VALUE)
    return name, data, path, kind


def dump(data: object) -> str:
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True)


# ---------------------------------------------------------------------- properties

@pytest.mark.integration
@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(key_mutation())
def test_a_mutated_key_is_loaded_or_named_in_a_config_error(workdir: Path,
                                                             case: tuple[str, dict[str, Any], Path_, str]) -> None:
    name, data, key, kind = case
    path = write(workdir, name, dump(data))
    err = load(name, path)
    if kind == "add":
        assert err is not None, f"unknown key {key} accepted in {name}"
    if err is not None:
        assert_names(err, path, name, key)


BREAKERS = ["x_key: [1, 2\n", "x_key: {a: 1\n", "\tx_key: 1\n", "{{{\n"]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(sorted(BASES)), st.sampled_from(BREAKERS), st.integers(0, 10_000))
def test_broken_yaml_is_a_config_error_naming_the_file(workdir: Path, name: str, breaker: str, line: int) -> None:
    lines = dump(BASES[name][1]).splitlines(keepends=True)
    lines.insert(line % (len(lines) + 1), breaker)
    path = write(workdir, name, "".join(lines))
    err = load(name, path)
    assert err is not None and "not valid YAML" in str(err) and str(path) in str(err), err


#: bytes that mean something to YAML (or to UTF-8)
YAML_BITS = [b":", b"- ", b"\n", b"[", b"}", b"&a", b"*a", b"!!", b"'", b'"', b"#", b"\xff", b"\xc3", b"\t"]


@st.composite
def text_mutation(draw: st.DrawFn) -> tuple[str, bytes]:
    name = draw(st.sampled_from(sorted(BASES)))
    raw = dump(BASES[name][1]).encode()
    for _ in range(draw(st.integers(1, 3))):
        pos = draw(st.integers(0, len(raw)))
        op = draw(st.sampled_from(["truncate", "insert", "delete", "replace"]))
        if op == "truncate":
            raw = raw[:pos]
        elif op == "insert":
            raw = raw[:pos] + draw(st.binary(min_size=1, max_size=8) | st.sampled_from(YAML_BITS)) + raw[pos:]
        elif op == "delete":
            raw = raw[:pos] + raw[pos + draw(st.integers(1, 20)):]
        else:
            raw = raw[:pos] + draw(st.binary(min_size=1, max_size=4)) + raw[pos + 4:]
    return name, raw


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(text_mutation())
def test_any_damaged_text_loads_or_raises_config_error(workdir: Path, case: tuple[str, bytes]) -> None:
    name, raw = case
    path = write(workdir, name, raw)
    err = load(name, path)
    if err is not None:
        assert_names(err, path, name, None)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(sorted(BASES)), st.data())
def test_values_that_are_still_valid_load_fine(workdir: Path, name: str, draw: st.DataObject) -> None:
    data = copy.deepcopy(BASES[name][1])
    for p in draw.draw(st.lists(st.sampled_from(FLOAT_PATHS[name]), max_size=4, unique=True)):
        parent, value = _get(data, p[:-1]), _get(data, p)
        how = draw.draw(st.sampled_from(["nudge", "string", "int"]))
        if how == "nudge":
            parent[p[-1]] = value * draw.draw(st.floats(0.999, 1.001))
        elif how == "string":       # YAML 1.1 reads 1e-7 as a string: numbers as strings are numbers
            parent[p[-1]] = repr(value)
        elif value.is_integer():
            parent[p[-1]] = int(value)
    err = load(name, write(workdir, name, dump(data)))
    assert err is None, err


@pytest.mark.parametrize("name,shipped", [("vehicle", CONFIGS / "vehicles" / "paper-table1.yaml"),
                                          ("controller", CONFIGS / "controllers" / "paper-section5.yaml"),
                                          ("ground", CONFIGS / "ground.yaml")])
def test_reserialised_file_loads_to_the_same_values(workdir: Path, name: str, shipped: Path) -> None:
    loader = BASES[name][0]
    assert loader(write(workdir, name, dump(BASES[name][1]))) == loader(shipped)


# -------------------------------------- regressions of the bugs found (fixed in 56d76d6)

@pytest.mark.parametrize("key", ["vehicle", "controller"])
@pytest.mark.parametrize("ref", ["no-such-file.yaml", "", "paper\0.yaml"])
def test_a_bad_file_reference_is_a_config_error_naming_the_scenario_and_the_key(workdir: Path, key: str,
                                                                               ref: str) -> None:
    """Was: '<dir>/no-such-file.yaml: file not found' (neither the scenario nor the key), and a NUL
    in the name raised ValueError('embedded null byte')."""
    data = copy.deepcopy(BASES["case1"][1])
    data[key] = ref
    path = write(workdir, "case1", dump(data))
    err = load("case1", path)
    assert err is not None
    assert str(path) in str(err) and key in str(err), str(err)


# ---------------------------------- regressions of the bugs found (fixed in the fuzz branch)

def _set_trajectory(workdir: Path, name: str, key: Path_, value: object) -> tuple[Path, ConfigError | None]:
    data = copy.deepcopy(BASES[name][1])
    _get(data, ("trajectory", *key[:-1]))[key[-1]] = value
    path = write(workdir, name, dump(data))
    return path, load(name, path)


@pytest.mark.filterwarnings("error::RuntimeWarning")   # no overflow computed with
@pytest.mark.parametrize("name,key,value", [
    ("case1-box_spline", ("points", 1, "position_m", 0), 1e308),
    ("case1-box_spline", ("max_speed_mps",), 5e-324),
    ("case1-takeoff_zigzag_land", ("pieces", 1, "max_speed_mps"), 1e50),
    ("case1-paper_case2", ("ramp_s",), 1e-200),
    ("case1-paper_case2", ("start_m", 0), -1e15),
    ("case1-paper_case1", ("amplitude_m",), 1e15),
    ("case1-circle", ("period_s",), 1e-300),
    ("case1-figure_eight", ("amplitude_m", 1), 5e-324),
    ("case1-box_spline", ("points", 1, "yaw_rad"), 1e300),
    ("case1-takeoff_zigzag_land", ("pieces", 0, "ramp_s"), 5e-324),
])
def test_extreme_trajectory_values_are_config_errors(workdir: Path, name: str, key: Path_, value: float) -> None:
    """Found by test_a_mutated_key_is_loaded_or_named_in_a_config_error."""
    path, err = _set_trajectory(workdir, name, key, value)
    assert err is not None
    assert_names(err, path, name, ("trajectory", *key))


@pytest.mark.parametrize("name,key,value,accepted", [
    ("case1-paper_case1", ("amplitude_m",), 1e15, "<= 10000 (m)"),
    ("case1-paper_case2", ("ramp_s",), 1e-200, ">= 0.01 and <= 10000 (s)"),
    ("case1-circle", ("period_s",), 1e-300, ">= 0.1 and <= 10000 (s)"),
    ("case1-box_spline", ("max_speed_mps",), 1e50, ">= 0.01 and <= 100 (m/s)"),
    ("case1-box_spline", ("points", 0, 2), 2e4, "each >= -10000 and <= 10000"),
])
def test_an_out_of_range_trajectory_value_error_gives_the_accepted_range(workdir: Path, name: str, key: Path_,
                                                                        value: float, accepted: str) -> None:
    _, err = _set_trajectory(workdir, name, key, value)
    assert err is not None and accepted in str(err), str(err)


def test_timed_waypoints_closer_than_one_loop_step_are_an_error_naming_the_row(workdir: Path) -> None:
    """Times 1e-300 s apart made the quintics' 1 / h^5 overflow (ZeroDivisionError, no key)."""
    data = copy.deepcopy(BASES["case1"][1])
    data["trajectory"] = {"kind": "waypoints", "points": [{"position_m": [0, 0, 1], "t_s": 0},
                                                          {"position_m": [1, 0, 1], "t_s": 1e-300}]}
    path = write(workdir, "case1", dump(data))
    err = load("case1", path)
    assert err is not None and "trajectory.points[1].t_s" in str(err) and ">= 0.01 s" in str(err), str(err)


@pytest.mark.filterwarnings("error::RuntimeWarning")   # no overflow computed with
@pytest.mark.parametrize("name,key,value", [
    ("case1-paper_case1", ("omega_x_radps",), 1e103),
    ("case1-box_spline", ("points", 1, "position_m", 0), 1e155),
    ("case1-takeoff_zigzag_land", ("pieces", 1, "max_speed_mps"), 1e100),
])
def test_huge_trajectory_value_errors_name_the_key(workdir: Path, name: str, key: Path_, value: float) -> None:
    """Found by test_a_mutated_key_is_loaded_or_named_in_a_config_error (1e308 into every key)."""
    path, err = _set_trajectory(workdir, name, key, value)
    assert err is not None
    assert_names(err, path, name, ("trajectory", *key))


@pytest.mark.parametrize("ref", ["no-such-file.csv", "paths", "paths/sq\0uare.csv"])
def test_a_bad_waypoint_file_reference_is_a_config_error_naming_the_scenario_and_the_key(workdir: Path,
                                                                                        ref: str) -> None:
    path, err = _set_trajectory(workdir, "case1-square_waypoints", ("file",), ref)
    assert err is not None
    assert str(path) in str(err) and "trajectory.file" in str(err), str(err)


def test_numbers_written_as_strings_in_inline_waypoints_load(workdir: Path) -> None:
    """Found by test_values_that_are_still_valid_load_fine."""
    text = dump(BASES["case1-box_spline"][1]).replace("- - 0.0\n    - 1.0\n    - 0.8", "- - 1e-3\n    - 1.0\n    - 0.8")
    assert "1e-3" in text
    err = load("case1-box_spline", write(workdir, "case1-box_spline", text))
    assert err is None, str(err)
