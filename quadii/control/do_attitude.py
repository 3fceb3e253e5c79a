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


def check_attitude_inputs(m: AttitudeMeasurement, ref: AttitudeReference) -> None:
    """ControlError if any input is NaN or infinite (one isfinite on a sum: NaN and inf propagate).

    Written out on scalars because it runs at the onboard rate (1 kHz).
    """
    e, w, re, rw, ra = m.euler, m.body_rates, ref.euler, ref.body_rates, ref.body_accel
    total = (e[0] + e[1] + e[2] + w[0] + w[1] + w[2] + m.rotor_rate_sum + re[0] + re[1] + re[2]
             + rw[0] + rw[1] + rw[2] + ra[0] + ra[1] + ra[2])
    if not math.isfinite(total):
        require_finite("attitude measurement or reference", e, w, (m.rotor_rate_sum,), re, rw, ra)
        raise ControlError(f"non-finite attitude input {m}, {ref}: expected finite values")


def sliding_terms(Lambda: Vec3, m: AttitudeMeasurement, ref: AttitudeReference) -> tuple[Vec3, Vec3, Vec3]:
    """(e_Omega, T e_Omega, s) of eqs. (28)-(29) for one sample."""
    phi, theta, psi = m.euler
    e_theta = (phi - ref.euler[0], theta - ref.euler[1], wrap_pi(psi - ref.euler[2]))
    ex = m.body_rates[0] - ref.body_rates[0]
    ey = m.body_rates[1] - ref.body_rates[1]
    ez = m.body_rates[2] - ref.body_rates[2]
    sp, cp = math.sin(phi), math.cos(phi)
    tt, sec = math.tan(theta), 1.0 / math.cos(theta)
    T_e = (ex + sp * tt * ey + cp * tt * ez, cp * ey - sp * ez, sp * sec * ey + cp * sec * ez)  # eq. (2)
    e_omega = (ex, ey, ez)
    s = (Lambda[0] * e_theta[0] + ex, Lambda[1] * e_theta[1] + ey, Lambda[2] * e_theta[2] + ez)
    return e_omega, T_e, s


class DOAttitudeController:
    """The onboard DO-based robust adaptive attitude law of section III-B."""

    name = "do"

    def __init__(self, nominal: VehicleParams, gains: AttitudeGains) -> None:
        self.nominal = nominal
        self.gains = gains
        self._model = NominalModelTerms(nominal)
        self.reset()

    def reset(self) -> None:
        self._clock = Clock()
        self.eta_hat = [0.0, 0.0, 0.0]
        self.p: list[float] | None = None
        self.D_hat = [0.0, 0.0, 0.0]
        self._last_s: Vec3 = (0.0, 0.0, 0.0)
        self._last_e_omega: Vec3 = (0.0, 0.0, 0.0)
        self._last_tau: Vec3 | None = None

    def update(
        self, t: float, measurement: AttitudeMeasurement, reference: AttitudeReference
    ) -> TorqueCommand:
        """tau_bar (rad^2/s^2) for the attitude measured at vehicle time t (s)."""
        check_attitude_inputs(measurement, reference)
        dt = self._clock.advance(t)
        g = self.gains
        e_omega, T_e, s = sliding_terms(g.Lambda, measurement, reference)
        inv_eps = 1.0 / g.epsilon
        th = (math.tanh(s[0] * inv_eps), math.tanh(s[1] * inv_eps), math.tanh(s[2] * inv_eps))
        eta, l_omega, lim = self.eta_hat, g.l_Omega, g.disturbance_max
        if self.p is None:
            self.p = [-l_omega[0] * e_omega[0], -l_omega[1] * e_omega[1], -l_omega[2] * e_omega[2]]
            p = self.p                                                   # D_hat(0) = 0
        else:
            p = self.p
            if dt > 0.0:
                for i in (0, 1, 2):
                    eta_dot = g.gamma_eta[i] * (th[i] * s[i] - g.sigma_eta[i] * eta[i])      # (34)
                    p_dot = -l_omega[i] * (-g.k_s[i] * s[i] - g.Lambda[i] * T_e[i]
                                           - th[i] * eta[i])                                # (35)
                    e = eta[i] + dt * eta_dot
                    eta[i] = 0.0 if e < 0.0 else (g.eta_max if e > g.eta_max else e)
                    p[i] += dt * p_dot
        d_hat = self.D_hat
        for i in (0, 1, 2):
            d = p[i] + l_omega[i] * e_omega[i]                                               # (35)
            if d > lim or d < -lim:
                d = lim if d > 0 else -lim
                p[i] = d - l_omega[i] * e_omega[i]
            d_hat[i] = d
        tau_N = self._model.nominal_torque(g.k_s, g.Lambda, s, T_e, measurement.body_rates,
                                           measurement.rotor_rate_sum, reference.body_accel)
        B = self._model.B
        tau = (tau_N[0] + (-th[0] * eta[0] - d_hat[0]) / B[0],
               tau_N[1] + (-th[1] * eta[1] - d_hat[1]) / B[1],
               tau_N[2] + (-th[2] * eta[2] - d_hat[2]) / B[2])                               # (31), (36)
        self._last_s, self._last_e_omega, self._last_tau = s, e_omega, tau
        return TorqueCommand(tau)

    def internals(self) -> dict[str, Signal]:
        """s, e_omega, D_hat (rad/s^2), eta_hat (rad/s^2), tau_bar (last update; empty before)."""
        if self._last_tau is None:
            return {}
        return {"s": self._last_s, "e_omega": self._last_e_omega, "D_hat": tuple(self.D_hat),
                "eta_hat": tuple(self.eta_hat), "tau_bar": self._last_tau}
