"""PX4's multicopter attitude and rate controller as a third onboard law (``--attitude-law px4``).

The structure of PX4's mc_att_control (AttitudeControl) and mc_rate_control (RateControl),
written for quadii's frames (body FLU, world ENU; PX4's own are FRD/NED, but every step
below is frame-covariant) and run at the onboard rate:

1. **Tilt limit**: the attitude setpoint q_d is split into a tilt (the shortest rotation of
   the world z axis onto the desired thrust axis) and a heading; a tilt beyond
   ``tilt_max`` is reduced to it.
2. **Attitude error with yaw weighting**: the reduced setpoint q_red turns the measured
   thrust axis onto the desired one by the shortest arc (roll and pitch first); the rest of
   the rotation to q_d, a rotation about the thrust axis, is scaled by ``yaw_weight``. The
   error is e_q = 2 Im(q^-1 q_d') (the quaternion's vector part, sign-canonical).
3. **P on attitude**: Omega_sp = K_att e_q (the yaw gain divided by the yaw weight, as PX4
   does), plus the setpoint's body-rate feed-forward Omega_d rotated from the setpoint's body
   frame into the measured one, then limited per axis to ``rate_limit``.
4. **PID on the body rates**: u = K_P (Omega_sp - Omega) + I - K_D dOmega/dt + K_FF Omega_sp,
   with D on the *measured* rate's derivative (low-passed), the integral scaled down for large
   rate errors, held where the mixer saturated the axis in that direction (anti-windup),
   clamped to ``integral_limit`` and held while the thrust setpoint says landed.
5. **Normalized torque**: u is clipped to [-1, 1] per axis and becomes tau_bar = u
   ``torque_scale`` for the onboard mixer (:func:`quadii.model.mixer.fit_to_limits`: roll and
   pitch first, then the collective, yaw given up first, as PX4's mixer desaturation does),
   with the normalized thrust scaled like the other laws'.

The law's state lives in the LAW_STATE record (:mod:`quadii.control.attitude_law`):
``integral``, ``rate_prev``, ``accel`` (the filtered derivative), ``sat_pos``/``sat_neg``
(the mixer's saturation of the last step, set by :func:`saturation_flags`), ``rate_sp``, and
``s``/``e_omega``/``tau_bar`` hold e_q, the rate error and the output of the last update.
"""

from __future__ import annotations

import math
from typing import Any

from quadii.control.attitude_law import (
    BAD_INPUT,
    LAW_PX4,
    OK,
    AttitudeLaw,
    LawConstants,
    R,
    clock_step,
    record_last,
)
from quadii.control.base import Signal
from quadii.control.px4_gains import Px4Constants, Px4Gains
from quadii.jit import jit
from quadii.model.mixer import unmix
from quadii.records import vector
from quadii.rotation import (
    body_z_axis_jit,
    quat_conjugate_jit,
    quat_from_euler_jit,
    quat_multiply_jit,
    quat_rotate_jit,
)
from quadii.types import Quat, Vec3

Rotor4 = tuple[float, float, float, float]


@jit
def _normalized(q: Quat) -> Quat:
    """q / |q|; all NaN for a zero quaternion (the output check then rejects the step)."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not n > 0.0:
        return (math.nan, math.nan, math.nan, math.nan)
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


@jit
def _canonical(q: Quat) -> Quat:
    """q or -q, whichever has w >= 0 (the same rotation, the shorter way)."""
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


@jit
def shortest_arc(a: Vec3, b: Vec3) -> Quat:
    """The unit quaternion of the shortest rotation taking direction a onto direction b."""
    cx, cy, cz = a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]
    d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    if math.sqrt(cx * cx + cy * cy + cz * cz) < 1e-5 and d < 0.0:
        # opposite directions: half a turn about any axis perpendicular to a
        ax, ay, az = abs(a[0]), abs(a[1]), abs(a[2])
        if ax < ay:
            v = (0.0, -a[2], a[1]) if ax < az else (-a[1], a[0], 0.0)
        else:
            v = (a[2], 0.0, -a[0]) if ay < az else (-a[1], a[0], 0.0)
        n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        return (0.0, v[0] / n, v[1] / n, v[2] / n)
    w = d + math.sqrt((a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) * (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]))
    return _normalized((w, cx, cy, cz))


@jit
def tilt_limited(qd: Quat, tilt_max: float) -> Quat:
    """qd with its tilt (the angle of its thrust axis from the world z axis) at most tilt_max."""
    tilt = shortest_arc((0.0, 0.0, 1.0), body_z_axis_jit(qd))
    angle = 2.0 * math.acos(min(max(tilt[0], -1.0), 1.0))
    if angle <= tilt_max:
        return qd
    heading = quat_multiply_jit(quat_conjugate_jit(tilt), qd)
    s = math.sin(0.5 * angle)
    k = math.sin(0.5 * tilt_max) / s
    reduced = (math.cos(0.5 * tilt_max), tilt[1] * k, tilt[2] * k, tilt[3] * k)
    return _normalized(quat_multiply_jit(reduced, heading))


@jit
def attitude_error(q: Quat, qd: Quat, yaw_weight: float) -> Vec3:
    """e_q = 2 Im(q^-1 q_d'), q_d' the setpoint with its yaw part scaled by ``yaw_weight``."""
    red = shortest_arc(body_z_axis_jit(q), body_z_axis_jit(qd))
    if abs(red[1]) > 1.0 - 1e-5 or abs(red[2]) > 1.0 - 1e-5:
        red = qd                 # thrust axes opposite: the full attitude, the yaw comes with it
    else:
        red = quat_multiply_jit(red, q)        # a world-frame tilt applied to q
    dyaw = _canonical(quat_multiply_jit(quat_conjugate_jit(red), qd))
    w, z = min(max(dyaw[0], -1.0), 1.0), min(max(dyaw[3], -1.0), 1.0)
    qd_w = quat_multiply_jit(red, (math.cos(yaw_weight * math.acos(w)), 0.0, 0.0,
                                   math.sin(yaw_weight * math.asin(z))))
    qe = _canonical(quat_multiply_jit(quat_conjugate_jit(q), qd_w))
    return (2.0 * qe[1], 2.0 * qe[2], 2.0 * qe[3])


@jit
def rate_setpoint(c: Px4Constants, q: Quat, qd: Quat, rates_d: Vec3) -> tuple[Vec3, Vec3]:
    """(Omega_sp in rad/s, e_q): steps 1-3 of the module docstring."""
    qd = tilt_limited(qd, c.tilt_max)
    e = attitude_error(q, qd, c.yaw_weight)
    ff = quat_rotate_jit(quat_multiply_jit(quat_conjugate_jit(q), qd), rates_d)
    sp = (min(max(c.attitude_p[0] * e[0] + ff[0], -c.rate_limit[0]), c.rate_limit[0]),
          min(max(c.attitude_p[1] * e[1] + ff[1], -c.rate_limit[1]), c.rate_limit[1]),
          min(max(c.attitude_p[2] * e[2] + ff[2], -c.rate_limit[2]), c.rate_limit[2]))
    return sp, e


@jit
def _rate_axis(c: Px4Constants, st: R, i: int, dt: float, rate: float, sp: float, hold: bool) -> float:
    """Step 4 on axis i: the normalized torque; the integral, filter and rate memory in ``st``."""
    if dt > 0.0:
        a = (rate - st.rate_prev[i]) / dt
        st.accel[i] += dt / (dt + c.dgyro_tau) * (a - st.accel[i])      # first-order low-pass
    st.rate_prev[i] = rate
    err = sp - rate
    u: float = c.rate_p[i] * err + st.integral[i] - c.rate_d[i] * st.accel[i] + c.rate_ff[i] * sp
    if dt > 0.0 and not hold:
        e = min(err, 0.0) if st.sat_pos[i] != 0.0 else err              # anti-windup: not further
        e = max(e, 0.0) if st.sat_neg[i] != 0.0 else e                  # into the saturation
        f = e / math.radians(400.0)
        factor = max(0.0, 1.0 - f * f)                                    # less I for large errors
        new = st.integral[i] + factor * c.rate_i[i] * e * dt
        if math.isfinite(new):
            st.integral[i] = min(max(new, -c.integral_limit[i]), c.integral_limit[i])
    return min(max(u, -1.0), 1.0)


@jit
def px4_update(c: Px4Constants, st: R, t: float, q: Quat, rates: Vec3, qd: Quat, rates_d: Vec3,
               thrust: float) -> tuple[int, Vec3]:
    """(status, tau_bar in rad^2/s^2) of the PX4-style law at time t (s) on the LAW_STATE
    record ``st`` (as ``rec[0]``): q, rates the estimate (body FLU -> world ENU; rad/s), qd and
    rates_d the setpoint's attitude and body-rate feed-forward, thrust its normalized thrust."""
    total = (q[0] + q[1] + q[2] + q[3] + rates[0] + rates[1] + rates[2] + qd[0] + qd[1] + qd[2] + qd[3]
             + rates_d[0] + rates_d[1] + rates_d[2] + thrust)
    if not math.isfinite(total):
        return BAD_INPUT, (0.0, 0.0, 0.0)
    status, dt = clock_step(st, t)
    if status != OK:
        return status, (0.0, 0.0, 0.0)
    sp, e = rate_setpoint(c, _normalized(q), _normalized(qd), rates_d)
    hold = thrust < c.landed_thrust
    u = (_rate_axis(c, st, 0, dt, rates[0], sp[0], hold), _rate_axis(c, st, 1, dt, rates[1], sp[1], hold),
         _rate_axis(c, st, 2, dt, rates[2], sp[2], hold))
    for i in range(3):
        st.rate_sp[i] = sp[i]
    tau = (u[0] * c.torque_scale[0], u[1] * c.torque_scale[1], u[2] * c.torque_scale[2])
    record_last(st, e, (sp[0] - rates[0], sp[1] - rates[1], sp[2] - rates[2]), tau)
    return OK, tau


@jit
def saturation_flags(st: R, tau: Vec3, w: Rotor4) -> None:
    """Which torque axes the mixer could not give in full (squared speeds w for demand tau):
    the rate integrators do not wind further that way at the next step."""
    got = unmix(w)[1]
    for i in range(3):
        tol = 1e-9 * (abs(tau[i]) + 1.0)
        st.sat_pos[i] = 1.0 if got[i] < tau[i] - tol else 0.0
        st.sat_neg[i] = 1.0 if got[i] > tau[i] + tol else 0.0


@jit
def px4_tau_bar(c: LawConstants, rec: Any, t: float, euler: Vec3, rates: Vec3, omega_r: float,
                euler_d: Vec3, rates_d: Vec3, accel_d: Vec3) -> tuple[int, Vec3]:
    """:func:`px4_update` on Euler angles and a record's ``data`` container (the Python API of
    every onboard law); airborne (thrust 1), omega_r and accel_d unused."""
    q = quat_from_euler_jit(euler[0], euler[1], euler[2])
    qd = quat_from_euler_jit(euler_d[0], euler_d[1], euler_d[2])
    return px4_update(c.px4, rec[0], t, q, rates, qd, rates_d, 1.0)


class Px4AttitudeController(AttitudeLaw):
    """PX4's attitude and rate controller structure, with gains for the Table 1 airframe.

    ``gains`` (the DO law's :class:`~quadii.control.gains.AttitudeGains`) are kept for the
    common interface and unused; the law's own are :attr:`px4_gains` (:class:`Px4Gains`).
    """

    name = "px4"
    kind = LAW_PX4
    _compiled = staticmethod(px4_tau_bar)

    def set_px4_gains(self, px4: Px4Gains) -> None:
        """New PX4-style gains from the next update on (the integrators are kept)."""
        self.px4_gains = px4
        self.gains = self.gains                 # rebuilds the constants

    def internals(self) -> dict[str, Signal]:
        """e_q (attitude error, rad), e_omega (rate error, rad/s), rate_sp (rad/s), integral
        (normalized torque), tau_bar (rad^2/s^2) of the last update (empty before the first)."""
        out = super().internals()
        if not out:
            return out
        x, y, z = vector(self.state, "rate_sp")
        i, j, k = vector(self.state, "integral")
        return {"e_q": out["s"], "e_omega": out["e_omega"], "rate_sp": (x, y, z), "integral": (i, j, k),
                "tau_bar": out["tau_bar"]}
