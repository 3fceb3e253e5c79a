"""Payload builders: quadii's typed values -> flight log messages (plain dicts).

Pure functions, no I/O: they make the payload of each topic from the values the flight
code already has, so field names and units stay those of :mod:`quadii.flightlog.topics`.
Times ``t_s`` are vehicle times, s; ``stamp_ns`` (Foxglove timestamps) is the ground wall
clock, ns since the Unix epoch (use the message's ``log_time``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from link.messages import ExtendedSysState, Heartbeat, LandedState, StatusText, SysStatus
from quadii.rotation import euler_from_quat, quat_from_euler
from quadii.types import AttitudeThrustSetpoint, Quat, ReferenceSample, Vec3, VehicleState

__all__ = [
    "attitude",
    "attitude_target",
    "controller",
    "extended_sys_state",
    "failsafe",
    "foxglove_time",
    "frame_transform",
    "heartbeat",
    "local_position",
    "onboard_estimates",
    "phase",
    "pose_in_frame",
    "poses_in_frame",
    "reference",
    "reference_pose",
    "setpoint",
    "state_messages",
    "statustext",
    "sys_status",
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


def _pose(position: Vec3, q_wxyz: Quat) -> Payload:
    w, x, y, z = q_wxyz
    return {"position": {"x": position[0], "y": position[1], "z": position[2]},
            "orientation": {"x": x, "y": y, "z": z, "w": w}}


#: the body frame's name in ``/vehicle/tf`` (child of ``world``)
BODY_FRAME = "base_link"


def frame_transform(stamp_ns: int, position: Vec3, q_wxyz: Quat, parent: str = "world",
                    child: str = BODY_FRAME) -> Payload:
    """``foxglove.FrameTransform`` (``/vehicle/tf``): the body frame (FLU) in the world (ENU), m.

    Foxglove's transform maps the child's coordinates into the parent's: the translation is the
    body origin in world ENU, the rotation body FLU -> world ENU (the attitude quaternion).
    """
    w, x, y, z = q_wxyz
    return {
        "timestamp": foxglove_time(stamp_ns),
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": {"x": position[0], "y": position[1], "z": position[2]},
        "rotation": {"x": x, "y": y, "z": z, "w": w},
    }


def poses_in_frame(stamp_ns: int, poses: list[tuple[Vec3, Quat]], frame_id: str = "world") -> Payload:
    """``foxglove.PosesInFrame`` (``/vehicle/path``): poses in world ENU (m), oldest first."""
    return {"timestamp": foxglove_time(stamp_ns), "frame_id": frame_id,
            "poses": [_pose(p, q) for p, q in poses]}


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


# ---------------------------------------------------------------- vehicle messages
# One builder per MAVLink message logged under /vehicle/*: the flight recorder (live) and
# the log importer (tlog, ULog) both write these, so the payloads cannot drift apart.


def heartbeat(m: Heartbeat, sysid: int, compid: int, mode: str) -> Payload:
    """``/vehicle/heartbeat``: the raw fields, armed, and the mode name the caller decoded."""
    return {"sysid": sysid, "compid": compid, "type": m.type, "autopilot": m.autopilot, "base_mode": m.base_mode,
            "custom_mode": m.custom_mode, "system_status": m.system_status, "mavlink_version": m.mavlink_version,
            "armed": m.armed, "mode": mode}


def statustext(m: StatusText, sysid: int, compid: int) -> Payload:
    """``/vehicle/statustext``: severity (number and name) and the text."""
    return {"sysid": sysid, "compid": compid, "severity": m.severity, "severity_name": m.severity_name,
            "text": m.text}


def sys_status(m: SysStatus) -> Payload:
    """``/vehicle/sys_status``: battery (V, A, %), load, link drop rate and errors, sensor bits."""
    return {"battery_voltage_v": m.battery_voltage, "battery_current_a": m.battery_current,
            "battery_remaining_pct": m.battery_remaining, "load": m.load, "drop_rate_comm": m.drop_rate_comm,
            "errors_comm": m.errors_comm, "sensors_present": m.sensors_present,
            "sensors_enabled": m.sensors_enabled, "sensors_health": m.sensors_health}


def extended_sys_state(m: ExtendedSysState) -> Payload:
    """``/vehicle/extended_sys_state``: landed state (number and name) and VTOL state."""
    try:
        name = LandedState(m.landed_state).name
    except ValueError:
        name = f"UNKNOWN_{m.landed_state}"
    return {"landed_state": m.landed_state, "landed_state_name": name, "vtol_state": m.vtol_state}


def attitude_target(t_s: float | None, q_wxyz: Quat, body_rates: Vec3, thrust: float, type_mask: int, *,
                    euler: bool = True) -> Payload:
    """``/vehicle/attitude_target``: the setpoint the vehicle says it tracks (ENU/FLU, rad/s, 0..1)."""
    out: Payload = {"t_s": t_s, "q_wxyz": q_wxyz}
    if euler:
        out["euler_rad"] = euler_from_quat(q_wxyz)
    out.update(body_rates_radps=body_rates, thrust=thrust, type_mask=type_mask)
    return out


def onboard_estimates(t_s: float | None, d_hat: Vec3 | None, eta_hat: Vec3 | None) -> Payload:
    """``/vehicle/onboard_estimates``: the simulator's latest disturbance estimate and bound; one
    not received yet is left out (the schema has no null for them)."""
    out: Payload = {"t_s": t_s}
    if d_hat is not None:
        out["d_hat"] = d_hat
    if eta_hat is not None:
        out["eta_hat"] = eta_hat
    return out

