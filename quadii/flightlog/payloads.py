"""Payload builders: quadii's typed values -> flight log messages (plain dicts).

Pure functions, no I/O: they make the payload of each topic from the values the flight
code already has, so field names and units stay those of :mod:`quadii.flightlog.topics`.
Times ``t_s`` are vehicle times, s; ``stamp_ns`` (Foxglove timestamps) is the ground wall
clock, ns since the Unix epoch (use the message's ``log_time``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from quadii.rotation import euler_from_quat, quat_from_euler
from quadii.types import AttitudeThrustSetpoint, Quat, ReferenceSample, Vec3, VehicleState

__all__ = [
    "attitude",
    "controller",
    "failsafe",
    "foxglove_time",
    "local_position",
    "phase",
    "pose_in_frame",
    "reference",
    "reference_pose",
    "setpoint",
    "state_messages",
]

Payload = dict[str, Any]


def foxglove_time(stamp_ns: int) -> dict[str, int]:
    """``{"sec", "nsec"}`` of a time in ns since the Unix epoch (Foxglove's ``time``)."""
    return {"sec": stamp_ns // 1_000_000_000, "nsec": stamp_ns % 1_000_000_000}


def local_position(t_s: float | None, position: Vec3, velocity: Vec3) -> Payload:
    """``/vehicle/local_position``: world ENU position (m) and velocity (m/s) at vehicle time t_s."""
    return {"t_s": t_s, "position_m": position, "velocity_mps": velocity}


def attitude(t_s: float | None, q_wxyz: Quat, body_rates: Vec3, *, euler: bool = True) -> Payload:
    """``/vehicle/attitude``: quaternion (body FLU -> ENU), its Z-Y-X Euler angles (rad), rates (rad/s).

    ``euler=False``: without ``euler_rad`` (a compact log; readers derive it from ``q_wxyz``).
    """
    if not euler:
        return {"t_s": t_s, "q_wxyz": q_wxyz, "body_rates_radps": body_rates}
    return {"t_s": t_s, "q_wxyz": q_wxyz, "euler_rad": euler_from_quat(q_wxyz),
            "body_rates_radps": body_rates}


def pose_in_frame(stamp_ns: int, position: Vec3, q_wxyz: Quat, frame_id: str = "world") -> Payload:
    """``foxglove.PoseInFrame`` (``/vehicle/pose``, ``/ground/reference_pose``); world ENU, m."""
    w, x, y, z = q_wxyz
    return {
        "timestamp": foxglove_time(stamp_ns),
        "frame_id": frame_id,
        "pose": {"position": {"x": position[0], "y": position[1], "z": position[2]},
                 "orientation": {"x": x, "y": y, "z": z, "w": w}},
    }


def state_messages(state: VehicleState, stamp_ns: int) -> tuple[Payload, Payload, Payload]:
    """The ``/vehicle/local_position``, ``/vehicle/attitude`` and ``/vehicle/pose`` payloads of a state."""
    return (local_position(state.t, state.position, state.velocity),
            attitude(state.t, state.attitude, state.body_rates),
            pose_in_frame(stamp_ns, state.position, state.attitude))


def reference(ref: ReferenceSample) -> Payload:
    """``/ground/reference``: the trajectory sample (world ENU; m, m/s, m/s^2, m/s^3; rad, rad/s)."""
    return {"t_s": ref.t, "position_m": ref.position, "velocity_mps": ref.velocity,
            "acceleration_mps2": ref.acceleration, "jerk_mps3": ref.jerk, "yaw_rad": ref.yaw,
            "yaw_rate_radps": ref.yaw_rate}


def reference_pose(ref: ReferenceSample, stamp_ns: int) -> Payload:
    """``/ground/reference_pose``: the reference position with the yaw-only attitude."""
    return pose_in_frame(stamp_ns, ref.position, quat_from_euler(0.0, 0.0, ref.yaw))


def setpoint(sp: AttitudeThrustSetpoint, type_mask: int | None = None, *, euler: bool = True) -> Payload:
    """``/ground/setpoint``: attitude (FLU -> ENU), Euler (rad), Omega_d (rad/s), thrust 0..1, f_bar.

    ``euler=False``: without ``euler_rad`` (a compact log; readers derive it from ``q_wxyz``).
    """
    out: Payload = {"t_s": sp.t, "q_wxyz": sp.attitude}
    if euler:
        out["euler_rad"] = euler_from_quat(sp.attitude)
    out.update(body_rates_radps=sp.body_rates, thrust=sp.thrust, collective_rad2ps2=sp.collective)
    if type_mask is not None:
        out["type_mask"] = type_mask
    return out


def controller(t_s: float, law: str, internals: Mapping[str, Any]) -> Payload:
    """``/ground/controller``: a position law's ``internals()`` with its time and name."""
    return {"t_s": t_s, "law": law, **internals}


def phase(t_s: float | None, new: str, previous: str, reason: str = "") -> Payload:
    """``/ground/phase``: a phase change at vehicle time t_s."""
    out: Payload = {"t_s": t_s, "phase": new, "previous": previous}
    if reason:
        out["reason"] = reason
    return out


def failsafe(t_s: float | None, kind: str, reason: str, action: str) -> Payload:
    """``/ground/failsafe``: what happened (kind, reason) and what the ground did (action)."""
    return {"t_s": t_s, "kind": kind, "reason": reason, "action": action}
