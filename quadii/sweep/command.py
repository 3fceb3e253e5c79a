"""``quadii sweep SPEC.yaml``: run a spec's runs in batches on a backend, table and summarise them.

Output directory OUT (``--out``, default ``logs/sweeps/<spec stem>``): ``spec.yaml`` (a copy),
``runs.csv`` (and ``runs.parquet`` with pyarrow), ``summary.json``, ``summary.md``, ``plots/``.
Re-running with the same OUT runs only the runs missing from its table. ``--json`` prints one
object on stdout and nothing else; otherwise a short table. A progress bar with an ETA goes to
stderr when it is a terminal. Diverged runs are results, not failures: the exit code is 0 once
every run is in the table, 2 for a bad spec or option (one line on stderr).

``wall_s`` is this invocation's, from reading the spec to the last batch (start-up, scenario
building, workers starting and loading the compiled loop included). ``compute_s`` is the span
in which the runs were computed: from the first batch's start to the last one's end on this
machine's monotonic clock (the local backend, or a local Ray), else the backend's whole time
(a Ray cluster's clocks are not this machine's). ``vehicle_steps_per_s`` is the physics steps
simulated over ``compute_s``: the figure ``quadii simulate``'s own ``wall_seconds`` (its closed
loop, no start-up) compares with. Null when a resume found nothing to run.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import math
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from quadii import exitcodes, jsonout
from quadii.errors import ConfigError

#: most runs in one batch by default (a batch is one engine call; more batches balance the workers)
MAX_DEFAULT_BATCH = 256
#: batches per worker by default: a slow batch at the end leaves the other workers idle less
BATCHES_PER_WORKER = 4

Backend = Callable[[Sequence[Sequence[Any]], Callable[[int, list[Any]], None]], None]


def add_sweep_parser(sub: Any) -> None:
    """The ``sweep`` subcommand, on the ``quadii`` parser's subparsers."""
    p = sub.add_parser("sweep", help="run a Monte-Carlo campaign (a sweep spec): a table, a summary and plots")
    p.add_argument("spec", metavar="SPEC.yaml", help="sweep spec YAML (docs/sweeps.md), or a name in configs/sweeps/")
    p.add_argument("--workers", type=int, metavar="N", help="local backend: worker processes (default: every core)")
    p.add_argument("--backend", choices=["local", "ray"], default="local",
                   help="local: processes on this machine; ray: Ray tasks (pip install 'quadii[ray]')")
    p.add_argument("--ray-address", metavar="ADDR",
                   help="with --backend ray: the cluster (default: a local Ray started on demand)")
    p.add_argument("--out", type=Path, metavar="DIR", help="output directory (default logs/sweeps/<spec stem>); "
                                            "the same --out again resumes")
    p.add_argument("--batch-size", type=int, metavar="N",
                   help=f"runs per batch (default: runs / ({BATCHES_PER_WORKER} x workers), at most "
                        f"{MAX_DEFAULT_BATCH})")
    p.add_argument("--json", action="store_true", help="print one JSON object (and nothing else on stdout)")
    p.set_defaults(func=run_sweep)


def run_sweep(args: argparse.Namespace) -> int:
    """The command. Returns an exit code (:mod:`quadii.exitcodes`)."""
    from quadii.configio import find_config
    from quadii.sweep.local_backend import default_workers
    from quadii.sweep.runs import ScenarioBuilder, expand_runs
    from quadii.sweep.spec import load_spec
    from quadii.sweep.table import RunTable, columns, identity_cells, prepare_out, row_cells

    wall0 = time.perf_counter()
    _check_options(args)
    workers = args.workers if args.workers is not None else default_workers()
    backend = _backend(args, workers)            # a missing Ray: said before any work
    spec = load_spec(find_config(args.spec, "sweeps", "spec"))
    runs = expand_runs(spec)
    builder = ScenarioBuilder(spec)
    builder.check_values()
    out: Path = args.out if args.out is not None else Path("logs") / "sweeps" / spec.path.stem
    prepare_out(out, spec.path, builder.scenario_key)
    header = columns(spec.varied_keys)
    table = RunTable(out / "runs.csv", header, [identity_cells(r) for r in runs])
    todo = [r for r in runs if r.index not in table.done]
    scenarios = list(builder.scenarios(todo))
    size = args.batch_size or _default_batch_size(len(todo), workers)
    starts = range(0, len(todo), size)
    batches = [scenarios[s:s + size] for s in starts]
    batch_runs = [todo[s:s + size] for s in starts]
    steps = 0
    span = [math.inf, -math.inf]        # the batches' first start and last end (monotonic clock, s)

    with _progress(len(todo), enabled=not args.json and sys.stderr.isatty()) as advance:
        def on_done(i: int, scores: list[Any]) -> None:
            nonlocal steps
            table.append([row_cells(run, score) for run, score in zip(batch_runs[i], scores, strict=True)])
            steps += sum(score.vehicle_steps for score in scores)
            span[0] = min([span[0], *(score.started_s for score in scores)])
            span[1] = max([span[1], *(score.ended_s for score in scores)])
            advance(len(scores))

        backend0 = time.perf_counter()
        try:
            backend(batches, on_done)
        finally:
            table.close()
        backend_s = time.perf_counter() - backend0
    wall_s = time.perf_counter() - wall0
    one_clock = args.backend == "local" or args.ray_address is None
    compute_s = span[1] - span[0] if one_clock and span[1] > span[0] else backend_s
    return _finish(args, spec, runs, table, out, header, builder.duration_s, len(todo), steps,
                   (wall_s, compute_s))


def _finish(args: argparse.Namespace, spec: Any, runs: Sequence[Any], table: Any, out: Path, header: list[str],
            duration_s: float, ran: int, steps: int, times: tuple[float, float]) -> int:
    """Summary, Parquet, plots and the report, once every batch is in the table.
    ``times``: (wall_s, compute_s), see the module docstring."""
    from quadii.sweep.summary import console_table, median_rms_xy, summarize, write_summary
    from quadii.sweep.table import write_parquet

    wall_s, compute_s = times
    records = table.records()
    summary = summarize(spec, runs, records, duration_s)
    summary["wall_s"] = wall_s
    summary["compute_s"] = compute_s
    summary["ran"] = ran                       # by this invocation (not the rows kept from an earlier one)
    summary["vehicle_steps"] = steps
    summary["vehicle_steps_per_s"] = steps / compute_s if steps and compute_s > 0.0 else math.nan
    summary_json, _ = write_summary(summary, out)
    write_parquet(records, header, out / "runs.parquet")
    _plots(records, spec.varied_keys, out / "plots")
    if args.json:
        print(jsonout.dumps({
            "runs": summary["runs"], "completed": summary["completed"], "diverged": summary["diverged"],
            "vehicle_steps_per_s": summary["vehicle_steps_per_s"], "wall_s": wall_s, "compute_s": compute_s,
            "median_rms_xy_m": median_rms_xy(summary), "table": str(table.path), "summary": str(summary_json)}))
    else:
        rate = (f"{summary['vehicle_steps_per_s']:.0f} vehicle-steps/s over {compute_s:.1f} s of compute"
                if steps else "nothing left to run")
        print(f"sweep {spec.path}: {len(runs)} runs ({ran} run now, {len(records) - ran} kept from {out}), "
              f"{summary['diverged']} diverged; {wall_s:.1f} s wall, {rate}")
        print(console_table(summary))
        print(f"table {table.path}, summary {summary_json}")
    return exitcodes.OK


def _check_options(args: argparse.Namespace) -> None:
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers {args.workers}: expected a number of processes >= 1")
    if args.batch_size is not None and args.batch_size < 1:
        raise ConfigError(f"--batch-size {args.batch_size}: expected a number of runs >= 1")
    if args.backend != "ray" and args.ray_address is not None:
        raise ConfigError("--ray-address: expected --backend ray with it")
    if args.backend == "ray" and args.workers is not None:
        raise ConfigError("--workers: the local backend's option (Ray uses its cluster's CPUs): expected no "
                          "--workers with --backend ray")


def _default_batch_size(runs: int, workers: int) -> int:
    return max(1, min(MAX_DEFAULT_BATCH, math.ceil(runs / (BATCHES_PER_WORKER * workers))))


def _backend(args: argparse.Namespace, workers: int) -> Backend:
    """``run_batches`` of the chosen backend, with its options bound."""
    if args.backend == "local":
        from quadii.sweep.local_backend import run_batches

        return lambda batches, on_done: run_batches(batches, on_done=on_done, workers=workers)
    try:            # Ray itself first: a missing Ray is said before any work, whatever the backend does
        importlib.import_module("ray")
        ray_backend = importlib.import_module("quadii.sweep.ray_backend")
    except ModuleNotFoundError as err:
        raise _ray_missing(err) from err

    def run(batches: Sequence[Sequence[Any]], on_done: Callable[[int, list[Any]], None]) -> None:
        try:            # the backend may import Ray only when it is called
            ray_backend.run_batches(batches, address=args.ray_address, on_done=on_done)
        except ModuleNotFoundError as err:
            raise _ray_missing(err) from err

    return run


def _ray_missing(err: ModuleNotFoundError) -> Exception:
    """The one-line error for a missing Ray (or this tree's missing Ray backend), else ``err`` itself."""
    name = err.name or ""
    if name == "ray" or name.startswith(("ray.", "quadii.sweep.ray")):
        return ConfigError("--backend ray needs Ray: pip install 'quadii[ray]'")
    return err


def _plots(records: list[dict[str, object]], varied: list[str], out: Path) -> None:
    """``quadii.sweep.plots.write_plots`` where that module exists (it may not, in this tree yet)."""
    try:
        plots = importlib.import_module("quadii.sweep.plots")
    except ModuleNotFoundError as err:
        if err.name == "quadii.sweep.plots":
            return
        raise
    out.mkdir(exist_ok=True)
    plots.write_plots(records, varied, out)


@contextlib.contextmanager
def _progress(total: int, *, enabled: bool) -> Iterator[Callable[[int], None]]:
    """A rich progress bar with an ETA on stderr (``advance(n)``: n more runs done), or nothing."""
    if not enabled or total == 0:
        yield lambda n: None
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    with Progress(TextColumn("sweep"), BarColumn(), MofNCompleteColumn(), TextColumn("runs, elapsed"),
                  TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                  console=Console(stderr=True)) as progress:
        task = progress.add_task("sweep", total=total)
        yield lambda n: progress.advance(task, n)
