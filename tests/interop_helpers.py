"""Helpers for the third-party interoperability tests: ``quadii sim`` and its peers as child processes.

Everything here stays on the loopback interface, every wait is bounded, and every child
process is ended by the ``finally`` of the context manager that started it.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]
LOOPBACK = "127.0.0.1"

#: The sim's closing line: ``... setpoints accepted N, rejected M {...}, failsafes F``.
_SIM_SUMMARY = re.compile(r"setpoints accepted (\d+), rejected (\d+).*failsafes (\d+)")


def require_module(name: str, why: str) -> ModuleType:
    """Import a test dependency: skip (with the reason) on a developer's machine, fail in CI.

    CI installs ``.[test]``, so a missing module there is a broken install step, not a
    reason to skip silently.
    """
    try:
        return importlib.import_module(name)
    except ImportError as err:
        message = f"{name} is not installed ({err}); {why}: pip install -e '.[test]'"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)


def free_port(kind: socket.SocketKind) -> int:
    """A port that was free on the loopback a moment ago (bind port 0, read it, release it)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind((LOOPBACK, 0))
        port: int = s.getsockname()[1]
        return port


class OutputWatcher:
    """Reads a child's text output in a thread; lets a test wait for a pattern in it."""

    def __init__(self, stream: Iterable[str], name: str) -> None:
        self.name = name
        self._lines: list[str] = []
        self._cond = threading.Condition()
        self._closed = False
        self._thread = threading.Thread(target=self._read, args=(stream,), name=f"watch-{name}", daemon=True)
        self._thread.start()

    def _read(self, stream: Iterable[str]) -> None:
        try:
            for line in stream:
                with self._cond:
                    self._lines.append(line)
                    self._cond.notify_all()
        except (OSError, ValueError):
            pass
        finally:
            with self._cond:
                self._closed = True
                self._cond.notify_all()

    @property
    def text(self) -> str:
        with self._cond:
            return "".join(self._lines)

    def mark(self) -> int:
        """The number of lines read so far (to wait only for what comes after)."""
        with self._cond:
            return len(self._lines)

    def wait_for(self, pattern: str, timeout: float, *, after: int = 0) -> re.Match[str]:
        """The first match of ``pattern`` in a line read after line ``after``; fails after ``timeout`` s."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        seen = after
        with self._cond:
            while True:
                for line in self._lines[seen:]:
                    m = regex.search(line)
                    if m:
                        return m
                seen = max(seen, len(self._lines))
                remaining = deadline - time.monotonic()
                if remaining <= 0.0 or self._closed:
                    break
                self._cond.wait(remaining)
        why = "its output ended" if self._closed else f"not within {timeout:g} s"
        raise AssertionError(f"{self.name}: no line matching {pattern!r} ({why}); output:\n{self.text[-4000:]}")

    def join(self, timeout: float) -> None:
        self._thread.join(timeout)


def stop_process(proc: subprocess.Popen[str], *, interrupt: bool = True, timeout_s: float = 5.0) -> None:
    """End a child: SIGINT (a clean exit that prints its summary) or SIGTERM, then SIGKILL."""
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            proc.send_signal(signal.SIGINT if interrupt else signal.SIGTERM)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout_s)
    for stream in (proc.stdin, proc.stdout):
        if stream is not None:
            with contextlib.suppress(OSError):
                stream.close()


@contextlib.contextmanager
def child(argv: Sequence[str], name: str, *, cwd: Path = ROOT, env: dict[str, str] | None = None,
          stdin: bool = False, interrupt: bool = True) -> Iterator[tuple[subprocess.Popen[str], OutputWatcher]]:
    """Start ``argv`` with its stdout and stderr watched; stopped (and reaped) on exit."""
    proc = subprocess.Popen(
        list(argv), cwd=cwd, env=env, text=True, bufsize=1,
        stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    assert proc.stdout is not None
    watcher = OutputWatcher(proc.stdout, name)
    try:
        yield proc, watcher
    finally:
        stop_process(proc, interrupt=interrupt)
        watcher.join(5.0)


def sim_argv(connect: str, *, speed: float = 1.0, extra: Sequence[str] = ()) -> list[str]:
    """``python -m quadii.cli -v sim --connect CONNECT --speed SPEED`` (the default scenario, paper-case1);
    the sim also stops by itself should the test process die without ending it."""
    return [sys.executable, "-m", "quadii.cli", "-v", "sim", "--connect", connect, "--speed", f"{speed:g}",
            "--stop-with-parent", *extra]


def sim_env() -> dict[str, str]:
    """The environment for a child that imports quadii: unbuffered, with the checkout on the path."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH", "")) if p)
    return env


def sim_summary(watcher: OutputWatcher) -> tuple[int, int, int]:
    """(setpoints accepted, setpoints rejected, failsafes) from the sim's closing line."""
    m = _SIM_SUMMARY.search(watcher.text)
    assert m, f"the sim printed no summary; output:\n{watcher.text[-4000:]}"
    return int(m.group(1)), int(m.group(2)), int(m.group(3))
