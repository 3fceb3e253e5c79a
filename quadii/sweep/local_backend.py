"""The local sweep backend: batches of scenarios scored by worker processes on this machine.

:func:`run_batches` hands each batch to :func:`quadii.sweep.engine.run_batch` and calls
``on_done(batch_index, scores)`` in the calling thread as each batch finishes, in whatever
order they finish. A run's numbers depend only on its scenario, so the worker count changes
the wall time, never the scores.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait

from quadii.sim.scenario import Scenario
from quadii.sweep.engine import RunScore, run_batch, warm_up

OnDone = Callable[[int, list[RunScore]], None]


def default_workers() -> int:
    """Every core of the machine (``os.cpu_count()``, 1 if unknown)."""
    return os.cpu_count() or 1


def run_batches(batches: Sequence[Sequence[Scenario]], *, on_done: OnDone, workers: int | None = None) -> None:
    """Score every batch; ``on_done(i, scores)`` as batch ``i`` finishes (scores in batch order).

    ``workers``: processes (default :func:`default_workers`); 1 scores in this process, in
    order. An exception in a batch (a bug: a run's own failures are scores) propagates after
    the batches not yet started are cancelled; the batches reported so far stay reported.
    """
    n = workers if workers is not None else default_workers()
    if n < 1:
        raise ValueError(f"workers = {n}: expected >= 1")
    if n == 1 or len(batches) <= 1:
        warm_up()
        for i, batch in enumerate(batches):
            on_done(i, run_batch(batch))
        return
    # spawn, not fork: the parent may run threads (the progress bar's refresher), and a forked
    # child of a threaded process can inherit a held lock
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(n, len(batches)), mp_context=context,
                             initializer=_start_worker) as pool:
        pending: dict[Future[list[RunScore]], int] = {pool.submit(run_batch, b): i for i, b in enumerate(batches)}
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    i = pending.pop(future)
                    on_done(i, future.result())
        except BaseException:       # Ctrl-C, or a batch's error: stop now, not after the queued batches
            # the workers themselves (no public way before Python 3.14's terminate_workers; shutdown
            # forgets them, so first)
            for process in list((getattr(pool, "_processes", None) or {}).values()):
                process.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _start_worker() -> None:
    """In a worker: Ctrl-C is the parent's to handle (it stops the workers), not a traceback each;
    the compiled loop loaded before the first batch (no batch's time includes it)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    warm_up()
