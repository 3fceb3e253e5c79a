"""The figures of a sweep, from its per-run table: PNG files in ``OUT/plots/``.

:func:`write_plots` takes the table's rows (``run``, ``law``, ``seed``, one column per varied
key, ``rms_xy_m``, ``diverged``, ... as in docs/sweeps.md; values parsed, or the CSV's text)
and the varied keys in the spec's order, and draws:

* two or more varied keys: ``rms_xy_map.png``, the median horizontal RMS error (m) over the
  first two keys, one panel per law (I&I first, next to nominal), one shared logarithmic
  colour scale; ``divergence_map.png``, the fraction of diverged runs over the same cells;
* one varied key: ``rms_xy_line.png`` (median and interquartile band per law, log y) and
  ``divergence_line.png`` instead;
* always: ``rms_xy_distribution.png``, the distribution of the RMS per law (log x).

A cell pools every run with those two values: all seeds and every value of the other keys.
A diverged run counts as an infinite RMS in a median (it is worse than any finished run):
a cell whose median is infinite (half of its runs or more diverged) is drawn black. A key
with more than :data:`MAX_LEVELS` distinct numbers (``sample:`` draws) is binned into
:data:`BINS` equal intervals. matplotlib's Agg canvas, no pyplot state.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

F64 = npt.NDArray[np.float64]
Row = Mapping[str, object]

#: a numeric key with more distinct values than this is binned (sampled keys)
MAX_LEVELS = 12
#: how many equal intervals a binned key gets
BINS = 8
#: how laws are named in the figures; other laws keep their own name, after these
LAW_LABELS = {"ii": "I&I + DO", "nominal": "nominal"}
_LAW_COLORS = {"ii": "tab:blue", "nominal": "tab:red"}
_OTHER_COLORS = ("tab:green", "tab:purple", "tab:brown", "tab:olive")


# ------------------------------------------------------------------------------------------ data


def rms_of(row: Row) -> float:
    """The run's xy RMS (m) for medians: +inf when it diverged, NaN when it has none."""
    if diverged_of(row):
        return math.inf
    try:
        return float(str(row["rms_xy_m"]))
    except (KeyError, ValueError):
        return math.nan


def diverged_of(row: Row) -> bool:
    """The ``diverged`` column as a bool (the CSV writes true/false)."""
    v = row.get("diverged", False)
    return v if isinstance(v, bool) else str(v).strip().lower() == "true"


def laws_of(rows: Sequence[Row]) -> list[str]:
    """The laws present: ii, nominal, then any other in sorted order."""
    present = {str(r["law"]) for r in rows}
    return [law for law in LAW_LABELS if law in present] + sorted(present - set(LAW_LABELS))


def _number(v: object) -> float | None:
    if isinstance(v, bool):
        return None
    try:
        x = float(str(v))
    except ValueError:
        return None
    return x if math.isfinite(x) else None


@dataclass(frozen=True, slots=True)
class KeyAxis:
    """How one varied key's values map to positions 0..n-1 on a plot axis.

    Attributes:
        key: the dotted key.
        labels: tick label of each position.
        centers: a numeric axis' positions in the key's unit (a level, or a bin's centre);
            None for a categorical key (strings, booleans).
        edges: the bin edges of a binned key, else None.
    """

    key: str
    labels: tuple[str, ...]
    centers: tuple[float, ...] | None
    edges: tuple[float, ...] | None

    def index(self, value: object) -> int:
        """The position of a row's value (a binned value: its interval, the top edge included)."""
        if self.edges is not None:
            x = _number(value)
            assert x is not None
            return min(int(np.searchsorted(self.edges, x, side="right")) - 1, len(self.labels) - 1)
        if self.centers is not None:
            x = _number(value)
            return self.centers.index(x) if x is not None else -1
        return self.labels.index(str(value))


def key_axis(key: str, values: Sequence[object]) -> KeyAxis:
    """The axis of ``key`` for these values (numbers sorted; binned past MAX_LEVELS; else text)."""
    numbers = [_number(v) for v in values]
    if not values or any(x is None for x in numbers):
        labels = tuple(sorted({str(v) for v in values}))
        return KeyAxis(key, labels, None, None)
    levels = sorted({x for x in numbers if x is not None})
    if len(levels) <= MAX_LEVELS:
        return KeyAxis(key, tuple(f"{x:g}" for x in levels), tuple(levels), None)
    edges = np.linspace(levels[0], levels[-1], BINS + 1)
    centers = tuple(float(c) for c in 0.5 * (edges[:-1] + edges[1:]))
    return KeyAxis(key, tuple(f"{c:.3g}" for c in centers), centers, tuple(float(e) for e in edges))


def cell_runs(rows: Sequence[Row], law: str, axes: Sequence[KeyAxis]) -> dict[tuple[int, ...], list[Row]]:
    """The runs of ``law`` grouped by their positions on ``axes``."""
    cells: dict[tuple[int, ...], list[Row]] = {}
    for r in rows:
        if str(r["law"]) == law:
            cells.setdefault(tuple(a.index(r[a.key]) for a in axes), []).append(r)
    return cells


def grid(rows: Sequence[Row], law: str, axes: Sequence[KeyAxis]) -> tuple[F64, F64]:
    """(median xy RMS in m, diverged fraction) per cell, shaped by the axes' lengths; NaN: no run."""
    shape = tuple(len(a.labels) for a in axes)
    median, rate = np.full(shape, np.nan), np.full(shape, np.nan)
    for at, runs in cell_runs(rows, law, axes).items():
        rms = np.array([rms_of(r) for r in runs])
        rms = rms[~np.isnan(rms)]
        if rms.size:
            median[at] = float(np.median(rms))
        rate[at] = sum(diverged_of(r) for r in runs) / len(runs)
    return median, rate


# --------------------------------------------------------------------------------------- drawing


def _style() -> dict[str, Any]:
    from quadii.tools.plot_figures import MPL_STYLE
    return {**MPL_STYLE, "axes.grid": False}


def _new_figure(ncols: int, width_per: float = 4.6, height: float = 3.8) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(max(width_per * ncols, 5.0), height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _color(law: str, i: int) -> str:
    return _LAW_COLORS.get(law, _OTHER_COLORS[i % len(_OTHER_COLORS)])


def _label(law: str) -> str:
    return LAW_LABELS.get(law, law)


def _ticks(ax: Axes, x: KeyAxis, y: KeyAxis) -> None:
    ax.set_xticks(range(len(x.labels)), x.labels, rotation=45 if len(x.labels) > 6 else 0)
    ax.set_yticks(range(len(y.labels)), y.labels)
    ax.set_xlabel(x.key + (" (binned)" if x.edges else ""))
    ax.set_ylabel(y.key + (" (binned)" if y.edges else ""))


def _annotate(ax: Axes, values: F64, fmt: str, dark: Callable[[float], bool]) -> None:
    """Each cell's value written in it, white where ``dark(value)`` (small grids only: past
    12 x 12 it is unreadable); an infinite value is written "div"."""
    if values.shape[0] > MAX_LEVELS or values.shape[1] > MAX_LEVELS:
        return
    for (i, j), v in np.ndenumerate(values):
        if math.isnan(v):
            continue
        text = "div" if math.isinf(v) else fmt.format(v)
        ax.text(i, j, text, ha="center", va="center", fontsize=7, color="white" if dark(v) else "black")


def _rms_map(rows: Sequence[Row], laws: Sequence[str], x: KeyAxis, y: KeyAxis, path: Path) -> Path:
    from matplotlib.colors import LogNorm

    grids = {law: grid(rows, law, (x, y))[0] for law in laws}
    finite = np.concatenate([g[np.isfinite(g) & (g > 0)] for g in grids.values()])
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (1e-3, 1.0)
    hi = hi * 1.0001 if hi > lo else lo * 10.0
    fig = _new_figure(len(laws))
    axs = fig.subplots(1, len(laws), squeeze=False)[0]
    import matplotlib as mpl
    cmap = mpl.colormaps["viridis"].with_extremes(over="black", bad="0.85")
    norm = LogNorm(lo, hi)
    image = None
    for ax, law in zip(axs, laws, strict=True):
        g = grids[law]
        shown = np.where(np.isinf(g), hi * 10.0, np.clip(g, lo, None))   # inf: the "over" colour
        image = ax.imshow(shown.T, origin="lower", aspect="auto", cmap=cmap, norm=norm)
        # viridis is dark at its low end; black (inf) is dark too
        _annotate(ax, g * 100.0, "{:.2g}", lambda v: math.isinf(v) or float(norm(v / 100.0)) < 0.45)
        _ticks(ax, x, y)
        ax.set_title(f"{_label(law)}: median xy RMS (cm in cells)")
    assert image is not None
    fig.colorbar(image, ax=list(axs), label="median xy RMS, m (log; black: diverged)", extend="max")
    fig.savefig(path, format="png")
    return path


def _divergence_map(rows: Sequence[Row], laws: Sequence[str], x: KeyAxis, y: KeyAxis, path: Path) -> Path:
    import matplotlib as mpl

    fig = _new_figure(len(laws))
    axs = fig.subplots(1, len(laws), squeeze=False)[0]
    cmap = mpl.colormaps["Reds"].with_extremes(bad="0.85")
    image = None
    for ax, law in zip(axs, laws, strict=True):
        rate = grid(rows, law, (x, y))[1]
        image = ax.imshow(rate.T, origin="lower", aspect="auto", cmap=cmap, vmin=0.0, vmax=1.0)
        _annotate(ax, rate * 100.0, "{:.0f}%", lambda v: v > 55.0)
        _ticks(ax, x, y)
        ax.set_title(f"{_label(law)}: diverged runs")
    assert image is not None
    fig.colorbar(image, ax=list(axs), label="fraction of runs diverged")
    fig.savefig(path, format="png")
    return path


def _positions(axis: KeyAxis) -> F64:
    return np.array(axis.centers if axis.centers is not None else range(len(axis.labels)), dtype=float)


def _line_plots(rows: Sequence[Row], laws: Sequence[str], x: KeyAxis, out_dir: Path) -> list[Path]:
    """One key: median RMS with its interquartile band, and the divergence rate, per law."""
    xs = _positions(x)
    rms_fig, rate_fig = _new_figure(1, 6.0), _new_figure(1, 6.0)
    rms_ax, rate_ax = rms_fig.subplots(), rate_fig.subplots()
    for i, law in enumerate(laws):
        cells = cell_runs(rows, law, (x,))
        q = np.full((len(xs), 3), np.nan)
        rate = np.full(len(xs), np.nan)
        for (at,), runs in cells.items():
            rms = np.array([rms_of(r) for r in runs])
            rms = rms[~np.isnan(rms)]
            if rms.size:
                with np.errstate(invalid="ignore"):     # inf - inf between two diverged runs: NaN, dropped below
                    q[at] = np.percentile(rms, (25.0, 50.0, 75.0))
            rate[at] = sum(diverged_of(r) for r in runs) / len(runs)
        q[~np.isfinite(q)] = np.nan            # an infinite median: no point (the divergence plot shows it)
        c = _color(law, i)
        rms_ax.plot(xs, q[:, 1], "o-", color=c, label=_label(law))
        rms_ax.fill_between(xs, q[:, 0], q[:, 2], color=c, alpha=0.2, linewidth=0)
        rate_ax.plot(xs, 100.0 * rate, "o-", color=c, label=_label(law))
    for ax in (rms_ax, rate_ax):
        if x.centers is None:
            ax.set_xticks(xs, x.labels)
        ax.set_xlabel(x.key + (" (binned)" if x.edges else ""))
        ax.grid(True, alpha=0.35)
        ax.legend()
    rms_ax.set_yscale("log")
    rms_ax.set_ylabel("xy RMS, m (median, 25-75 % band)")
    rate_ax.set_ylabel("diverged runs, %")
    rate_ax.set_ylim(-2.0, 102.0)
    paths = [out_dir / "rms_xy_line.png", out_dir / "divergence_line.png"]
    rms_fig.savefig(paths[0], format="png")
    rate_fig.savefig(paths[1], format="png")
    return paths


def _distribution(rows: Sequence[Row], laws: Sequence[str], path: Path) -> Path:
    """Step histograms of the finished runs' xy RMS per law on log bins; diverged runs counted in the legend."""
    fig = _new_figure(1, 6.0)
    ax = fig.subplots()
    per_law = {law: [r for r in rows if str(r["law"]) == law] for law in laws}
    finite = {law: np.array([v for v in map(rms_of, runs) if math.isfinite(v) and v > 0.0])
              for law, runs in per_law.items()}
    pooled = np.concatenate(list(finite.values())) if finite else np.array([])
    bins: list[float] = []
    if pooled.size:
        lo, hi = float(pooled.min()), float(pooled.max())
        bins = [float(b) for b in np.geomspace(lo, hi * 1.0001 if hi > lo else lo * 10.0, 31)]
    for i, law in enumerate(laws):
        n_div = sum(diverged_of(r) for r in per_law[law])
        label = f"{_label(law)} ({len(per_law[law])} runs, {n_div} diverged)"
        if finite[law].size:
            ax.hist(finite[law], bins=bins, histtype="step", linewidth=1.5, color=_color(law, i), label=label)
        else:
            ax.plot([], [], color=_color(law, i), label=label)
    ax.set_xscale("log")
    ax.set_xlabel("xy RMS error, m (runs that did not diverge)")
    ax.set_ylabel("runs")
    ax.grid(True, alpha=0.35)
    ax.legend()
    fig.savefig(path, format="png")
    return path


def write_plots(rows: list[dict[str, object]], varied: list[str], out_dir: Path) -> list[Path]:
    """Draw the sweep's figures into ``out_dir`` (created) and return the files written.

    Args:
        rows: the per-run table's rows; each has ``law``, ``rms_xy_m``, ``diverged`` and a
            value for every key of ``varied``.
        varied: the varied and sampled keys, in the spec's order; the maps use the first two.
        out_dir: where the PNG files go.

    Raises:
        ValueError: a row lacks ``law`` or one of the varied keys (the caller's table is wrong).
    """
    import matplotlib as mpl

    for r in rows:
        missing = [k for k in ("law", *varied) if k not in r]
        if missing:
            raise ValueError(f"sweep plots: run {r.get('run', '?')} has no column {', '.join(missing)}")
    out_dir.mkdir(parents=True, exist_ok=True)
    if not rows:
        return []
    laws = laws_of(rows)
    written: list[Path] = []
    with mpl.rc_context(cast(Any, _style())):
        if len(varied) >= 2:
            x = key_axis(varied[0], [r[varied[0]] for r in rows])
            y = key_axis(varied[1], [r[varied[1]] for r in rows])
            written.append(_rms_map(rows, laws, x, y, out_dir / "rms_xy_map.png"))
            written.append(_divergence_map(rows, laws, x, y, out_dir / "divergence_map.png"))
        elif len(varied) == 1:
            written += _line_plots(rows, laws, key_axis(varied[0], [r[varied[0]] for r in rows]), out_dir)
        written.append(_distribution(rows, laws, out_dir / "rms_xy_distribution.png"))
    return written
