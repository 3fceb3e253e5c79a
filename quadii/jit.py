"""Compile the vehicle loop with numba where it is there; run the same functions as Python where not.

The 1 kHz vehicle loop (rigid-body dynamics, the onboard attitude laws, the mixer, the
disturbances and sensors of the simulated world) is written once, as plain functions over
the named records of :mod:`quadii.records`. :func:`jit` is their decorator:

* with numba importable and ``QUADII_JIT`` not set to ``0``/``false``/``no``/``off``, it
  returns ``numba.njit(cache=True, error_model="numpy")`` of the function: compiled on first
  call, IEEE double arithmetic without FMA contraction (numba's default, ``fastmath`` off),
  a division that produces inf/NaN gives inf/NaN rather than raising (the callers check
  their results and report errors themselves);
* otherwise it returns the function unchanged, so the very same code runs in the
  interpreter (slower, the same results), and :func:`warn_if_interpreted` says so once.

The machine code is cached on disk per *version of the loop's sources*: numba keys a cached
function by its own file only, so a caller compiled before a callee in another module was
edited would otherwise keep running the old callee. :data:`SOURCES` lists every module that
holds a compiled function (a function from elsewhere is refused at import), and the cache
lives in a directory named by the hash of their contents.
"""

from __future__ import annotations

import hashlib
import logging
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

log = logging.getLogger(__name__)

F = TypeVar("F", bound=Callable[..., Any])

_PACKAGE = Path(__file__).resolve().parent

#: the modules (relative to the package) whose functions make up the compiled vehicle loop
#: (link/frames.py: the angle wrap, shared with the link's frame conversions)
SOURCES = (
    "../link/frames.py",
    "rotation.py", "model/dynamics.py", "model/mixer.py", "model/disturbances.py",
    "model/sensing.py", "control/attitude_law.py", "control/do_attitude.py",
    "control/nominal_attitude.py", "control/px4_attitude.py", "onboard.py",
    "control/ii_position.py", "control/nominal_position.py", "control/setpoint.py",
    "control/predictor.py", "sim/batch.py",
    "sim/kernel.py",
)


def _wanted() -> bool:
    return os.environ.get("QUADII_JIT", "1").strip().lower() not in ("0", "false", "no", "off")


def _numba() -> Any:
    """The numba module, or None (not installed, or switched off with QUADII_JIT=0)."""
    if not _wanted():
        return None
    try:
        import numba
    except ImportError:
        return None
    return numba


_NUMBA = _numba()
#: True when the vehicle loop is compiled (numba there and not switched off)
ENABLED = _NUMBA is not None


def source_hash(package: Path = _PACKAGE) -> str:
    """The hash of every module of :data:`SOURCES` under ``package``: the cache's name."""
    h = hashlib.sha256()
    for rel in SOURCES:
        h.update(rel.encode())
        h.update((package / rel).read_bytes())
    return h.hexdigest()[:16]


def _cache_dir() -> str:
    """Beside the package when it is writable, else in the user's cache directory."""
    name = f"numba-{source_hash()}"
    local = _PACKAGE / "__pycache__"
    try:
        local.mkdir(exist_ok=True)
        if os.access(local, os.W_OK):
            return str(local / name)
    except OSError:
        pass
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return str(base / "quadii" / name)


_CACHE_DIR = _cache_dir() if ENABLED else ""


def jit(fn: F) -> F:
    """The vehicle-loop function ``fn`` compiled (see the module docstring), or ``fn`` itself."""
    if _NUMBA is None:
        return fn
    _check_source(fn)
    config = _NUMBA.config
    saved = config.CACHE_DIR
    config.CACHE_DIR = _CACHE_DIR       # numba picks the cache directory when it wraps fn
    try:
        out: F = _NUMBA.njit(cache=True, error_model="numpy")(fn)
    finally:
        config.CACHE_DIR = saved
    return out


def jitable(fn: F) -> F:
    """``fn`` itself for Python callers, and callable from compiled vehicle-loop functions too
    (numba's ``register_jitable``): one function for the interpreted flight path and the
    compiled batched sweep. ``fn`` must be in a module of :data:`SOURCES`."""
    if _NUMBA is None:
        return fn
    _check_source(fn)
    from numba.extending import register_jitable

    out: F = register_jitable(fn)
    return out


def _check_source(fn: Callable[..., Any]) -> None:
    path = Path(fn.__code__.co_filename).resolve()
    if not any(path == (_PACKAGE / rel).resolve() for rel in SOURCES):
        raise RuntimeError(f"quadii.jit: {fn.__qualname__} is in {path}: expected a module "
                           f"listed in quadii.jit.SOURCES (the cache key)")


_WARNED = False


def warn_if_interpreted() -> None:
    """Log once per process that the vehicle loop runs in the interpreter, and why."""
    global _WARNED
    if ENABLED or _WARNED:
        return
    _WARNED = True
    why = "QUADII_JIT is off" if not _wanted() else "numba is not installed"
    log.warning("%s: the simulated vehicle loop runs as plain Python (the same functions, "
                "several times slower)", why)
