"""The Ray backend of ``quadii sweep``: each batch of runs is one Ray task.

:func:`run_batches` ships every batch (its :class:`~quadii.sim.scenario.Scenario` objects,
pickled: a cluster's workers need none of the spec's files) as one task calling
:func:`quadii.sweep.engine.run_batch`, to a running Ray cluster at ``address`` or to a local
Ray started on demand, and hands each batch's scores to ``on_done`` as the batch finishes
(any order). A run's numbers depend only on its scenario, so the table is the one the local
backend writes, bit for bit, provided every worker runs the same quadii code: each task
checks that (:func:`code_fingerprint`) and fails in one line otherwise.

Which quadii the workers import: when the driver's quadii is a source checkout (not an
installed wheel), the tasks' environment puts that checkout first on ``PYTHONPATH``, so a
local Ray's workers import the very code the driver runs (not, say, another editable
install). Remote nodes need quadii installed, the same version; the fingerprint check
catches a node whose code differs.

Ray is optional (``pip install 'quadii[ray]'``): without it, :func:`run_batches` raises a
one-line :class:`~quadii.errors.ConfigError` saying how to install it.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import socket
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from quadii.errors import ConfigError
from quadii.sim.scenario import Scenario
from quadii.sweep import engine
from quadii.sweep.engine import RunScore, run_batch

#: the one line ``--backend ray`` prints when Ray cannot be imported
NEEDS_RAY = "--backend ray needs Ray: pip install 'quadii[ray]'"

#: the package folder whose source the fingerprint covers (quadii/)
_PACKAGE = Path(__file__).resolve().parents[1]

OnDone = Callable[[int, list[RunScore]], None]


def import_ray() -> Any:
    """The ``ray`` module, or the one-line ConfigError :data:`NEEDS_RAY` when it is missing."""
    try:
        import ray
    except ImportError as err:   # also sys.modules["ray"] = None
        raise ConfigError(NEEDS_RAY) from err
    return ray


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 (hex, 16 digits) over quadii's own Python source: relative paths and bytes.

    Two processes with the same fingerprint run the same quadii code (configs are not
    covered: scenarios travel already loaded). Computed once per process.
    """
    h = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        h.update(path.relative_to(_PACKAGE).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


@functools.lru_cache(maxsize=1)
def _warm_up() -> None:
    """The engine's ``warm_up`` (load or compile its compiled loop), once per worker process, so
    that no batch's wall time includes it."""
    engine.warm_up()


def run_checked(batch: Sequence[Scenario], expected_fingerprint: str) -> list[RunScore]:
    """:func:`run_batch` after checking that this process runs the driver's quadii code (and,
    the first time in the process, warming the engine up).

    This is the body of every Ray task (a plain function, so it runs in-process too).

    Raises:
        ConfigError: this process's :func:`code_fingerprint` is not ``expected_fingerprint``.
    """
    mine = code_fingerprint()
    if mine != expected_fingerprint:
        raise ConfigError(
            f"--backend ray: the worker on {socket.gethostname()} runs other quadii code than the driver "
            f"(source fingerprint {mine}, expected {expected_fingerprint}; quadii at {_PACKAGE}): "
            f"install the same quadii on every node")
    _warm_up()
    return run_batch(batch)


def _source_root() -> Path | None:
    """The checkout holding the driver's quadii (for the workers' PYTHONPATH), None for a wheel install."""
    root = _PACKAGE.parent
    return root if (root / "pyproject.toml").is_file() else None


def _task_runtime_env() -> dict[str, Any]:
    """The tasks' runtime_env: the driver's checkout first on PYTHONPATH (empty for a wheel)."""
    root = _source_root()
    if root is None:
        return {}
    path = os.pathsep.join(p for p in (str(root), os.environ.get("PYTHONPATH", "")) if p)
    return {"env_vars": {"PYTHONPATH": path}}


def _host_port(address: str) -> tuple[str, int] | None:
    """(host, port) of ``host:port`` or ``ray://host:port``; None for ``auto`` and other forms."""
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit():
        return None
    return host.strip("[]"), int(port)


def check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Refuse, in one line, a cluster address nothing listens at (Ray itself retries for minutes).

    Raises:
        ConfigError: a TCP connection to ``host:port`` failed within ``timeout_s`` (s).
    """
    target = _host_port(address)
    if target is None:
        return
    try:
        socket.create_connection(target, timeout=timeout_s).close()
    except OSError as err:
        raise ConfigError(f"--ray-address {address}: cannot reach a Ray cluster there ({err}): expected the "
                          f"address of a running head node (ray start --head)") from err


def _connect(ray: Any, address: str | None, num_cpus: int | None) -> bool:
    """Join the cluster at ``address`` or start a local Ray; True when this call started it.

    A Ray session the caller already opened (``ray.init`` before) is used as it is.
    """
    if address is not None:
        check_reachable(address)
    if ray.is_initialized():
        return False
    kw: dict[str, Any] = {"include_dashboard": False, "logging_level": logging.WARNING,
                          "configure_logging": True}
    if address is None:
        kw["num_cpus"] = num_cpus            # None: Ray counts the machine's CPUs
    elif num_cpus is not None:
        raise ConfigError(f"--ray-address {address}: a cluster's CPUs are its own (num_cpus is for a local Ray)")
    try:
        # "local": a new Ray of our own; ray.init() without an address would join whatever cluster
        # was last started on this machine (RAY_ADDRESS, /tmp/ray/ray_current_cluster), someone else's
        ray.init(address=address or "local", **kw)
    except ConnectionError as err:
        if address is None:
            raise ConfigError(f"--backend ray: cannot start a local Ray: {err}") from err
        raise ConfigError(f"--ray-address {address}: cannot reach a Ray cluster there: {err}") from err
    return True


#: what Ray's RuntimeError says when a worker cannot import the task's function
_IMPORT_FAILED = "failed to import on the worker"


def _unwrap(ray: Any, err: Exception) -> BaseException:
    """A failed task's own exception (a ConfigError stays one line); a worker that cannot
    import the task (no quadii, or one without this module) as one line; else the Ray error."""
    cause = getattr(err, "cause", None)
    if isinstance(err, ray.exceptions.RayTaskError) and isinstance(cause, BaseException):
        return cause
    if isinstance(err, RuntimeError) and _IMPORT_FAILED in str(err):
        return ConfigError("--backend ray: a worker cannot import quadii.sweep.ray_backend (its quadii is "
                           "missing or another version): expected the same quadii installed on every node")
    return err


def run_batches(batches: Sequence[Sequence[Scenario]], address: str | None, on_done: OnDone,
                num_cpus: int | None = None) -> None:
    """Run every batch as one Ray task; call ``on_done(batch_index, scores)`` as each finishes.

    Args:
        batches: the runs, grouped; a batch's scores come back in its order.
        address: a Ray cluster (``"auto"``, ``"ray://head:10001"``, ``"head:6379"``); None
            starts a new local Ray with ``num_cpus`` CPUs (None: all of the machine's), never
            joining a cluster already running here.
        on_done: called in this process, once per batch, in completion order.
        num_cpus: for a local Ray only.

    A Ray this call started is shut down before it returns (also on an error or Ctrl-C);
    one the caller opened stays up. Tasks still running when an error arrives are cancelled.

    Raises:
        ConfigError: Ray is not installed, the cluster cannot be reached, or a worker runs
            other quadii code.
    """
    ray = import_ray()
    if not batches:
        return
    started = _connect(ray, address, num_cpus)
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(run_checked).options(runtime_env=_task_runtime_env())
        fingerprint = code_fingerprint()
        window = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))   # bounds the object store
        todo = list(range(len(batches)))[::-1]
        pending: dict[Any, int] = {}
        try:
            while todo or pending:
                while todo and len(pending) < window:
                    i = todo.pop()
                    pending[task.remote(list(batches[i]), fingerprint)] = i
                (ref,), _ = ray.wait(list(pending), num_returns=1)
                i = pending.pop(ref)
                try:
                    scores = ray.get(ref)
                except Exception as err:   # a worker's error: its own, one line when it is a ConfigError
                    raise _unwrap(ray, err) from None
                on_done(i, scores)
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)
    finally:
        if started:
            ray.shutdown()
