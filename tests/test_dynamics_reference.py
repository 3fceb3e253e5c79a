"""QuadrotorDynamics.step against an independent, plainly written RK4 of eqs. (1)-(10).

The production step is hand-inlined on floats for speed (four RK4 stages written out,
constants pre-divided by m and J). This test integrates the equations of the module
docstring with numpy matrices, a generic RK4 and the exact first-order motor response
at the stage times, with every term switched on (motor lag, rotor gyro, damping, torque
and force disturbances), so a slip in one stage or one sign shows up.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadii.model.dynamics import QuadrotorDynamics, RigidBodyState
from quadii.model.params import ROTOR_SPIN, MotorParams, VehicleParams
from quadii.rotation import quat_from_euler

PARAMS = VehicleParams(
    "reference-test", mass_kg=0.0337, arm_length_m=0.05, gravity_mps2=9.81,
    inertia_kgm2=(1.5e-5, 1.7e-5, 2.7e-5), rotor_inertia_kgm2=4e-7,   # J_r exaggerated: gyro visible
    thrust_coefficient=2.5e-7, drag_coefficient=5e-9,
    translational_damping=(0.02, 0.03, 0.04), rotational_damping=(2e-6, 3e-6, 4e-6),
    motor=MotorParams(time_constant_s=0.02, omega_min_radps=50.0, omega_max_radps=833.33),
)


def _rotation(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _reference_step(p: VehicleParams, s: RigidBodyState, cmd: np.ndarray, dt: float,
                    d: np.ndarray, f_ext: np.ndarray) -> tuple[np.ndarray, ...]:
    m, g = p.mass_kg, p.gravity_mps2
    J = np.diag(p.inertia_kgm2)
    K_xi, K_th = np.diag(p.translational_damping), np.diag(p.rotational_damping)
    k = math.sqrt(0.5) * p.thrust_coefficient * p.arm_length_m
    spin = np.array(ROTOR_SPIN)
    cmd = np.clip(cmd, p.motor.omega_min_radps, p.motor.omega_max_radps)
    w0 = np.array(s.rotor_speeds)

    def rotors(tau: float) -> np.ndarray:   # exact first-order motor response, command held
        out: np.ndarray = cmd + (w0 - cmd) * math.exp(-tau / p.motor.time_constant_s)
        return out

    def f(tau: float, y: np.ndarray) -> np.ndarray:
        v, q, om = y[3:6], y[6:10], y[10:13]
        w = rotors(tau)
        sq = w * w
        thrust = p.thrust_coefficient * sq.sum()
        torque = np.array([k * (-sq[0] - sq[1] + sq[2] + sq[3]), k * (-sq[0] + sq[1] + sq[2] - sq[3]),
                           p.drag_coefficient * (sq[0] - sq[1] + sq[2] - sq[3])])   # eq. (7)
        tau_g = np.cross(om, np.array([0.0, 0.0, p.rotor_inertia_kgm2 * spin @ w]))
        acc = (_rotation(q) @ np.array([0.0, 0.0, thrust]) - K_xi @ v + f_ext) / m - np.array([0, 0, g])
        om_dot = np.linalg.solve(J, torque - tau_g - K_th @ om + d - np.cross(om, J @ om))
        qw, qv = q[0], q[1:]
        q_dot = 0.5 * np.concatenate(([-qv @ om], qw * om + np.cross(qv, om)))
        return np.concatenate((v, acc, q_dot, om_dot))

    y = np.concatenate((s.position, s.velocity, s.attitude, s.body_rates))
    k1 = f(0.0, y)
    k2 = f(dt / 2, y + dt / 2 * k1)
    k3 = f(dt / 2, y + dt / 2 * k2)
    k4 = f(dt, y + dt * k3)
    y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    q = y[6:10] / np.linalg.norm(y[6:10])
    return y[0:3], y[3:6], q, y[10:13], rotors(dt)


def _vec3(a: np.ndarray) -> tuple[float, float, float]:
    return (float(a[0]), float(a[1]), float(a[2]))


def _rotor4(a: np.ndarray) -> tuple[float, float, float, float]:
    return (float(a[0]), float(a[1]), float(a[2]), float(a[3]))


@pytest.mark.parametrize("dt", [1e-3, 4e-3])
def test_step_matches_reference_rk4(dt: float) -> None:
    rng = np.random.default_rng(7)
    dyn = QuadrotorDynamics(PARAMS)
    for _ in range(20):
        phi, theta, psi = rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(-3.0, 3.0)
        s = RigidBodyState(position=_vec3(rng.uniform(1.0, 3.0, 3)), velocity=_vec3(rng.uniform(-2, 2, 3)),
                           attitude=quat_from_euler(phi, theta, psi),
                           body_rates=_vec3(rng.uniform(-8.0, 8.0, 3)),
                           rotor_speeds=_rotor4(rng.uniform(300.0, 800.0, 4)))
        cmd = rng.uniform(0.0, 1000.0, 4)          # some below omega_min / above omega_max: clamped
        d = rng.uniform(-2e-5, 2e-5, 3)
        f_ext = rng.uniform(-0.05, 0.05, 3)
        got = dyn.step(s, _rotor4(cmd), dt, _vec3(d), _vec3(f_ext))
        want = _reference_step(PARAMS, s, cmd, dt, d, f_ext)
        for name, a, b in zip(("position", "velocity", "attitude", "body_rates", "rotor_speeds"),
                              (got.position, got.velocity, got.attitude, got.body_rates,
                               got.rotor_speeds), want, strict=True):
            assert np.allclose(a, b, rtol=1e-11, atol=1e-12), (name, a, b)
        # the step must really move every part of the state (the comparison is not vacuous)
        assert not np.allclose(got.body_rates, s.body_rates, rtol=1e-6)
        assert not np.allclose(got.rotor_speeds, s.rotor_speeds, rtol=1e-6)
