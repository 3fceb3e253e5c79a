"""``quadii plot``: the figures of the paper's section V (figs. 3-12) for any flight log.

::

    quadii plot LOG [LOG2 ...] [-o DIR] [--format png|svg|pdf] [--time-origin takeoff|vehicle]

One file per figure (see :data:`FIGURES`), written headless with matplotlib's Agg canvas
(no display, no pyplot state). With two or more logs every figure overlays the flights,
labelled ``<file stem> (<position law>)``, e.g. I&I against the nominal law in the same
wind. The fan's windows (``simulation`` metadata) are shaded, failsafes are red dashed
lines, phase changes grey dotted lines. Time on the x axes is the vehicle time ``t_s``,
from each flight's first take-off (``--time-origin takeoff``, the default: 0 s at
take-off) or as logged (``vehicle``). Long logs are drawn with at most ``max_points``
points per line (min/max per bucket, so peaks stay). Whatever a figure cannot show from
the log (e.g. the onboard torque inputs, which are not logged) is said in its title or
footer, and a figure whose data are missing from every log is skipped with a note.

Bad input (missing, empty or non-MCAP file, no position telemetry, a flight that never
left the ground) raises :class:`~quadii.tools.plot_data.PlotInputError`, a
:class:`~quadii.flightlog.LogError`: one line, exit code 2 from the command line.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import textwrap
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from quadii.tools.plot_data import (
    FlightData,
    FloatArray,
    PlotInputError,
    Series,
    decimate,
    gap_times,
    insert_gaps,
    load_flight,
    match_exact,
)

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

# matplotlib itself is imported where a figure is drawn: importing it costs ~0.8 s, and every
# ``quadii`` command (a flight, the simulated vehicle) builds the parser that registers ``plot``

__all__ = [
    "FIGURES",
    "FORMATS",
    "MAX_POINTS",
    "PlotInputError",
    "PlotResult",
    "add_plot_parser",
    "default_out_dir",
    "plot_flights",
    "plot_logs",
    "run_plot",
]

#: Output formats.
FORMATS = ("png", "svg", "pdf")

#: Default cap on the points of one line (long logs are decimated to it).
MAX_POINTS = 5000

#: The figures, file name (without extension) -> what it shows.
FIGURES: dict[str, str] = {
    "position": "position tracking per axis with the reference (paper fig. 3 / 8)",
    "position_error": "position error measured - reference per axis (paper fig. 4 / 9)",
    "attitude": "attitude tracking: measured and desired roll, pitch, yaw (paper fig. 5)",
    "attitude_error": "attitude error measured - desired (paper fig. 6 / 10)",
    "mb_estimate": "m/b estimate with the true value when known (paper fig. 7)",
    "do_estimates": "disturbance-observer estimates D_hat per axis (paper fig. 11)",
    "eta_estimates": "adaptive bounding estimates eta_hat per axis (DO attitude law)",
    "control_inputs": "control inputs: collective f_bar, normalized thrust, position-law u (paper fig. 12)",
    "path_xy": "x-y path, measured and reference",
}

_FLIGHT_COLORS = ("tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan",
                  "tab:gray")
_REF_STYLE: dict[str, Any] = {"color": "black", "linestyle": "--", "linewidth": 1.0}
_FAN_COLOR = "tab:orange"
_FAILSAFE_COLOR = "red"
_PHASE_COLOR = "0.45"
_LAW_COLOR = "darkviolet"
_PHASES_SHOWN = ("takeoff", "trajectory", "land", "disarm")  # others are shown only if unusual
_PHASES_HIDDEN = ("connect", "preflight", "stream", "arm", "offboard", "done")
_AXES_XYZ = ("x east", "y north", "z up")
_EULER = (r"roll $\phi$", r"pitch $\theta$", r"yaw $\psi$")
_BODY = ("roll (body x)", "pitch (body y)", "yaw (body z)")
_RC: dict[str, Any] = {
    "font.size": 9.0,
    "axes.titlesize": 9.0,
    "axes.labelsize": 9.0,
    "legend.fontsize": 8.0,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.2,
    "axes.formatter.limits": (-4, 5),
    "axes.formatter.use_mathtext": False,  # mathtext tick labels cost ~40 % of the drawing time
    "savefig.dpi": 110,
    "svg.hashsalt": "quadii-plot",
    "path.simplify": True,
    "agg.path.chunksize": 20000,
}


@dataclass
class PlotResult:
    """What :func:`plot_flights` wrote: the files and the notes (skipped figures, missing data)."""

    files: list[Path] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    seconds: float = 0.0


# ---------------------------------------------------------------------------------------- helpers


def _wrap(text: str, width: int = 150) -> str:
    return "\n".join(textwrap.fill(line, width) for line in text.split("\n"))


def _unwrap_deg(y: FloatArray) -> FloatArray:
    """Degrees without the +-180 jumps (NaN kept)."""
    out: FloatArray = np.array(y, dtype=np.float64)
    ok = np.isfinite(y)
    if ok.sum() > 1:
        out[ok] = np.degrees(np.unwrap(np.radians(y[ok])))
    return out


def _yaw_pair(measured: FloatArray, desired: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Measured and desired yaw (deg) unwrapped, the desired one shifted by whole turns next to the measured."""
    m, d = _unwrap_deg(measured), _unwrap_deg(desired)
    fm, fd = m[np.isfinite(m)], d[np.isfinite(d)]
    if fm.size and fd.size:
        d = d + 360.0 * round((float(np.median(fm[:100])) - float(np.median(fd[:100]))) / 360.0)
    return m, d


def _rms(y: FloatArray) -> float:
    y = y[np.isfinite(y)]
    return float(np.sqrt(np.mean(y * y))) if y.size else math.nan


def _wrap_deg(d: FloatArray) -> FloatArray:
    out: FloatArray = (d + 180.0) % 360.0 - 180.0
    return out


def _trajectory_window(f: FlightData) -> tuple[float, float] | None:
    """The first trajectory phase (start, end), vehicle time, or None."""
    start = next((e.t for e in f.phases if e.name == "trajectory"), None)
    if start is None:
        return None
    end = next((e.t for e in f.phases if e.t > start and e.name != "trajectory"), f.t_end)
    return start, end


def _label_flights(flights: Sequence[FlightData]) -> None:
    stems = [f.stem for f in flights]
    for i, f in enumerate(flights):
        name = f.stem
        if stems.count(name) > 1:
            name = f"{f.path.parent.name}/{f.stem}" if f.path.parent.name else f.stem
            if [g.path.parent.name + "/" + g.stem for g in flights].count(name) > 1:
                name = f"{f.stem} #{i + 1}"
        f.label = f"{name} ({f.law})"


def default_out_dir(paths: Sequence[str | os.PathLike[str]]) -> Path:
    """``plots/<stem>/`` beside the first log (``plots/<stem1>_vs_<stem2>.../`` for several logs)."""
    first = Path(paths[0])
    stems = [Path(p).name.removesuffix(".mcap") for p in paths]
    name = stems[0] if len(stems) == 1 else "_vs_".join(stems)
    if len(name) > 120:
        name = f"{stems[0]}_vs_{len(stems) - 1}_more"
    return first.parent / "plots" / name


# ---------------------------------------------------------------------------------------- the plotter


class _Plotter:
    """Draws the figures of a set of flights (one colour per flight)."""

    def __init__(self, flights: Sequence[FlightData], time_origin: str, max_points: int) -> None:
        self.flights = list(flights)
        self.origin = time_origin
        self.max_points = max_points
        self.colors = {id(f): _FLIGHT_COLORS[i % len(_FLIGHT_COLORS)] for i, f in enumerate(self.flights)}
        self.single = len(self.flights) == 1
        self.x_min = min(self.x(f, f.t0) for f in self.flights)
        self.x_max = max(self.x(f, f.t_end) for f in self.flights)
        if not self.x_max > self.x_min:
            self.x_max = self.x_min + 1.0
        if time_origin == "takeoff":
            sources = {f.t0_source for f in self.flights}
            since = "take-off" if sources == {"take-off"} else \
                "the first sample" if sources == {"first sample"} else "take-off (or the first sample)"
            self.time_label = f"time since {since}, $t - t_0$ (vehicle time, s)"
        else:
            self.time_label = "vehicle time $t$ (s)"

    # -- basics

    def color(self, f: FlightData) -> str:
        return self.colors[id(f)]

    def x(self, f: FlightData, t: Any) -> Any:
        """Vehicle time -> x axis."""
        return t - f.t0 if self.origin == "takeoff" else t

    def line(self, ax: Axes, f: FlightData, t: FloatArray, y: FloatArray, **kw: Any) -> None:
        """``y(t)`` from the flight's take-off on, decimated, broken at telemetry gaps."""
        keep = t >= f.t0
        t, y = t[keep], y[keep]
        if t.size == 0:
            ax.plot([], [], **kw)
            return
        if not self.single:  # overlays: let the other flights show through
            kw.setdefault("alpha", 0.85)
        gaps = gap_times(t)
        t, y = decimate(t, y, self.max_points)
        t, y = insert_gaps(t, y, gaps)
        ax.plot(self.x(f, t), y, **kw)

    def figure(self, nrows: int, title: str, subtitle: str, notes: Sequence[str] = (),
               row_height: float = 2.2) -> tuple[Figure, list[Axes]]:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(11.0, 1.9 + row_height * nrows), layout="constrained")
        FigureCanvasAgg(fig)
        grid = fig.subplots(nrows, 1, sharex=True, squeeze=False)
        axes: list[Axes] = [grid[i, 0] for i in range(nrows)]
        fig.suptitle(title, fontsize=12, fontweight="bold")
        axes[0].set_title(_wrap(subtitle), fontsize=8.5, color="0.25")
        axes[-1].set_xlabel(self.time_label)
        self.footer(fig, notes)
        return fig, axes

    def footer(self, fig: Figure, notes: Sequence[str]) -> None:
        lines = []
        for f in self.flights:
            origin = f"t0 = {f.t0:.2f} s vehicle time ({f.t0_source})"
            extra = f"; attitude law {f.attitude_law}" if f.attitude_law else ""
            lines.append(f"{f.label}: {f.path.name}, {origin}{extra}" + "".join(f"; {n}" for n in f.notes))
        lines.extend(notes)
        fig.supxlabel("\n".join(lines), fontsize=7.0, x=0.005, ha="left", color="0.3")

    def decorate(self, axes: Sequence[Axes], *, legend_per_axis: bool = False) -> None:
        """Fan windows, failsafes, phase changes, law switches, limits and the legends."""
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        extra: list[Artist] = []
        fans: list[tuple[float, float]] = []
        for f in self.flights:
            for on, off in f.fan_windows:
                w = (float(self.x(f, on)), float(self.x(f, off)))
                if not any(abs(w[0] - a) < 0.05 and abs(w[1] - b) < 0.05 for a, b in fans):
                    fans.append(w)
        for a, b in fans:
            for ax in axes:
                ax.axvspan(a, b, color=_FAN_COLOR, alpha=0.13, linewidth=0, zorder=0)
        if fans:
            extra.append(Patch(color=_FAN_COLOR, alpha=0.3, label="fan on (simulation)"))

        first = self.flights[0]
        shown = [e for e in first.phases
                 if e.t >= first.t0 and e.name not in _PHASES_HIDDEN and e.t <= first.t_end + 1.0]
        groups: list[tuple[float, list[str]]] = []  # labels closer than 1.5 % of the axis are joined
        for e in shown:
            xe = float(self.x(first, e.t))
            for ax in axes:
                ax.axvline(xe, color=_PHASE_COLOR, linestyle=":", linewidth=0.9, zorder=1)
            if groups and xe - groups[-1][0] < 0.015 * (self.x_max - self.x_min):
                groups[-1][1].append(e.name)
            else:
                groups.append((xe, [e.name]))
        for xe, names in groups:
            axes[0].text(xe, 0.98, " / ".join(names), transform=axes[0].get_xaxis_transform(), rotation=90,
                         va="top", ha="left", fontsize=7, color=_PHASE_COLOR)
        if shown:
            whose = "" if self.single else f" ({first.label})"
            extra.append(Line2D([], [], color=_PHASE_COLOR, linestyle=":", label=f"phase change{whose}"))

        n_fail = 0
        for f in self.flights:
            for e in f.failsafes:
                if e.t < f.t0:
                    continue
                n_fail += 1
                xe = self.x(f, e.t)
                for ax in axes:
                    ax.axvline(xe, color=_FAILSAFE_COLOR, linestyle="--", linewidth=1.3, zorder=3)
                who = "" if self.single else f" [{f.stem}]"
                axes[0].text(xe, 0.02, f"failsafe: {e.name}{who}", transform=axes[0].get_xaxis_transform(),
                             rotation=90, va="bottom", ha="right", fontsize=7, color=_FAILSAFE_COLOR)
        if n_fail:
            extra.append(Line2D([], [], color=_FAILSAFE_COLOR, linestyle="--", label="failsafe"))

        n_law = 0
        for f in self.flights:
            for e in f.law_changes:
                if e.t < f.t0:
                    continue
                n_law += 1
                xe = self.x(f, e.t)
                for ax in axes:
                    ax.axvline(xe, color=_LAW_COLOR, linestyle="-.", linewidth=1.1, zorder=3)
                axes[0].text(xe, 0.02, e.text, transform=axes[0].get_xaxis_transform(), rotation=90,
                             va="bottom", ha="left", fontsize=7, color=_LAW_COLOR)
        if n_law:
            extra.append(Line2D([], [], color=_LAW_COLOR, linestyle="-.", label="position law switch"))

        for ax in axes:
            ax.set_xlim(self.x_min, self.x_max)
        targets = axes if legend_per_axis else axes[:1]
        for i, ax in enumerate(targets):
            handles, _ = ax.get_legend_handles_labels()
            ax.legend(handles=list(handles) + (extra if i == 0 else []), loc="upper left",
                      bbox_to_anchor=(1.005, 1.0), borderaxespad=0.0, frameon=True, framealpha=0.9)

    def references_to_draw(self, get: Callable[[FlightData], Series]) -> list[tuple[FlightData, str]]:
        """The flights whose reference is drawn: the first, and any other that differs from it (> 1 cm)."""
        first = self.flights[0]
        out: list[tuple[FlightData, str]] = []
        if get(first).has_values():
            out.append((first, "reference" if self.single else f"reference ({first.stem})"))
        base = get(first).after(first.t0)
        for f in self.flights[1:]:
            s = get(f).after(f.t0)
            if not s.has_values():
                continue
            if base.has_values():
                xb, xs = self.x(first, base.t), self.x(f, s.t)
                lo, hi = max(xb[0], xs[0]), min(xb[-1], xs[-1])
                if hi > lo:
                    grid = np.linspace(lo, hi, 2000)
                    diff = max(float(np.nanmax(np.abs(np.interp(grid, xb, base.v[:, k])
                                                      - np.interp(grid, xs, s.v[:, k]))))
                               for k in range(base.v.shape[1]))
                    if diff <= 0.01:
                        continue
            out.append((f, f"reference ({f.stem})"))
        return out

    # -- figures

    def fig_position(self) -> Figure:
        fig, axes = self.figure(3, "Position tracking (paper fig. 3 / 8)",
                                "measured position (/vehicle/local_position) and reference (/ground/reference), "
                                "world ENU")
        refs = self.references_to_draw(lambda f: f.reference)
        for k, ax in enumerate(axes):
            for g, label in refs:
                style = _REF_STYLE if g is self.flights[0] else {**_REF_STYLE, "color": self.color(g)}
                self.line(ax, g, g.reference.t, g.reference.v[:, k], label=label, **style)
            for f in self.flights:
                self.line(ax, f, f.position.t, f.position.v[:, k], color=self.color(f),
                          label="measured" if self.single else f.label)
            ax.set_ylabel(f"{_AXES_XYZ[k]} (m)")
        self.decorate(axes)
        return fig

    def fig_position_error(self) -> tuple[Figure, list[str]]:
        notes = []
        errors = []
        for f in self.flights:
            t, p, r = match_exact(f.position, f.reference)
            errors.append((f, t, 100.0 * (p - r)))
            if not f.reference.has_values():
                notes.append(f"{f.label}: no /ground/reference in the log: no error curve")
                continue
            lo, hi = max(f.t0, float(f.reference.t[0])), float(f.reference.t[-1])
            inside = int(np.count_nonzero((f.position.t >= lo) & (f.position.t <= hi)))
            matched = int(np.count_nonzero((t >= lo) & (t <= hi)))
            if matched < inside:
                notes.append(f"{f.label}: {inside - matched} of {inside} position samples while the reference "
                             "runs have no reference at the same t_s (not in the error curve)")
        fig, axes = self.figure(3, "Position tracking error (paper fig. 4 / 9)",
                                "e = measured - reference, matched on equal vehicle time t_s, world ENU; "
                                "RMS over the trajectory phase (without one: the whole plot)", notes)
        for k, ax in enumerate(axes):
            for f, t, e in errors:
                win = _trajectory_window(f)
                sel = (t >= win[0]) & (t < win[1]) if win else t >= f.t0
                rms = _rms(e[sel, k])
                name = "error" if self.single else f.label
                self.line(ax, f, t, e[:, k], color=self.color(f), label=f"{name}\nRMS {rms:.2f} cm (trajectory)")
            ax.axhline(0.0, color="black", linewidth=0.6)
            ax.set_ylabel(f"$e_{{{'xyz'[k]}}}$, {_AXES_XYZ[k]} (cm)")
        self.decorate(axes, legend_per_axis=True)
        return fig, notes

    def fig_attitude(self) -> Figure:
        fig, axes = self.figure(3, "Attitude tracking (paper fig. 5)",
                                "measured (/vehicle/attitude) and desired (/ground/setpoint); Euler Z-Y-X, "
                                "ENU/FLU (paper convention): nose-up is negative pitch; yaw unwrapped (no +-180 deg "
                                "jumps)")
        for k, ax in enumerate(axes):
            for f in self.flights:
                c = self.color(f)
                att, des = f.attitude.after(f.t0), f.desired.after(f.t0)
                measured, desired = np.degrees(att.v[:, k]), np.degrees(des.v[:, k])
                if k == 2:
                    measured, desired = _yaw_pair(measured, desired)
                self.line(ax, f, att.t, measured, color=c, label="measured" if self.single else f"{f.label} measured")
                style: dict[str, Any] = _REF_STYLE if self.single else \
                    {"color": c, "linestyle": "--", "linewidth": 0.9, "alpha": 0.8}
                self.line(ax, f, des.t, desired, label="desired" if self.single else f"{f.label} desired", **style)
            ax.set_ylabel(f"{_EULER[k]} (deg)")
        self.decorate(axes)
        return fig

    def fig_attitude_error(self) -> tuple[Figure, list[str]]:
        notes = []
        errors = []
        for f in self.flights:
            t, a, d = match_exact(f.attitude, f.desired)
            e = np.degrees(a - d)
            e[:, 2] = _wrap_deg(e[:, 2])
            errors.append((f, t, e))
            if not f.desired.has_values():
                notes.append(f"{f.label}: no /ground/setpoint in the log: no error curve")
        fig, axes = self.figure(3, "Attitude tracking error (paper fig. 6 / 10)",
                                "measured - desired at equal vehicle time t_s (yaw wrapped to +-180 deg); Euler "
                                "Z-Y-X, ENU/FLU (paper convention); RMS over the trajectory phase (without one: the "
                                "whole plot)", notes)
        for k, ax in enumerate(axes):
            for f, t, e in errors:
                win = _trajectory_window(f)
                sel = (t >= win[0]) & (t < win[1]) if win else t >= f.t0
                name = "error" if self.single else f.label
                self.line(ax, f, t, e[:, k], color=self.color(f),
                          label=f"{name}\nRMS {_rms(e[sel, k]):.2f} deg (trajectory)")
            ax.axhline(0.0, color="black", linewidth=0.6)
            ax.set_ylabel(f"{_EULER[k]} error (deg)")
        self.decorate(axes, legend_per_axis=True)
        return fig, notes

    def fig_mb(self) -> Figure:
        truths = sorted({f.mb_true for f in self.flights if f.mb_true is not None})
        nominals = sorted({f.mb_nominal for f in self.flights if f.mb_nominal is not None})
        notes = []
        if not truths:
            notes.append("true m/b unknown (no 'simulation' metadata with mb_true): not drawn")
        fig, axes = self.figure(2 if truths else 1,
                                r"m/b estimate $\hat\vartheta_{23} + \beta_{23}$ (paper fig. 7)",
                                "from /ground/controller (mb_estimate; the nominal law uses the fixed nominal "
                                "m_N/b_N)", notes, row_height=2.8)
        ax = axes[0]
        for f in self.flights:
            name = "estimate" if self.single else f.label
            if f.law == "nominal":
                name += ": fixed $m_N/b_N$"
            self.line(ax, f, f.mb.t, f.mb.v[:, 0], color=self.color(f), label=name)
        for v in truths:
            ax.axhline(v, color="black", linestyle="--", linewidth=1.0, label=f"true (simulation) {v:.4g}")
        for v in nominals:
            ax.axhline(v, color="0.5", linestyle="-.", linewidth=1.0, label=f"nominal $m_N/b_N$ {v:.4g}")
        ax.set_ylabel(r"$m/b$ (rad$^2$/m)")
        if truths:
            rel = axes[1]
            for f in self.flights:
                if f.mb_true is None:
                    continue
                err = 100.0 * (f.mb.v[:, 0] / f.mb_true - 1.0)
                sel = f.mb.t >= f.t0
                final = err[sel][np.isfinite(err[sel])]
                last = f", last {final[-1]:+.1f} %" if final.size else ""
                self.line(rel, f, f.mb.t, err, color=self.color(f),
                          label=("estimate" if self.single else f.label) + last)
            rel.axhline(0.0, color="black", linewidth=0.6)
            rel.set_ylabel("estimate / true - 1 (%)")
        self.decorate(axes, legend_per_axis=True)
        return fig

    def fig_do(self, which: str) -> Figure:
        if which == "d_hat":
            title = r"Disturbance-observer estimates $\hat D$ (paper fig. 11)"
            sub = "onboard DO estimate per body axis (FLU) from /vehicle/onboard_estimates"
            sym = r"$\hat D$"
        else:
            title = r"Adaptive bounding estimates $\hat\eta$ (DO attitude law)"
            sub = "onboard robust bounding estimate per body axis (FLU) from /vehicle/onboard_estimates"
            sym = r"$\hat\eta$"
        fig, axes = self.figure(3, title, sub)
        for k, ax in enumerate(axes):
            for f in self.flights:
                s = f.d_hat if which == "d_hat" else f.eta_hat
                self.line(ax, f, s.t, s.v[:, k], color=self.color(f), label=sym if self.single else f.label)
            ax.axhline(0.0, color="black", linewidth=0.6)
            ax.set_ylabel(f"{sym} {_BODY[k]}\n(rad/s$^2$)")
        self.decorate(axes)
        return fig

    def fig_control(self) -> Figure:
        fig, axes = self.figure(
            3, "Control inputs (paper fig. 12)",
            r"collective $\bar f = \sum \omega_i^2$ and normalized thrust as sent (/ground/setpoint), position-law "
            r"output $u$ (/ground/controller)" "\n"
            r"not in the log: the torque inputs $\bar\tau$ (computed onboard by the attitude law), so they "
            "are not plotted")
        for f in self.flights:
            c = self.color(f)
            self.line(axes[0], f, f.thrust.t, f.thrust.v[:, 1], color=c,
                      label=r"$\bar f$" if self.single else f.label)
            self.line(axes[1], f, f.thrust.t, f.thrust.v[:, 0], color=c,
                      label="thrust" if self.single else f.label)
            for k, style in ((0, "-"), (1, "--")):
                self.line(axes[2], f, f.u.t, f.u.v[:, k], linestyle=style,
                          color=c if not self.single or k == 0 else "tab:green",
                          label=f"$u_{'xy'[k]}$" if self.single else f"{f.label} $u_{'xy'[k]}$")
        axes[0].set_ylabel(r"collective $\bar f$ (rad$^2$/s$^2$)")
        axes[1].set_ylabel("normalized thrust (0..1)")
        axes[2].set_ylabel(r"$u_x$, $u_y$ (rad$^2$/s$^2$)")
        axes[2].axhline(0.0, color="black", linewidth=0.6)
        self.decorate(axes, legend_per_axis=True)
        return fig

    def fig_path(self) -> Figure:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(8.5, 8.5), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        fig.suptitle("x-y path", fontsize=12, fontweight="bold")
        ax.set_title(_wrap("measured (/vehicle/local_position) and reference (/ground/reference) from t0 on, "
                           "world ENU", 110), fontsize=8.5, color="0.25")
        for g, label in self.references_to_draw(lambda f: f.reference):
            s = g.reference.after(g.t0)
            style = _REF_STYLE if g is self.flights[0] else {**_REF_STYLE, "color": self.color(g)}
            ax.plot(*self._xy(s), label=label, **style)
        fan_label = True
        fail_label = True
        for f in self.flights:
            s = f.position.after(f.t0)
            c = self.color(f)
            ax.plot(*self._xy(s), color=c, label="measured" if self.single else f.label)
            if len(s):
                ax.plot(s.v[0, 0], s.v[0, 1], "o", color=c, markersize=6)
                ax.plot(s.v[-1, 0], s.v[-1, 1], "s", color=c, markersize=6)
            for on, off in f.fan_windows:
                sel = (s.t >= on) & (s.t <= off)
                if sel.any():
                    ax.plot(*self._xy(Series(s.t[sel], s.v[sel])), color=_FAN_COLOR, linewidth=5, alpha=0.35,
                            zorder=0, solid_capstyle="round", label="while the fan is on" if fan_label else None)
                    fan_label = False
            for e in f.failsafes:
                if e.t < f.t0 or not len(s):
                    continue
                i = min(int(np.searchsorted(s.t, e.t)), len(s) - 1)
                ax.plot(s.v[i, 0], s.v[i, 1], "X", color=_FAILSAFE_COLOR, markersize=10,
                        label="failsafe" if fail_label else None)
                ax.annotate(e.name, (s.v[i, 0], s.v[i, 1]), xytext=(7, 5), textcoords="offset points",
                            color=_FAILSAFE_COLOR, fontsize=7)
                fail_label = False
        ax.plot([], [], "o", color="0.3", label="start (t0)")
        ax.plot([], [], "s", color="0.3", label="end")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x east (m)")
        ax.set_ylabel("y north (m)")
        ax.legend(loc="best", framealpha=0.9)
        self.footer(fig, [])
        return fig

    def _xy(self, s: Series) -> tuple[FloatArray, FloatArray]:
        n = len(s)
        if n <= self.max_points:
            return s.v[:, 0], s.v[:, 1]
        step = -(-n // self.max_points)
        idx = np.unique(np.append(np.arange(0, n, step), n - 1))
        return s.v[idx, 0], s.v[idx, 1]


# ---------------------------------------------------------------------------------------- entry points


def _save(fig: Figure, path: Path, fmt: str) -> None:
    # no dates in the files: the same log gives the same SVG/PDF
    meta: dict[str, Any] = {"Software": "quadii plot"} if fmt == "png" else \
        {"Date": None} if fmt == "svg" else {"CreationDate": None}
    try:
        fig.savefig(path, format=fmt, metadata=meta)
    except OSError as err:
        raise PlotInputError(f"cannot write {path}: {err.strerror or err}") from err


def plot_flights(flights: Sequence[FlightData], out_dir: str | os.PathLike[str], fmt: str = "png", *,
                 time_origin: str = "takeoff", max_points: int = MAX_POINTS) -> PlotResult:
    """Write the figures of already loaded flights (see :func:`plot_logs`)."""
    if fmt not in FORMATS:
        raise PlotInputError(f"unknown figure format {fmt!r} (expected one of {', '.join(FORMATS)})")
    if time_origin not in ("takeoff", "vehicle"):
        raise PlotInputError(f"unknown time origin {time_origin!r} (expected takeoff or vehicle)")
    if not flights:
        raise PlotInputError("no flight log to plot")
    start = time.perf_counter()
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise PlotInputError(f"cannot create the output directory {out}: {err.strerror or err}") from err
    _label_flights(flights)
    result = PlotResult()
    result.notes.extend(f"{f.label}: {n}" for f in flights for n in f.notes)
    import matplotlib

    with matplotlib.rc_context(cast(Any, _RC)):
        p = _Plotter(flights, time_origin, max(int(max_points), 100))

        def need(name: str, what: str, ok: Callable[[FlightData], bool]) -> bool:
            missing = [f.label for f in flights if not ok(f)]
            if len(missing) == len(flights):
                stale = out / f"{name}.{fmt}"
                removed = ""
                if stale.is_file():  # an earlier run's figure would pass for this log's
                    try:
                        stale.unlink()
                        removed = f" (removed the earlier {stale.name})"
                    except OSError:
                        removed = f" (an earlier {stale.name} is still there)"
                result.notes.append(f"{name}: skipped: {what} in {'the log' if p.single else 'any log'}{removed}")
                return False
            if missing:
                result.notes.append(f"{name}: {what} in {', '.join(missing)}: not drawn for it")
            return True

        jobs: list[tuple[str, Callable[[], Figure]]] = [("position", p.fig_position)]
        if need("position_error", "no /ground/reference", lambda f: f.reference.has_values()):
            jobs.append(("position_error", lambda: _with_notes(p.fig_position_error(), result)))
        if need("attitude", "no /vehicle/attitude or /ground/setpoint",
                lambda f: f.attitude.has_values() or f.desired.has_values()):
            jobs.append(("attitude", p.fig_attitude))
        if need("attitude_error", "no /vehicle/attitude and /ground/setpoint at equal t_s",
                lambda f: match_exact(f.attitude, f.desired)[0].size > 0):
            jobs.append(("attitude_error", lambda: _with_notes(p.fig_attitude_error(), result)))
        if need("mb_estimate", "no m/b estimate on /ground/controller", lambda f: f.mb.has_values()):
            jobs.append(("mb_estimate", p.fig_mb))
        if need("do_estimates", "no D_hat on /vehicle/onboard_estimates", lambda f: f.d_hat.has_values()):
            jobs.append(("do_estimates", lambda: p.fig_do("d_hat")))
        if need("eta_estimates", "no eta_hat on /vehicle/onboard_estimates", lambda f: f.eta_hat.has_values()):
            jobs.append(("eta_estimates", lambda: p.fig_do("eta_hat")))
        if need("control_inputs", "no /ground/setpoint thrust or /ground/controller u",
                lambda f: f.thrust.has_values() or f.u.has_values()):
            jobs.append(("control_inputs", p.fig_control))
        jobs.append(("path_xy", p.fig_path))
        for name, make in jobs:
            fig = make()
            path = out / f"{name}.{fmt}"
            _save(fig, path, fmt)
            result.files.append(path)
    result.notes.append("not in any figure: the onboard torque inputs tau_bar (not logged)")
    result.seconds = time.perf_counter() - start
    return result


def _with_notes(made: tuple[Figure, list[str]], result: PlotResult) -> Figure:
    fig, notes = made
    result.notes.extend(notes)
    return fig


def plot_logs(paths: Sequence[str | os.PathLike[str]], out_dir: str | os.PathLike[str] | None = None,
              fmt: str = "png", *, time_origin: str = "takeoff", max_points: int = MAX_POINTS) -> list[Path]:
    """Plot one or more flight logs; returns the files written (one per figure, see :data:`FIGURES`).

    Args:
        paths: the ``.mcap`` logs; with several, every figure overlays them.
        out_dir: where to write (created if missing); default :func:`default_out_dir`.
        fmt: ``"png"``, ``"svg"`` or ``"pdf"``.
        time_origin: ``"takeoff"`` (x = t_s - t_s at the first take-off, or at the first sample)
            or ``"vehicle"`` (x = t_s).
        max_points: the most points drawn per line (long logs are decimated, min/max per bucket).

    Raises:
        PlotInputError: a file is missing, empty, not MCAP, has no position telemetry or is of a
            flight that never left the ground (the message names the file), or the output
            cannot be written.
    """
    return _plot(paths, out_dir, fmt, time_origin=time_origin, max_points=max_points).files


def _plot(paths: Sequence[str | os.PathLike[str]], out_dir: str | os.PathLike[str] | None, fmt: str, *,
          time_origin: str, max_points: int, progress: Callable[[str], None] | None = None) -> PlotResult:
    """``progress``, if given, hears what is being done (reading each log, drawing): plotting a long
    flight takes seconds, and the operator must not wonder whether anything happens."""
    if isinstance(paths, str | os.PathLike):
        paths = [paths]
    if not paths:
        raise PlotInputError("no flight log to plot")
    if fmt not in FORMATS:
        raise PlotInputError(f"unknown figure format {fmt!r} (expected one of {', '.join(FORMATS)})")
    flights = []
    for p in paths:
        if progress is not None:
            progress(f"reading {p}{_size_text(p)}")
        flights.append(load_flight(p))
    target = default_out_dir(paths) if out_dir is None else out_dir
    if progress is not None:
        progress(f"drawing the figures into {target}")
    return plot_flights(flights, target, fmt, time_origin=time_origin, max_points=max_points)


def _size_text(path: str | os.PathLike[str]) -> str:
    try:
        return f" ({os.stat(path).st_size / 1e6:.1f} MB)"
    except OSError:
        return ""         # load_flight says what is wrong with it


def add_plot_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``quadii plot`` (``func=run_plot``)."""
    plot = sub.add_parser(
        "plot", help="plot the paper's section V figures of flight logs (overlays with several logs)",
        description="Write the figures of the paper's section V (position and attitude tracking and errors, "
                    "m/b estimate, DO estimates, control inputs, x-y path) for one flight log, or overlaid "
                    "for several (e.g. I&I vs nominal in the same wind). One file per figure; fan windows "
                    "shaded, failsafes marked.")
    plot.add_argument("logs", nargs="+", metavar="LOG", help="flight log(s) (.mcap) written by quadii fly")
    plot.add_argument("-o", "--out-dir", metavar="DIR",
                      help="output directory (default plots/<log stem>/ beside the first log)")
    plot.add_argument("--format", choices=FORMATS, default="png", help="figure file format (default png)")
    plot.add_argument("--time-origin", choices=("takeoff", "vehicle"), default="takeoff",
                      help="x axis: vehicle time since each flight's first take-off (default), or as logged")
    plot.add_argument("--max-points", type=int, default=MAX_POINTS,
                      help=f"most points drawn per line; longer lines are decimated (default {MAX_POINTS})")
    plot.set_defaults(func=run_plot)


def run_plot(args: argparse.Namespace) -> int:
    """``quadii plot``: print the files written (and notes on stderr); 0 on success.

    Raises:
        PlotInputError: bad input (one line; the command line turns it into exit code 2).
    """
    def progress(text: str) -> None:
        print(f"quadii plot: {text} ...", file=sys.stderr, flush=True)

    # progress for the operator at a terminal; a script's stderr keeps only notes and the one-line error
    result = _plot(args.logs, args.out_dir, args.format, time_origin=getattr(args, "time_origin", "takeoff"),
                   max_points=getattr(args, "max_points", MAX_POINTS),
                   progress=progress if sys.stderr.isatty() else None)
    for note in result.notes:
        print(f"quadii plot: note: {note}", file=sys.stderr)
    for path in result.files:
        print(path)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m quadii.tools.plot_command LOG ...``: ``quadii plot`` on its own (same errors, exit codes)."""
    from quadii import exitcodes
    from quadii.errors import QuadiiError

    parser = argparse.ArgumentParser(prog="quadii")
    add_plot_parser(parser.add_subparsers(dest="command", metavar="COMMAND"))
    args = parser.parse_args(["plot", *(sys.argv[1:] if argv is None else argv)])
    try:
        return run_plot(args)
    except PlotInputError as err:
        print(f"quadii: log error: {err}", file=sys.stderr)
        return exitcodes.BAD_INPUT
    except QuadiiError as err:
        print(f"quadii: {err}", file=sys.stderr)
        return exitcodes.RUN_FAILED


if __name__ == "__main__":
    sys.exit(main())
