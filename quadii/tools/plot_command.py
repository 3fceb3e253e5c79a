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
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from quadii.tools.plot_data import FlightData, PlotInputError, load_flight, match_exact
from quadii.tools.plot_figures import MPL_STYLE, FigurePlotter

if TYPE_CHECKING:
    from matplotlib.figure import Figure

# matplotlib itself is imported where a figure is drawn: it is slow to import, and every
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


@dataclass
class PlotResult:
    """What :func:`plot_flights` wrote: the files and the notes (skipped figures, missing data)."""

    files: list[Path] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    seconds: float = 0.0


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

    with matplotlib.rc_context(cast(Any, MPL_STYLE)):
        p = FigurePlotter(flights, time_origin, max(int(max_points), 100))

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
