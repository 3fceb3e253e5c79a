"""Tests that must have the machine to themselves while the suite runs on several xdist workers.

Under pytest-xdist every test holds a *shared* lock on one file of the run while it runs (set
up, call, tear down: the conftest's ``pytest_runtest_protocol``); :func:`alone` takes the same
lock *exclusively*, so it waits until the other workers' current tests end and keeps their next
ones waiting until it is done. A test marked ``@pytest.mark.alone``, or a fixture that flies
inside ``with alone():`` (the degradation matrix: six real-time flights at once), so runs on the
machine as it would in a one-process run, with no other test's processes beside it.

A second lock is a turnstile: a test waiting to be alone is not starved by the other workers'
next tests (``flock`` gives a waiting exclusive lock no priority over new shared ones).

The lock files live in the run's temporary directory, the parent of every worker's basetemp
(the conftest's ``pytest_configure`` calls :func:`use_directory` on each worker); outside an xdist
worker (``-n 0``) nothing is locked. The locks are ``fcntl.flock`` locks: the kernel drops them if
a worker dies.
"""

from __future__ import annotations

import fcntl
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

_DIRECTORY: list[Path] = []         # the run's directory, once this process is an xdist worker


def use_directory(path: Path) -> None:
    """Lock with files in ``path``, a directory every worker of the run shares."""
    _DIRECTORY[:] = [path]


def _lock_paths() -> tuple[Path, Path] | None:
    """(turnstile, lock) files of this xdist run, or None outside an xdist worker."""
    if not _DIRECTORY:
        return None
    return _DIRECTORY[0] / "machine_share.turnstile", _DIRECTORY[0] / "machine_share.lock"


class _SharedHold:
    """This worker's shared hold (one test at a time per worker); :func:`alone` gives it up."""

    def __init__(self) -> None:
        self._lock: IO[str] | None = None

    def acquire(self) -> None:
        paths = _lock_paths()
        if paths is None or self._lock is not None:
            return
        lock = paths[1].open("a")
        with paths[0].open("a") as turnstile:
            fcntl.flock(turnstile, fcntl.LOCK_EX)   # behind a test already waiting to be alone
            fcntl.flock(lock, fcntl.LOCK_SH)
        self._lock = lock                           # closing the turnstile's file unlocked it

    def release(self) -> None:
        if self._lock is not None:
            self._lock.close()                      # closing the file drops its flock
            self._lock = None


_HOLD = _SharedHold()


@contextmanager
def held_shared() -> Iterator[None]:
    """What every test holds while it runs: any number of workers at once, none beside :func:`alone`."""
    _HOLD.acquire()
    try:
        yield
    finally:
        _HOLD.release()


@contextmanager
def alone() -> Iterator[None]:
    """No other worker's test runs while this is held.

    Inside a test (which holds the lock shared) this worker's shared hold is given up first and
    taken again after, so a worker never waits for itself.
    """
    paths = _lock_paths()
    if paths is None:
        yield
        return
    had = _HOLD._lock is not None
    with paths[0].open("a") as turnstile, paths[1].open("a") as lock:
        fcntl.flock(turnstile, fcntl.LOCK_EX)       # new shared holders queue behind this
        _HOLD.release()
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
            fcntl.flock(turnstile, fcntl.LOCK_UN)
    if had:
        _HOLD.acquire()


@contextmanager
def one_worker_at_a_time(name: str) -> Iterator[None]:
    """A lock of this run named ``name``: one worker inside at a time, the others wait at the door
    (their shared hold kept: other workers' tests go on). For work that the first worker does and
    the later ones find done (a compiler's cache). Outside an xdist worker nothing is locked."""
    if not _DIRECTORY:
        yield
        return
    with (_DIRECTORY[0] / f"once.{name}.lock").open("a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
