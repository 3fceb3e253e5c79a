"""The one place where MAVLink's NED/FRD frames meet quadii's ENU/FLU frames.

Inside quadii (REP 103, the paper's z-up convention):

* world **ENU**: x east, y north, z up;
* body **FLU**: x forward, y left, z up;
* quaternions ``(w, x, y, z)`` rotating body vectors into the world frame;
* Euler angles Z-Y-X ``(phi, theta, psi)`` with ``R = Rz(psi) Ry(theta) Rx(phi)``.

On the wire (MAVLink common.xml, ``MAV_FRAME_LOCAL_NED`` / ``MAV_FRAME_BODY_FRD``):

* world **NED**: x north, y east, z down;
* body **FRD**: x forward, y right, z down;
* quaternions ``(w, x, y, z)`` rotating FRD vectors into NED (MAVLink calls this
  "from LOCAL_NED to BODY_FRD", meaning the attitude of the body in the NED frame);
* Euler angles roll/pitch/yaw with the same Z-Y-X composition.

The two frame changes are both proper rotations by 180 degrees, so each is its own
inverse, and every function here is an involution:

* ``C = C_ENU<-NED`` swaps x and y and flips z: 180 deg about (1, 1, 0)/sqrt(2),
  quaternion ``(0, s, s, 0)`` with ``s = sqrt(2)/2``; note ``C = Rz(pi/2) Rx(pi)``.
* ``B = C_FRD<-FLU = C_FLU<-FRD`` flips y and z: 180 deg about x, quaternion
  ``(0, 1, 0, 0)``.

A body->world rotation changes as ``R_enu_flu = C R_ned_frd B``, the quaternion as
``q_enu_flu = q_C (x) q_ned_frd (x) q_B``. Multiplying the constants out gives the closed
form used below, written with the overall sign chosen so that level-and-north maps to
``(s, 0, 0, s)`` (q and -q are the same rotation).

For Euler angles, ``B Rz(psi) B = Rz(-psi)``, ``B Ry(theta) B = Ry(-theta)`` and
``B Rx(phi) B = Rx(phi)``, hence with ``C = Rz(pi/2) B``::

    R_enu_flu = Rz(pi/2) B Rz(psi) Ry(theta) Rx(phi) B = Rz(pi/2 - psi) Ry(-theta) Rx(phi)

so ``(phi, theta, psi)_flu = (roll, -pitch, pi/2 - yaw)_frd``, yaw wrapped to [-pi, pi).
Roll keeps its sign (right wing down in FRD is left wing up in FLU, the same physical
rotation about the forward axis); a *nose-up* attitude has positive MAVLink pitch but
negative internal theta (positive rotation about y-left lowers the nose). The tests
check these against the quaternion path and against physical pictures.

Nothing here normalizes or validates: non-finite values pass through unchanged so a
consumer can see and reject them, and a conversion never raises.
"""

from __future__ import annotations

import math

from link.types import Quat, Vec3

__all__ = [
    "Q_ENU_FROM_NED",
    "Q_FLU_FROM_FRD",
    "enu_to_ned",
    "euler_enu_flu_to_ned_frd",
    "euler_ned_frd_to_enu_flu",
    "flu_to_frd",
    "frd_to_flu",
    "ned_to_enu",
    "quat_enu_flu_to_ned_frd",
    "quat_ned_frd_to_enu_flu",
    "wrap_pi",
]


def wrap_pi(angle: float) -> float:
    """Wrap an angle to [-pi, pi), rad (quadii re-exports it from :mod:`quadii.rotation`)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


_S = math.sqrt(0.5)

#: Quaternion of the world frame change NED -> ENU (and ENU -> NED, it is an involution).
Q_ENU_FROM_NED: Quat = (0.0, _S, _S, 0.0)
#: Quaternion of the body frame change FRD -> FLU (and FLU -> FRD).
Q_FLU_FROM_FRD: Quat = (0.0, 1.0, 0.0, 0.0)


def ned_to_enu(v: Vec3) -> Vec3:
    """A world vector (position m, velocity m/s, ...) from NED to ENU: (y, x, -z)."""
    return (v[1], v[0], -v[2])


def enu_to_ned(v: Vec3) -> Vec3:
    """A world vector from ENU to NED: (y, x, -z) (the same swap; it is an involution)."""
    return (v[1], v[0], -v[2])


def frd_to_flu(v: Vec3) -> Vec3:
    """A body vector (rates rad/s, accelerations, torques) from FRD to FLU: (x, -y, -z)."""
    return (v[0], -v[1], -v[2])


def flu_to_frd(v: Vec3) -> Vec3:
    """A body vector from FLU to FRD: (x, -y, -z)."""
    return (v[0], -v[1], -v[2])


def quat_ned_frd_to_enu_flu(q: Quat) -> Quat:
    """Attitude FRD->NED (MAVLink ``q``) to attitude FLU->ENU (quadii), (w, x, y, z).

    Closed form of ``Q_ENU_FROM_NED (x) q (x) Q_FLU_FROM_FRD`` (up to the sign of the
    whole quaternion): ``s * (w + z, x + y, x - y, w - z)``.
    """
    w, x, y, z = q
    return (_S * (w + z), _S * (x + y), _S * (x - y), _S * (w - z))


def quat_enu_flu_to_ned_frd(q: Quat) -> Quat:
    """Attitude FLU->ENU (quadii) to attitude FRD->NED (MAVLink ``q``), (w, x, y, z).

    The same map as :func:`quat_ned_frd_to_enu_flu`: applying it twice gives
    ``0.5 * (2w, 2x, 2y, 2z) = q`` exactly in real arithmetic.
    """
    w, x, y, z = q
    return (_S * (w + z), _S * (x + y), _S * (x - y), _S * (w - z))


def euler_ned_frd_to_enu_flu(roll: float, pitch: float, yaw: float) -> Vec3:
    """MAVLink roll, pitch, yaw (rad, FRD in NED) to quadii (phi, theta, psi) (rad, FLU in ENU).

    ``(roll, -pitch, wrap(pi/2 - yaw))``; see the module docstring for the derivation.
    """
    return (roll, -pitch, wrap_pi(0.5 * math.pi - yaw))


def euler_enu_flu_to_ned_frd(phi: float, theta: float, psi: float) -> Vec3:
    """quadii (phi, theta, psi) (rad, FLU in ENU) to MAVLink roll, pitch, yaw (rad, FRD in NED)."""
    return (phi, -theta, wrap_pi(0.5 * math.pi - psi))
