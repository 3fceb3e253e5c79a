"""The DO attitude law flying the simulated vehicle: its sign and each of its gains show.

A hover on the paper's vehicle (true = nominal, ideal motors and sensors) under a constant
body torque switched on at 1 s, then a 0.1 rad roll step at 4 s. With the nominal model exact,
eqs. (29)-(36) predict the closed loop in closed form (section III-B):

* the observer: D_hat_dot = l_Omega (D - D_hat), so D_hat reaches 1 - 1/e of the true
  lumped disturbance D = J^-1 d after 1/l_Omega and D itself after a few of those, while the
  attitude error stays far below the nominal law's D / (k_s Lambda);
* the reaching phase: s_dot = -k_s s (the disturbance compensated), so s falls by e^(-k_s t),
  and faster with the bounding term of eqs. (34), (36) when it adapts fast;
* the sliding phase: e_dot = -Lambda e + s, so the roll error after 1/Lambda is
  e^-1 (1 + Lambda / (k_s - Lambda)) of the step.

Each bound is that prediction with a margin well inside what a sign error or a gain off by a
factor of two gives (``tests/test_do_closed_loop.py`` was checked against those mutations of
the law: each one fails at least one of the tests).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pytest

from quadii.control.do_attitude import DOAttitudeController
from quadii.rotation import euler_from_quat, quat_from_euler
from quadii.sim.scenario import load_scenario
from quadii.sim.world import SimulatedWorld
from quadii.types import AttitudeThrustSetpoint

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
D_TRUE = np.array([20.0, -15.0, 5.0])          # the lumped disturbance J^-1 d, rad/s^2
INERTIA = np.array([1.5e-5, 1.5e-5, 2.7e-5])   # paper-table1.yaml
T_ON, T_STEP, T_END, ROLL_STEP = 1.0, 4.0, 4.5, 0.1

SCENARIO = """
name: do-closed-loop
vehicle: {configs}/vehicles/paper-table1.yaml
controller: {configs}/controllers/paper-section5.yaml
trajectory: {{kind: hover, position_m: [0.0, 0.0, 1.0]}}
initial_state: {{position_m: [0.0, 0.0, 1.0]}}
disturbance:
  fans:
    - {{t_on_s: {t_on}, t_off_s: 100.0, torque_nm: [{d0}, {d1}, {d2}]}}
duration_s: 5.0
seed: 1
"""


@dataclass
class Flight:
    """Per physics step: time, Euler angles, and the law's s and D_hat."""

    t: list[float] = field(default_factory=list)
    euler: list[tuple[float, float, float]] = field(default_factory=list)
    s: list[tuple[float, ...]] = field(default_factory=list)
    d_hat: list[tuple[float, ...]] = field(default_factory=list)

    def at(self, t: float) -> int:
        return int(np.searchsorted(self.t, t - 1e-9))


def fly(tmp: Path, gamma_eta: float | None = None) -> Flight:
    """The flight of the module docstring (with the bounding law's gain ``gamma_eta``)."""
    d = D_TRUE * INERTIA                                     # N m
    path = tmp / "scenario.yaml"
    path.write_text(SCENARIO.format(configs=CONFIGS, t_on=T_ON, d0=d[0], d1=d[1], d2=d[2]))
    sc = load_scenario(path)
    world = SimulatedWorld(sc, "do")
    if gamma_eta is not None:
        world.onboard.set_gains(replace(sc.controller.attitude, gamma_eta=(gamma_eta,) * 3))
    law = world.onboard.controller
    assert isinstance(law, DOAttitudeController)
    thrust = sc.nominal.thrust_to_normalized(sc.nominal.hover_collective)
    world.onboard.set_setpoint(AttitudeThrustSetpoint(0.0, quat_from_euler(0.0, 0.0, 0.0),
                                                      (0.0, 0.0, 0.0), thrust, 0.0))
    out = Flight()
    while world.t < T_END:
        if world.t == T_STEP:
            world.onboard.set_setpoint(AttitudeThrustSetpoint(
                T_STEP, quat_from_euler(ROLL_STEP, 0.0, 0.0), (0.0, 0.0, 0.0), thrust, 0.0))
        world.advance(1)                 # the law ran at the step's start time, world.t - dt
        internals = law.internals()
        out.t.append(world.t - world.dt)
        out.euler.append(euler_from_quat(world.state.attitude))
        out.s.append(tuple(internals["s"]))                    # type: ignore[arg-type]
        out.d_hat.append(law.D_hat)
    return out


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Flight:
    return fly(tmp_path_factory.mktemp("do"))


@pytest.fixture(scope="module")
def fast_bound_flight(tmp_path_factory: pytest.TempPathFactory) -> Flight:
    """The bounding law (34) adapting 1000 times faster than section V's."""
    return fly(tmp_path_factory.mktemp("do-fast-eta"), gamma_eta=1000.0)


def test_hover_is_an_equilibrium_before_the_disturbance(flight: Flight) -> None:
    k = flight.at(T_ON)
    assert np.max(np.abs(flight.euler[:k])) < 1e-9
    assert np.max(np.abs(flight.d_hat[:k])) < 1e-9


def test_the_observer_converges_to_the_disturbance_at_its_gain(flight: Flight) -> None:
    """D_hat_dot = l_Omega (D - D_hat): D_hat = D (1 - exp(-l_Omega (t - t_on))) all along,
    1 - 1/e of D after 1/l_Omega, D after 2.9 s."""
    l_omega = np.array([2.0, 2.0, 5.0])              # paper-section5.yaml
    for axis in range(3):
        k = flight.at(T_ON + 1.0 / l_omega[axis])
        ratio = flight.d_hat[k][axis] / D_TRUE[axis]
        assert 0.60 < ratio < 0.66, (axis, ratio)           # 1 - 1/e = 0.632
    k0, k1 = flight.at(T_ON), flight.at(T_STEP)
    t = np.array(flight.t[k0:k1]) - T_ON
    want = D_TRUE * (1.0 - np.exp(-np.outer(t, l_omega)))
    worst = np.max(np.abs(np.array(flight.d_hat[k0:k1]) - want), axis=0) / np.abs(D_TRUE)
    assert (worst < 0.01).all(), worst
    assert np.allclose(flight.d_hat[flight.at(T_STEP - 0.1)], D_TRUE, rtol=0.02)


def test_the_attitude_holds_under_the_disturbance(flight: Flight) -> None:
    """Below the nominal law's steady error D / (k_s Lambda) while D_hat converges (the residual
    D - D_hat only falls from D), and 50 times below it once D_hat has D."""
    nominal_error = np.abs(D_TRUE) / (80.0 * 5.0)
    during = np.abs(np.array(flight.euler[flight.at(T_ON):flight.at(T_STEP)]))
    assert (during.max(axis=0) < nominal_error).all(), during.max(axis=0)
    after = np.abs(np.array(flight.euler[flight.at(T_STEP - 0.1)]))
    assert (after < nominal_error / 50.0).all(), after


def test_the_sliding_variable_falls_at_k_s(flight: Flight) -> None:
    """Right after the roll step s = Lambda e, then s_dot = -k_s s."""
    k0 = flight.at(T_STEP)
    s0 = flight.s[k0][0]
    assert s0 == pytest.approx(-5.0 * ROLL_STEP, rel=0.02)           # Lambda (0 - 0.1 rad)
    dt = 0.012
    ratio = flight.s[flight.at(T_STEP + dt)][0] / s0
    assert ratio == pytest.approx(math.exp(-80.0 * dt), rel=0.2)     # k_s = 80 /s


def test_the_roll_error_falls_at_lambda_along_the_surface(flight: Flight) -> None:
    """e_dot = -Lambda e + s with s(0) = Lambda e(0): e(1/Lambda) = e^-1 (1 + L / (k_s - L)) e(0)."""
    lam, k_s = 5.0, 80.0
    e0 = flight.euler[flight.at(T_STEP)][0] - ROLL_STEP
    e1 = flight.euler[flight.at(T_STEP + 1.0 / lam)][0] - ROLL_STEP
    want = math.exp(-1.0) * (1.0 + lam / (k_s - lam))
    assert e1 / e0 == pytest.approx(want, rel=0.1)


def test_the_bounding_term_speeds_the_reaching_phase(fast_bound_flight: Flight) -> None:
    """Eq. (36)'s -tanh(s/eps) eta_hat adds to -k_s s in s_dot: with eta_hat adapting fast
    (eq. 34) while |s| is large, s falls clearly faster than e^(-k_s t)."""
    f = fast_bound_flight
    k0 = f.at(T_STEP)
    dt = 0.012
    ratio = f.s[f.at(T_STEP + dt)][0] / f.s[k0][0]
    assert ratio < 0.93 * math.exp(-80.0 * dt), ratio
