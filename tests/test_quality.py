"""The tree stays ruff-clean and mypy-clean (strict) on the packages, as the project requires,
within the house's size limits with ``link`` standing alone, and the fast tier
(``-m "not integration"``) keeps out sockets, processes and ptys."""

from __future__ import annotations

import ast
import os
import shutil
import socket
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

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


#: the house's size limits (issue #15): a module of quadii/ or link/ at most this many lines, a
#: function at most this many (the longest ones are the frame parser and the link budget)
MAX_MODULE_LINES = 700
MAX_FUNCTION_LINES = 80


def _package_sources() -> list[Path]:
    return sorted(p for package in ("quadii", "link") for p in (ROOT / package).rglob("*.py"))


def test_no_module_over_the_size_limit() -> None:
    too_long = {str(p.relative_to(ROOT)): n for p in _package_sources()
                if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES}
    assert too_long == {}, f"modules over {MAX_MODULE_LINES} lines: split them by what they do"


def test_no_function_over_the_size_limit() -> None:
    too_long = {}
    for path in _package_sources():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno is not None:
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    too_long[f"{path.relative_to(ROOT)}:{node.name}"] = n
    assert too_long == {}, f"functions over {MAX_FUNCTION_LINES} lines"


def test_link_does_not_import_quadii() -> None:
    imports = []
    for path in sorted((ROOT / "link").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) and node.level == 0 else [])
            imports += [f"{path.relative_to(ROOT)}: {n}" for n in names if n.split(".")[0] == "quadii"]
    assert imports == [], "link/ stands alone (the project imports it, never the other way)"
