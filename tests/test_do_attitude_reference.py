"""The DO attitude law's written-out 1 kHz form against a per-axis reference of eqs. (29)-(36).

``DOAttitudeController.tau_bar`` is unrolled on local floats for speed. Here the same law
is written the plain way (lists, a loop over the axes, the shared helpers of eq. (32)) and
the two must agree bit for bit over a long random sequence that drives the observer and the
bounds (D_hat and eta_hat limits, yaw wrap, repeated and advancing time).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from quadii.control.base import AttitudeMeasurement, AttitudeReference
from quadii.control.do_attitude import DOAttitudeController, NominalModelTerms, sliding_terms
from quadii.control.gains import AttitudeGains
from quadii.control.nominal_attitude import NominalAttitudeController
from quadii.errors import ControlError
from quadii.model.params import VehicleParams
from quadii.types import Vec3


class ReferenceDO:
    """Eqs. (29)-(36) per axis, as in the paper (the form the fast law was derived from)."""

    def __init__(self, nominal: VehicleParams, g: AttitudeGains) -> None:
        self.g, self.model = g, NominalModelTerms(nominal)
        self.eta = [0.0, 0.0, 0.0]
        self.p: list[float] | None = None
        self.t_prev: float | None = None

    def tau_bar(self, t: float, euler: Vec3, rates: Vec3, omega_r: float, euler_d: Vec3,
                rates_d: Vec3, accel_d: Vec3) -> tuple[Vec3, list[float]]:
        g = self.g
        dt = 0.0 if self.t_prev is None else t - self.t_prev
        self.t_prev = t
        e_omega, T_e, s = sliding_terms(g.Lambda, euler, rates, euler_d, rates_d)
        inv_eps = 1.0 / g.epsilon
        th = [math.tanh(s[i] * inv_eps) for i in range(3)]
        if self.p is None:
            self.p = [-g.l_Omega[i] * e_omega[i] for i in range(3)]
        elif dt > 0.0:
            for i in range(3):
                eta_dot = g.gamma_eta[i] * (th[i] * s[i] - g.sigma_eta[i] * self.eta[i])       # (34)
                p_dot = -g.l_Omega[i] * (-g.k_s[i] * s[i] - g.Lambda[i] * T_e[i] - th[i] * self.eta[i])
                self.eta[i] = min(max(self.eta[i] + dt * eta_dot, 0.0), g.eta_max)
                self.p[i] += dt * p_dot                                                        # (35)
        d_hat = [0.0, 0.0, 0.0]
        for i in range(3):
            d = self.p[i] + g.l_Omega[i] * e_omega[i]
            if abs(d) > g.disturbance_max:
                d = math.copysign(g.disturbance_max, d)
                self.p[i] = d - g.l_Omega[i] * e_omega[i]
            d_hat[i] = d
        tau_N = self.model.nominal_torque(g.k_s, g.Lambda, s, T_e, rates, omega_r, accel_d)   # (32)
        B = self.model.B
        tau = tuple(tau_N[i] + (-th[i] * self.eta[i] - d_hat[i]) / B[i] for i in range(3))   # (36)
        return (tau[0], tau[1], tau[2]), d_hat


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
def test_fast_law_matches_reference_bit_for_bit(gains: AttitudeGains, nominal: VehicleParams) -> None:
    fast, ref = DOAttitudeController(nominal, gains), ReferenceDO(nominal, gains)
    hit_eta = hit_d = False
    for args in _inputs(np.random.default_rng(3), 3000):
        want, d_hat = ref.tau_bar(*args)
        assert fast.tau_bar(*args) == want
        assert list(fast.D_hat) == d_hat and list(fast.eta_hat) == ref.eta
        hit_eta |= max(ref.eta) == gains.eta_max
        hit_d |= max(map(abs, d_hat)) == gains.disturbance_max
    if gains.eta_max < 10.0:
        assert hit_eta and hit_d          # the bounds were really exercised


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
