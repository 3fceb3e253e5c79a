"""``quadii fly --sim``'s vehicle: ``quadii sim`` as a child process that dies with its parent.

:func:`simulated_vehicle` starts it on a free UDP port of 127.0.0.1 in its own session (the
operator's Ctrl-C goes to the ground, which lands; not to the vehicle), waits for its banner
(:func:`wait_until_listening`: the first run after an install compiles its world loop) and
stops it however the parent ends (on Linux also when the parent is killed: PR_SET_PDEATHSIG).
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from link.statustext import printable
from quadii.errors import LinkError
from quadii.simvehicle import READY_BANNER

#: longest wait for the simulated vehicle to open its endpoint, wall s: the first run after an
#: install builds its compiled loop (quadii.sim.kernel), which takes a while on a small machine
SIM_START_TIMEOUT_S = 180.0
#: after this long, say why the start takes time (once), wall s
SIM_START_NOTICE_S = 2.0


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@contextlib.contextmanager
def simulated_vehicle(scenario: str, lockstep: bool, attitude_law: str | None = None,
                      faults: list[str] | None = None, signing_key: bytes | None = None,
                      system_id: int = 0, autopilot: str | None = None) -> Iterator[str]:
    """Start ``quadii sim`` as a child process; yields the ground's connection string.

    ``system_id``: the child's MAVLink system id (0: its default, 1).

    ``signing_key``: the child signs with it too; it gets it in a temporary file (mode 0600,
    as hex, deleted when the child is gone), never on its command line.
    """
    port = _free_udp_port()
    cmd = [sys.executable, "-m", "quadii.cli", "sim", "--connect", f"udpin:127.0.0.1:{port}",
           "--scenario", scenario, "--stop-with-parent", str(os.getpid())]
    key_dir = tempfile.TemporaryDirectory(prefix="quadii-key-") if signing_key is not None else None
    if key_dir is not None and signing_key is not None:
        key_path = Path(key_dir.name) / "signing.key"
        fd = os.open(key_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(signing_key.hex() + "\n")
        cmd += ["--signing-key", str(key_path)]
    if attitude_law:
        cmd += ["--attitude-law", attitude_law]
    if autopilot:
        cmd += ["--autopilot", autopilot]
    if system_id:
        cmd += ["--system-id", str(system_id)]
    for fault in faults or []:
        cmd += ["--fault", fault]
    if lockstep:
        cmd.append("--lockstep")
    err = tempfile.TemporaryFile()  # noqa: SIM115 (closed in the finally below)
    out = tempfile.TemporaryFile()  # noqa: SIM115 (its banner says it listens; closed below)
    # its own session: the operator's Ctrl-C must reach the ground (which lands), not the vehicle.
    # No preexec_fn (Python between fork and exec can deadlock beside other threads): the child
    # itself asks the kernel to end it with us (--stop-with-parent)
    child = subprocess.Popen(cmd, stdout=out, stderr=err, stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        wait_until_listening(child, out, err)
        yield f"udpout:127.0.0.1:{port}"
    finally:
        code = child.poll()
        if code is not None and code != 0:
            # it died on its own: say why (its stderr), or the flight's own error is all one sees
            err.seek(0)
            text = printable(err.read()[-4096:].decode(errors="replace").strip())   # its last words, one line
            print(f"quadii fly: the simulated vehicle exited with code {code}" + (f": {text}" if text else ""),
                  file=sys.stderr)
        if code is None:
            child.send_signal(signal.SIGINT)
            try:
                child.wait(timeout=3)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
        err.close()
        out.close()
        if key_dir is not None:
            key_dir.cleanup()


def wait_until_listening(child: subprocess.Popen[bytes], out: IO[bytes], err: IO[bytes],
                         timeout_s: float = SIM_START_TIMEOUT_S,
                         notice_s: float = SIM_START_NOTICE_S) -> None:
    """Return once the child ``quadii sim`` printed its banner (its endpoint is open) to ``out``.

    The ground's wait for the first HEARTBEAT (``heartbeat_timeout_s``, 10 s) starts after this:
    on the first run after an install the vehicle builds its compiled loop first, which takes
    longer than that. Raises LinkError (with the child's stderr) if it exits, or after
    ``timeout_s`` wall seconds (the child is then killed).
    """
    t0 = time.monotonic()
    told = False
    while True:
        out.seek(0)
        if READY_BANNER.encode() in out.read():
            return
        if child.poll() is not None:
            err.seek(0)
            raise LinkError(f"the simulated vehicle did not start: {err.read().decode(errors='replace').strip()}")
        waited = time.monotonic() - t0
        if waited > timeout_s:
            where = _process_state(child.pid)
            child.kill()
            child.wait()
            err.seek(0)
            said = printable(err.read()[-1000:].decode(errors="replace").strip())
            raise LinkError(f"the simulated vehicle did not open its endpoint within {timeout_s:g} s"
                            + (f" ({where})" if where else "") + (f"; its stderr: {said}" if said else ""))
        if not told and waited > notice_s:
            told = True
            print("quadii fly: starting the simulated vehicle (the first run after an install builds its "
                  "compiled loop: 10-20 s)", file=sys.stderr, flush=True)
        time.sleep(0.05)


def _process_state(pid: int) -> str:
    """Where a child that does not start is, from Linux's /proc: what it runs, its state and the
    kernel function it waits in ("" elsewhere). A child still running the parent's program never
    reached its exec."""
    proc = Path("/proc") / str(pid)
    try:
        argv = (proc / "cmdline").read_bytes().split(b"\0")
        state = (proc / "stat").read_text().rsplit(")", 1)[1].split()[0]
        wchan = (proc / "wchan").read_text().strip() or "-"
    except (OSError, IndexError):
        return ""
    running = "quadii sim" if b"sim" in argv else "not yet quadii sim: " + b" ".join(argv[:4]).decode(errors="replace")
    return f"it runs {running}, state {state}, waiting in {wchan}"
