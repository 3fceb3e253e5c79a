"""The figures of ``quadii plot``: one matplotlib :class:`~matplotlib.figure.Figure` per figure.

:class:`FigurePlotter` draws the figures of :data:`quadii.tools.plot_command.FIGURES` for a set
of loaded flights (:class:`~quadii.tools.plot_data.FlightData`), one colour per flight, on
matplotlib's Agg canvas (no display, no pyplot state): x is vehicle time ``t_s`` (s, from each
flight's ``t0`` with ``time_origin="takeoff"``), positions in m (world ENU), angles in deg
(Euler Z-Y-X, ENU/FLU). Fan windows are shaded, failsafes red dashed lines, phase changes grey
dotted lines, position-law switches violet dash-dotted lines. It writes no file:
:func:`quadii.tools.plot_command.plot_flights` saves what it draws. Draw inside
``matplotlib.rc_context(MPL_STYLE)``.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from quadii.tools.plot_data import (
    Event,
    FlightData,
    FloatArray,
    Series,
    decimate,
    gap_times,
    insert_gaps,
    match_exact,
)

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

# matplotlib itself is imported where a figure is drawn: it is slow to import, and every
# ``quadii`` command builds the parser that registers ``plot``

__all__ = ["MPL_STYLE", "FigurePlotter"]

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
#: The matplotlib rc parameters every figure is drawn with.
MPL_STYLE: dict[str, Any] = {
    "font.size": 9.0,
    "axes.titlesize": 9.0,
    "axes.labelsize": 9.0,
    "legend.fontsize": 8.0,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.2,
    "axes.formatter.limits": (-4, 5),
    # mathtext tick labels are slow to draw (docs/benchmarks.md)
    "axes.formatter.use_mathtext": False,
    "savefig.dpi": 110,
    "svg.hashsalt": "quadii-plot",
    "path.simplify": True,
    "agg.path.chunksize": 20000,
}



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


class FigurePlotter:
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

        def failsafe_text(f: FlightData, e: Event) -> str:
            return f"failsafe: {e.name}" + ("" if self.single else f" [{f.stem}]")

        if self._mark_events(axes, lambda f: f.failsafes, failsafe_text,
                             color=_FAILSAFE_COLOR, linestyle="--", linewidth=1.3, ha="right"):
            extra.append(Line2D([], [], color=_FAILSAFE_COLOR, linestyle="--", label="failsafe"))
        if self._mark_events(axes, lambda f: f.law_changes, lambda f, e: e.text,
                             color=_LAW_COLOR, linestyle="-.", linewidth=1.1, ha="left"):
            extra.append(Line2D([], [], color=_LAW_COLOR, linestyle="-.", label="position law switch"))

        for ax in axes:
            ax.set_xlim(self.x_min, self.x_max)
        targets = axes if legend_per_axis else axes[:1]
        for i, ax in enumerate(targets):
            handles, _ = ax.get_legend_handles_labels()
            ax.legend(handles=list(handles) + (extra if i == 0 else []), loc="upper left",
                      bbox_to_anchor=(1.005, 1.0), borderaxespad=0.0, frameon=True, framealpha=0.9)

    def _mark_events(self, axes: Sequence[Axes], events: Callable[[FlightData], Sequence[Event]],
                     text: Callable[[FlightData, Event], str], *, color: str, linestyle: str, linewidth: float,
                     ha: str) -> int:
        """A vertical line on every axis per event from each flight's t0 on, labelled on the top axis.

        Returns:
            How many events were drawn.
        """
        n = 0
        for f in self.flights:
            for e in events(f):
                if e.t < f.t0:
                    continue
                n += 1
                xe = self.x(f, e.t)
                for ax in axes:
                    ax.axvline(xe, color=color, linestyle=linestyle, linewidth=linewidth, zorder=3)
                axes[0].text(xe, 0.02, text(f, e), transform=axes[0].get_xaxis_transform(), rotation=90,
                             va="bottom", ha=ha, fontsize=7, color=color)
        return n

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
