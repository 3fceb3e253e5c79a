"""From the position law's u to the attitude loop's setpoint: eq. (13), limits, Omega_d.

Erratum 7: ``u = f_bar R_d e3``, so the collective is ``f_bar = |u|`` and the
desired body z axis is ``u / |u|``. Then, with psi_d from the trajectory,

    phi_d   = asin(u_x s_psi - u_y c_psi)                              eq. (13)
    theta_d = atan2(u_x c_psi + u_y s_psi, u_z)

(the second is eq. (13)'s ``asin((u_x - s_phi s_psi)/(c_phi c_psi))`` rewritten
with atan2: the same angle for |theta| < pi/2, without the division by cos psi_d
that fails at psi_d = +-90 deg.)

Limits, in order: the vertical component is kept at least the minimum thrust
(the vehicle never commands itself upside down), the tilt is limited by
shrinking the horizontal part (height is kept first), and the collective is
limited to [thrust_min, thrust_max] of the full-throttle collective 4 w_max^2.

Erratum 8: the attitude error dynamics (28) need Omega_d consistent with
``Theta_dot_d = T(Theta_d) Omega_d``. Theta_dot_d is the filtered finite
difference of Theta_d between successive setpoints (psi_dot_d comes from the
trajectory exactly), and ``Omega_d = T(Theta_d)^-1 Theta_dot_d`` is sent as the
body-rate feed-forward of SET_ATTITUDE_TARGET. The onboard loop propagates
Theta_d with it between setpoints and takes Omega_dot_d = 0 (its disturbance
observer absorbs the residual, see :mod:`quadii.onboard`).
"""

from __future__ import annotations

import math

from quadii.control.base import Clock, require_finite
from quadii.control.gains import SetpointLimits
from quadii.jit import jitable
from quadii.model.params import VehicleParams
from quadii.rotation import body_rates_from_euler_rates, quat_from_euler, wrap_pi
from quadii.types import AttitudeThrustSetpoint, Vec3


@jitable
def map_u(uz_min: float, tan_tilt: float, f_min: float, f_max: float, tau: float, ux: float, uy: float,
          uz: float, yaw: float, dt: float, has_prev: bool, prev_phi: float, prev_theta: float,
          rate_phi: float, rate_theta: float) -> tuple[float, float, float, float, float, bool, bool]:
    """Eq. (13) with the limits and the Theta_dot_d filter, for u (world ENU, rad^2/s^2) and psi_d.

    Returns (phi_d, theta_d, the limited collective f_bar, the filtered phi_dot_d and theta_dot_d
    (rad/s), tilt limited, thrust limited). ``has_prev``: (prev_phi, prev_theta) are the previous
    setpoint's angles, ``dt`` s before. Shared by the mapper (interpreted) and the batched sweep
    (:mod:`quadii.sim.batch`); sqrt rather than hypot, which CPython and numba compute differently.
    """
    # keep the thrust pointing up with at least the minimum collective
    uz_eff = uz if uz >= uz_min else uz_min
    horizontal = math.sqrt(ux * ux + uy * uy)
    h_max = uz_eff * tan_tilt
    tilt_limited = horizontal > h_max or uz_eff != uz
    if horizontal > h_max:
        scale = h_max / horizontal
        ux, uy = ux * scale, uy * scale
    f_bar = math.sqrt(ux * ux + uy * uy + uz_eff * uz_eff)
    zx, zy, zz = ux / f_bar, uy / f_bar, uz_eff / f_bar    # desired body z axis R_d e3
    f_limited = f_min if f_bar < f_min else (f_max if f_bar > f_max else f_bar)
    thrust_limited = f_limited != f_bar
    sp, cp = math.sin(yaw), math.cos(yaw)
    s_phi = zx * sp - zy * cp
    phi_d = math.asin(-1.0 if s_phi < -1.0 else (1.0 if s_phi > 1.0 else s_phi))   # eq. (13)
    theta_d = math.atan2(zx * cp + zy * sp, zz)                   # eq. (13), atan2 form
    # Theta_dot_d: the filtered finite difference (erratum 8)
    if tau > 0.0 and has_prev and dt > 0.0:
        alpha = dt / (tau + dt)
        rate_phi += alpha * ((phi_d - prev_phi) / dt - rate_phi)
        rate_theta += alpha * ((theta_d - prev_theta) / dt - rate_theta)
    return phi_d, theta_d, f_limited, rate_phi, rate_theta, tilt_limited, thrust_limited



class ThrustAttitudeMapper:
    """u (world ENU, rad^2/s^2) + psi_d -> AttitudeThrustSetpoint, with limits and Omega_d.

    Args:
        nominal: nominal vehicle (for the normalized-thrust scale 4 w_max^2).
        limits: tilt and thrust limits, feed-forward filter.
    """

    def __init__(self, nominal: VehicleParams, limits: SetpointLimits) -> None:
        self.nominal = nominal
        self.limits = limits
        self._f_full = nominal.max_collective
        self._f_min = limits.thrust_min * self._f_full
        self._f_max = limits.thrust_max * self._f_full
        self._tan_tilt = math.tan(limits.tilt_max_rad)
        self._uz_min = self._f_min * math.cos(limits.tilt_max_rad)   # the least vertical u kept
        self.reset()

    @property
    def constants(self) -> tuple[float, float, float, float, float, float]:
        """(least vertical u kept, tan of the tilt limit, f_min, f_max, the Theta_dot_d filter's
        tau s, the full collective 4 w_max^2): the numbers :func:`map_u` takes, and the scale."""
        return (self._uz_min, self._tan_tilt, self._f_min, self._f_max, self.limits.rate_feedforward_filter_s,
                self._f_full)

    def reset(self) -> None:
        self._clock = Clock()
        self._prev_euler: tuple[float, float] | None = None
        self._rates = [0.0, 0.0]   # filtered phi_dot_d, theta_dot_d, rad/s
        self.tilt_limited = False
        self.thrust_limited = False

    def update(self, t: float, u: Vec3, yaw: float, yaw_rate: float = 0.0) -> AttitudeThrustSetpoint:
        """The setpoint for vehicle time t (s)."""
        require_finite("position-law output u", u, (yaw, yaw_rate))
        dt = self._clock.advance(t)
        tau = self.limits.rate_feedforward_filter_s
        prev = self._prev_euler
        phi_d, theta_d, f_limited, self._rates[0], self._rates[1], self.tilt_limited, self.thrust_limited = map_u(
            self._uz_min, self._tan_tilt, self._f_min, self._f_max, tau, u[0], u[1], u[2], yaw, dt,
            prev is not None, prev[0] if prev else 0.0, prev[1] if prev else 0.0, self._rates[0], self._rates[1])
        psi_d = wrap_pi(yaw)
        self._prev_euler = (phi_d, theta_d)
        # Omega_d = T(Theta_d)^-1 Theta_dot_d (erratum 8)
        if tau > 0.0:
            omega_d = body_rates_from_euler_rates(phi_d, theta_d,
                                                  (self._rates[0], self._rates[1], yaw_rate))
        else:
            omega_d = (0.0, 0.0, 0.0)
        return AttitudeThrustSetpoint(
            t=t,
            attitude=quat_from_euler(phi_d, theta_d, psi_d),
            body_rates=omega_d,
            thrust=f_limited / self._f_full,
            collective=f_limited,
        )
