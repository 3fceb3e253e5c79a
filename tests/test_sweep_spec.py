"""Sweep specs (quadii.sweep.spec, quadii.sweep.runs): the run order, the dotted keys, the values'
text, the table's resume checks and the summary; every bad spec is one line naming what was wrong."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
import yaml

from quadii.cli import main
from quadii.errors import ConfigError
from quadii.sim.scenario import load_scenario
from quadii.sweep.engine import RunScore
from quadii.sweep.runs import (
    ScenarioBuilder,
    expand_runs,
    format_value,
    parse_set_options,
    parse_value,
    reproduce_command,
    scenario_with_values,
    set_dotted,
)
from quadii.sweep.spec import load_spec
from quadii.sweep.summary import summarize
from quadii.sweep.table import RunTable, columns, identity_cells, prepare_out, row_cells

from .conftest import SCENARIOS

#: the sweep's compiled loop is built before these tests (conftest's sweep_compiled)
pytestmark = pytest.mark.usefixtures("sweep_compiled")

BASE: dict[str, Any] = {"scenario": "paper-case2-realistic", "controllers": ["ii", "nominal"], "seeds": 2}


def _spec(tmp_path: Path, name: str = "spec.yaml", **changes: Any) -> Path:
    data = {**BASE, **changes}
    data = {k: v for k, v in data.items() if v is not None}
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_run_order_is_points_then_laws_then_seeds(tmp_path: Path) -> None:
    spec = load_spec(_spec(tmp_path, seeds=[3, 5], vary={"sensing.delay_s": [0.0, 0.03],
                                                          "true_vehicle.mass_kg.scale": [1.0, 1.3, 1.6]}))
    runs = expand_runs(spec)
    assert spec.run_count == len(runs) == 2 * 3 * 2 * 2
    assert [r.index for r in runs] == list(range(24))
    # the last vary key varies fastest; within a point, laws then seeds
    assert [(r.law, r.seed) for r in runs[:4]] == [("ii", 3), ("ii", 5), ("nominal", 3), ("nominal", 5)]
    assert dict(runs[0].values) == {"sensing.delay_s": 0.0, "true_vehicle.mass_kg.scale": 1.0}
    assert dict(runs[4].values) == {"sensing.delay_s": 0.0, "true_vehicle.mass_kg.scale": 1.3}
    assert dict(runs[12].values) == {"sensing.delay_s": 0.03, "true_vehicle.mass_kg.scale": 1.0}
    assert spec.varied_keys == ["sensing.delay_s", "true_vehicle.mass_kg.scale"]


def test_seeds_count_and_no_vary(tmp_path: Path) -> None:
    spec = load_spec(_spec(tmp_path, seeds=3, controllers=["nominal"]))
    assert spec.seeds == (0, 1, 2) and spec.points() == [{}] and len(expand_runs(spec)) == 3


def test_sample_draws_are_seeded_in_range_and_nested_in_the_grid(tmp_path: Path) -> None:
    sample = {"count": 5, "seed": 7, "ranges": {"true_vehicle.thrust_coefficient.scale": [0.7, 1.1],
                                                  "sensing.delay_s": [0.0, 0.05]}}
    spec = load_spec(_spec(tmp_path, vary={"true_vehicle.mass_kg.scale": [1.0, 1.5]}, sample=sample))
    points = spec.points()
    assert len(points) == 10 and spec.run_count == 10 * 2 * 2
    draws: list[dict[str, Any]] = [{k: v for k, v in p.items() if k != "true_vehicle.mass_kg.scale"} for p in points]
    assert draws[:5] == draws[5:]                   # every grid point gets the same draws
    assert all(0.7 <= d["true_vehicle.thrust_coefficient.scale"] <= 1.1 for d in draws)
    assert all(0.0 <= d["sensing.delay_s"] <= 0.05 for d in draws)
    assert len({d["sensing.delay_s"] for d in draws[:5]}) == 5
    assert load_spec(_spec(tmp_path, sample=sample)).points() == load_spec(_spec(tmp_path, sample=sample)).points()
    other = load_spec(_spec(tmp_path, sample={**sample, "seed": 8})).points()
    assert other != load_spec(_spec(tmp_path, sample=sample)).points()


@pytest.mark.parametrize("changes,expected", [
    ({"sweeps": 3}, "unknown key 'sweeps'"),
    ({"controllers": []}, "controllers = []"),
    ({"controllers": ["ii", "pid"]}, "unknown controller 'pid'"),
    ({"controllers": ["ii", "ii"]}, "'ii' appears twice"),
    ({"controllers": None}, "missing key controllers"),
    ({"seeds": []}, "seeds = []"),
    ({"seeds": 0}, "seeds = 0"),
    ({"seeds": [1, -2]}, "seeds: -2: expected integers >= 0"),
    ({"seeds": [1, 1]}, "1 appears twice"),
    ({"seeds": True}, "seeds = True"),
    ({"scenario": "no-such-scenario"}, "'no-such-scenario': file not found"),
    ({"scenario": None}, "missing key scenario"),
    ({"scenario": "a\0b"}, "file not found"),
    ({"scenario": 3}, "scenario = 3"),
    ({"duration_s": -1}, "duration_s = -1"),
    ({"vary": {"sensing.delay_s": []}}, "vary: sensing.delay_s = []: expected a list of at least one value"),
    ({"vary": {"sensing.delay_s": 0.03}}, "expected a list of at least one value"),
    ({"vary": {}}, "vary = {}"),
    ({"vary": {"sensing.delay_s": [0.0, 0.0]}}, "0.0 appears twice"),
    ({"vary": {"seed": [1, 2]}}, "set by the spec's seeds:"),
    ({"vary": {"sensing..delay_s": [1]}}, "expected dotted scenario keys"),
    ({"vary": {"true_vehicle.mass_kg": [0.04], "true_vehicle.mass_kg.scale": [1.0]}}, "overlap"),
    ({"sample": {"count": 3, "seed": 1, "ranges": {"sensing.delay_s": [0.05, 0.01]}}}, "low > high"),
    ({"sample": {"count": 0, "seed": 1, "ranges": {"sensing.delay_s": [0.0, 0.01]}}}, "sample.count = 0"),
    ({"sample": {"count": 2, "seed": 1, "ranges": {}}}, "sample.ranges: expected at least one key"),
    ({"sample": {"count": 2, "seed": 1, "ranges": {"sensing.delay_s": [0.0]}}}, "a list of 2 numbers"),
    ({"sample": {"count": 2, "ranges": {"sensing.delay_s": [0.0, 1.0]}}}, "missing key sample.seed"),
    ({"sample": {"count": 2, "seed": 1, "draws": 3, "ranges": {"sensing.delay_s": [0, 1]}}},
     "unknown key sample.draws"),
    ({"vary": {"sensing.delay_s": [0.0]}, "sample": {"count": 2, "seed": 1, "ranges": {"sensing.delay_s": [0, 1]}}},
     "in both vary and sample.ranges"),
    ({"seeds": 10**7}, "runs: expected at most"),
])
def test_bad_spec_is_one_line(tmp_path: Path, changes: dict[str, Any], expected: str) -> None:
    path = _spec(tmp_path, **changes)
    with pytest.raises(ConfigError) as info:
        load_spec(path)
    msg = str(info.value)
    assert expected in msg and str(path) in msg and "\n" not in msg


@pytest.mark.parametrize("vary,expected", [
    ({"true_vehicle.mas_kg.scale": [1.0]}, "unknown key true_vehicle.mas_kg"),
    ({"sensing.delai_s": [0.0]}, "unknown key sensing.delai_s"),
    ({"windd.speed": [1.0]}, "unknown key windd"),
    ({"sensing.delay_s": [0.0, -0.1]}, "sensing.delay_s = -0.1"),
    ({"true_vehicle.mass_kg.scale": [1.0, "heavy"]}, "'heavy'"),
    ({"true_vehicle.thrust_coefficient.scale.x": [1.0]}, "is 0.85 in the scenario, not a mapping"),
    ({"disturbance.fans.3.t_on_s": [1.0]}, "expected an index below 1"),
])
def test_bad_scenario_key_or_value_names_the_spec_and_key(tmp_path: Path, vary: dict[str, Any],
                                                          expected: str) -> None:
    """The scenario loader judges the keys; the spec file and the key=value come first."""
    path = _spec(tmp_path, vary=vary)
    with pytest.raises(ConfigError) as info:
        ScenarioBuilder(load_spec(path)).check_values()
    msg = str(info.value)
    assert msg.startswith(f"{path}: {next(iter(vary))}=") and expected in msg and "\n" not in msg


def test_bad_sample_range_end_is_checked(tmp_path: Path) -> None:
    path = _spec(tmp_path, sample={"count": 2, "seed": 0, "ranges": {"sensing.delay_s": [0.0, 5.0]}})
    with pytest.raises(ConfigError, match=r"sensing.delay_s=5.0: .*sensing.delay_s = 5.0"):
        ScenarioBuilder(load_spec(path)).check_values()


def test_the_scenario_key_changes_with_a_file_the_scenario_names(tmp_path: Path) -> None:
    scenario = yaml.safe_load((SCENARIOS / "paper-case2-realistic.yaml").read_text())
    vehicle = yaml.safe_load((SCENARIOS.parent / "vehicles" / "paper-table1.yaml").read_text())
    scenario.update(vehicle="v.yaml", controller="paper-section5.yaml")
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(scenario))
    (tmp_path / "v.yaml").write_text(yaml.safe_dump(vehicle))
    spec = load_spec(_spec(tmp_path, scenario="s.yaml"))
    key = ScenarioBuilder(spec).scenario_key
    assert ScenarioBuilder(spec).scenario_key == key
    vehicle["arm_length_m"] *= 1.01
    (tmp_path / "v.yaml").write_text(yaml.safe_dump(vehicle))
    assert ScenarioBuilder(spec).scenario_key != key


def test_a_run_that_ends_before_scoring_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="ends before scoring starts"):
        ScenarioBuilder(load_spec(_spec(tmp_path, duration_s=5.0)))


def test_bad_spec_through_the_command_exits_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _spec(tmp_path, vary={"sensing.delay_s": []})
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "sensing.delay_s = []" in err
    assert not (tmp_path / "out").exists()
    assert main(["sweep", str(path), "--workers", "0"]) == 2
    assert "--workers 0" in capsys.readouterr().err


def test_backend_ray_without_ray_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    import sys
    monkeypatch.setitem(sys.modules, "ray", None)           # `import ray` fails as if not installed
    monkeypatch.delitem(sys.modules, "quadii.sweep.ray_backend", raising=False)
    assert main(["sweep", str(_spec(tmp_path)), "--backend", "ray", "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()              # said before any work
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'quadii[ray]'" in err


def test_set_dotted_creates_mappings_indexes_lists_and_refuses_scalars() -> None:
    data: dict[str, Any] = {"a": {"b": 1}, "l": [{"x": 1}, {"x": 2}], "s": 3}
    set_dotted(data, "a.c.d", 5)
    set_dotted(data, "l.1.x", 7)
    set_dotted(data, "new", [1, 2])
    assert data == {"a": {"b": 1, "c": {"d": 5}}, "l": [{"x": 1}, {"x": 7}], "s": 3, "new": [1, 2]}
    with pytest.raises(ConfigError, match="s is 3 in the scenario, not a mapping"):
        set_dotted(data, "s.t", 1)
    with pytest.raises(ConfigError, match="index below 2"):
        set_dotted(data, "l.2.x", 1)


@pytest.mark.parametrize("value", [0.1, 1e-07, 1.3, 3, True, False, "goto", "true", "1.5", [0.0, 1.0, 2.5],
                                   {"scale": 1.2}, 0.1 + 0.2, math.pi])
def test_values_round_trip_through_their_text(value: object) -> None:
    text = format_value(value)
    back = parse_value(text)
    assert back == (float(value) if value == "1.5" else value) and type(back) is (float if value == "1.5"
                                                                                    else type(value))


def test_simulate_set_builds_the_runs_scenario(tmp_path: Path) -> None:
    spec = load_spec(_spec(tmp_path, duration_s=12.0, vary={"true_vehicle.mass_kg.scale": [1.6],
                                                            "sensing.delay_s": [0.03]}))
    builder = ScenarioBuilder(spec)
    run = expand_runs(spec)[3]
    swept = next(builder.scenarios([run]))
    command = reproduce_command(spec, run, builder.duration_s)
    assert command == ("quadii simulate paper-case2-realistic --controller nominal --seed 1 --duration 12.0 "
                       "--set true_vehicle.mass_kg.scale=1.6 --set sensing.delay_s=0.03")
    alone = scenario_with_values(SCENARIOS / "paper-case2-realistic.yaml",
                                 parse_set_options(["true_vehicle.mass_kg.scale=1.6", "sensing.delay_s=0.03"]),
                                 seed=1, duration_s=12.0).with_laws("nominal", "nominal")
    assert repr(alone) == repr(swept)            # (a trajectory compares by identity)
    base = load_scenario(SCENARIOS / "paper-case2-realistic.yaml")
    assert swept.true.mass_kg == pytest.approx(base.true.mass_kg / 1.3 * 1.6) and swept.sensing.delay_s == 0.03
    with pytest.raises(ConfigError, match="use --seed"):
        parse_set_options(["seed=3"])
    with pytest.raises(ConfigError, match="expected KEY=VALUE"):
        parse_set_options(["sensing.delay_s"])


def _score(rms_x: float, *, diverged: bool = False, sim_s: float = 3.0) -> RunScore:
    return RunScore((rms_x, 0.0, 0.01), (2 * rms_x, 0.0, 0.02), 1.1, 1.0, sim_s, round(sim_s * 1000), diverged,
                    "tilt 80 deg at t = 1 s" if diverged else "", 0.5)


def _table(tmp_path: Path, spec_path: Path) -> tuple[Any, list[Any], list[str]]:
    spec = load_spec(spec_path)
    runs = expand_runs(spec)
    header = columns(spec.varied_keys)
    return spec, runs, header


def test_table_resume_keeps_rows_drops_a_cut_line_and_refuses_another_sweep(tmp_path: Path) -> None:
    spec_path = _spec(tmp_path, vary={"sensing.delay_s": [0.0, 0.03]})
    _, runs, header = _table(tmp_path, spec_path)
    out = tmp_path / "out"
    prepare_out(out, spec_path)
    ids = [identity_cells(r) for r in runs]
    table = RunTable(out / "runs.csv", header, ids)
    table.append([row_cells(runs[i], _score(0.01 * i)) for i in (5, 2)])
    table.close()
    text = (out / "runs.csv").read_text()
    assert [line.split(",")[0] for line in text.splitlines()[1:]] == ["2", "5"]     # sorted by run
    assert "0.05,0.0,0.01,0.05," in text                                          # repr: exact
    (out / "runs.csv").write_text(text + "6,nominal,0,0.03,0.1,0.0")               # a kill mid-line
    again = RunTable(out / "runs.csv", header, ids)
    assert sorted(again.done) == [2, 5]
    again.close()
    records = again.records()
    assert records[0]["run"] == 2 and records[0]["rms_x_m"] == 0.02 and records[0]["diverged"] is False
    assert records[0]["sensing.delay_s"] == 0.0 and records[1]["sensing.delay_s"] == 0.03
    prepare_out(out, spec_path)                      # the same spec: fine
    with pytest.raises(ConfigError, match="another version of the base scenario"):
        prepare_out(out, spec_path, "an edited scenario's key")
    other = _spec(tmp_path, "other.yaml", seeds=3, vary={"sensing.delay_s": [0.0, 0.03]})
    with pytest.raises(ConfigError, match="holds the results of another spec"):
        prepare_out(out, other)
    empty = tmp_path / "empty"                       # no rows yet (a spec refused mid-way): any spec may start
    prepare_out(empty, spec_path)
    RunTable(empty / "runs.csv", header, ids).close()
    prepare_out(empty, other, "another key")
    assert (empty / "spec.yaml").read_text() == other.read_text()
    shifted_spec = load_spec(_spec(tmp_path, "shifted.yaml", vary={"sensing.delay_s": [0.01, 0.03]}))
    shifted = [identity_cells(r) for r in expand_runs(shifted_spec)]
    with pytest.raises(ConfigError, match="is not this sweep's run 2"):
        RunTable(out / "runs.csv", header, shifted)


def test_summary_percentiles_divergence_and_worst_run(tmp_path: Path) -> None:
    spec, runs, header = _table(tmp_path, _spec(tmp_path, seeds=4, vary={"sensing.delay_s": [0.0]}))
    # ii: runs 0..3, nominal: runs 4..7; nominal's run 6 diverges at 1 s, run 5 at 2 s
    scores = {0: _score(0.01), 1: _score(0.03), 2: _score(0.02), 3: _score(0.04),
              4: _score(0.05), 5: _score(math.nan, diverged=True, sim_s=2.0),
              6: _score(math.nan, diverged=True, sim_s=1.0), 7: _score(0.07)}
    out = tmp_path / "out"
    prepare_out(out, spec.path)
    table = RunTable(out / "runs.csv", header, [identity_cells(r) for r in runs])
    table.append([row_cells(runs[i], s) for i, s in scores.items()])
    table.close()
    s = summarize(spec, runs, table.records(), 20.0)
    ii, nominal = s["laws"]["ii"], s["laws"]["nominal"]  # type: ignore[index]
    assert ii["runs"] == ii["completed"] == 4 and ii["diverged"] == 0 and ii["diverged_rate"] == 0.0
    assert ii["rms_xy_m"]["p50"] == pytest.approx(0.025) and ii["rms_xy_m"]["p5"] == pytest.approx(0.0115)
    assert ii["worst"]["run"] == 3 and "--seed 3" in ii["worst"]["command"]
    assert nominal["diverged"] == 2 and nominal["diverged_rate"] == 0.5
    assert nominal["rms_xy_m"]["p50"] == pytest.approx(0.06)         # over the two that held
    assert nominal["worst"]["run"] == 6 and nominal["worst"]["diverged"] is True
    assert s["completed"] == 8 and s["diverged"] == 2


def test_parquet_holds_the_csv_values(tmp_path: Path) -> None:
    """runs.parquet (where pyarrow is installed): the same values, numbers as float64."""
    pq = pytest.importorskip("pyarrow.parquet")
    from quadii.sweep.table import write_parquet

    spec, runs, header = _table(tmp_path, _spec(tmp_path, vary={"sensing.delay_s": [0, 0.03],
                                                                 "trajectory.kind": ["goto"]}))
    out = tmp_path / "out"
    prepare_out(out, spec.path)
    table = RunTable(out / "runs.csv", header, [identity_cells(r) for r in runs])
    table.append([row_cells(r, _score(0.01 * r.index, diverged=r.index == 3)) for r in runs])
    table.close()
    records = table.records()
    assert write_parquet(records, header, out / "runs.parquet")
    back = pq.read_table(out / "runs.parquet").to_pylist()
    assert list(back[0]) == header
    assert [r["sensing.delay_s"] for r in back] == [0.0] * 4 + [0.03] * 4      # 0 and 0.03: one float column
    assert [r["trajectory.kind"] for r in back] == ["goto"] * 8
    assert [r["rms_x_m"] for r in back] == [r["rms_x_m"] for r in records]
    assert [r["diverged"] for r in back] == [i == 3 for i in range(8)] and back[5]["run"] == 5
