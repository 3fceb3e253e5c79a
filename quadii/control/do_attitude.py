"""DO-based robust adaptive attitude controller, eqs. (29)-(36) (the onboard firmware's law).

With e_Theta = Theta - Theta_d (yaw error wrapped to [-pi, pi)), e_Omega = Omega - Omega_d:

    s        = Lambda e_Theta + e_Omega                                            (29)
    tau_N    = B_N^-1 (-k_s s - Lambda T e_Omega - A1N phi_1 - A2N phi_2 - A3N phi_3
                       + Omega_dot_d)                                              (32)
    eta_hat' = gamma_eta tanh(s/eps) s - gamma_eta sigma_eta eta_hat                (34)
    D_hat    = p + l_Omega e_Omega,
    p'       = -l_Omega (-k_s s - Lambda T e_Omega - tanh(s/eps) eta_hat)          (35)
    tau_RA   = B_N^-1 (-tanh(s/eps) eta_hat - D_hat)                               (36)
    tau_bar  = tau_N + tau_RA                                                      (31)

A_1N, A_2N, A_3N, B_N from the nominal parameters (B_N with the X-frame factor
sqrt(2)/2 of eq. (7), erratum 2). phi_2 carries the rotor-speed sum omega_r that
eq. (28) leaves out: the gyroscopic torque is J_r omega_r (Omega x e3).

p starts at -l_Omega e_Omega(0) so that D_hat(0) = 0 (the paper starts every
state at 0; with the vehicle at rest both are the same). eta_hat and D_hat are
bounded (``eta_max``, ``disturbance_max``) so a sensor glitch cannot wind them up.
"""

from __future__ import annotations

import math
from typing import NoReturn

from quadii.control.base import (
    AttitudeMeasurement,
    AttitudeReference,
    Clock,
    Signal,
    TorqueCommand,
    require_finite,
)
from quadii.control.gains import AttitudeGains
from quadii.errors import ControlError
from quadii.model.params import VehicleParams
from quadii.rotation import wrap_pi
from quadii.types import Vec3


class NominalModelTerms:
    """The nominal matrices of eq. (32): A_1N, A_2N, A_3N, B_N (diagonals)."""

    def __init__(self, nominal: VehicleParams) -> None:
        jx, jy, jz = nominal.inertia_kgm2
        jr = nominal.rotor_inertia_kgm2
        kr, kp, kq = nominal.rotational_damping
        self.A1 = ((jy - jz) / jx, (jz - jx) / jy, (jx - jy) / jz)
        self.A2 = (jr / jx, jr / jy, 0.0)
        self.A3 = (kr / jx, kp / jy, kq / jz)
        self.B = nominal.input_matrix_B

    def nominal_torque(self, k_s: Vec3, Lambda: Vec3, s: Vec3, T_e: Vec3, rates: Vec3,
                       omega_r: float, omega_dot_d: Vec3) -> Vec3:
        """tau_bar_N of eq. (32), rad^2/s^2."""
        ox, oy, oz = rates
        phi_1 = (oy * oz, ox * oz, ox * oy)
        phi_2 = (-oy * omega_r, ox * omega_r, 0.0)
        phi_3 = (-ox, -oy, -oz)
        A1, A2, A3, B = self.A1, self.A2, self.A3, self.B
        return (
            (-k_s[0] * s[0] - Lambda[0] * T_e[0] - A1[0] * phi_1[0] - A2[0] * phi_2[0]
             - A3[0] * phi_3[0] + omega_dot_d[0]) / B[0],
            (-k_s[1] * s[1] - Lambda[1] * T_e[1] - A1[1] * phi_1[1] - A2[1] * phi_2[1]
             - A3[1] * phi_3[1] + omega_dot_d[1]) / B[1],
            (-k_s[2] * s[2] - Lambda[2] * T_e[2] - A1[2] * phi_1[2] - A2[2] * phi_2[2]
             - A3[2] * phi_3[2] + omega_dot_d[2]) / B[2],
        )


def reject_attitude_inputs(euler: Vec3, body_rates: Vec3, omega_r: float, euler_d: Vec3,
                           rates_d: Vec3, accel_d: Vec3) -> NoReturn:
    """Raise the ControlError for attitude inputs whose sum was found non-finite.

    The laws test one isfinite on the sum of their inputs (NaN and inf propagate through a
    sum) and call this only then, to name what was wrong.
    """
    require_finite("attitude measurement or reference", euler, body_rates, (omega_r,), euler_d,
                   rates_d, accel_d)
    raise ControlError(f"non-finite attitude input {euler}, {body_rates}, {omega_r}, {euler_d}, "
                       f"{rates_d}, {accel_d}: expected finite values")


def sliding_terms(Lambda: Vec3, euler: Vec3, body_rates: Vec3, euler_d: Vec3,
                  rates_d: Vec3) -> tuple[Vec3, Vec3, Vec3]:
    """(e_Omega, T e_Omega, s) of eqs. (28)-(29) for one sample (angles rad, rates rad/s)."""
    phi, theta, psi = euler
    e_theta = (phi - euler_d[0], theta - euler_d[1], wrap_pi(psi - euler_d[2]))
    ex = body_rates[0] - rates_d[0]
    ey = body_rates[1] - rates_d[1]
    ez = body_rates[2] - rates_d[2]
    sp, cp = math.sin(phi), math.cos(phi)
    tt, sec = math.tan(theta), 1.0 / math.cos(theta)
    T_e = (ex + sp * tt * ey + cp * tt * ez, cp * ey - sp * ez, sp * sec * ey + cp * sec * ez)  # eq. (2)
    e_omega = (ex, ey, ez)
    s = (Lambda[0] * e_theta[0] + ex, Lambda[1] * e_theta[1] + ey, Lambda[2] * e_theta[2] + ez)
    return e_omega, T_e, s


class DOAttitudeController:
    """The onboard DO-based robust adaptive attitude law of section III-B.

    Attributes:
        eta_hat: the adaptive bounds eta_hat of eq. (34), per axis, rad/s^2.
        D_hat: the lumped-disturbance estimate of eq. (35), per axis, rad/s^2.
    """

    name = "do"

    def __init__(self, nominal: VehicleParams, gains: AttitudeGains) -> None:
        self.nominal = nominal
        self._model = NominalModelTerms(nominal)
        self.gains = gains
        self.reset()

    @property
    def gains(self) -> AttitudeGains:
        return self._gains

    @gains.setter
    def gains(self, gains: AttitudeGains) -> None:
        """New gains from the next update on; the states (p, eta_hat, D_hat) are kept."""
        self._gains = gains
        g, m = gains, self._model
        # every constant of eqs. (29)-(36) as one flat tuple: the 1 kHz update unpacks it into
        # locals at once instead of indexing gain and model tuples per axis
        self._k = (*g.Lambda, *g.k_s, *g.l_Omega, *g.gamma_eta, *g.sigma_eta, 1.0 / g.epsilon,
                   g.eta_max, g.disturbance_max, *m.A1, *m.A2, *m.A3, *m.B)

    def reset(self) -> None:
        self._clock = Clock()
        self.eta_hat: Vec3 = (0.0, 0.0, 0.0)
        self.p: Vec3 | None = None
        self.D_hat: Vec3 = (0.0, 0.0, 0.0)
        #: (s, e_Omega, tau_bar) of the last update, for internals()
        self._last: tuple[Vec3, Vec3, Vec3] | None = None

    def update(
        self, t: float, measurement: AttitudeMeasurement, reference: AttitudeReference
    ) -> TorqueCommand:
        """tau_bar (rad^2/s^2) for the attitude measured at vehicle time t (s)."""
        return TorqueCommand(self.tau_bar(t, measurement.euler, measurement.body_rates,
                                          measurement.rotor_rate_sum, reference.euler,
                                          reference.body_rates, reference.body_accel))

    def tau_bar(self, t: float, euler: Vec3, body_rates: Vec3, omega_r: float, euler_d: Vec3,
                rates_d: Vec3, accel_d: Vec3) -> Vec3:
        """:meth:`update` on plain values (what the onboard loop calls at 1 kHz), rad^2/s^2.

        Args:
            t: vehicle time, s.  euler: Theta = (phi, theta, psi), rad.  body_rates: Omega, body
            FLU, rad/s.  omega_r: rotor-speed sum of the gyroscopic term, rad/s.  euler_d,
            rates_d, accel_d: Theta_d (rad), Omega_d (rad/s), Omega_dot_d (rad/s^2).

        Written out per axis on local floats (the same arithmetic, in the same order, as
        :func:`sliding_terms` and :meth:`NominalModelTerms.nominal_torque`; the tests check
        that this law with its observer and bound switched off is exactly eq. (32)).
        """
        phi, theta, psi = euler
        ox, oy, oz = body_rates
        phi_d, theta_d, psi_d = euler_d
        oxd, oyd, ozd = rates_d
        axd, ayd, azd = accel_d
        if not math.isfinite(phi + theta + psi + ox + oy + oz + omega_r + phi_d + theta_d + psi_d
                             + oxd + oyd + ozd + axd + ayd + azd):
            reject_attitude_inputs(euler, body_rates, omega_r, euler_d, rates_d, accel_d)
        dt = self._clock.advance(t)
        (L1, L2, L3, ks1, ks2, ks3, l1, l2, l3, ge1, ge2, ge3, se1, se2, se3, inv_eps, eta_max, lim,
         A11, A12, A13, A21, A22, A23, A31, A32, A33, B1, B2, B3) = self._k

        # e_Omega, T(Theta) e_Omega (eq. 2) and s (eq. 29); the yaw error wrapped to [-pi, pi)
        ex, ey, ez = ox - oxd, oy - oyd, oz - ozd
        sp, cp = math.sin(phi), math.cos(phi)
        tt, sec = math.tan(theta), 1.0 / math.cos(theta)
        Te1 = ex + sp * tt * ey + cp * tt * ez
        Te2 = cp * ey - sp * ez
        Te3 = sp * sec * ey + cp * sec * ez
        s1 = L1 * (phi - phi_d) + ex
        s2 = L2 * (theta - theta_d) + ey
        s3 = L3 * ((psi - psi_d + _PI) % _TWO_PI - _PI) + ez
        th1, th2, th3 = math.tanh(s1 * inv_eps), math.tanh(s2 * inv_eps), math.tanh(s3 * inv_eps)

        eta1, eta2, eta3 = self.eta_hat
        if self.p is None:
            p1, p2, p3 = -l1 * ex, -l2 * ey, -l3 * ez                   # D_hat(0) = 0
        else:
            p1, p2, p3 = self.p
            if dt > 0.0:
                # eq. (35)'s p_dot uses eta_hat before this step's eq. (34) update
                p1 += dt * (-l1 * (-ks1 * s1 - L1 * Te1 - th1 * eta1))                   # (35)
                p2 += dt * (-l2 * (-ks2 * s2 - L2 * Te2 - th2 * eta2))
                p3 += dt * (-l3 * (-ks3 * s3 - L3 * Te3 - th3 * eta3))
                e1 = eta1 + dt * (ge1 * (th1 * s1 - se1 * eta1))                         # (34)
                e2 = eta2 + dt * (ge2 * (th2 * s2 - se2 * eta2))
                e3 = eta3 + dt * (ge3 * (th3 * s3 - se3 * eta3))
                eta1 = 0.0 if e1 < 0.0 else (eta_max if e1 > eta_max else e1)
                eta2 = 0.0 if e2 < 0.0 else (eta_max if e2 > eta_max else e2)
                eta3 = 0.0 if e3 < 0.0 else (eta_max if e3 > eta_max else e3)
                self.eta_hat = (eta1, eta2, eta3)
        # D_hat = p + l_Omega e_Omega (35), bounded by moving p
        d1, d2, d3 = p1 + l1 * ex, p2 + l2 * ey, p3 + l3 * ez
        if d1 > lim or d1 < -lim:
            d1 = lim if d1 > 0 else -lim
            p1 = d1 - l1 * ex
        if d2 > lim or d2 < -lim:
            d2 = lim if d2 > 0 else -lim
            p2 = d2 - l2 * ey
        if d3 > lim or d3 < -lim:
            d3 = lim if d3 > 0 else -lim
            p3 = d3 - l3 * ez
        self.p = (p1, p2, p3)
        self.D_hat = (d1, d2, d3)

        # tau_bar = tau_N (32) + tau_RA (36), with phi_1 = (oy oz, ox oz, ox oy),
        # phi_2 = omega_r (-oy, ox, 0), phi_3 = -Omega
        tau = (
            (-ks1 * s1 - L1 * Te1 - A11 * (oy * oz) - A21 * (-oy * omega_r) - A31 * -ox + axd) / B1
            + (-th1 * eta1 - d1) / B1,
            (-ks2 * s2 - L2 * Te2 - A12 * (ox * oz) - A22 * (ox * omega_r) - A32 * -oy + ayd) / B2
            + (-th2 * eta2 - d2) / B2,
            (-ks3 * s3 - L3 * Te3 - A13 * (ox * oy) - A23 * 0.0 - A33 * -oz + azd) / B3
            + (-th3 * eta3 - d3) / B3,
        )
        self._last = ((s1, s2, s3), (ex, ey, ez), tau)
        return tau

    def internals(self) -> dict[str, Signal]:
        """s, e_omega, D_hat (rad/s^2), eta_hat (rad/s^2), tau_bar (last update; empty before)."""
        if self._last is None:
            return {}
        s, e_omega, tau = self._last
        return {"s": s, "e_omega": e_omega, "D_hat": self.D_hat, "eta_hat": self.eta_hat,
                "tau_bar": tau}


_PI = math.pi
_TWO_PI = 2.0 * math.pi
