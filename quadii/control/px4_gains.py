"""Gains of the PX4-style onboard law (:mod:`quadii.control.px4_attitude`), tuned for Table 1.

The structure and the parameter names follow PX4's mc_att_control / mc_rate_control
(``MC_ROLL_P``, ``MC_ROLLRATE_P``/``_I``/``_D``/``_FF``, ``MC_RR_INT_LIM``, ``MC_ROLLRATE_MAX``,
``MC_YAW_WEIGHT``). The values are our own for the paper's 34 g quadrotor (Table 1), whose
normalized torque u = 1 (tau_bar = 2 omega_max^2, see :attr:`Px4Constants.torque_scale`)
gives an angular acceleration of about G = 818 rad/s^2 in roll and pitch and only 26 rad/s^2
in yaw (c_d is 500 times smaller than b l):

* rate loop, roll and pitch: P = 0.08 (a crossover near P G = 65 rad/s), D = 0.001 on the
  filtered derivative of the measured rate (G D = 0.8: damping without amplifying gyro
  noise), I = 0.15 1/s, integrator limit 0.3; yaw: P = 1.0 (26 rad/s), I = 0.5, no D;
* attitude loop: P = 6.5 1/s in roll and pitch, 2.8 1/s in yaw with the yaw weight 0.4 of
  PX4's default (the tilt is corrected first), well below the rate loop;
* rate limits 220 deg/s (roll, pitch) and 200 deg/s (yaw), a 60 deg tilt limit, the
  D-term's derivative low-passed at 30 Hz; the integrators hold while the thrust setpoint is
  below 0.1 (PX4 holds them while landed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from quadii.types import Vec3


@dataclass(frozen=True, slots=True)
class Px4Gains:
    """PX4-style attitude (P) and rate (PID + feed-forward) gains, per axis (roll, pitch, yaw).

    Attributes:
        attitude_p: attitude error (rad) -> rate setpoint (rad/s), 1/s.
        yaw_weight: 0..1, how much of the yaw error the attitude loop corrects with the tilt.
        rate_p, rate_i, rate_d, rate_ff: rate error (rad/s) -> normalized torque; I in 1/s, D in s.
        integral_limit: |integral term| limit, normalized torque.
        rate_limit_radps: |rate setpoint| limit, rad/s.
        tilt_max_rad: largest tilt of the attitude setpoint, rad.
        dgyro_cutoff_hz: low-pass cutoff of the measured rate's derivative (the D input), Hz.
        landed_thrust: below this normalized thrust setpoint the integrators hold.
    """

    attitude_p: Vec3 = (6.5, 6.5, 2.8)
    yaw_weight: float = 0.4
    rate_p: Vec3 = (0.08, 0.08, 1.0)
    rate_i: Vec3 = (0.15, 0.15, 0.5)
    rate_d: Vec3 = (0.001, 0.001, 0.0)
    rate_ff: Vec3 = (0.0, 0.0, 0.0)
    integral_limit: Vec3 = (0.3, 0.3, 0.3)
    rate_limit_radps: Vec3 = (math.radians(220.0), math.radians(220.0), math.radians(200.0))
    tilt_max_rad: float = math.radians(60.0)
    dgyro_cutoff_hz: float = 30.0
    landed_thrust: float = 0.1


def _v3(v: tuple[float, ...]) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


class Px4Constants(NamedTuple):
    """:class:`Px4Gains` as the compiled law uses them; ``attitude_p`` has PX4's yaw gain
    divided by the yaw weight (the weight rescales the yaw error), ``dgyro_tau`` is the
    derivative filter's time constant 1/(2 pi f_c) s and ``torque_scale`` the tau_bar
    (rad^2/s^2) of a normalized torque of 1 on each axis: 2 omega_max^2 of the nominal vehicle
    (two rotors at full speed and two stopped)."""

    attitude_p: Vec3
    yaw_weight: float
    rate_p: Vec3
    rate_i: Vec3
    rate_d: Vec3
    rate_ff: Vec3
    integral_limit: Vec3
    rate_limit: Vec3
    tilt_max: float
    dgyro_tau: float
    landed_thrust: float
    torque_scale: Vec3

    @classmethod
    def of(cls, g: Px4Gains, omega_max_radps: float) -> Px4Constants:
        w = min(max(float(g.yaw_weight), 0.0), 1.0)
        p = _v3(g.attitude_p)
        yaw_p = p[2] / w if w > 1e-4 else p[2]
        full = 2.0 * float(omega_max_radps) ** 2
        return cls((p[0], p[1], yaw_p), w, _v3(g.rate_p), _v3(g.rate_i), _v3(g.rate_d), _v3(g.rate_ff),
                   _v3(g.integral_limit), _v3(g.rate_limit_radps), float(g.tilt_max_rad),
                   1.0 / (2.0 * math.pi * float(g.dgyro_cutoff_hz)), float(g.landed_thrust),
                   (full, full, full))
