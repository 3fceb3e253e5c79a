"""Typed values passed between quadii's parts.

Frames (REP 103, the paper's z-up convention): world **ENU** (x east, y north,
z up), body **FLU** (x forward, y left, z up). Quaternions are ``(w, x, y, z)``
and rotate body vectors into the world frame. Euler angles are the paper's
Z-Y-X set ``(phi, theta, psi)``: ``R = Rz(psi) Ry(theta) Rx(phi)``, eq. (1).
MAVLink's NED/FRD never appear here; :mod:`link.frames` converts at the wire.

Hot paths use plain tuples of floats rather than numpy arrays: the control laws run
once per telemetry sample on 3-vectors, where numpy's per-call overhead dominates
(the figure is in docs/benchmarks.md).
"""

from __future__ import annotations

from dataclasses import dataclass

# The wire-facing types are the link's (it stands alone); quadii's code imports them from here.
from link.types import IDENTITY_QUAT, ZERO3, AttitudeThrustSetpoint, Quat, Vec3

__all__ = ["IDENTITY_QUAT", "ZERO3", "AttitudeThrustSetpoint", "Quat", "ReferenceSample", "Vec3", "VehicleState"]


@dataclass(frozen=True, slots=True)
class VehicleState:
    """What the ground knows of the vehicle at vehicle time ``t``.

    Attributes:
        t: vehicle time of the measurement, s (from telemetry timestamps).
        position: world ENU position, m.
        velocity: world ENU velocity, m/s.
        attitude: body FLU -> world ENU quaternion (w, x, y, z).
        body_rates: body FLU angular velocity, rad/s.
    """

    t: float
    position: Vec3
    velocity: Vec3
    attitude: Quat = IDENTITY_QUAT
    body_rates: Vec3 = ZERO3


@dataclass(frozen=True, slots=True)
class ReferenceSample:
    """The desired trajectory and its derivatives at time ``t`` (Assumption 2, up to order 3).

    Attributes:
        t: trajectory time, s.
        position, velocity, acceleration, jerk: world ENU, m, m/s, m/s^2, m/s^3.
        yaw, yaw_rate, yaw_accel: psi_d and its derivatives, rad, rad/s, rad/s^2
            (yaw about world z-up, counter-clockwise from east).
    """

    t: float
    position: Vec3
    velocity: Vec3 = ZERO3
    acceleration: Vec3 = ZERO3
    jerk: Vec3 = ZERO3
    yaw: float = 0.0
    yaw_rate: float = 0.0
    yaw_accel: float = 0.0
