"""The vehicle model: hover equilibrium, mixer, rigid-body signs, motors, ground contact."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadii.model.dynamics import QuadrotorDynamics, RigidBodyState, hover_state
from quadii.model.mixer import mix, mix_with_limits, unmix
from quadii.model.params import MotorParams, VehicleParams
from quadii.rotation import euler_from_quat


def test_table1_derived_numbers(nominal: VehicleParams) -> None:
    # the paper's errata 6/7: m/b = 1.348e5, hover about 0.48 of full throttle
    assert nominal.mass_over_thrust == pytest.approx(1.348e5)
    assert nominal.thrust_to_normalized(nominal.hover_collective) == pytest.approx(0.4756, abs=1e-3)
    # B from eq. (7): sqrt(2)/2 b l / J_x
    assert nominal.input_matrix_B[0] == pytest.approx(math.sqrt(0.5) * 2.5e-7 * 0.05 / 1.5e-5)


def test_hover_equilibrium_stays_put(nominal: VehicleParams) -> None:
    dyn = QuadrotorDynamics(nominal)
    s = hover_state(nominal, (0.3, -0.2, 1.0), yaw=0.7)
    for _ in range(5000):  # 5 s at 1 kHz
        s = dyn.step(s, s.rotor_speeds, 1e-3)
    assert s.position == pytest.approx((0.3, -0.2, 1.0), abs=1e-9)
    assert s.velocity == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    assert euler_from_quat(s.attitude)[2] == pytest.approx(0.7, abs=1e-12)


@given(st.floats(0, 3e6), st.floats(-3e5, 3e5), st.floats(-3e5, 3e5), st.floats(-3e5, 3e5))
def test_mixer_and_inverse_round_trip(f: float, t1: float, t2: float, t3: float) -> None:
    f2, tau = unmix(mix(f, (t1, t2, t3)))
    assert f2 == pytest.approx(f, abs=1e-6)
    assert tau == pytest.approx((t1, t2, t3), abs=1e-6)


def test_mixer_limits_keep_roll_pitch_first() -> None:
    w_max = 833.33**2
    res = mix_with_limits(0.9 * 4 * w_max, (2e5, 0.0, 1e5), 0.0, w_max)
    assert res.saturated
    assert max(res.omega_squared) <= w_max + 1e-6 and min(res.omega_squared) >= 0.0
    _, tau = unmix(res.omega_squared)
    assert tau[0] == pytest.approx(2e5, rel=1e-6)       # roll kept whole
    assert abs(tau[2]) < 1e5                              # yaw given up first


def _torque_response(nominal: VehicleParams, tau_bar: tuple[float, float, float]) -> tuple[float, ...]:
    dyn = QuadrotorDynamics(nominal)
    s = hover_state(nominal)
    w = mix(nominal.hover_collective, tau_bar)
    cmd = tuple(math.sqrt(x) for x in w)
    s = dyn.step(s, cmd, 1e-3)  # type: ignore[arg-type]
    return s.body_rates


def test_torque_signs_follow_eq7_in_flu(nominal: VehicleParams) -> None:
    # positive tau_bar_1 rolls about +x (forward), tau_bar_2 pitches about +y (left), tau_bar_3 yaws +z
    for axis in range(3):
        tau = [0.0, 0.0, 0.0]
        tau[axis] = 2e4
        rates = _torque_response(nominal, (tau[0], tau[1], tau[2]))
        assert rates[axis] > 0.0
        assert all(abs(rates[j]) < 1e-3 * abs(rates[axis]) for j in range(3) if j != axis)
        # magnitude: Omega_dot = B tau_bar (eq. 28) over one step
        assert rates[axis] == pytest.approx(nominal.input_matrix_B[axis] * 2e4 * 1e-3, rel=2e-3)


def test_tilted_thrust_accelerates_toward_tilt(nominal: VehicleParams) -> None:
    # pitch nose-down (negative pitch about +y left... in FLU a positive pitch tilts the nose DOWN)
    from quadii.rotation import quat_from_euler
    dyn = QuadrotorDynamics(nominal)
    s = hover_state(nominal)._replace(attitude=quat_from_euler(0.0, 0.1, 0.0))
    s = dyn.step(s, s.rotor_speeds, 1e-2)
    assert s.velocity[0] > 0.0     # R e3 has +x for positive theta (eq. 1): moves east/forward
    s = hover_state(nominal)._replace(attitude=quat_from_euler(0.1, 0.0, 0.0))
    s = dyn.step(s, s.rotor_speeds, 1e-2)
    assert s.velocity[1] < 0.0     # positive roll about forward axis tilts thrust to -y (right)


def test_first_order_motor_lag(nominal: VehicleParams) -> None:
    params = replace(nominal, motor=MotorParams(time_constant_s=0.03, omega_max_radps=833.33))
    dyn = QuadrotorDynamics(params)
    s = RigidBodyState(position=(0.0, 0.0, 5.0), rotor_speeds=(0.0, 0.0, 0.0, 0.0))
    for _ in range(30):
        s = dyn.step(s, (500.0, 500.0, 500.0, 500.0), 1e-3)
    # after one time constant: 1 - 1/e of the step
    assert s.rotor_speeds[0] == pytest.approx(500.0 * (1 - math.exp(-1.0)), rel=1e-9)
    # commands beyond the rated speed are clamped
    for _ in range(2000):
        s = dyn.step(s, (5000.0, 5000.0, 5000.0, 5000.0), 1e-3)
    assert s.rotor_speeds[0] == pytest.approx(833.33, rel=1e-6)


def test_rest_on_ground_and_lift_off(nominal: VehicleParams) -> None:
    dyn = QuadrotorDynamics(nominal)
    s = RigidBodyState(on_ground=True)
    for _ in range(1000):
        s = dyn.step(s, (0.0, 0.0, 0.0, 0.0), 1e-3)
    assert s.position[2] == 0.0 and s.on_ground      # does not fall through z = 0
    up = math.sqrt(1.2 * nominal.hover_collective / 4)
    for _ in range(500):
        s = dyn.step(s, (up, up, up, up), 1e-3)
    assert s.position[2] > 0.01 and not s.on_ground


def test_rk4_converges_with_fourth_order(nominal: VehicleParams) -> None:
    """Halving the step shrinks the error by about 16 (RK4 is 4th order)."""
    from quadii.rotation import quat_from_euler
    dyn = QuadrotorDynamics(nominal)
    s0 = hover_state(nominal, (0, 0, 5))._replace(attitude=quat_from_euler(0.2, -0.1, 0.3),
                 body_rates=(3.0, -2.0, 1.0))
    cmd = (500.0, 600.0, 550.0, 580.0)

    def run(dt: float) -> np.ndarray:
        s = s0
        for _ in range(round(0.2 / dt)):
            s = dyn.step(s, cmd, dt)
        return np.array([*s.position, *s.attitude])

    ref = run(1.25e-4)
    e1 = np.abs(run(4e-3) - ref).max()
    e2 = np.abs(run(2e-3) - ref).max()
    assert e1 / e2 > 10.0


@settings(max_examples=25)
@given(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-3, 3))
def test_attitude_stays_unit_quaternion(phi: float, theta: float, psi: float) -> None:
    from quadii.rotation import quat_from_euler
    params = VehicleParams("t", 0.0337, 0.05, 9.8, (1.5e-5, 1.5e-5, 2.7e-5), 1e-7, 2.5e-7, 5e-10)
    dyn = QuadrotorDynamics(params)
    s = hover_state(params, (0, 0, 10))._replace(attitude=quat_from_euler(phi, theta, psi),
                body_rates=(1.0, 2.0, -1.0))
    for _ in range(100):
        s = dyn.step(s, (600.0, 560.0, 580.0, 590.0), 1e-3)
    assert math.isclose(sum(q * q for q in s.attitude), 1.0, rel_tol=1e-12)


def test_disturbances_are_eq_8_and_the_fans() -> None:
    """DisturbanceModel.evaluate (the compiled disturbance_at) against eq. (8) written plainly:
    d_i(t) = d_i0 + sum_k a_ik sin(w_ik t + q_ik), plus each fan between t_on and t_off."""
    from quadii.model.disturbances import DisturbanceModel, Fan, Sinusoid, SumOfSinusoids

    gust = SumOfSinusoids((1e-6, -2e-6, 0.0), (Sinusoid(0, 2e-5, 1.3, 0.3), Sinusoid(2, 1e-6, 0.7, 2.0),
                                              Sinusoid(0, 5e-6, 4.0, -1.0)))
    force = SumOfSinusoids((0.0, 0.0, 0.01), (Sinusoid(1, 0.01, 2.0, 0.0),))
    fans = (Fan(0.5, 1.5, (3e-4, -3e-4, 0.0), (0.02, 0.0, 0.0)), Fan(1.0, 2.0, (0.0, 0.0, 1e-5)))
    model = DisturbanceModel(gust, force, fans)
    for t in np.linspace(0.0, 3.0, 61):
        want_tq = np.array(gust.bias, dtype=float)
        want_fo = np.array(force.bias, dtype=float)
        for s in gust.terms:
            want_tq[s.axis] += s.amplitude * math.sin(s.omega_radps * t + s.phase_rad)
        for s in force.terms:
            want_fo[s.axis] += s.amplitude * math.sin(s.omega_radps * t + s.phase_rad)
        for fan in fans:
            if fan.t_on_s <= t < fan.t_off_s:
                want_tq += fan.torque_nm
                want_fo += fan.force_n
        tq, fo = model.evaluate(float(t))
        assert np.allclose(tq, want_tq, rtol=1e-12, atol=1e-18) and np.allclose(fo, want_fo, rtol=1e-12)
    assert DisturbanceModel().evaluate(1.0) == ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
