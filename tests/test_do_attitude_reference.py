"""The DO attitude law (eqs. 29-36) and eq. (32) against an oracle written plainly from the paper.

The oracle below shares no code with quadii's law: it builds A_1N, A_2N, A_3N and B_N from
the vehicle parameters itself (eq. 28 with erratum 2's sqrt(2)/2 X-frame factor), T(Theta)
as the matrix of eq. (2), and integrates eqs. (34)-(35) with forward Euler over a long random
sequence that drives the observer and the bounds (D_hat and eta_hat limits, yaw wrap, repeated
and advancing time). Law and oracle must agree to rounding (relative 1e-9).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from quadii.control.base import AttitudeMeasurement, AttitudeReference
from quadii.control.do_attitude import DOAttitudeController
from quadii.control.gains import AttitudeGains
from quadii.control.nominal_attitude import NominalAttitudeController
from quadii.errors import ControlError
from quadii.model.params import VehicleParams
from quadii.types import Vec3

RTOL, ATOL = 1e-9, 1e-9


def _T(phi: float, theta: float) -> np.ndarray:
    """Theta_dot = T(Theta) Omega, eq. (2)."""
    return np.array([[1.0, math.sin(phi) * math.tan(theta), math.cos(phi) * math.tan(theta)],
                     [0.0, math.cos(phi), -math.sin(phi)],
                     [0.0, math.sin(phi) / math.cos(theta), math.cos(phi) / math.cos(theta)]])


class PaperDO:
    """Eqs. (29)-(36) as printed (with the errata), vectors and matrices in numpy."""

    def __init__(self, p: VehicleParams, g: AttitudeGains, observer: bool = True) -> None:
        jx, jy, jz = p.inertia_kgm2
        self.A1 = np.diag([(jy - jz) / jx, (jz - jx) / jy, (jx - jy) / jz])
        self.A2 = np.diag([p.rotor_inertia_kgm2 / jx, p.rotor_inertia_kgm2 / jy, 0.0])
        self.A3 = np.diag(np.array(p.rotational_damping) / np.array([jx, jy, jz]))
        k = math.sqrt(2.0) / 2.0 * p.thrust_coefficient * p.arm_length_m           # erratum 2
        self.B = np.diag([k / jx, k / jy, p.drag_coefficient / jz])
        self.L, self.ks = np.diag(g.Lambda), np.diag(g.k_s)
        self.l, self.ge, self.se = np.diag(g.l_Omega), np.diag(g.gamma_eta), np.diag(g.sigma_eta)
        self.g, self.observer = g, observer
        self.eta, self.p = np.zeros(3), None
        self.D = np.zeros(3)
        self.t_prev: float | None = None

    def tau_bar(self, t: float, euler: Vec3, rates: Vec3, omega_r: float, euler_d: Vec3,
                rates_d: Vec3, accel_d: Vec3) -> np.ndarray:
        g = self.g
        dt = 0.0 if self.t_prev is None else t - self.t_prev
        self.t_prev = t
        e_theta = np.array(euler) - np.array(euler_d)
        e_theta[2] = (e_theta[2] + math.pi) % (2.0 * math.pi) - math.pi                 # yaw wrapped
        e_omega = np.array(rates) - np.array(rates_d)
        s = self.L @ e_theta + e_omega                                                    # (29)
        Te = _T(euler[0], euler[1]) @ e_omega
        ox, oy, oz = rates
        phi1 = np.array([oy * oz, ox * oz, ox * oy])
        phi2 = omega_r * np.array([-oy, ox, 0.0])
        phi3 = -np.array(rates)
        reach = -self.ks @ s - self.L @ Te
        tau_N = np.linalg.solve(self.B, reach - self.A1 @ phi1 - self.A2 @ phi2 - self.A3 @ phi3
                                + np.array(accel_d))                                      # (32)
        if not self.observer:
            return tau_N
        th = np.tanh(s / g.epsilon)
        if self.p is None:
            self.p = -self.l @ e_omega                                                    # D_hat(0) = 0
        elif dt > 0.0:
            eta_dot = self.ge @ (th * s) - self.ge @ self.se @ self.eta                  # (34)
            p_dot = -self.l @ (reach - th * self.eta)                                     # (35)
            self.p = self.p + dt * p_dot
            self.eta = np.clip(self.eta + dt * eta_dot, 0.0, g.eta_max)
        D = self.p + self.l @ e_omega
        clipped = np.clip(D, -g.disturbance_max, g.disturbance_max)
        self.p = self.p + (clipped - D)                                  # the bound moves p
        self.D = clipped
        return tau_N + np.linalg.solve(self.B, -th * self.eta - self.D)                  # (36), (31)


def _inputs(rng: np.random.Generator, n: int) -> list[tuple[float, Vec3, Vec3, float, Vec3, Vec3, Vec3]]:
    out = []
    t = 0.0
    for k in range(n):
        t += 0.0 if k % 97 == 5 else 1e-3 * rng.uniform(0.5, 2.0)     # now and then a repeated time
        scale = 1.0 if k % 3 == 0 else 0.01          # mostly inside the tanh boundary layer

        def v(lo: float, hi: float, scale: float = scale) -> Vec3:
            a = scale * rng.uniform(lo, hi, 3)
            return (float(a[0]), float(a[1]), float(a[2]))
        euler = v(-0.6, 0.6)
        euler_d = (*v(-0.6, 0.6)[:2], float(rng.uniform(-math.pi, math.pi)))   # large yaw errors wrap
        out.append((t, euler, v(-20.0, 20.0), float(rng.uniform(-200.0, 200.0)), euler_d,
                    v(-5.0, 5.0), v(-50.0, 50.0)))
    return out


@pytest.mark.parametrize("gains", [
    AttitudeGains(),
    # small limits and fast adaptation: the eta_hat and D_hat bounds are hit often
    AttitudeGains(l_Omega=(40.0, 30.0, 50.0), gamma_eta=(50.0, 40.0, 30.0), eta_max=5.0,
                  disturbance_max=3.0),
])
def test_do_law_matches_the_paper(gains: AttitudeGains, nominal: VehicleParams) -> None:
    law, paper = DOAttitudeController(nominal, gains), PaperDO(nominal, gains)
    hit_eta = hit_d = False
    for args in _inputs(np.random.default_rng(3), 3000):
        want = paper.tau_bar(*args)
        assert np.allclose(law.tau_bar(*args), want, rtol=RTOL, atol=ATOL)
        assert np.allclose(law.D_hat, paper.D, rtol=RTOL, atol=ATOL)
        assert np.allclose(law.eta_hat, paper.eta, rtol=RTOL, atol=ATOL)
        hit_eta |= bool(max(paper.eta) == gains.eta_max)
        hit_d |= bool(max(abs(paper.D)) == gains.disturbance_max)
    assert max(map(abs, law.eta_hat)) > 0.0 and max(map(abs, law.D_hat)) > 0.0   # the observer ran
    if gains.eta_max < 10.0:
        assert hit_eta and hit_d          # the bounds were really exercised


def test_nominal_law_matches_eq_32(nominal: VehicleParams) -> None:
    g = AttitudeGains()
    law, paper = NominalAttitudeController(nominal, g), PaperDO(nominal, g, observer=False)
    for args in _inputs(np.random.default_rng(8), 1000):
        assert np.allclose(law.tau_bar(*args), paper.tau_bar(*args), rtol=RTOL, atol=ATOL)


def test_update_is_tau_bar_and_nominal_is_do_without_observer(nominal: VehicleParams) -> None:
    g = AttitudeGains()
    via_update, via_plain = DOAttitudeController(nominal, g), DOAttitudeController(nominal, g)
    # l_Omega = 0 and gamma_eta = 0: D_hat and eta_hat stay 0, tau_bar is eq. (32) alone
    no_observer = DOAttitudeController(nominal, replace(g, l_Omega=(0.0,) * 3, gamma_eta=(0.0,) * 3))
    nom = NominalAttitudeController(nominal, g)
    for t, e, w, wr, ed, wd, ad in _inputs(np.random.default_rng(4), 500):
        out = via_update.update(t, AttitudeMeasurement(e, w, wr), AttitudeReference(ed, wd, ad))
        assert out.tau_bar == via_plain.tau_bar(t, e, w, wr, ed, wd, ad)
        assert no_observer.tau_bar(t, e, w, wr, ed, wd, ad) == nom.tau_bar(t, e, w, wr, ed, wd, ad)
        assert nom.update(t, AttitudeMeasurement(e, w, wr),
                          AttitudeReference(ed, wd, ad)).tau_bar == nom.tau_bar(t, e, w, wr, ed, wd, ad)


def test_new_gains_apply_from_the_next_update(nominal: VehicleParams) -> None:
    args = _inputs(np.random.default_rng(5), 2)
    stiff = replace(AttitudeGains(), k_s=(160.0, 120.0, 100.0), Lambda=(7.0, 6.0, 5.0))
    c = DOAttitudeController(nominal, AttitudeGains())
    c.gains = stiff                                    # before the first update: the same as built so
    assert c.tau_bar(*args[0]) == DOAttitudeController(nominal, stiff).tau_bar(*args[0])
    assert c.gains is stiff


@pytest.mark.parametrize("cls", [DOAttitudeController, NominalAttitudeController])
def test_non_finite_plain_inputs_are_errors_and_leave_the_state(cls: type, nominal: VehicleParams) -> None:
    c = cls(nominal, AttitudeGains())
    good = _inputs(np.random.default_rng(6), 3)
    c.tau_bar(*good[0])
    before = c.internals()
    t, e, w, wr, ed, wd, ad = good[1]
    with pytest.raises(ControlError, match="non-finite"):
        c.tau_bar(t, e, (w[0], math.nan, w[2]), wr, ed, wd, ad)
    with pytest.raises(ControlError, match="non-finite"):
        c.tau_bar(t, e, w, math.inf, ed, wd, ad)
    assert c.internals() == before
