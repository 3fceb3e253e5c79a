"""Rotation helpers in quadii's internal frames (world ENU, body FLU), pure floats.

Euler angles are the paper's Z-Y-X set (phi roll, theta pitch, psi yaw) with
``R = Rz(psi) Ry(theta) Rx(phi)`` as printed under eq. (1); quaternions are
(w, x, y, z), body -> world. Frame *changes* (ENU <-> NED) are not here: they
live only in :mod:`link.frames`.

The ``*_jit`` names are the same functions compiled for the vehicle loop (:mod:`quadii.jit`);
the plain names stay interpreted for callers outside that loop.
"""

from __future__ import annotations

import math

# defined with the frame conversions (the link stands alone), re-exported here
from link.frames import wrap_pi as wrap_pi
from quadii.jit import jit
from quadii.types import Quat, Vec3


def quat_from_euler(phi: float, theta: float, psi: float) -> Quat:
    """Quaternion of R = Rz(psi) Ry(theta) Rx(phi) (eq. 1), rad -> (w, x, y, z)."""
    cr, sr = math.cos(0.5 * phi), math.sin(0.5 * phi)
    cp, sp = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cy, sy = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_from_quat(q: Quat) -> Vec3:
    """(phi, theta, psi) in rad of a unit quaternion, inverse of :func:`quat_from_euler`."""
    w, x, y, z = q
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    theta = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    psi = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (phi, theta, psi)


def quat_multiply(a: Quat, b: Quat) -> Quat:
    """Hamilton product a * b."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_conjugate(q: Quat) -> Quat:
    return (q[0], -q[1], -q[2], -q[3])


def quat_normalize(q: Quat) -> Quat:
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not n > 0.0 or not math.isfinite(n):
        raise ValueError(f"cannot normalize quaternion {q}: expected a finite, non-zero quaternion")
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def quat_rotate(q: Quat, v: Vec3) -> Vec3:
    """R(q) v: a body vector expressed in the world frame."""
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 * (q_vec x v); v' = v + w t + q_vec x t
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (
        vx + w * tx + (y * tz - z * ty),
        vy + w * ty + (z * tx - x * tz),
        vz + w * tz + (x * ty - y * tx),
    )


def body_z_axis(q: Quat) -> Vec3:
    """R(q) e3, the body z axis in the world frame (third column of R)."""
    w, x, y, z = q
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))


def euler_rates(phi: float, theta: float, body_rates: Vec3) -> Vec3:
    """Theta_dot = T(Theta) Omega (eq. 2), rad/s."""
    ox, oy, oz = body_rates
    sp, cp = math.sin(phi), math.cos(phi)
    tt, sec = math.tan(theta), 1.0 / math.cos(theta)
    return (ox + (sp * oy + cp * oz) * tt, cp * oy - sp * oz, (sp * oy + cp * oz) * sec)


def body_rates_from_euler_rates(phi: float, theta: float, euler_rates: Vec3) -> Vec3:
    """Omega = T(Theta)^-1 Theta_dot (inverse of eq. 2), rad/s."""
    dphi, dtheta, dpsi = euler_rates
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    return (dphi - st * dpsi, cp * dtheta + sp * ct * dpsi, -sp * dtheta + cp * ct * dpsi)


wrap_pi_jit = jit(wrap_pi)
quat_from_euler_jit = jit(quat_from_euler)
euler_from_quat_jit = jit(euler_from_quat)
euler_rates_jit = jit(euler_rates)
body_rates_from_euler_rates_jit = jit(body_rates_from_euler_rates)
quat_multiply_jit = jit(quat_multiply)
quat_conjugate_jit = jit(quat_conjugate)
quat_rotate_jit = jit(quat_rotate)
body_z_axis_jit = jit(body_z_axis)
