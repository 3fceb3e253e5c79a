"""I&I adaptive position controller, eqs. (14)-(19), with the errata of DESIGN.md.

Per axis i (x, y, z of world ENU; G = (0, 0, g)), with e_P = xi - xi_d,
e_D = xi_dot - xi_dot_d, e_I = integral of e_P, and the reference's velocity
v = xi_dot_d, acceleration a = xi_ddot_d, jerk j = xi_dddot_d:

    phi_0   = -xi_dot = -(e_D + v)                                      regressor, eq. (11)
    beta_1  = -gamma_1 (e_D^2/2 + v e_D)                                 eq. (19), closed form
    r       = -k_P e_P - k_I e_I - k_D e_D - (theta_hat_1 + beta_1) phi_0 + G + a
    beta_2  = gamma_2 (k_P e_P e_D + k_I e_I e_D + k_D e_D^2/2 - G e_D - a e_D
                       - theta_hat_1 (e_D^2/2 + v e_D)
                       + gamma_1 (e_D^4/8 + v e_D^3/2 + v^2 e_D^2/2))   eq. (19), closed form
    u       = (theta_hat_2 + beta_2) r                                   eq. (17)

and the update laws (18), with every explicit time dependence of beta cancelled
(errata 3 and 4: beta depends on v(t) and a(t), so the d beta/dv * a and
d beta_2/da * j terms belong in the update; the paper prints xi_ddot_d where
the jerk belongs and leaves out the v terms):

    theta_hat_1_dot = -gamma_1 phi_0 w + gamma_1 e_D a - gamma_1 sigma_1 (theta_hat_1 + beta_1)
    theta_hat_2_dot = -gamma_2 k_I e_D e_P - gamma_2 k_P e_D^2 + gamma_2 r w
                      - dbeta_2/dtheta_hat_1 theta_hat_1_dot - dbeta_2/dv a - dbeta_2/da j
                      - gamma_2 sigma_2 (theta_hat_2 + beta_2)
    with w = -k_P e_P - k_I e_I - k_D e_D.

With these, the off-the-manifold coordinates zeta_1 = theta_hat_1 - theta_1 + beta_1
and zeta_2 = theta_hat_2 - m/b + beta_2 (eq. 15) obey eq. (22)/(23) exactly in
continuous time (tests/test_ii_theory.py checks it numerically).

Remark 4 (the default, ``mb_estimator: single``): one m/b estimate,
theta_hat_23 + beta_23 from the height loop, multiplies r of all three axes.
``per_axis`` is the paper's over-parametrized form with three estimates.

Bounds (not in the paper; DESIGN.md reports the printed law diverging after a
1 m step with motor lag): the totals theta_hat_1 + beta_1 (K/m) and
theta_hat_2 + beta_2 (m/b) are projected into configured intervals by moving
theta_hat (the integrated state), and |e_I| is limited (anti-windup).

Integration: semi-implicit Euler over the vehicle-time step between calls:
the derivatives use the current errors and the previous estimates.
"""

from __future__ import annotations

from typing import Any

from quadii.control.base import Clock, PositionCommand, Signal, require_finite
from quadii.control.gains import PositionGains
from quadii.model.params import VehicleParams
from quadii.types import ReferenceSample, Vec3, VehicleState


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


class IIAdaptivePositionController:
    """The ground-side I&I adaptive position law (section III-A).

    Args:
        nominal: the nominal vehicle parameters (g, and m_N/b_N for the estimate bounds).
        gains: PositionGains (section V by default).
    """

    name = "ii"

    def __init__(self, nominal: VehicleParams, gains: PositionGains) -> None:
        self.nominal = nominal
        self.gains = gains
        self._G = (0.0, 0.0, nominal.gravity_mps2)
        mb_n = nominal.mass_over_thrust
        self._mb_lo = gains.mb_bounds_ratio[0] * mb_n
        self._mb_hi = gains.mb_bounds_ratio[1] * mb_n
        self._single = gains.mb_estimator == "single"
        # the axes whose m/b estimate is adapted: only z (index 2) under Remark 4
        self._mb_axes = (2,) if self._single else (0, 1, 2)
        self.reset()

    def reset(self) -> None:
        """Back to the initial estimates (theta_hat_1(0), theta_hat_2(0)) and zero e_I."""
        self._clock = Clock()
        self.e_I = [0.0, 0.0, 0.0]
        self.theta_hat_1 = list(self.gains.theta_hat_1_initial)
        self.theta_hat_2 = [self.gains.theta_hat_2_initial] * 3
        self._last_step: tuple[Any, ...] | None = None
        #: non-empty when the last update had to project the m/b estimate into its bounds
        self.projection_active = ""

    # -- the closed forms of eq. (19) ---------------------------------------------------
    def _beta_1(self, i: int, e_D: float, v: float) -> float:
        return -self.gains.gamma_1[i] * (0.5 * e_D * e_D + v * e_D)

    def _beta_2(self, i: int, e_I: float, e_P: float, e_D: float, v: float, a: float,
                theta_hat_1: float) -> float:
        g = self.gains
        integral = (-theta_hat_1 * (0.5 * e_D * e_D + v * e_D)
                    + g.gamma_1[i] * (e_D**4 / 8.0 + 0.5 * v * e_D**3 + 0.5 * v * v * e_D * e_D))
        return g.gamma_2[i] * (g.k_P[i] * e_P * e_D + g.k_I[i] * e_I * e_D + 0.5 * g.k_D[i] * e_D * e_D
                               - self._G[i] * e_D - a * e_D + integral)

    def _r(self, i: int, e_I: float, e_P: float, e_D: float, a: float, theta_1: float,
           phi_0: float) -> float:
        g = self.gains
        return (-g.k_P[i] * e_P - g.k_I[i] * e_I - g.k_D[i] * e_D - theta_1 * phi_0
                + self._G[i] + a)

    # -- the law ------------------------------------------------------------------------
    def update(self, t: float, measurement: VehicleState, reference: ReferenceSample) -> PositionCommand:
        """u = f_bar R_d e3 (world ENU, rad^2/s^2) for the state measured at vehicle time t (s)."""
        require_finite("position measurement", measurement.position, measurement.velocity)
        require_finite("reference", reference.position, reference.velocity,
                       reference.acceleration, reference.jerk)
        dt = self._clock.advance(t)
        g = self.gains
        e_P = [measurement.position[i] - reference.position[i] for i in range(3)]
        e_D = [measurement.velocity[i] - reference.velocity[i] for i in range(3)]
        v, a, j = reference.velocity, reference.acceleration, reference.jerk

        if dt > 0.0:
            # e_I_dot = e_P (eq. 14), limited (anti-windup)
            e_I_new = [_clamp(self.e_I[i] + dt * e_P[i], -g.integral_limit_m_s[i],
                              g.integral_limit_m_s[i]) for i in range(3)]
            th1_dot = [0.0, 0.0, 0.0]
            for i in range(3):
                phi_0 = -(e_D[i] + v[i])
                w = -g.k_P[i] * e_P[i] - g.k_I[i] * self.e_I[i] - g.k_D[i] * e_D[i]
                theta_1 = self.theta_hat_1[i] + self._beta_1(i, e_D[i], v[i])
                th1_dot[i] = (-g.gamma_1[i] * phi_0 * w + g.gamma_1[i] * e_D[i] * a[i]
                              - g.gamma_1[i] * g.sigma_1[i] * theta_1)            # eq. (18)
            for i in self._mb_axes:
                eI, eP, eD, vi, ai = self.e_I[i], e_P[i], e_D[i], v[i], a[i]
                th1 = self.theta_hat_1[i]
                phi_0 = -(eD + vi)
                w = -g.k_P[i] * eP - g.k_I[i] * eI - g.k_D[i] * eD
                theta_1 = th1 + self._beta_1(i, eD, vi)
                r = self._r(i, eI, eP, eD, ai, theta_1, phi_0)
                beta_2_i = self._beta_2(i, eI, eP, eD, vi, ai, th1)
                gamma_2 = g.gamma_2[i]
                dbeta2_dth1 = -gamma_2 * (0.5 * eD * eD + vi * eD)
                dbeta2_dv = gamma_2 * (-th1 * eD + g.gamma_1[i] * (0.5 * eD**3 + vi * eD * eD))
                dbeta2_da = -gamma_2 * eD
                th2_dot = (-gamma_2 * g.k_I[i] * eD * eP - gamma_2 * g.k_P[i] * eD * eD
                           + gamma_2 * r * w
                           - dbeta2_dth1 * th1_dot[i] - dbeta2_dv * ai - dbeta2_da * j[i]
                           - gamma_2 * g.sigma_2[i] * (self.theta_hat_2[i] + beta_2_i))  # eq. (18)
                self.theta_hat_2[i] += dt * th2_dot
            for i in range(3):
                self.theta_hat_1[i] += dt * th1_dot[i]
            self.e_I = e_I_new

        # outputs with the updated states; estimates projected into their bounds
        beta_1 = [0.0, 0.0, 0.0]
        beta_2 = [0.0, 0.0, 0.0]
        r_out = [0.0, 0.0, 0.0]
        lo1, hi1 = g.damping_bounds_per_s
        for i in range(3):
            beta_1[i] = self._beta_1(i, e_D[i], v[i])
            theta_1 = self.theta_hat_1[i] + beta_1[i]
            if theta_1 < lo1 or theta_1 > hi1:
                theta_1 = _clamp(theta_1, lo1, hi1)
                self.theta_hat_1[i] = theta_1 - beta_1[i]
            r_out[i] = self._r(i, self.e_I[i], e_P[i], e_D[i], a[i], theta_1, -(e_D[i] + v[i]))
        mb = [0.0, 0.0, 0.0]
        self.projection_active = ""
        for i in self._mb_axes:
            beta_2[i] = self._beta_2(i, self.e_I[i], e_P[i], e_D[i], v[i], a[i], self.theta_hat_1[i])
            total = self.theta_hat_2[i] + beta_2[i]
            if total < self._mb_lo or total > self._mb_hi:
                self.projection_active = (f"m/b estimate {total:.4g} outside "
                                          f"[{self._mb_lo:.4g}, {self._mb_hi:.4g}]")
                total = _clamp(total, self._mb_lo, self._mb_hi)
                self.theta_hat_2[i] = total - beta_2[i]
            mb[i] = total
        if self._single:
            mb[0] = mb[1] = mb[2]
        u: Vec3 = (mb[0] * r_out[0], mb[1] * r_out[1], mb[2] * r_out[2])   # eq. (17)
        # kept as they are; internals() builds the named view only when someone asks (the log)
        self._last_step = (tuple(self.e_I), e_P, e_D, tuple(self.theta_hat_1), tuple(self.theta_hat_2),
                           beta_1, beta_2, r_out, mb[2], u)
        return PositionCommand(u=u, mb_estimate=mb[2])

    def internals(self) -> dict[str, Signal]:
        """e_I, e_P, e_D, theta_hat_1, theta_hat_2, beta_1, beta_2, r, mb_estimate, u (last update)."""
        if self._last_step is None:
            return {}
        e_I, e_P, e_D, th1, th2, beta_1, beta_2, r, mb, u = self._last_step
        return {
            "e_I": e_I, "e_P": tuple(e_P), "e_D": tuple(e_D), "theta_hat_1": th1,
            "theta_hat_2": tuple(th2[i] if i in self._mb_axes else 0.0 for i in range(3)),
            "beta_1": tuple(beta_1), "beta_2": tuple(beta_2), "r": tuple(r), "mb_estimate": mb, "u": u,
        }
