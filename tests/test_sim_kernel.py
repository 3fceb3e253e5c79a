"""The compiled world loop (quadii.sim.kernel) is the Python loop bit for bit, errors included.

Two worlds of the same scenario, one running the numba-compiled loop and one the plain-Python
reference (``SimulatedWorld.advance_python``), are flown through the same schedule of
setpoints, chunk sizes and motor switching; after every chunk their states, commands, law
states and telemetry must be equal (``==`` on floats: not close, identical).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from quadii.control.do_attitude import DOAttitudeController
from quadii.errors import ControlError
from quadii.rotation import quat_from_euler
from quadii.sim import kernel as kn
from quadii.sim.scenario import Scenario, load_scenario
from quadii.sim.world import SimulatedWorld
from quadii.types import AttitudeThrustSetpoint

SCENARIOS = Path(__file__).resolve().parents[1] / "configs" / "scenarios"

#: a scenario with everything the loop handles: onboard attitude and gyro noise, telemetry
#: noise and delay, torque gusts with a bias, a world-frame force with sinusoids, a fan with
#: torque and force, motor lag; it starts on the ground
EVERYTHING = """
name: kernel-everything
vehicle: {configs}/vehicles/paper-table1.yaml
controller: {configs}/controllers/paper-section5.yaml
true_vehicle:
  mass_kg: {{scale: 1.3}}
  motor:
    time_constant_s: {tm}
trajectory: {{kind: hover, position_m: [0.0, 0.0, 1.0]}}
initial_state: {{position_m: [0.0, 0.0, 0.0]}}
disturbance:
  gust_torque:
    bias_nm: [1.0e-6, -2.0e-6, 0.0]
    components:
      - {{axis: 0, amplitude_nm: 2.0e-5, omega_radps: 1.3, phase_rad: 0.3}}
      - {{axis: 2, amplitude_nm: 1.0e-6, omega_radps: 0.7, phase_rad: 2.0}}
  force:
    components:
      - {{axis: 1, amplitude_n: 0.01, omega_radps: 2.0, phase_rad: 0.0}}
  fans:
    - {{t_on_s: 0.5, t_off_s: 1.5, torque_nm: [3.0e-4, -3.0e-4, 0.0], force_n: [0.02, 0.0, 0.0]}}
sensing:
  position_noise_m: 0.002
  velocity_noise_mps: 0.01
  attitude_noise_rad: 0.002
  rate_noise_radps: 0.01
  delay_s: 0.02
  onboard_rate_noise_radps: 0.005
  onboard_attitude_noise_rad: 0.001
duration_s: 5.0
seed: 7
"""


def everything(tmp_path: Path, tm: float = 0.03) -> Scenario:
    path = tmp_path / "everything.yaml"
    path.write_text(EVERYTHING.format(configs=SCENARIOS.parent, tm=tm))
    return load_scenario(path)


def pair(sc: Scenario, law: str | None = None) -> tuple[SimulatedWorld, SimulatedWorld]:
    compiled = SimulatedWorld(sc, law)
    assert compiled._kernel is not None, "numba is a dependency: the compiled loop must be there"
    python = SimulatedWorld(sc, law)
    python._kernel = None
    return compiled, python


def law_state(w: SimulatedWorld) -> tuple[object, ...]:
    c = w.onboard.controller
    extra = (c.p, c.eta_hat, c.D_hat) if isinstance(c, DOAttitudeController) else ()
    return (c._clock.t_prev, c.internals(), *extra)


def assert_same(a: SimulatedWorld, b: SimulatedWorld) -> None:
    assert a.steps == b.steps
    assert a.state == b.state
    assert a.omega_cmd == b.omega_cmd
    assert a.onboard.last_command == b.onboard.last_command
    assert a.onboard.saturated == b.onboard.saturated
    assert a.onboard._theta_d == b.onboard._theta_d and a.onboard._t_prop == b.onboard._t_prop
    assert law_state(a) == law_state(b)
    assert (a._att_noise.index, a._rate_noise.index) == (b._att_noise.index, b._rate_noise.index)
    assert a.telemetry() == b.telemetry()        # the sensor ring, its noise and delay


def sp(t: float, thrust: float, yaw: float = 0.0, roll: float = 0.0,
       rates: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> AttitudeThrustSetpoint:
    return AttitudeThrustSetpoint(t, quat_from_euler(roll, 0.0, yaw), rates, thrust, 0.0)


def fly_schedule(worlds: tuple[SimulatedWorld, SimulatedWorld]) -> dict[str, bool]:
    """Climb, a saturating yaw demand, a fall to the ground, motors off, no setpoint, a reset."""
    seen = {"airborne": False, "saturated": False, "landed_again": False}
    schedule: list[tuple[int, AttitudeThrustSetpoint | str | None, bool]] = [
        (7, sp(0.0, 0.9, rates=(0.01, -0.02, 0.3)), True),     # climb with rate feed-forward
        (13, None, True), (1, None, True), (600, None, True),
        (300, sp(0.6, 1.0, yaw=3.0, roll=0.4), True),          # full thrust, 3 rad of yaw: saturates
        (40, None, False),                                      # motors off in the air
        (1500, sp(1.0, 0.0), True),                             # no thrust: falls to the ground
        (25, "clear", True),                                    # no setpoint (the autopilot's idle)
        (10, "reset", True),                                    # onboard.reset(): the law starts again
        (333, sp(2.5, 0.8, yaw=-1.0, rates=(0.0, 0.0, -0.2)), True),
    ]
    for chunk, action, motors in schedule:
        for w in worlds:
            w.motors_enabled = motors
            if isinstance(action, AttitudeThrustSetpoint):
                w.onboard.set_setpoint(action)
            elif action == "clear":
                w.onboard.setpoint = None
            elif action == "reset":
                w.onboard.reset()
                w.onboard.set_setpoint(sp(2.4, 0.7))
            w.advance(chunk)
        assert_same(*worlds)
        z = worlds[0].state.position[2]
        seen["airborne"] |= z > 0.2
        seen["saturated"] |= worlds[0].onboard.saturated
        seen["landed_again"] |= seen["airborne"] and worlds[0].state.on_ground
    return seen


@pytest.mark.parametrize("law", ["do", "nominal"])
def test_compiled_loop_is_the_python_loop(tmp_path: Path, law: str) -> None:
    seen = fly_schedule(pair(everything(tmp_path), law))
    assert seen == {"airborne": True, "saturated": True, "landed_again": True}   # what was covered


def test_ideal_motors_and_the_paper_scenarios(tmp_path: Path) -> None:
    """T_m = 0 (motors follow the command at once), and the shipped scenarios' closed loops."""
    fly_schedule(pair(everything(tmp_path, tm=0.0)))
    for name in ("paper-case1-realistic", "paper-case2"):
        a, b = pair(load_scenario(SCENARIOS / f"{name}.yaml"))
        for w in (a, b):
            w.motors_enabled = True
            w.onboard.set_setpoint(sp(0.0, 0.75, rates=(0.0, 0.05, 0.0)))
            w.advance(2000)
        assert_same(a, b)


def test_a_rejected_input_raises_as_in_python(tmp_path: Path) -> None:
    """A NaN feed-forward reaches the law at the next onboard step (every step at 1 kHz): the
    same ControlError, the same steps kept (the compiled loop hands the step to Python, which
    raises)."""
    worlds = pair(everything(tmp_path))
    errors = []
    for w in worlds:
        w.motors_enabled = True
        w.onboard.set_setpoint(sp(0.0, 0.8))
        w.advance(55)
        w.onboard.set_setpoint(sp(0.055, 0.8, rates=(math.nan, 0.0, 0.0)))
        with pytest.raises(ControlError) as err:
            w.advance(10)
        errors.append(str(err.value))
    a, b = worlds
    assert errors[0] == errors[1] and "non-finite" in errors[0]
    assert a.steps == b.steps == 55 and a.state == b.state      # the step of the error is not taken


def test_noise_blocks_refill_in_the_same_order(tmp_path: Path) -> None:
    """Onboard noise is drawn 1024 samples at a time: 3000 steps cross two refills."""
    a, b = pair(everything(tmp_path))
    for w in (a, b):
        w.motors_enabled = True
        w.onboard.set_setpoint(sp(0.0, 0.8))
        w.advance(3000)
    assert_same(a, b)
    assert a._att_noise.index == 3000 - 2 * 1024        # two blocks used up, the third in use


def test_quadii_jit_0_turns_the_compiled_loop_off(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("QUADII_JIT", "0")
    assert kn._compile() is None


def test_a_loop_that_fails_to_build_falls_back_to_python_with_a_warning(
        monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture, tmp_path: Path) -> None:
    def broken(*_: object) -> tuple[int, int]:
        raise RuntimeError("no LLVM for this CPU")

    monkeypatch.setattr(kn, "_KERNEL_TRIED", False)
    monkeypatch.setattr(kn, "_KERNEL", None)
    monkeypatch.setattr(kn, "_compile", lambda: broken)
    with caplog.at_level("WARNING", logger="quadii.sim.kernel"):
        assert kn.kernel() is None
        world = SimulatedWorld(everything(tmp_path))
    assert world._kernel is None
    assert "failed to build (RuntimeError: no LLVM for this CPU)" in caplog.text
    assert "plain-Python loop" in caplog.text
    world.advance(20)                                   # and the world still runs
    assert world.steps == 20
