"""Shared fixtures: paths to the shipped configs and the nominal vehicle."""

from __future__ import annotations

from pathlib import Path

import pytest

from quadii.model.params import VehicleParams, load_vehicle

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
SCENARIOS = CONFIGS / "scenarios"


@pytest.fixture(scope="session")
def nominal() -> VehicleParams:
    return load_vehicle(CONFIGS / "vehicles" / "paper-table1.yaml")
