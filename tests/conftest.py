"""Shared fixtures (paths to the shipped configs, the nominal vehicle) and the test tiers.

Before the first test, the sources' bytecode is written (:func:`_write_bytecode`) and the
simulated world's compiled loop (quadii.sim.kernel) is built once (numba caches it beside the
source), so that no test that starts a vehicle process has the compilation inside its own time
limits; the sweep's compiled loop is built by the first sweep test (the ``sweep_compiled``
fixture).

Tiers: a test that opens a socket, starts a process, opens a pseudo-terminal, talks to a
third-party client or runs for more than about 2 s is marked ``@pytest.mark.integration``.
``python -m pytest -q -m "not integration"`` is the fast tier; ``python -m pytest -q`` (CI) runs
both. A test without the marker that opens a socket, a process or a pty fails with a message
saying so, so the fast tier stays free of them (``QUADII_TEST_GUARD=0`` switches the guard off).

Parallel runs (pytest-xdist, ``-n 3 --dist loadgroup`` in pyproject's addopts; three workers on
two cores because most of the integration tier waits on real-time flights, whose processes use a
fraction of a core: with two workers the run used about 1.4 of the 2 cores): the tests of a
module that has a module-, class- or session-scoped fixture of its own (a flight several tests
read) are one xdist group, so one worker sets the fixture up once; every other test goes to
whichever worker is free. A test marked ``@pytest.mark.alone`` (or a fixture inside
``machine_share.alone()``) runs with no other worker's test beside it (:mod:`tests.machine_share`).
``-n 0`` runs everything in one process (``-p no:xdist`` does not: addopts holds ``-n``).
"""

from __future__ import annotations

import os
import pty
import socket
import subprocess
import threading
from collections.abc import Generator, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from quadii.model.params import VehicleParams, load_vehicle

from . import machine_share

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
SCENARIOS = CONFIGS / "scenarios"

_VIOLATIONS = pytest.StashKey[list[str]]()


class UnmarkedIntegrationError(RuntimeError):
    """A test without the ``integration`` marker used a socket, a process or a pty."""


@contextmanager
def _resources_refused(item: pytest.Item) -> Iterator[None]:
    """Make socket, process and pty creation raise (and be recorded) while ``item`` runs."""
    violations = item.stash.setdefault(_VIOLATIONS, [])
    saved: list[tuple[Any, str, Any]] = []
    # threads left running by an earlier test (a daemon of an integration test) are not this test's
    leftover = {t.ident for t in threading.enumerate()} - {threading.main_thread().ident}

    def refuse(owner: Any, name: str, what: str) -> None:
        original = getattr(owner, name)

        def refused(*args: Any, **kwargs: Any) -> Any:
            if threading.get_ident() in leftover:
                return original(*args, **kwargs)
            message = (f"{item.nodeid} {what} without @pytest.mark.integration; mark it "
                       "(the fast tier, -m 'not integration', runs no sockets, processes or ptys)")
            violations.append(message)
            raise UnmarkedIntegrationError(message)

        saved.append((owner, name, original))
        setattr(owner, name, refused)

    refuse(socket.socket, "__init__", "opened a socket")
    refuse(subprocess.Popen, "__init__", "started a process")
    refuse(os, "openpty", "opened a pseudo-terminal")
    refuse(pty, "openpty", "opened a pseudo-terminal")
    try:
        yield
    finally:
        for owner, name, original in reversed(saved):
            setattr(owner, name, original)


def _guarded(item: pytest.Item) -> bool:
    return item.get_closest_marker("integration") is None and os.environ.get("QUADII_TEST_GUARD", "1") != "0"


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Generator[None, object, object]:
    share = machine_share.alone() if item.get_closest_marker("alone") else machine_share.held_shared()
    with share:
        if not _guarded(item):
            return (yield)
        with _resources_refused(item):
            return (yield)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Generator[
        None, pytest.TestReport, pytest.TestReport]:
    """A test that swallowed the guard's exception still fails: the violation was recorded."""
    report = yield
    violations = item.stash.get(_VIOLATIONS, [])
    if violations and report.when == "call" and report.passed:
        report.outcome = "failed"
        report.longrepr = violations[0]
    return report


def pytest_configure(config: pytest.Config) -> None:
    """On an xdist worker: the run's directory (its basetemp's parent) holds the machine_share locks.
    Once per run (the xdist controller, or a run without xdist): the compiled code built now."""
    basetemp = getattr(config.option, "basetemp", None)
    if hasattr(config, "workerinput"):
        if basetemp:
            machine_share.use_directory(Path(basetemp).parent)
    else:
        _write_bytecode()
        _build_compiled_code()


def _write_bytecode() -> None:
    """Write the bytecode of quadii's, link's and the tests' sources beside them, once per run.

    Where ``PYTHONDONTWRITEBYTECODE`` is set (CI's machines set it), no process writes it on import,
    so every vehicle, ground and tool process a test starts would compile all of quadii from source
    again (about half a CPU second each). ``compileall`` writes it whatever the variable says;
    imports check each file's timestamp, so an edited module is still compiled afresh.
    """
    import compileall

    for package in ("quadii", "link", "tests"):
        compileall.compile_dir(ROOT / package, quiet=1, workers=1)


def _build_compiled_code() -> None:
    """Compile (on a fresh checkout, or after an edit of the compiled code) or load the simulated
    world's numba loop before any test: else the first tests compile it in parallel, in every
    vehicle and ground process they start, and the real-time flights beside them fly late on a
    machine busy compiling. The sweep's batch loop is built later, by the first test that needs
    it (:func:`sweep_compiled`), while the other workers go on."""
    from quadii.configio import find_config
    from quadii.sim.closed_loop import ClosedLoopSim
    from quadii.sim.scenario import load_scenario

    ClosedLoopSim(load_scenario(find_config("paper-case1", "scenarios", "scenario"), duration_s=0.05)).run()


@pytest.fixture(scope="session")
def sweep_compiled() -> None:
    """The sweep's compiled batch loop is built (numba caches it beside the source) before the
    test runs: one worker compiles it, a second one waiting at the lock then loads it from the
    cache, so no sweep test's processes compile it in parallel inside the test's own time."""
    from quadii.sweep.engine import warm_up

    with machine_share.one_worker_at_a_time("sweep_compiled"):
        warm_up()


def _shares_a_fixture(item: pytest.Item) -> bool:
    """``item`` uses a fixture wider than one test that its own module defines."""
    info = getattr(item, "_fixtureinfo", None)
    module = item.nodeid.split("::", 1)[0]
    for defs in (info.name2fixturedefs.values() if info is not None else ()):
        for fixture in defs:
            if fixture.scope != "function" and fixture.baseid == module:
                return True
    return False


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """One xdist group per module whose tests share a fixture (see the module docstring)."""
    if not config.pluginmanager.hasplugin("xdist"):
        return
    for item in items:
        if _shares_a_fixture(item):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::", 1)[0]))


@pytest.fixture(scope="session", autouse=True)
def compiled_world_loop() -> None:
    """Build (or load) the compiled world loop before the first test."""
    from quadii.sim import kernel

    kernel.kernel()


@pytest.fixture(scope="session")
def nominal() -> VehicleParams:
    return load_vehicle(CONFIGS / "vehicles" / "paper-table1.yaml")


@pytest.fixture
def no_link(monkeypatch: pytest.MonkeyPatch) -> None:
    """Starting a vehicle or opening a link fails the test: the inputs must be checked before both."""
    from quadii.ground import fly_command

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("a link was opened (or a vehicle started) before the inputs were checked")

    monkeypatch.setattr(fly_command, "open_transport", refuse)
    monkeypatch.setattr(fly_command, "simulated_vehicle", refuse)
