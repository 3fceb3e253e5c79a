"""Shared fixtures: paths to the shipped configs and the nominal vehicle.

Before the first test, the simulated world's compiled loop (quadii.sim.kernel) is built once
(about 15 s on a fresh checkout; numba caches it beside the source), so that no test that
starts a vehicle process has the compilation inside its own time limits.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from quadii.model.params import VehicleParams, load_vehicle

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
SCENARIOS = CONFIGS / "scenarios"


@pytest.fixture(scope="session", autouse=True)
def compiled_world_loop() -> None:
    """Build (or load) the compiled world loop before the first test."""
    from quadii.sim import kernel

    kernel.kernel()


@pytest.fixture(scope="session")
def nominal() -> VehicleParams:
    return load_vehicle(CONFIGS / "vehicles" / "paper-table1.yaml")
