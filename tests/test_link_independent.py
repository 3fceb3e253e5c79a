"""The link package stands alone: every module of ``link`` imports with ``quadii`` blocked,
and quadii's re-exports keep its error hierarchy and types as they were (#15, item 3)."""

from __future__ import annotations

import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import link
from link import errors as link_errors
from link import types as link_types

REPO = Path(__file__).resolve().parents[1]

_BLOCKED_IMPORT = """
import importlib, importlib.abc, sys

class Blocker(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "quadii" or name.startswith("quadii."):
            raise ImportError(f"link imported {name}")
        return None

sys.meta_path.insert(0, Blocker())
for name in sys.argv[1:]:
    importlib.import_module(name)
assert not [m for m in sys.modules if m == "quadii" or m.startswith("quadii.")]
print("ok", len(sys.argv) - 1)
"""


def _link_modules() -> list[str]:
    return sorted(f"link.{m.name}" for m in pkgutil.iter_modules(link.__path__))


@pytest.mark.integration
def test_every_link_module_imports_without_quadii() -> None:
    modules = _link_modules()
    assert len(modules) >= 15 and "link.codec" in modules and "link.transport" in modules
    out = subprocess.run([sys.executable, "-c", _BLOCKED_IMPORT, *modules], cwd=REPO,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["ok", str(len(modules))]


@pytest.mark.integration
def test_the_blocker_does_catch_an_import_of_quadii() -> None:
    """The check above can fail: a module that imports quadii is refused."""
    out = subprocess.run([sys.executable, "-c", _BLOCKED_IMPORT, "quadii.errors"], cwd=REPO,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode != 0 and "link imported quadii" in out.stderr


def test_quadii_reexports_the_same_classes() -> None:
    from link.frames import wrap_pi
    from quadii import errors as q_errors
    from quadii import rotation, types

    for name in ("QuadiiError", "ConfigError", "LinkError", "ProtocolError"):
        assert getattr(q_errors, name) is getattr(link_errors, name)
    for name in ("Vec3", "Quat", "ZERO3", "IDENTITY_QUAT", "AttitudeThrustSetpoint"):
        assert getattr(types, name) is getattr(link_types, name)
    assert rotation.wrap_pi is wrap_pi


@pytest.mark.parametrize("name", ["ConfigError", "LinkError", "ProtocolError", "ControlError"])
def test_every_quadii_error_is_still_a_quadii_error(name: str) -> None:
    from quadii import errors as q_errors

    cls = getattr(q_errors, name)
    assert issubclass(cls, q_errors.QuadiiError)
    with pytest.raises(q_errors.QuadiiError):
        raise cls("x")


def test_the_link_errors_raised_are_caught_as_quadii_errors() -> None:
    from link.codec import CodecError, MavlinkCodec
    from link.faults import FaultConfig, FaultConfigError
    from link.transport import open_transport
    from quadii.errors import ConfigError, LinkError, QuadiiError

    with pytest.raises(QuadiiError):
        MavlinkCodec(0, 0)
    assert issubclass(CodecError, QuadiiError)
    with pytest.raises(ConfigError):
        FaultConfig(loss=2.0)
    assert issubclass(FaultConfigError, LinkError)
    with pytest.raises(LinkError):
        open_transport("nonsense:1")


def test_no_link_source_imports_quadii_even_lazily() -> None:
    """Also imports inside functions (which importing the modules does not run)."""
    import ast

    offenders = []
    for path in sorted((REPO / "link").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            offenders += [f"{path.relative_to(REPO)}:{node.lineno} {n}" for n in names
                          if n == "quadii" or n.startswith("quadii.")]
    assert offenders == []
