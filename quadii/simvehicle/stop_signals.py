"""How ``quadii sim`` is told to stop: SIGINT (Ctrl-C) and SIGTERM set a flag its loop checks.

The handlers are installed whatever the process inherited: a background job of a non-interactive
shell starts with SIGINT ignored, and Python then leaves it ignored, so ``kill -INT`` (and a test's
SIGINT) would not stop a vehicle started that way. They only set the runner's ``stop`` event,
which the loop sees within one pass (a few ms of wall time); it then closes the link and prints
its summary. A flag is also safer than Python's KeyboardInterrupt, which is dropped when it is
raised inside a finalizer. SIGTERM (a supervisor, ``kill``, or the kernel when the ``quadii fly``
that started the vehicle dies: :func:`die_with_parent`) gets the same clean stop. A second signal
raises KeyboardInterrupt, as Ctrl-C twice does anywhere.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextmanager
def stop_on_signals(stop: threading.Event) -> Iterator[None]:
    """While inside: the first SIGINT or SIGTERM sets ``stop``; the next one raises KeyboardInterrupt.

    Outside the main thread (where ``signal.signal`` may not be called) nothing is installed.
    The previous handlers come back on exit.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []

    def handle(signum: int, frame: FrameType | None) -> None:
        received.append(signum)
        if len(received) > 1:
            raise KeyboardInterrupt
        stop.set()      # the main thread never holds stop's lock: it only reads the flag

    previous = {sig: signal.signal(sig, handle) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def die_with_parent() -> bool:
    """Linux: have the kernel send us SIGTERM when our parent dies, SIGKILL included; True if set.

    Set here, in the child itself, not in a ``preexec_fn`` of the parent: Python code between fork
    and exec can deadlock when the parent has other threads. It applies to the parent we have now:
    the caller checks ``os.getppid()`` after it (a parent that died before was replaced). False
    where it cannot be set (not Linux): the caller watches ``os.getppid()`` instead.
    """
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    pr_set_pdeathsig = 1
    return int(ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGTERM), 0, 0, 0)) == 0
