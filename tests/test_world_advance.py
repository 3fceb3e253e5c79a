"""SimulatedWorld.advance(n) is n calls of step(): the same states, commands and telemetry."""

from __future__ import annotations

from pathlib import Path

import pytest

from quadii.sim.scenario import load_scenario
from quadii.sim.world import SimulatedWorld
from quadii.types import AttitudeThrustSetpoint

SCENARIOS = Path(__file__).resolve().parents[1] / "configs" / "scenarios"


@pytest.mark.parametrize("name", ["paper-case1-realistic", "paper-case2"])   # noise; fan disturbance
def test_advance_is_repeated_step(name: str) -> None:
    sc = load_scenario(SCENARIOS / f"{name}.yaml")
    worlds = [SimulatedWorld(sc), SimulatedWorld(sc)]
    climb = 0.9                      # normalized thrust: above hover for both vehicles
    for w in worlds:
        w.motors_enabled = True
        w.onboard.set_setpoint(AttitudeThrustSetpoint(0.0, (1.0, 0.0, 0.0, 0.0), (0.01, -0.02, 0.3),
                                                      climb, 0.0))
    one, many = worlds
    # uneven chunks that start between attitude ticks too; the motors off for a while
    for chunk, motors in ((7, True), (13, True), (1, True), (40, False), (2500, True)):
        one.motors_enabled = many.motors_enabled = motors
        for _ in range(chunk):
            one.step()
        many.advance(chunk)
        assert many.steps == one.steps and many.t == one.t
        assert many.state == one.state and many.omega_cmd == one.omega_cmd
        assert many.telemetry() == one.telemetry()
    assert one.state.position[2] > 0.05          # it flew: the comparison is not of a resting vehicle
