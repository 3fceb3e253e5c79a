"""The world's loop (quadii.sim.kernel) compiled and interpreted: the same results bit for bit.

The loop's functions are compiled by numba or run as plain Python (QUADII_JIT=0, or no numba)
for the whole process, so the interpreted run is a child process: both fly the same
schedule of setpoints, chunk sizes and motor switching, and the states, commands, law states
and telemetry after every chunk must be equal (``==`` on floats: not close, identical).
The rest: errors and noise refills of the loop, the fallback's warning, the cache key.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from quadii import jit
from quadii.control.do_attitude import DOAttitudeController
from quadii.errors import ControlError
from quadii.rotation import quat_from_euler
from quadii.sim.scenario import Scenario, load_scenario
from quadii.sim.world import SimulatedWorld
from quadii.types import AttitudeThrustSetpoint

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "configs" / "scenarios"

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


def snapshot(w: SimulatedWorld) -> list[object]:
    """Everything the loop changes, as JSON-able values (floats exact: JSON keeps repr)."""
    c = w.onboard.controller
    extra = [c.p, c.eta_hat, c.D_hat] if isinstance(c, DOAttitudeController) else []
    return [w.steps, list(w.state), w.omega_cmd, w.onboard.last_command, w.onboard.saturated,
            w.onboard.theta_d, c.t_prev, sorted(c.internals().items()), *extra,
            w._att_noise.index, w._rate_noise.index, repr(w.telemetry())]


def sp(t: float, thrust: float, yaw: float = 0.0, roll: float = 0.0,
       rates: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> AttitudeThrustSetpoint:
    return AttitudeThrustSetpoint(t, quat_from_euler(roll, 0.0, yaw), rates, thrust, 0.0)


def fly_schedule(w: SimulatedWorld) -> tuple[list[list[object]], dict[str, bool]]:
    """Climb, a saturating yaw demand, a fall to the ground, motors off, no setpoint, a reset.

    Returns the snapshots after every chunk, and what the flight covered.
    """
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
    out = []
    for chunk, action, motors in schedule:
        w.motors_enabled = motors
        if isinstance(action, AttitudeThrustSetpoint):
            w.onboard.set_setpoint(action)
        elif action == "clear":
            w.onboard.setpoint = None
        elif action == "reset":
            w.onboard.reset()
            w.onboard.set_setpoint(sp(2.4, 0.7))
        w.advance(chunk)
        out.append(snapshot(w))
        seen["airborne"] |= w.state.position[2] > 0.2
        seen["saturated"] |= w.onboard.saturated
        seen["landed_again"] |= seen["airborne"] and w.state.on_ground
    return out, seen


def flights(tmp_path: Path) -> dict[str, object]:
    """The flights compared between the compiled and the interpreted loop."""
    out: dict[str, object] = {}
    for law in ("do", "nominal", "px4"):
        out[law], out[f"{law} covered"] = fly_schedule(SimulatedWorld(everything(tmp_path), law))
    out["ideal motors"], _ = fly_schedule(SimulatedWorld(everything(tmp_path, tm=0.0)))
    for name in ("paper-case1-realistic", "paper-case2"):
        w = SimulatedWorld(load_scenario(SCENARIOS / f"{name}.yaml"))
        w.motors_enabled = True
        w.onboard.set_setpoint(sp(0.0, 0.75, rates=(0.0, 0.05, 0.0)))
        w.advance(2000)                       # crosses a noise-block refill (realistic)
        out[name] = snapshot(w)
    exact: dict[str, object] = json.loads(json.dumps(out))
    return exact


CHILD = """
import json, sys
from pathlib import Path
sys.path.insert(0, {tests!r})
import test_sim_kernel as t
from quadii import jit
assert not jit.ENABLED, "the child must run the interpreted loop"
print(json.dumps(t.flights(Path({tmp!r}))))
"""


def run_child(code: str, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, env={**os.environ, **env},
                          capture_output=True, text=True, timeout=600)


@pytest.mark.integration
def test_compiled_loop_is_the_interpreted_loop(tmp_path: Path) -> None:
    assert jit.ENABLED, "numba is a dependency: this process runs the compiled loop"
    compiled = flights(tmp_path)
    assert compiled["do covered"] == compiled["nominal covered"] == compiled["px4 covered"] == {
        "airborne": True, "saturated": True, "landed_again": True}     # what the schedule covered
    child = run_child(CHILD.format(tests=str(ROOT / "tests"), tmp=str(tmp_path)), {"QUADII_JIT": "0"})
    assert child.returncode == 0, child.stderr
    assert "runs as plain Python" in child.stderr          # the fallback says so
    interpreted = json.loads(child.stdout)
    for key in compiled:
        assert interpreted[key] == compiled[key], key


@pytest.mark.integration
def test_without_numba_the_loop_is_interpreted_with_a_warning() -> None:
    """numba missing (its import fails): the same functions run as Python, with one warning."""
    code = ("import sys; sys.modules['numba'] = None\n"
            "from quadii import jit; from quadii.sim import kernel; from quadii.model import dynamics\n"
            "assert not jit.ENABLED and kernel.kernel() is kernel.advance_steps\n"
            "assert type(dynamics.rk4_step).__name__ == 'function'\n"
            "print('interpreted')")
    child = run_child(code, {"QUADII_JIT": "1"})
    assert child.returncode == 0, child.stderr
    assert child.stdout.strip() == "interpreted"
    assert "numba is not installed: the simulated vehicle loop runs as plain Python" in child.stderr


def test_a_rejected_input_raises_and_keeps_the_steps_before(tmp_path: Path) -> None:
    """A NaN feed-forward reaches the law at the next onboard step (every step at 1 kHz): a
    ControlError, and the steps before it kept."""
    w = SimulatedWorld(everything(tmp_path))
    w.motors_enabled = True
    w.onboard.set_setpoint(sp(0.0, 0.8))
    w.advance(55)
    before = w.state
    w.onboard.set_setpoint(sp(0.055, 0.8, rates=(math.nan, 0.0, 0.0)))
    with pytest.raises(ControlError, match="non-finite"):
        w.advance(10)
    assert w.steps == 55 and w.state == before          # the step of the error is not taken


def test_noise_blocks_refill_in_the_generator_order(tmp_path: Path) -> None:
    """Onboard noise is drawn 1024 samples at a time: 3000 steps cross two refills, each block
    drawn attitude first, then gyro, from the one seeded generator (as GaussianNoise.draw)."""
    import numpy as np

    sc = everything(tmp_path)
    w = SimulatedWorld(sc)
    w.motors_enabled = True
    w.onboard.set_setpoint(sp(0.0, 0.8))
    w.advance(3000)
    assert w._att_noise.index == 3000 - 2 * 1024        # two blocks used up, the third in use
    rng = np.random.default_rng(sc.seed)
    for _ in range(3):
        att = rng.normal(0.0, sc.sensing.onboard_attitude_noise_rad, (1024, 3))
        gyro = rng.normal(0.0, sc.sensing.onboard_rate_noise_radps, (1024, 3))
    assert (w._att_noise.array == att).all() and (w._rate_noise.array == gyro).all()


def test_the_cache_key_changes_with_any_source_of_the_loop(tmp_path: Path) -> None:
    """numba keys a cached function by its own file only: the loop's cache directory is named
    by the hash of every source of the loop, so an edited callee is never run stale."""
    pkg = Path(jit.__file__).resolve().parent
    copy = tmp_path / "quadii"
    for rel in jit.SOURCES:
        (copy / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(pkg / rel, copy / rel)
    assert jit.source_hash(copy) == jit.source_hash(pkg)
    with (copy / "control" / "do_attitude.py").open("a") as f:
        f.write("# edited\n")
    assert jit.source_hash(copy) != jit.source_hash(pkg)


@pytest.mark.skipif(not jit.ENABLED, reason="the compiled loop only")
def test_a_compiled_function_outside_the_cache_key_is_refused() -> None:
    def stray(x: float) -> float:
        return x

    with pytest.raises(RuntimeError, match=r"quadii\.jit\.SOURCES"):
        jit.jit(stray)
