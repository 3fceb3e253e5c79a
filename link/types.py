"""Typed values the link exchanges with its user.

Frames (REP 103, the paper's z-up convention): world **ENU** (x east, y north,
z up), body **FLU** (x forward, y left, z up). Quaternions are ``(w, x, y, z)``
and rotate body vectors into the world frame. MAVLink's NED/FRD never appear
here; :mod:`link.frames` converts at the wire. quadii re-exports these from
:mod:`quadii.types`.

Plain tuples of floats rather than numpy arrays: for 3-vectors CPython
arithmetic on floats is faster than small-array numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["IDENTITY_QUAT", "ZERO3", "AttitudeThrustSetpoint", "Quat", "Vec3"]

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

ZERO3: Vec3 = (0.0, 0.0, 0.0)
IDENTITY_QUAT: Quat = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class AttitudeThrustSetpoint:
    """What the ground sends the onboard attitude loop (SET_ATTITUDE_TARGET, in internal frames).

    Attributes:
        t: vehicle time this setpoint was computed for, s.
        attitude: desired body FLU -> world ENU quaternion (w, x, y, z).
        body_rates: desired body rates Omega_d (FLU, rad/s), the feed-forward of erratum 8.
        thrust: normalized collective thrust, 0..1 (the vehicle model maps f_bar to it).
        collective: the collective input f_bar = sum of omega_i^2, rad^2/s^2 (eq. 10).
    """

    t: float
    attitude: Quat
    body_rates: Vec3
    thrust: float
    collective: float
