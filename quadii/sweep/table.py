"""The per-run table of a sweep: OUT/runs.csv (and OUT/runs.parquet where pyarrow is importable).

Columns, in order: ``run, law, seed``, one per varied key (named by the dotted key), then
:data:`METRICS`. Errors are world ENU metres; floats are written with ``repr`` (an exact
round trip), bools as ``true``/``false``. Every column but ``wall_s`` depends only on the run.

Rows are appended and flushed as batches finish (a killed sweep loses at most the batches in
flight, and a line cut short by the kill is dropped on resume), then the file is rewritten
sorted by ``run`` when the sweep ends. A resume keeps the rows found and refuses, in one line, a
table or OUT/spec.yaml that belongs to another sweep.
"""

from __future__ import annotations

import csv
import importlib
import io
import os
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

import yaml

from quadii.errors import ConfigError
from quadii.sweep.engine import RunScore
from quadii.sweep.runs import Run, format_value, parse_value

METRICS = ("rms_x_m", "rms_y_m", "rms_z_m", "rms_xy_m", "max_x_m", "max_y_m", "max_z_m", "mb_error_ratio",
           "diverged", "diverged_reason", "sim_s", "vehicle_steps", "wall_s")
_INTS = ("run", "seed", "vehicle_steps")
_STRINGS = ("law", "diverged_reason")


def columns(varied: Sequence[str]) -> list[str]:
    """The table's header for a spec with these varied keys."""
    return ["run", "law", "seed", *varied, *METRICS]


def identity_cells(run: Run) -> list[str]:
    """The cells that say which run a row is: run, law, seed and the varied values."""
    return [str(run.index), run.law, str(run.seed), *(format_value(v) for _, v in run.values)]


def row_cells(run: Run, score: RunScore) -> list[str]:
    """One table row, as text."""
    numbers = (*score.rms_error_m, score.rms_xy_m, *score.max_error_m, score.mb_error_ratio)
    return [*identity_cells(run), *(repr(float(v)) for v in numbers), "true" if score.diverged else "false",
            score.diverged_reason, repr(float(score.sim_seconds)), str(score.vehicle_steps),
            repr(float(score.wall_seconds))]


def prepare_out(out: Path, spec_path: Path, scenario_key: str = "") -> None:
    """Make OUT; keep a copy of the spec as OUT/spec.yaml, or check the copy there is the same
    spec (compared as parsed YAML: comments and layout may differ). ``scenario_key`` (kept as
    OUT/scenario.key) stands for the base scenario as loaded: a resume over an edited scenario,
    or an edited file it names, is refused too."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"--out {out}: cannot make the directory: {err}") from err
    copy, table = out / "spec.yaml", out / "runs.csv"
    if not _has_rows(table):        # nothing to keep: this spec's directory from now on
        if table.exists() and not copy.exists():
            raise ConfigError(f"{out}: holds runs.csv but no spec.yaml: expected the --out of a sweep "
                              "(or a new directory)")
        shutil.copyfile(spec_path, copy)
        (out / "scenario.key").write_text(scenario_key + "\n")
        return
    try:
        same = yaml.safe_load(copy.read_text()) == yaml.safe_load(spec_path.read_text())
    except (OSError, yaml.YAMLError):
        same = False
    if not same:
        raise ConfigError(f"{out}: holds the results of another spec ({copy} differs from {spec_path}): "
                          "expected the same spec to resume, or another --out")
    key_file = out / "scenario.key"
    if key_file.exists() and key_file.read_text().strip() != scenario_key:
        raise ConfigError(f"{out}: its rows were run over another version of the base scenario (it, or a file it "
                          "names, changed since): expected the same scenario to resume, or another --out")


def _has_rows(table: Path) -> bool:
    """The table holds a complete row (beyond its header line)."""
    if not table.exists():
        return False
    with table.open() as f:
        return sum(1 for line in f if line.endswith("\n")) > 1


class RunTable:
    """OUT/runs.csv, opened for a sweep with ``identities[i]`` the identity cells of run ``i``.

    ``done`` maps the run index of each row already in the file to its cells.
    """

    def __init__(self, path: Path, header: list[str], identities: Sequence[list[str]]) -> None:
        self.path = path
        self.header = header
        self.done: dict[int, list[str]] = self._read(identities) if path.exists() else {}
        # the kept rows, rewritten whole: a line cut short by a kill goes
        self._write_sorted()
        self._file: TextIO | None = path.open("a", newline="")
        self._writer = csv.writer(self._file, lineterminator="\n")

    def append(self, rows: Sequence[list[str]]) -> None:
        """Add rows (a finished batch) and flush them to the file."""
        assert self._file is not None
        for cells in rows:
            self.done[int(cells[0])] = cells
            self._writer.writerow(cells)
        self._file.flush()

    def close(self) -> None:
        """Rewrite the table sorted by run and close it."""
        if self._file is not None:
            self._file.close()
            self._file = None
        self._write_sorted()

    def records(self) -> list[dict[str, object]]:
        """The rows, sorted by run, as typed values (ints, floats, bools, str; varied values parsed)."""
        return [parse_record(dict(zip(self.header, self.done[i], strict=True))) for i in sorted(self.done)]

    def _read(self, identities: Sequence[list[str]]) -> dict[int, list[str]]:
        text = self.path.read_text()
        text = text[:text.rfind("\n") + 1]          # no newline after the last cells: cut short, drop them
        lines = list(csv.reader(io.StringIO(text)))
        if not lines:
            return {}
        if lines[0] != self.header:
            raise ConfigError(f"{self.path}: its columns are not this sweep's: expected {','.join(self.header)}")
        done: dict[int, list[str]] = {}
        for number, cells in enumerate(lines[1:], start=2):
            index = int(cells[0]) if cells and cells[0].isdigit() else -1
            if len(cells) != len(self.header) or not 0 <= index < len(identities):
                raise ConfigError(f"{self.path}: line {number} is not a row of this sweep: expected "
                                  f"{len(self.header)} cells and a run below {len(identities)}")
            n = len(identities[index])
            if cells[:n] != identities[index]:
                raise ConfigError(f"{self.path}: line {number} ({','.join(cells[:n])}) is not this sweep's run "
                                  f"{index} ({','.join(identities[index])}): expected another --out")
            done.setdefault(index, cells)
        return done

    def _write_sorted(self) -> None:
        tmp = self.path.with_suffix(".csv.tmp")
        with tmp.open("w", newline="") as f:
            writer = csv.writer(f, lineterminator="\n")
            writer.writerow(self.header)
            writer.writerows(self.done[i] for i in sorted(self.done))
        os.replace(tmp, self.path)


def parse_record(row: dict[str, str]) -> dict[str, object]:
    """A row's cells as typed values (what plots and the summary read)."""
    out: dict[str, object] = {}
    for key, cell in row.items():
        if key in _INTS:
            out[key] = int(cell)
        elif key in _STRINGS:
            out[key] = cell
        elif key == "diverged":
            out[key] = cell == "true"
        elif key in METRICS:
            out[key] = float(cell)
        else:
            out[key] = parse_value(cell)
    return out


def write_parquet(records: list[dict[str, object]], header: list[str], path: Path) -> bool:
    """OUT/runs.parquet from the records, if pyarrow is importable (False if not). A varied column
    of numbers is float64; one of anything else is its table text."""
    try:        # an optional dependency: no stubs, and no error without it
        pa = importlib.import_module("pyarrow")
        pq = importlib.import_module("pyarrow.parquet")
    except ImportError:
        return False
    data: dict[str, list[object]] = {}
    for key in header:
        values = [r[key] for r in records]
        if key not in METRICS and key not in _INTS and key not in _STRINGS:
            numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
            values = [float(v) for v in values] if numeric else [format_value(v) for v in values]  # type: ignore[arg-type]
        data[key] = values
    pq.write_table(pa.table(data), path)
    return True

