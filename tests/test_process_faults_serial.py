"""The serial device disappears mid-flight (issue #6, item 6): `quadii fly` over a real pseudo-terminal.

The vehicle (the loopback simulator, in a thread of this process) sits on a pty's master side;
`quadii fly` (a child process, as a user runs it) opens the slave through a symlink, the way
``/dev/serial/by-id/...`` names a USB adapter. Unplugging closes the master and removes the
symlink; plugging back in makes a new pty behind the same symlink. The ground must notice at once
(well within its telemetry timeout), try to reopen for ``reopen_for_s``, and then either land
(device back: the failsafe's landing continues, the trajectory is not resumed; exit 7) or give up
with a clear message (exit 3). Either way the log is complete and says what happened.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import select
import subprocess
import sys
import threading
import time
import tty
from collections.abc import Iterator
from pathlib import Path

import pytest

from link.transport import Transport
from quadii.flightlog import read_log

from .mavlink_harness import SimHandle, scenario, sim_thread

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs pseudo-terminals")

BAUD = 921600
STALE_S = 0.3       # the ground's telemetry_stale_s (default of configs/ground.yaml)


class ReplugPty(Transport):
    """The vehicle's end of a serial link whose device can be unplugged and plugged back in.

    The ground opens ``link`` (a symlink to the current pty's slave). While unplugged, what the
    vehicle sends is lost and it hears nothing, as with a pulled cable.
    """

    def __init__(self, link: Path) -> None:
        super().__init__(f"replug:{link}")
        self.link = link
        self._lock = threading.Lock()
        self._master: int | None = None
        self._slave: int | None = None
        self.plugs = 0
        self.plug()

    def plug(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)                 # no echo of the vehicle's bytes before the ground opens it
        os.set_blocking(master, False)    # a full pty buffer (nobody reading yet) drops, never blocks
        tmp = self.link.with_name(self.link.name + ".new")
        os.symlink(os.ttyname(slave), tmp)
        os.replace(tmp, self.link)
        with self._lock:
            self._master, self._slave = master, slave
            self.plugs += 1

    def unplug(self) -> None:
        with self._lock:
            master, slave = self._master, self._slave
            self._master = self._slave = None
        self.link.unlink(missing_ok=True)   # the device node goes away
        for fd in (master, slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)

    def fileno(self) -> int | None:
        return None

    def _send(self, data: bytes) -> bool:
        with self._lock:
            if self._master is None:
                return False
            try:
                os.write(self._master, data)
            except (BlockingIOError, OSError):
                return False
        return True

    def _recv(self, timeout: float) -> bytes:
        with self._lock:
            master = self._master
        if master is None:
            time.sleep(min(timeout, 0.01))
            return b""
        try:
            ready, _, _ = select.select([master], [], [], timeout)
            if not ready:
                return b""
            with self._lock:
                if self._master != master:
                    return b""
                return os.read(master, 65536)
        except (BlockingIOError, ValueError):
            return b""
        except OSError as err:
            if err.errno in (errno.EIO, errno.EBADF):   # no slave open / unplugged meanwhile
                time.sleep(min(timeout, 0.01))
                return b""
            raise

    def _close(self) -> None:
        self.unplug()


@contextlib.contextmanager
def _vehicle_on_pty(tmp_path: Path) -> Iterator[tuple[ReplugPty, SimHandle]]:
    pty = ReplugPty(tmp_path / "ttyVEHICLE")
    with sim_thread(pty, scenario("paper-case1")) as handle:
        yield pty, handle


def _start_fly(tmp_path: Path, link: Path, reopen_for_s: float) -> tuple[subprocess.Popen[str], Path]:
    cfg = tmp_path / "ground.yaml"
    cfg.write_text(f"reopen_for_s: {reopen_for_s}\ntelemetry_stale_s: {STALE_S}\n", encoding="utf-8")
    log = tmp_path / "flight.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "quadii.cli", "fly", "--connect", f"serial:{link}:{BAUD}", "--config", str(cfg),
         "--duration", "20", "--log", str(log), "--json", "--max-time", "120"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return proc, log


def _wait_in_trajectory(handle: SimHandle, proc: subprocess.Popen[str], height_m: float = 0.8) -> None:
    """Until the vehicle has flown the trajectory for a while (take-off is ~2 s; then 3 s more)."""
    deadline = time.monotonic() + 90
    airborne_t: float | None = None
    while airborne_t is None or handle.world.t < airborne_t + 3.0:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the vehicle never flew its trajectory"
        if airborne_t is None and handle.autopilot.in_offboard and handle.world.state.position[2] > height_m:
            airborne_t = handle.world.t
        time.sleep(0.005)


def _finish(proc: subprocess.Popen[str]) -> tuple[int, dict[str, object], str]:
    try:
        out, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert out.strip(), err
    return proc.returncode, json.loads(out), err


def _logged(log: Path, topic: str) -> list[tuple[int, dict[str, object]]]:
    data = read_log(log, topics=[topic])
    return list(data.messages.get(topic, []))


@pytest.mark.integration
def test_device_unplugged_and_back_lands_and_says_so(tmp_path: Path) -> None:
    with _vehicle_on_pty(tmp_path) as (pty, handle):
        proc, log = _start_fly(tmp_path, pty.link, reopen_for_s=3.0)
        _wait_in_trajectory(handle, proc)
        cut_ns = time.time_ns()
        pty.unplug()
        time.sleep(1.0)                  # the adapter is back 1 s later (within reopen_for_s)
        pty.plug()
        code, s, err = _finish(proc)
        assert not handle.error, handle.error
        landed, armed = handle.autopilot.landed, handle.autopilot.armed
    assert code == 7, err                                      # a failsafe fired; landed and disarmed
    assert s["outcome"] == "failsafe_landed" and s["landed"] is True and s["disarmed"] is True
    assert landed and not armed
    assert s["link_reopens"] == 1 and s["link_losses"] == 1
    assert "ttyVEHICLE" in str(s["link_error"])
    kinds = [f["kind"] for f in s["failsafes"]]                 # type: ignore[index, union-attr]
    # the link failsafe first; after 1 s without setpoints the vehicle's own failsafe had taken
    # over (AUTO.LAND): the ground sees it and lands too; while it ignores our setpoints the I&I
    # estimate may wind up to its bounds and switch to eq. (47)
    assert kinds[0] == "link" and "mode" in kinds and set(kinds) <= {"link", "mode", "controller"}, kinds
    # after the link is back the flight lands: the trajectory is never resumed
    phases = [p["phase"] for p in s["phases"]]                  # type: ignore[index, union-attr]
    after = phases[phases.index("trajectory") + 1:]
    assert after == ["land", "disarm", "done"], phases
    assert "reopened after" in err and "link" in err and "Traceback" not in err
    # the log is complete and says what happened, when
    data = read_log(log)
    assert data.clean
    failsafes = _logged(log, "/ground/failsafe")
    assert [p["kind"] for _, p in failsafes] == kinds and "ttyVEHICLE" in str(failsafes[0][1]["reason"])
    detect_s = (failsafes[0][0] - cut_ns) / 1e9
    assert 0.0 <= detect_s < STALE_S, detect_s                  # noticed within the telemetry timeout
    lands = [p for t, p in _logged(log, "/ground/phase") if p["phase"] == "land"]
    assert lands and "link" in str(lands[-1]["reason"])
    texts = [str(p["message"]) for _, p in _logged(log, "/log")]
    assert any("link" in t and "reopening it for 3 s" in t for t in texts), texts


@pytest.mark.integration
def test_device_that_stays_away_ends_after_reopen_for_s_with_exit_3(tmp_path: Path) -> None:
    reopen_for_s = 1.0
    with _vehicle_on_pty(tmp_path) as (pty, handle):
        proc, log = _start_fly(tmp_path, pty.link, reopen_for_s=reopen_for_s)
        _wait_in_trajectory(handle, proc)
        cut_ns = time.time_ns()
        pty.unplug()
        code, s, err = _finish(proc)
        assert not handle.error, handle.error
        # the vehicle is on its own: its offboard-loss failsafe lands it
        deadline = time.monotonic() + 30
        while handle.autopilot.armed and time.monotonic() < deadline:
            time.sleep(0.05)
        assert handle.autopilot.counters.failsafes == 1 and not handle.autopilot.armed
    assert code == 3, err
    assert s["outcome"] == "link_lost" and s["exit_code"] == 3 and s["link_reopens"] == 0
    # a clear message that names the device, what was tried, and what happens now: shown once as
    # an error and once as the phase it ends in (the console wraps long lines: compare without spaces)
    flat = re.sub(r"\s+", "", err)
    assert flat.count("couldnotreopenitwithin1s") == 2, err
    assert "Traceback" not in err
    failed = [(t, p) for t, p in _logged(log, "/ground/phase") if p["phase"] == "failed"]
    why = str(failed[0][1]["reason"])
    assert why.startswith(f"link lost: serial:{pty.link}:{BAUD}: device lost"), why
    assert "could not reopen it within 1 s" in why and "No such file or directory" in why, why
    assert "the vehicle's own offboard-loss failsafe must land it" in why
    data = read_log(log)
    assert data.clean                                # closed properly: summary and footer
    failsafes = _logged(log, "/ground/failsafe")
    assert [p["kind"] for _, p in failsafes] == ["link"]
    assert (failsafes[0][0] - cut_ns) / 1e9 < STALE_S
    tried_s = (failed[0][0] - failsafes[0][0]) / 1e9
    assert reopen_for_s <= tried_s < reopen_for_s + 0.5, tried_s
