"""A sweep's summary: per position law, the divergence rate, RMS percentiles and the worst run.

Percentiles (numpy's linear interpolation) are over the runs of the law that did not diverge
and have a finite score; errors are world ENU metres. The worst run of a law is its diverged
run that diverged soonest (least simulated time; the lowest run index on a tie) if any, else its
run of largest ``rms_xy_m``; it comes with the ``quadii simulate`` command that flies it alone.
Written as OUT/summary.json (strict JSON: null where nothing is defined) and OUT/summary.md.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from quadii import jsonout
from quadii.sweep.runs import Run, format_value, reproduce_command
from quadii.sweep.spec import SweepSpec

PERCENTILES = (5, 25, 50, 75, 95)

Record = dict[str, object]


def summarize(spec: SweepSpec, runs: Sequence[Run], records: Sequence[Record], duration_s: float) -> dict[str, object]:
    """The per-law summary of the table's ``records`` (typed rows) for the spec's ``runs``."""
    laws: dict[str, object] = {}
    for law in spec.controllers:
        mine = [r for r in records if r["law"] == law]
        diverged = sum(1 for r in mine if r["diverged"])
        held = [r for r in mine if not r["diverged"]]
        worst = _worst(mine)
        laws[law] = {
            "runs": sum(1 for r in runs if r.law == law),
            "completed": len(mine),
            "diverged": diverged,
            "diverged_rate": diverged / len(mine) if mine else math.nan,
            "rms_xy_m": _percentiles([r["rms_xy_m"] for r in held]),
            "rms_z_m": _percentiles([r["rms_z_m"] for r in held]),
            "worst": None if worst is None else _describe_worst(spec, runs[_int(worst["run"])], worst, duration_s),
        }
    return {
        "spec": str(spec.path),
        "scenario": spec.scenario_arg,
        "duration_s": duration_s,
        "varied": spec.varied_keys,
        "runs": len(runs),
        "completed": len(records),
        "diverged": sum(1 for r in records if r["diverged"]),
        "laws": laws,
    }


def median_rms_xy(summary: dict[str, object]) -> dict[str, float]:
    """law -> the median of its rms_xy_m (NaN when no run of it held)."""
    laws = summary["laws"]
    assert isinstance(laws, dict)
    return {law: entry["rms_xy_m"]["p50"] for law, entry in laws.items()}


def write_summary(summary: dict[str, object], out: Path) -> tuple[Path, Path]:
    """OUT/summary.json and OUT/summary.md; their paths."""
    json_path, md_path = out / "summary.json", out / "summary.md"
    json_path.write_text(jsonout.dumps(summary) + "\n")
    md_path.write_text(markdown(summary))
    return json_path, md_path


def markdown(summary: dict[str, object]) -> str:
    """The summary as a Markdown page (RMS in cm)."""
    lines = [f"# Sweep {summary['spec']}", "",
             f"Scenario `{summary['scenario']}`, {summary['duration_s']} s per run; varied: "
             f"{', '.join(f'`{k}`' for k in summary['varied']) or 'nothing'} "  # type: ignore[attr-defined]
             f"({summary['completed']} of {summary['runs']} runs done, {summary['diverged']} diverged).", "",
             "| law | runs | diverged | " + " | ".join(f"xy p{p} (cm)" for p in PERCENTILES)
             + " | z p50 (cm) | z p95 (cm) |",
             "|---|---|---|" + "---|" * (len(PERCENTILES) + 2)]
    for law, e in _laws(summary):
        xy, z = e["rms_xy_m"], e["rms_z_m"]
        lines.append(f"| {law} | {e['completed']} | {e['diverged']} ({_pct(e['diverged_rate'])}) | "
                     + " | ".join(_cm(xy[f"p{p}"]) for p in PERCENTILES) + f" | {_cm(z['p50'])} | {_cm(z['p95'])} |")
    lines.append("")
    for law, e in _laws(summary):
        w = e["worst"]
        if w is not None:
            lines += [f"Worst {law} run: {w['run']} ({_worst_text(w)}):", "", f"    {w['command']}", ""]
    return "\n".join(lines)


def console_table(summary: dict[str, object]) -> str:
    """A short table for the terminal (RMS in cm) and each law's worst run."""
    lines = [f"{'law':<9}{'runs':>6}{'diverged':>14}{'xy p50':>9}{'xy p95':>9}{'z p50':>9}{'z p95':>9}   (RMS, cm)"]
    for law, e in _laws(summary):
        xy, z = e["rms_xy_m"], e["rms_z_m"]
        lines.append(f"{law:<9}{e['completed']:>6}{e['diverged']:>6} ({_pct(e['diverged_rate']):>5})"
                     f"{_cm(xy['p50']):>9}{_cm(xy['p95']):>9}{_cm(z['p50']):>9}{_cm(z['p95']):>9}")
    for law, e in _laws(summary):
        w = e["worst"]
        if w is not None:
            lines.append(f"worst {law}: run {w['run']} ({_worst_text(w)}): {w['command']}")
    return "\n".join(lines)


def _percentiles(values: Sequence[object]) -> dict[str, float]:
    finite = [float(v) for v in values if isinstance(v, float) and math.isfinite(v)]
    if not finite:
        return {f"p{p}": math.nan for p in PERCENTILES}
    return {f"p{p}": float(np.percentile(finite, p)) for p in PERCENTILES}


def _worst(records: Sequence[Record]) -> Record | None:
    diverged = [r for r in records if r["diverged"]]
    if diverged:
        return min(diverged, key=lambda r: (_float(r["sim_s"]), _int(r["run"])))
    scored = [r for r in records if math.isfinite(_float(r["rms_xy_m"]))]
    if not scored:
        return None
    return min(scored, key=lambda r: (-_float(r["rms_xy_m"]), _int(r["run"])))


def _describe_worst(spec: SweepSpec, run: Run, record: Record, duration_s: float) -> dict[str, object]:
    return {
        "run": run.index, "seed": run.seed, "values": {k: v for k, v in run.values},
        "rms_xy_m": record["rms_xy_m"], "rms_z_m": record["rms_z_m"], "diverged": record["diverged"],
        "diverged_reason": record["diverged_reason"], "command": reproduce_command(spec, run, duration_s),
    }


def _worst_text(w: dict[str, object]) -> str:
    values = w["values"]
    assert isinstance(values, dict)
    settings = "".join(f", {k}={format_value(v)}" for k, v in values.items())
    outcome = f"diverged: {w['diverged_reason']}" if w["diverged"] else f"rms_xy {_cm(w['rms_xy_m'])} cm"
    return f"seed {w['seed']}{settings}; {outcome}"


def _laws(summary: dict[str, object]) -> list[tuple[str, dict[str, Record]]]:
    laws = summary["laws"]
    assert isinstance(laws, dict)
    return list(laws.items())


def _cm(value: object) -> str:
    v = _float(value)
    return f"{100.0 * v:.2f}" if math.isfinite(v) else "-"


def _pct(rate: object) -> str:
    v = _float(rate)
    return f"{100.0 * v:.0f}%" if math.isfinite(v) else "-"


def _float(value: object) -> float:
    return float(value) if isinstance(value, (int, float)) else math.nan


def _int(value: object) -> int:
    assert isinstance(value, int)
    return value
