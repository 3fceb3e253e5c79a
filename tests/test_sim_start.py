"""quadii fly --sim waits for the child vehicle to open its endpoint (the compiled loop's first build).

``wait_until_listening`` is what stands between the child's start and the ground's 10 s wait for a
HEARTBEAT: on the first run after an install the vehicle builds its compiled loop for 10-20 s first.
Real child processes stand in for ``quadii sim``.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import IO

import pytest

from quadii.errors import LinkError
from quadii.ground.sim_child import wait_until_listening
from quadii.simvehicle import READY_BANNER

pytestmark = pytest.mark.integration


def child(tmp_path: Path, code: str) -> tuple[subprocess.Popen[bytes], IO[bytes], IO[bytes]]:
    out, err = (tmp_path / "out").open("w+b"), (tmp_path / "err").open("w+b")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=out, stderr=err)
    return proc, out, err


def test_a_slow_start_is_waited_for_and_explained(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    proc, out, err = child(tmp_path, f"import time; time.sleep(1.5); print({READY_BANNER!r} + '1 (x)', flush=True); "
                           "time.sleep(30)")
    try:
        t0 = time.monotonic()
        wait_until_listening(proc, out, err, timeout_s=20.0, notice_s=0.5)
        waited = time.monotonic() - t0
        assert 1.4 <= waited < 10.0 and proc.poll() is None
        assert "builds its compiled loop" in capsys.readouterr().err      # said once, why it waits
    finally:
        proc.kill()
        proc.wait()


def test_a_child_that_exits_is_reported_with_its_stderr(tmp_path: Path) -> None:
    proc, out, err = child(tmp_path, "import sys; sys.stderr.write('bad scenario: no such file'); sys.exit(2)")
    with pytest.raises(LinkError, match="did not start: bad scenario: no such file"):
        wait_until_listening(proc, out, err, timeout_s=20.0)


def test_a_child_that_never_listens_is_killed_after_the_timeout(tmp_path: Path) -> None:
    proc, out, err = child(tmp_path, "import time; time.sleep(60)")
    with pytest.raises(LinkError, match="did not open its endpoint within 1 s") as raised:
        wait_until_listening(proc, out, err, timeout_s=1.0)
    if sys.platform.startswith("linux"):    # where it was stuck, from /proc: the next such report says
        assert "it runs not yet quadii sim: " in str(raised.value) and ", state S, waiting in " in str(raised.value)
    assert proc.poll() is not None            # not left running
