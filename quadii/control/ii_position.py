"""I&I adaptive position controller, eqs. (14)-(19), with the errata of docs/paper-as-implemented.md (3-5).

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

Bounds (not in the paper; the printed law diverges after a 1 m step with motor lag,
docs/paper-as-implemented.md "Decisions where the paper is silent"): the totals theta_hat_1 + beta_1 (K/m) and
theta_hat_2 + beta_2 (m/b) are projected into configured intervals by moving
theta_hat (the integrated state), and |e_I| is limited (anti-windup).

Freezing (``update(..., adapt=False)``, not in the paper): while the vehicle does not follow
the setpoints (not in offboard, on the ground, the mapper at its tilt or thrust limit) the
tracking error says nothing about m/b or K/m, and adapting on it winds the estimates into
their bounds (an uplink cut tripped the controller failsafe 2 s into the vehicle's own
landing). Frozen, theta_hat_1 and theta_hat_2 are not integrated and the totals
theta_hat + beta are held at their last values (theta_hat re-based under the moving beta),
so resuming is bumpless; e_I still integrates (within its limit).

Integration: semi-implicit Euler over the vehicle-time step between calls:
the derivatives use the current errors and the previous estimates.
"""

from __future__ import annotations

import math
from typing import Any

from quadii.control.base import Clock, PositionCommand, Signal, require_finite
from quadii.control.gains import PositionGains
from quadii.jit import jitable
from quadii.model.params import VehicleParams
from quadii.types import ReferenceSample, Vec3, VehicleState


@jitable
def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


@jitable
def _beta_1(gamma_1: float, e_D: float, v: float) -> float:
    """beta_1 of eq. (19), closed form, one axis."""
    return -gamma_1 * (0.5 * e_D * e_D + v * e_D)


@jitable
def _beta_2(k_P: float, k_I: float, k_D: float, gamma_1: float, gamma_2: float, G: float,
            e_I: float, e_P: float, e_D: float, v: float, a: float, theta_hat_1: float) -> float:
    """beta_2 of eq. (19), closed form, one axis (powers as products: the compiled and the
    interpreted forms then round alike)."""
    e_D2 = e_D * e_D
    integral = (-theta_hat_1 * (0.5 * e_D2 + v * e_D)
                + gamma_1 * (e_D2 * e_D2 / 8.0 + 0.5 * v * e_D2 * e_D + 0.5 * v * v * e_D2))
    return gamma_2 * (k_P * e_P * e_D + k_I * e_I * e_D + 0.5 * k_D * e_D2
                      - G * e_D - a * e_D + integral)


@jitable
def integrate_axis(k_P: float, k_I: float, k_D: float, gamma_1: float, gamma_2: float, sigma_1: float,
                   sigma_2: float, G: float, e_I_max: float, adapt_mb: bool, dt: float, eI: float, eP: float,
                   eD: float, vi: float, ai: float, ji: float, th1: float, th2: float,
                   adapt: bool) -> tuple[float, float, float]:
    """One axis of the integration step: (e_I, theta_hat_1, theta_hat_2) after ``dt`` s.

    e_I by eq. (14), limited to +-e_I_max; when ``adapt``, theta_hat_1 and (``adapt_mb``)
    theta_hat_2 by the update laws (18), semi-implicit Euler: the derivatives use the current
    errors and the previous estimates. Shared by the class (interpreted) and the batched sweep
    (:mod:`quadii.sim.batch`).
    """
    e_I_new = _clamp(eI + dt * eP, -e_I_max, e_I_max)       # e_I_dot = e_P (eq. 14), anti-windup
    if not adapt:
        return e_I_new, th1, th2
    phi_0 = -(eD + vi)
    w = -k_P * eP - k_I * eI - k_D * eD
    theta_1 = th1 + _beta_1(gamma_1, eD, vi)
    th1_dot = (-gamma_1 * phi_0 * w + gamma_1 * eD * ai
               - gamma_1 * sigma_1 * theta_1)                                       # eq. (18)
    if adapt_mb:
        r = -k_P * eP - k_I * eI - k_D * eD - theta_1 * phi_0 + G + ai
        beta_2_i = _beta_2(k_P, k_I, k_D, gamma_1, gamma_2, G, eI, eP, eD, vi, ai, th1)
        dbeta2_dth1 = -gamma_2 * (0.5 * eD * eD + vi * eD)
        dbeta2_dv = gamma_2 * (-th1 * eD + gamma_1 * (0.5 * eD * eD * eD + vi * eD * eD))
        dbeta2_da = -gamma_2 * eD
        th2_dot = (-gamma_2 * k_I * eD * eP - gamma_2 * k_P * eD * eD
                   + gamma_2 * r * w
                   - dbeta2_dth1 * th1_dot - dbeta2_dv * ai - dbeta2_da * ji
                   - gamma_2 * sigma_2 * (th2 + beta_2_i))                          # eq. (18)
        th2 = th2 + dt * th2_dot
    return e_I_new, th1 + dt * th1_dot, th2


@jitable
def output_axis(k_P: float, k_I: float, k_D: float, gamma_1: float, gamma_2: float, G: float,
                adapt_mb: bool, lo1: float, hi1: float, mb_lo: float, mb_hi: float, eI: float, eP: float,
                eD: float, vi: float, ai: float, th1: float, th2: float, held: bool, held_1: float,
                held_2: float) -> tuple[float, float, float, float, float, float, float, float]:
    """One axis of the outputs (eqs. 17, 19) with the updated states, the totals projected.

    Returns (theta_hat_1, theta_hat_2, r, beta_1, beta_2, theta_1 total, m/b total, the m/b
    total before projection; NaN when this axis adapts no m/b). ``held``: frozen, the totals
    are ``held_1``/``held_2`` (theta_hat re-based under the moving beta). theta_hat_1 +
    beta_1 is kept in [lo1, hi1] and theta_hat_2 + beta_2 in [mb_lo, mb_hi] by moving theta_hat.
    """
    b1 = _beta_1(gamma_1, eD, vi)
    theta_1 = th1 + b1
    if held:
        theta_1 = held_1
        th1 = theta_1 - b1
    if theta_1 < lo1 or theta_1 > hi1:
        theta_1 = _clamp(theta_1, lo1, hi1)
        th1 = theta_1 - b1
    r = -k_P * eP - k_I * eI - k_D * eD - theta_1 * -(eD + vi) + G + ai
    b2 = 0.0
    mb = 0.0
    raw = math.nan
    if adapt_mb:
        b2 = _beta_2(k_P, k_I, k_D, gamma_1, gamma_2, G, eI, eP, eD, vi, ai, th1)
        total = th2 + b2
        if held:
            total = held_2
            th2 = total - b2
        raw = total
        if total < mb_lo or total > mb_hi:
            total = _clamp(total, mb_lo, mb_hi)
            th2 = total - b2
        mb = total
    return th1, th2, r, b1, b2, theta_1, mb, raw


def projection_message(total: float, mb_lo: float, mb_hi: float) -> str:
    """The fault reason when the m/b estimate had to be projected into its bounds."""
    return f"m/b estimate {total:.4g} outside [{mb_lo:.4g}, {mb_hi:.4g}]"


class IIAdaptivePositionController:
    """The ground-side I&I adaptive position law (section III-A).

    Args:
        nominal: the nominal vehicle parameters (g, and m_N/b_N for the estimate bounds).
        gains: PositionGains (section V by default); fixed for the controller's life.
    """

    name = "ii"

    def __init__(self, nominal: VehicleParams, gains: PositionGains) -> None:
        self.nominal = nominal
        self._gains = gains
        self._G = (0.0, 0.0, nominal.gravity_mps2)
        mb_n = nominal.mass_over_thrust
        self._mb_lo = gains.mb_bounds_ratio[0] * mb_n
        self._mb_hi = gains.mb_bounds_ratio[1] * mb_n
        self._single = gains.mb_estimator == "single"
        # the axes whose m/b estimate is adapted: only z (index 2) under Remark 4
        self._mb_axes = (2,) if self._single else (0, 1, 2)
        g = gains
        #: per axis (k_P, k_I, k_D, gamma_1, gamma_2, sigma_1, sigma_2, G, |e_I| limit, adapts m/b),
        #: unpacked once per axis in update() rather than indexed term by term
        self._axes = tuple(
            (g.k_P[i], g.k_I[i], g.k_D[i], g.gamma_1[i], g.gamma_2[i], g.sigma_1[i], g.sigma_2[i],
             self._G[i], g.integral_limit_m_s[i], i in self._mb_axes) for i in range(3))
        self.reset()

    @property
    def gains(self) -> PositionGains:
        return self._gains

    @property
    def axes(self) -> tuple[tuple[float | bool, ...], ...]:
        """Per axis (k_P, k_I, k_D, gamma_1, gamma_2, sigma_1, sigma_2, G, |e_I| limit, adapts m/b)."""
        return self._axes

    @property
    def mb_bounds(self) -> tuple[float, float]:
        """The interval the m/b total theta_hat_2 + beta_2 is projected into, kg rad^2/(N s^2)."""
        return self._mb_lo, self._mb_hi

    def reset(self) -> None:
        """Back to the initial estimates (theta_hat_1(0), theta_hat_2(0)) and zero e_I."""
        self._clock = Clock()
        self.e_I = [0.0, 0.0, 0.0]
        self.theta_hat_1 = list(self.gains.theta_hat_1_initial)
        self.theta_hat_2 = [self.gains.theta_hat_2_initial] * 3
        self._last_step: tuple[Any, ...] | None = None
        #: the totals theta_hat_1 + beta_1 and theta_hat_2 + beta_2 of the last update (held while frozen)
        self._held: tuple[list[float], list[float]] | None = None
        #: non-empty when the last update had to project the m/b estimate into its bounds
        self.projection_active = ""

    # -- the law ------------------------------------------------------------------------
    def update(self, t: float, measurement: VehicleState, reference: ReferenceSample,
               adapt: bool = True) -> PositionCommand:
        """u = f_bar R_d e3 (world ENU, rad^2/s^2) for the state measured at vehicle time t (s).

        ``adapt=False`` freezes the estimates (see the module docstring).

        One pass over the axes per phase (every term of axis i depends on axis i only);
        the terms are evaluated in the order of the formulas in the module docstring.
        """
        require_finite("position measurement", measurement.position, measurement.velocity)
        require_finite("reference", reference.position, reference.velocity,
                       reference.acceleration, reference.jerk)
        dt = self._clock.advance(t)
        mp, mv, rp = measurement.position, measurement.velocity, reference.position
        v, a, j = reference.velocity, reference.acceleration, reference.jerk
        e_P = (mp[0] - rp[0], mp[1] - rp[1], mp[2] - rp[2])
        e_D = (mv[0] - v[0], mv[1] - v[1], mv[2] - v[2])
        if dt > 0.0:
            self._integrate(dt, e_P, e_D, v, a, j, adapt)
        mb, r_out, beta_1, beta_2, theta_1_total = self._outputs(e_P, e_D, v, a, adapt)
        self._held = (theta_1_total, list(mb))
        if self._single:
            mb[0] = mb[1] = mb[2]
        u: Vec3 = (mb[0] * r_out[0], mb[1] * r_out[1], mb[2] * r_out[2])   # eq. (17)
        # kept as they are; internals() builds the named view only when someone asks (the log)
        self._last_step = (tuple(self.e_I), e_P, e_D, tuple(self.theta_hat_1), tuple(self.theta_hat_2),
                           beta_1, beta_2, r_out, mb[2], u)
        return PositionCommand(u=u, mb_estimate=mb[2])

    def _integrate(self, dt: float, e_P: Vec3, e_D: Vec3, v: Vec3, a: Vec3, j: Vec3, adapt: bool) -> None:
        """e_I (eq. 14, limited) and, when ``adapt``, the update laws (18) over ``dt`` s (:func:`integrate_axis`)."""
        e_I, theta_hat_1, theta_hat_2 = self.e_I, self.theta_hat_1, self.theta_hat_2
        e_I_new = [0.0, 0.0, 0.0]
        for i in (0, 1, 2):
            k_P, k_I, k_D, gamma_1, gamma_2, sigma_1, sigma_2, G, e_I_max, adapt_mb = self._axes[i]
            e_I_new[i], theta_hat_1[i], theta_hat_2[i] = integrate_axis(
                k_P, k_I, k_D, gamma_1, gamma_2, sigma_1, sigma_2, G, e_I_max, adapt_mb, dt,
                e_I[i], e_P[i], e_D[i], v[i], a[i], j[i], theta_hat_1[i], theta_hat_2[i], adapt)
        self.e_I = e_I_new

    def _outputs(self, e_P: Vec3, e_D: Vec3, v: Vec3, a: Vec3,
                 adapt: bool) -> tuple[list[float], list[float], list[float], list[float], list[float]]:
        """m/b per axis, r, beta_1, beta_2 and theta_1 totals with the updated states (eqs. 17, 19);
        the estimates projected into their bounds (frozen at their last values unless ``adapt``)."""
        e_I, theta_hat_1, theta_hat_2 = self.e_I, self.theta_hat_1, self.theta_hat_2
        beta_1 = [0.0, 0.0, 0.0]
        beta_2 = [0.0, 0.0, 0.0]
        r_out = [0.0, 0.0, 0.0]
        mb = [0.0, 0.0, 0.0]
        theta_1_total = [0.0, 0.0, 0.0]
        lo1, hi1 = self.gains.damping_bounds_per_s
        mb_lo, mb_hi = self._mb_lo, self._mb_hi
        self.projection_active = ""
        held = self._held if not adapt else None
        for i in (0, 1, 2):
            k_P, k_I, k_D, gamma_1, gamma_2, _, _, G, _, adapt_mb = self._axes[i]
            (theta_hat_1[i], theta_hat_2[i], r_out[i], beta_1[i], beta_2[i], theta_1_total[i], mb[i],
             raw) = output_axis(k_P, k_I, k_D, gamma_1, gamma_2, G, adapt_mb, lo1, hi1, mb_lo, mb_hi,
                                e_I[i], e_P[i], e_D[i], v[i], a[i], theta_hat_1[i], theta_hat_2[i],
                                held is not None, held[0][i] if held else 0.0, held[1][i] if held else 0.0)
            if adapt_mb and (raw < mb_lo or raw > mb_hi):
                self.projection_active = projection_message(raw, mb_lo, mb_hi)
        return mb, r_out, beta_1, beta_2, theta_1_total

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
