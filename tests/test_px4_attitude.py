"""The PX4-style onboard law (quadii.control.px4_attitude): its structure, then closed-loop flights.

Structure, each piece against what PX4's mc_att_control / mc_rate_control do: the attitude P
loop with yaw weighting (tilt first), the body-rate feed-forward, the rate and tilt limits,
the rate PID with D on the measured rate, the integrator's limit, hold and anti-windup.
Flights: hover and paper case 1 in process with the I&I law on the ground (xy RMS <= 2 cm),
and case 2's fan rejected by the rate integrators.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from quadii.control.gains import AttitudeGains
from quadii.control.px4_attitude import Px4AttitudeController
from quadii.control.px4_gains import Px4Gains
from quadii.model.params import VehicleParams
from quadii.rotation import quat_from_euler
from quadii.sim.closed_loop import ClosedLoopSim
from quadii.sim.scenario import load_scenario
from quadii.sim.world import SimulatedWorld
from quadii.types import AttitudeThrustSetpoint, Vec3

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
G = Px4Gains()
ZERO: Vec3 = (0.0, 0.0, 0.0)


def rate_sp(law: Px4AttitudeController, t: float, euler: Vec3, euler_d: Vec3,
            rates: Vec3 = ZERO, rates_d: Vec3 = ZERO) -> np.ndarray:
    law.tau_bar(t, euler, rates, 0.0, euler_d, rates_d, ZERO)
    return np.array(law.internals()["rate_sp"])


@pytest.fixture
def law(nominal: VehicleParams) -> Px4AttitudeController:
    return Px4AttitudeController(nominal, AttitudeGains())


def test_attitude_p_and_its_sign(law: Px4AttitudeController) -> None:
    """A small roll or pitch error commands the rate toward the setpoint at K_att."""
    sp = rate_sp(law, 0.0, ZERO, (0.02, 0.0, 0.0))
    assert sp == pytest.approx((G.attitude_p[0] * 0.02, 0.0, 0.0), rel=1e-3, abs=1e-9)
    sp = rate_sp(law, 0.001, ZERO, (0.0, -0.03, 0.0))
    assert sp == pytest.approx((0.0, -G.attitude_p[1] * 0.03, 0.0), rel=1e-3, abs=1e-9)


def test_yaw_weighting_keeps_the_yaw_gain_and_corrects_the_tilt_first(law: Px4AttitudeController) -> None:
    """A pure yaw error gets MC_YAW_P (PX4 divides it by the weight that scales the error); a
    tilt error together with a large yaw error is still corrected at the full roll gain."""
    sp = rate_sp(law, 0.0, ZERO, (0.0, 0.0, 0.01))
    assert sp[2] == pytest.approx(G.attitude_p[2] * 0.01, rel=1e-3)
    # roll 0.02 rad at a heading 1 rad away: the thrust axis must tilt about the world-frame
    # axis (cos 1, sin 1, 0), at the full gain times cos of half the weighted yaw error
    psi, roll = 1.0, 0.02
    sp = rate_sp(law, 0.001, ZERO, (roll, 0.0, psi))
    tilt_axis = np.array([math.cos(psi), math.sin(psi)])
    half_yaw = 0.5 * G.yaw_weight * psi
    assert sp[:2] @ tilt_axis == pytest.approx(G.attitude_p[0] * roll * math.cos(half_yaw), rel=0.01)
    weighted = 2.0 * math.sin(half_yaw) * G.attitude_p[2] / G.yaw_weight
    assert weighted < G.rate_limit_radps[2] and sp[2] == pytest.approx(weighted, rel=0.01)


def test_rate_feed_forward_and_rate_limits(law: Px4AttitudeController) -> None:
    sp = rate_sp(law, 0.0, ZERO, ZERO, rates_d=(0.1, -0.2, 0.5))          # no error: Omega_d itself
    assert sp == pytest.approx((0.1, -0.2, 0.5), abs=1e-12)
    sp = rate_sp(law, 0.001, ZERO, (1.2, 0.0, 0.0))                        # a huge error: limited
    assert sp[0] == pytest.approx(G.rate_limit_radps[0], rel=1e-12)
    sp = rate_sp(law, 0.002, ZERO, (0.0, -1.2, 0.0))
    assert sp[1] == pytest.approx(-G.rate_limit_radps[1], rel=1e-12)


def test_the_tilt_limit(law: Px4AttitudeController) -> None:
    """A setpoint tilted 80 deg in roll is flown as one tilted tilt_max (60 deg)."""
    steep = rate_sp(law, 0.0, ZERO, (math.radians(80.0), 0.0, 0.0))
    limited = rate_sp(law, 0.001, ZERO, (G.tilt_max_rad, 0.0, 0.0))
    assert steep == pytest.approx(limited, rel=1e-9)


def test_rate_pid_with_d_on_the_measured_rate(law: Px4AttitudeController) -> None:
    """u = P e + I - D dOmega/dt: a step of the rate setpoint gives P e, no derivative kick;
    a change of the measured rate gives the D term through its filter."""
    dt = 0.001
    scale = 2.0 * law.nominal.motor.omega_max_radps ** 2
    law.tau_bar(0.0, ZERO, ZERO, 0.0, ZERO, ZERO, ZERO)
    tau = law.tau_bar(dt, ZERO, ZERO, 0.0, ZERO, (0.5, 0.0, 0.0), ZERO)       # setpoint step
    assert tau[0] / scale == pytest.approx(G.rate_p[0] * 0.5, rel=1e-6)
    law.reset()
    law.tau_bar(0.0, ZERO, ZERO, 0.0, ZERO, ZERO, ZERO)
    tau = law.tau_bar(dt, ZERO, (0.01, 0.0, 0.0), 0.0, ZERO, (0.01, 0.0, 0.0), ZERO)   # rate moved
    alpha = dt / (dt + 1.0 / (2.0 * math.pi * G.dgyro_cutoff_hz))
    assert tau[0] / scale == pytest.approx(-G.rate_d[0] * alpha * 0.01 / dt, rel=1e-6)


def test_integrator_limit_and_hold(nominal: VehicleParams) -> None:
    """The rate integral grows with a persistent error up to MC_RR_INT_LIM, and not at all
    while the thrust setpoint says landed."""
    world = SimulatedWorld(load_scenario(CONFIGS / "scenarios" / "paper-case1.yaml"), "px4")
    law = world.onboard.controller
    assert isinstance(law, Px4AttitudeController)
    world.motors_enabled = True
    world.onboard.set_setpoint(AttitudeThrustSetpoint(0.0, quat_from_euler(0.0, 0.0, 0.0),
                                                      (0.0, 0.0, 0.0), 0.05, 0.0))
    world.state = world.state._replace(body_rates=(0.3, 0.0, 0.0))   # on the ground, spinning
    world.advance(1)
    world.state = world.state._replace(body_rates=(0.3, 0.0, 0.0))
    world.advance(1)
    assert law.internals()["integral"] == (0.0, 0.0, 0.0)             # landed: held
    c = Px4AttitudeController(nominal, AttitudeGains())
    for k in range(20000):                                              # 20 s of a 1 rad/s error
        c.tau_bar(k * 1e-3, ZERO, (-1.0, 0.0, 0.0), 0.0, ZERO, ZERO, ZERO)
    integral = c.internals()["integral"]
    assert isinstance(integral, tuple) and integral[0] == pytest.approx(G.integral_limit[0])


def _yaw_integral(thrust: float, yaw_rate_d: float, steps: int = 8) -> tuple[float, bool]:
    world = SimulatedWorld(load_scenario(CONFIGS / "scenarios" / "paper-case1.yaml"), "px4")
    world.motors_enabled = True
    world.onboard.set_setpoint(AttitudeThrustSetpoint(0.0, quat_from_euler(0.0, 0.0, 0.0),
                                                      (0.0, 0.0, yaw_rate_d), thrust, 0.0))
    world.advance(steps)
    integral = world.onboard.controller.internals()["integral"]
    return integral[2], world.onboard.saturated   # type: ignore[index]


def test_saturation_stops_the_integrator_winding_further() -> None:
    """Yaw, the axis the mixer gives up first: a yaw demand beyond what 0.9 thrust leaves holds
    the yaw integral (PX4's anti-windup on the allocator's saturation flags); a demand the
    mixer can give (0.5 thrust, a smaller rate) lets it grow."""
    held, saturated = _yaw_integral(0.9, 3.0)
    assert saturated and held == 0.0
    grown, saturated = _yaw_integral(0.5, 0.5)
    assert not saturated and grown > 0.0


def flown(name: str, tmp_path: Path | None = None) -> tuple[float, float]:
    """xy RMS (m) of a scenario flown with I&I on the ground and the PX4 law onboard."""
    path = CONFIGS / "scenarios" / f"{name}.yaml"
    if tmp_path is not None:                      # the hover: case 1's vehicle and timing
        path = tmp_path / "hover.yaml"
        path.write_text((CONFIGS / "scenarios" / "paper-case1.yaml").read_text()
                        .replace("trajectory:\n  kind: two_sine\n  amplitude_m: 0.7\n  omega_x_radps: 0.5\n"
                                 "  omega_y_radps: 0.3\n  height_m: 1.0\n",
                                 "trajectory: {kind: hover, position_m: [0.3, -0.2, 1.0]}\n")
                        .replace("../", f"{CONFIGS}/"))
    sc = load_scenario(path).with_laws(position_law="ii", attitude_law="px4")
    sim = ClosedLoopSim(sc)
    assert sim.world.onboard.controller.name == "px4"
    result = sim.run()
    assert not result.diverged, result.diverged_reason
    return result.rms_error_m[0], result.rms_error_m[1]


def test_hover_with_ii_on_the_ground(tmp_path: Path) -> None:
    x, y = flown("hover", tmp_path)
    assert max(x, y) <= 0.02
    assert max(x, y) < 0.002                      # what it really flies (the limit is far)


def test_case_1_with_ii_on_the_ground() -> None:
    x, y = flown("paper-case1")
    assert max(x, y) <= 0.02


def test_case_2_fan_rejected_by_the_rate_integrators() -> None:
    """The fan's torque of case 2: the integrators take it (no nominal-law steady offset)."""
    x, y = flown("paper-case2")
    assert max(x, y) <= 0.02


def test_selectable_by_name_in_a_scenario(tmp_path: Path) -> None:
    """``attitude: {law: px4}`` in the controller file, as "do" and "nominal" are."""
    text = (CONFIGS / "controllers" / "paper-section5.yaml").read_text()
    assert "  law: do " in text
    (tmp_path / "px4.yaml").write_text(text.replace("  law: do ", "  law: px4 "))
    scenario = (CONFIGS / "scenarios" / "paper-case1.yaml").read_text().replace("../", f"{CONFIGS}/")
    (tmp_path / "s.yaml").write_text(scenario.replace(f"{CONFIGS}/controllers/paper-section5.yaml",
                                                      str(tmp_path / "px4.yaml")))
    sc = load_scenario(tmp_path / "s.yaml")
    assert sc.controller.attitude_law == "px4"
    assert SimulatedWorld(sc).onboard.controller.name == "px4"


def test_a_zero_setpoint_quaternion_is_an_error_not_a_command() -> None:
    """Whoever hands the onboard loop a zero attitude gets a ControlError (the world keeps the
    steps before), never NaN rotor commands."""
    from quadii.errors import ControlError

    world = SimulatedWorld(load_scenario(CONFIGS / "scenarios" / "paper-case1.yaml"), "px4")
    world.motors_enabled = True
    world.onboard.set_setpoint(AttitudeThrustSetpoint(0.0, (1.0, 0.0, 0.0, 0.0), ZERO, 0.5, 0.0))
    world.advance(3)
    world.onboard.setpoint = AttitudeThrustSetpoint(0.003, (0.0, 0.0, 0.0, 0.0), ZERO, 0.5, 0.0)
    with pytest.raises(ControlError, match="non-finite rotor command"):
        world.advance(2)
    assert world.steps == 3 and all(math.isfinite(w) for w in world.omega_cmd)
