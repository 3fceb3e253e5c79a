"""``quadii sim`` stops cleanly on SIGINT and SIGTERM, whenever after its READY line they arrive.

In one suite run, two tests saw a ``quadii sim`` fly on for 10 s after their SIGINT, with no
summary. The suite had been started as a background job of a non-interactive shell, which starts
with SIGINT ignored; Python leaves an inherited SIG_IGN alone, and every process the tests
started inherited it. The sim now installs its own handlers, which only set the runner's stop flag: that also
cannot be dropped the way a KeyboardInterrupt raised inside a finalizer is (shown below).
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

from quadii.simvehicle.stop_signals import stop_on_signals

from .interop_helpers import ROOT, sim_env


class _SignalsWhenCollected:
    """An object whose finalizer receives ``signum``: the signal's handler runs inside ``__del__``."""

    def __init__(self, signum: int) -> None:
        self.signum = signum

    def __del__(self) -> None:
        signal.raise_signal(self.signum)


def test_python_drops_a_keyboard_interrupt_raised_in_a_finalizer() -> None:
    """With Python's own handler this Ctrl-C is printed and lost (the flag of the sim's is not)."""
    dropped: list[type[BaseException]] = []
    saved_hook, saved_handler = sys.unraisablehook, signal.signal(signal.SIGINT, signal.default_int_handler)
    sys.unraisablehook = lambda info: dropped.append(info.exc_type)
    try:
        obj = _SignalsWhenCollected(signal.SIGINT)
        del obj                                 # no KeyboardInterrupt here ...
    finally:
        sys.unraisablehook = saved_hook
        signal.signal(signal.SIGINT, saved_handler)
    assert dropped == [KeyboardInterrupt]       # ... it went to the unraisable hook


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["sigint", "sigterm"])
def test_a_signal_in_a_finalizer_still_stops_the_loop(signum: int) -> None:
    stop = threading.Event()
    with stop_on_signals(stop):
        obj = _SignalsWhenCollected(signum)
        del obj
        assert stop.is_set()


def test_the_second_signal_interrupts_and_the_old_handlers_come_back() -> None:
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    stop = threading.Event()
    with pytest.raises(KeyboardInterrupt), stop_on_signals(stop):
        signal.raise_signal(signal.SIGTERM)
        assert stop.is_set()
        signal.raise_signal(signal.SIGINT)
    assert {sig: signal.getsignal(sig) for sig in before} == before


def test_outside_the_main_thread_nothing_is_installed() -> None:
    before = signal.getsignal(signal.SIGINT)
    seen: list[object] = []

    def worker() -> None:
        with stop_on_signals(threading.Event()):
            seen.append(signal.getsignal(signal.SIGINT))

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert seen == [before]


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.integration
@pytest.mark.parametrize(("signum", "after_s", "ignored_at_start"), [
    (signal.SIGINT, 0.0, False), (signal.SIGINT, 0.3, False), (signal.SIGTERM, 0.0, False), (signal.SIGINT, 0.3, True)],
    ids=["sigint-at-once", "sigint-later", "sigterm", "sigint-ignored-at-start"])
def test_the_sim_stops_with_its_summary_and_exit_0(signum: int, after_s: float, ignored_at_start: bool) -> None:
    """From the READY line on, at once or a little later, and when it started with SIGINT ignored
    (as a shell's background job: ``trap "" INT`` survives the exec): the summary, exit 0, soon."""
    argv = [sys.executable, "-m", "quadii.cli", "sim", "--connect", f"udpin:127.0.0.1:{_free_udp_port()}"]
    if ignored_at_start:
        argv = ["sh", "-c", 'trap "" INT; exec "$0" "$@"', *argv]
    proc = subprocess.Popen(argv, cwd=ROOT, env=sim_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        banner = proc.stdout.readline()
        assert banner.startswith("quadii sim: vehicle 1"), banner
        time.sleep(after_s)
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "quadii sim: stopped at t = " in out, out + err
    assert "Traceback" not in err, err
