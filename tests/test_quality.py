"""The tree stays ruff-clean and mypy-clean (strict) on the packages, as the project requires,
and the fast tier (``-m "not integration"``) keeps out sockets, processes and ptys."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
from collections.abc import Callable

import pytest

from .conftest import _VIOLATIONS, ROOT, UnmarkedIntegrationError


@pytest.mark.integration
def test_ruff_clean() -> None:
    if shutil.which("ruff") is None:
        pytest.fail("ruff is a test dependency: pip install -e '.[test]'")
    out = subprocess.run(["ruff", "check", "quadii", "link", "tests", "benchmarks"], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr


@pytest.mark.integration
def test_mypy_strict_clean() -> None:
    out = subprocess.run([sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr


@pytest.mark.skipif(os.environ.get("QUADII_TEST_GUARD", "1") == "0", reason="QUADII_TEST_GUARD=0")
def test_a_test_without_the_integration_marker_cannot_open_sockets_processes_or_ptys(
        request: pytest.FixtureRequest) -> None:
    openers: dict[str, Callable[[], object]] = {
        "opened a socket": socket.socket, "started a process": lambda: subprocess.Popen(["true"]),
        "opened a pseudo-terminal": os.openpty}
    for what, opener in openers.items():
        with pytest.raises(UnmarkedIntegrationError, match=f"{what} without @pytest.mark.integration"):
            opener()
    assert len(request.node.stash[_VIOLATIONS]) == 3   # recorded, so catching it does not hide it
    request.node.stash[_VIOLATIONS].clear()            # this test meant it


@pytest.mark.integration
def test_an_integration_test_can() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
    assert subprocess.run([sys.executable, "-c", "pass"], timeout=60).returncode == 0
