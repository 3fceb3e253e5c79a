"""`quadii sweep` end to end, in subprocesses: the table does not depend on the worker count,
a resumed sweep runs only the missing runs, the worst run's command reproduces its row, and
`--json` prints one object."""

from __future__ import annotations

import csv
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

from .conftest import ROOT, SCENARIOS

#: the sweep's compiled loop is built before these tests (conftest's sweep_compiled)
pytestmark = [pytest.mark.integration, pytest.mark.usefixtures("sweep_compiled")]

JSON_KEYS = {"runs", "completed", "diverged", "vehicle_steps_per_s", "wall_s", "compute_s", "median_rms_xy_m", "table",
             "summary"}


SWEEP = [sys.executable, "-m", "quadii.cli", "sweep"]


def _sweep(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*SWEEP, *args], cwd=ROOT, capture_output=True, text=True, timeout=300, check=check)


def _write_spec(folder: Path, name: str, duration_s: float) -> Path:
    """2 laws x 2 mass scales x 2 seeds over paper-case2-realistic, scored from 1 s (short runs)."""
    scenario = yaml.safe_load((SCENARIOS / "paper-case2-realistic.yaml").read_text())
    scenario.update(vehicle="paper-table1.yaml", controller="paper-section5.yaml", score_after_s=1.0)
    (folder / "short.yaml").write_text(yaml.safe_dump(scenario, sort_keys=False))
    spec = {"scenario": "short.yaml", "controllers": ["ii", "nominal"], "seeds": 2, "duration_s": duration_s,
            "vary": {"true_vehicle.mass_kg.scale": [1.0, 1.6]}}
    path = folder / name
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _without_wall(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]


def _stderr_on_a_terminal(argv: list[str]) -> tuple[subprocess.CompletedProcess[str], str]:
    """Run with stderr on a pseudo-terminal; (the process, what reached the terminal). The
    terminal is read while the process runs, so a full terminal buffer cannot stall it."""
    import pty
    import threading

    master, slave = pty.openpty()
    chunks: list[bytes] = []

    def read() -> None:
        while True:
            try:
                chunk = os.read(master, 65536)
            except OSError:         # EIO: the other end is closed and drained
                return
            if not chunk:
                return
            chunks.append(chunk)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        done = subprocess.run(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=slave, text=True, timeout=300,
                              check=True)
    finally:
        os.close(slave)
        reader.join(timeout=10)
        os.close(master)
    return done, b"".join(chunks).decode(errors="replace")


@pytest.fixture(scope="module")
def swept(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[str, Any]]:
    """The small sweep with 2 workers: (spec, out, its --json object)."""
    folder = tmp_path_factory.mktemp("sweep")
    spec = _write_spec(folder, "small.yaml", 3.0)
    out = folder / "out2"
    done = _sweep(str(spec), "--workers", "2", "--out", str(out), "--json")
    return spec, out, json.loads(done.stdout)


def test_json_is_one_object_and_the_table_is_complete(swept: tuple[Path, Path, dict[str, Any]]) -> None:
    spec, out, data = swept
    assert set(data) == JSON_KEYS
    assert data["runs"] == data["completed"] == 8 and data["diverged"] == 0
    assert data["table"] == str(out / "runs.csv") and data["summary"] == str(out / "summary.json")
    assert set(data["median_rms_xy_m"]) == {"ii", "nominal"} and data["vehicle_steps_per_s"] > 0
    rows = _rows(out / "runs.csv")
    assert [r["run"] for r in rows] == [str(i) for i in range(8)]
    assert [r["true_vehicle.mass_kg.scale"] for r in rows] == ["1.0"] * 4 + ["1.6"] * 4
    assert all(r["sim_s"] == "3.0" and r["vehicle_steps"] == "3000" for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["laws"]["ii"]["rms_xy_m"]["p50"] == data["median_rms_xy_m"]["ii"]
    assert (out / "spec.yaml").read_text() == spec.read_text() and (out / "summary.md").exists()


def test_one_worker_gives_the_same_table(swept: tuple[Path, Path, dict[str, Any]], tmp_path: Path) -> None:
    """(With stderr on a terminal: the progress bar is there.)"""
    spec, out2, _ = swept
    out1 = tmp_path / "out1"
    done, terminal = _stderr_on_a_terminal([*SWEEP, str(spec), "--workers", "1", "--out", str(out1)])
    assert "worst ii" in done.stdout and "8/8" in terminal and "ETA" in terminal
    one, two = _rows(out1 / "runs.csv"), _rows(out2 / "runs.csv")
    assert _without_wall(one) == _without_wall(two)
    assert len({r["rms_xy_m"] for r in one}) == 8          # the runs differ from each other


def test_the_ray_backend_gives_the_same_table(swept: tuple[Path, Path, dict[str, Any]], tmp_path: Path) -> None:
    """``--backend ray`` (a local Ray the command starts and stops) writes the workers' table."""
    pytest.importorskip("ray")
    spec, out2, _ = swept
    out_ray = tmp_path / "out_ray"
    done = _sweep(str(spec), "--backend", "ray", "--out", str(out_ray), "--json")
    assert json.loads(done.stdout)["completed"] == 8
    assert _without_wall(_rows(out_ray / "runs.csv")) == _without_wall(_rows(out2 / "runs.csv"))


def test_resume_runs_only_the_missing_runs(swept: tuple[Path, Path, dict[str, Any]], tmp_path: Path) -> None:
    spec, full, _ = swept
    out = tmp_path / "resumed"
    shutil.copytree(full, out)
    lines = (out / "runs.csv").read_text().splitlines(keepends=True)
    # rows 2 and 5 lost, row 7 cut short mid-line (a kill while writing it)
    kept = [line for line in lines if line.split(",")[0] not in ("2", "5", "7")]
    (out / "runs.csv").write_text("".join(kept) + lines[8][:25])
    done, terminal = _stderr_on_a_terminal([*SWEEP, str(spec), "--out", str(out), "--json"])
    assert "ETA" not in terminal                         # no progress bar with --json
    data = json.loads(done.stdout)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ran"] == 3 and data["completed"] == 8
    assert summary["vehicle_steps"] == 3 * 3000
    before, after = _rows(full / "runs.csv"), _rows(out / "runs.csv")
    assert _without_wall(after) == _without_wall(before)
    # the kept rows were not run again: their wall times are the first sweep's
    assert [r["wall_s"] for r in after if r["run"] not in ("2", "5", "7")] == \
           [r["wall_s"] for r in before if r["run"] not in ("2", "5", "7")]
    again = json.loads(_sweep(str(spec), "--out", str(out), "--json").stdout)
    assert json.loads((out / "summary.json").read_text())["ran"] == 0 and again["completed"] == 8


def test_resume_after_a_kill(tmp_path: Path) -> None:
    """SIGKILL while it runs (one run per batch, one worker): the rerun runs what is missing."""
    spec = _write_spec(tmp_path, "killed.yaml", 8.0)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "quadii.cli", "sweep", str(spec), "--workers", "1",
                             "--batch-size", "1", "--out", str(out)], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and proc.poll() is None:
            table = out / "runs.csv"
            if table.exists() and table.read_text().count("\n") >= 3:     # header + 2 rows
                break
            time.sleep(0.005)
        assert proc.poll() is None, "the sweep ended before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    text = (out / "runs.csv").read_text()
    kept = text[:text.rfind("\n") + 1].count("\n") - 1
    assert 2 <= kept < 8
    _sweep(str(spec), "--out", str(out), "--json")
    assert json.loads((out / "summary.json").read_text())["ran"] == 8 - kept
    assert [r["run"] for r in _rows(out / "runs.csv")] == [str(i) for i in range(8)]


def _alive_in_group(pgid: int) -> list[int]:
    """The processes of group ``pgid`` that are not zombies (Linux /proc)."""
    alive = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            alive.append(int(stat.parent.name))
    return alive


def test_ctrl_c_stops_the_workers_and_keeps_the_table(tmp_path: Path) -> None:
    """SIGINT to the sweep's process group (a terminal's Ctrl-C): exit 130 with one line, soon,
    no worker left behind, the finished rows kept."""
    spec = _write_spec(tmp_path, "interrupted.yaml", 8.0)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "quadii.cli", "sweep", str(spec), "--workers", "2",
                             "--batch-size", "1", "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and proc.poll() is None:
            if (out / "runs.csv").exists() and (out / "runs.csv").read_text().count("\n") >= 2:
                break
            time.sleep(0.005)
        assert proc.poll() is None, "the sweep ended before it could be interrupted"
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130 and err == "quadii: interrupted\n"
    deadline = time.monotonic() + 10.0                # multiprocessing's resource tracker takes a moment
    while _alive_in_group(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _alive_in_group(proc.pid) == []
    rows = _rows(out / "runs.csv")
    assert 1 <= len(rows) < 8 and [r["run"] for r in rows] == sorted((r["run"] for r in rows), key=int)


def test_worst_runs_command_reproduces_its_row(swept: tuple[Path, Path, dict[str, Any]]) -> None:
    _, out, _ = swept
    rows = {r["run"]: r for r in _rows(out / "runs.csv")}
    summary = json.loads((out / "summary.json").read_text())
    for law in ("ii", "nominal"):
        worst = summary["laws"][law]["worst"]
        argv = shlex.split(worst["command"])
        assert argv[:2] == ["quadii", "simulate"] and "--set" in argv
        done = subprocess.run([sys.executable, "-m", "quadii.cli", *argv[1:], "--json"], cwd=ROOT,
                              capture_output=True, text=True, timeout=120, check=True)
        alone = json.loads(done.stdout)
        row = rows[str(worst["run"])]
        assert row["law"] == law and alone["position_law"] == law
        assert alone["rms_error_m"] == [float(row["rms_x_m"]), float(row["rms_y_m"]), float(row["rms_z_m"])]
        assert alone["max_error_m"] == [float(row["max_x_m"]), float(row["max_y_m"]), float(row["max_z_m"])]


def test_bad_spec_exits_2_with_one_line(tmp_path: Path) -> None:
    spec = tmp_path / "bad.yaml"
    spec.write_text("scenario: paper-case2-realistic\ncontrollers: [ii]\nseeds: 2\n"
                    "sample: {count: 4, seed: 1, ranges: {sensing.delay_s: [0.05, 0.0]}}\n")
    done = _sweep(str(spec), "--out", str(tmp_path / "out"), check=False)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.count("\n") == 1 and "low > high" in done.stderr and str(spec) in done.stderr
