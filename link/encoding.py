"""Typed encoding: link.messages (ENU/FLU) -> pymavlink messages of the pinned dialect (NED/FRD).

One function per typed message, building the dialect's generated message from the typed
dataclass with the frame conversions of :mod:`link.frames`; :class:`link.codec.MavlinkCodec`
packs it (CRC, sequence number, signature). Which function serves which type is the
catalogue's (:mod:`link.catalogue`). A value the wire cannot carry (a string too long)
raises :class:`link.wire.EncodeError`.
"""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import common as _dialect

from link.frames import enu_to_ned, euler_enu_flu_to_ned_frd, flu_to_frd, quat_enu_flu_to_ned_frd
from link.messages import (
    DEBUG_VECT_NAME_DOBS,
    DEBUG_VECT_NAME_ETA,
    AdaptiveBoundEstimate,
    Attitude,
    AttitudeQuaternion,
    AttitudeTarget,
    AutopilotVersion,
    CommandAck,
    CommandLong,
    DebugVect,
    DisturbanceEstimate,
    ExtendedSysState,
    GlobalPosition,
    GpsRaw,
    Heartbeat,
    HomePosition,
    LocalPosition,
    NamedValueFloat,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    RadioStatus,
    SetAttitudeTarget,
    SetMode,
    StatusText,
    SysStatus,
    Timesync,
)
from link.types import Vec3
from link.wire import EncodeError


def _ms(t: float) -> int:
    return round(t * 1000.0)


def _us(t: float) -> int:
    return round(t * 1_000_000.0)


def _chars(value: str, size: int, field: str) -> bytes:
    raw = value.encode("utf-8")
    if len(raw) > size:
        raise EncodeError(f"{field} {value!r} is {len(raw)} bytes: expected at most {size}")
    return raw


def heartbeat(m: Heartbeat) -> Any:
    return _dialect.MAVLink_heartbeat_message(
        m.type, m.autopilot, m.base_mode, m.custom_mode, m.system_status, m.mavlink_version
    )


def local_position(m: LocalPosition) -> Any:
    x, y, z = enu_to_ned(m.position)
    vx, vy, vz = enu_to_ned(m.velocity)
    return _dialect.MAVLink_local_position_ned_message(_ms(m.t), x, y, z, vx, vy, vz)


def attitude_quaternion(m: AttitudeQuaternion) -> Any:
    q = quat_enu_flu_to_ned_frd(m.attitude)
    p, q_, r = flu_to_frd(m.body_rates)
    return _dialect.MAVLink_attitude_quaternion_message(
        _ms(m.t), q[0], q[1], q[2], q[3], p, q_, r, [0.0, 0.0, 0.0, 0.0]
    )


def attitude(m: Attitude) -> Any:
    roll, pitch, yaw = euler_enu_flu_to_ned_frd(m.roll, m.pitch, m.yaw)
    p, q, r = flu_to_frd(m.body_rates)
    return _dialect.MAVLink_attitude_message(_ms(m.t), roll, pitch, yaw, p, q, r)


def attitude_target(m: AttitudeTarget) -> Any:
    q = quat_enu_flu_to_ned_frd(m.attitude)
    p, q_, r = flu_to_frd(m.body_rates)
    return _dialect.MAVLink_attitude_target_message(
        _ms(m.t), m.type_mask, list(q), p, q_, r, m.thrust
    )


def set_attitude_target(m: SetAttitudeTarget) -> Any:
    q = quat_enu_flu_to_ned_frd(m.attitude)
    p, q_, r = flu_to_frd(m.body_rates)
    return _dialect.MAVLink_set_attitude_target_message(
        _ms(m.t), m.target_system, m.target_component, m.type_mask, list(q), p, q_, r, m.thrust
    )


def command_long(m: CommandLong) -> Any:
    return _dialect.MAVLink_command_long_message(
        m.target_system, m.target_component, m.command, m.confirmation, *m.params
    )


def command_ack(m: CommandAck) -> Any:
    return _dialect.MAVLink_command_ack_message(
        m.command, m.result, m.progress, m.result_param2, m.target_system, m.target_component
    )


def statustext(m: StatusText) -> Any:
    return _dialect.MAVLink_statustext_message(
        m.severity, _chars(m.text, 50, "STATUSTEXT text"), m.id, m.chunk_seq
    )


def timesync(m: Timesync) -> Any:
    return _dialect.MAVLink_timesync_message(m.tc1, m.ts1)


def sys_status(m: SysStatus) -> Any:
    mv = 0xFFFF if m.battery_voltage is None else round(m.battery_voltage * 1000.0)
    ca = -1 if m.battery_current is None else round(m.battery_current * 100.0)
    rem = -1 if m.battery_remaining is None else m.battery_remaining
    return _dialect.MAVLink_sys_status_message(
        m.sensors_present,
        m.sensors_enabled,
        m.sensors_health,
        round(m.load * 1000.0),
        mv,
        ca,
        rem,
        round(m.drop_rate_comm * 10000.0),
        m.errors_comm,
        0,
        0,
        0,
        0,
    )


def extended_sys_state(m: ExtendedSysState) -> Any:
    return _dialect.MAVLink_extended_sys_state_message(m.vtol_state, m.landed_state)


def home_position(m: HomePosition) -> Any:
    x, y, z = enu_to_ned(m.position)
    ax, ay, az = enu_to_ned(m.approach)
    return _dialect.MAVLink_home_position_message(
        round(m.latitude * 1e7),
        round(m.longitude * 1e7),
        round(m.altitude * 1000.0),
        x,
        y,
        z,
        list(quat_enu_flu_to_ned_frd(m.attitude)),
        ax,
        ay,
        az,
        _us(m.t),
    )


def global_position(m: GlobalPosition) -> Any:
    east, north, up = m.velocity
    hdg = 0xFFFF if m.heading_deg is None else round(m.heading_deg * 100.0) % 36000
    return _dialect.MAVLink_global_position_int_message(
        _ms(m.t), round(m.latitude * 1e7), round(m.longitude * 1e7), round(m.altitude * 1000.0),
        round(m.relative_altitude * 1000.0), round(north * 100.0), round(east * 100.0), round(-up * 100.0), hdg,
    )


def _u16_or_unknown(value: float | None, scale: float) -> int:
    return 0xFFFF if value is None else min(0xFFFE, max(0, round(value * scale)))


def gps_raw(m: GpsRaw) -> Any:
    return _dialect.MAVLink_gps_raw_int_message(
        _us(m.t), m.fix_type, round(m.latitude * 1e7), round(m.longitude * 1e7), round(m.altitude * 1000.0),
        _u16_or_unknown(m.hdop, 100.0), _u16_or_unknown(m.vdop, 100.0), _u16_or_unknown(m.ground_speed, 100.0),
        0xFFFF if m.course_deg is None else round(m.course_deg * 100.0) % 36000,
        255 if m.satellites_visible is None else min(254, max(0, m.satellites_visible)),
    )


def _fixed_bytes(value: bytes, size: int, field: str) -> list[int]:
    if len(value) > size:
        raise EncodeError(f"{field} is {len(value)} bytes: expected at most {size}")
    return list(value.ljust(size, b"\x00"))


def autopilot_version(m: AutopilotVersion) -> Any:
    return _dialect.MAVLink_autopilot_version_message(
        m.capabilities,
        m.flight_sw_version,
        m.middleware_sw_version,
        m.os_sw_version,
        m.board_version,
        _fixed_bytes(m.flight_custom_version, 8, "flight_custom_version"),
        _fixed_bytes(m.middleware_custom_version, 8, "middleware_custom_version"),
        _fixed_bytes(m.os_custom_version, 8, "os_custom_version"),
        m.vendor_id,
        m.product_id,
        m.uid,
        _fixed_bytes(m.uid2, 18, "uid2"),
    )


def param_value(m: ParamValue) -> Any:
    return _dialect.MAVLink_param_value_message(
        _chars(m.param_id, 16, "param_id"), m.value, m.param_type, m.param_count, m.param_index
    )


def param_set(m: ParamSet) -> Any:
    return _dialect.MAVLink_param_set_message(
        m.target_system,
        m.target_component,
        _chars(m.param_id, 16, "param_id"),
        m.value,
        m.param_type,
    )


def param_request_read(m: ParamRequestRead) -> Any:
    return _dialect.MAVLink_param_request_read_message(
        m.target_system, m.target_component, _chars(m.param_id, 16, "param_id"), m.param_index
    )


def set_mode(m: SetMode) -> Any:
    return _dialect.MAVLink_set_mode_message(m.target_system, m.base_mode, m.custom_mode)


def param_request_list(m: ParamRequestList) -> Any:
    return _dialect.MAVLink_param_request_list_message(m.target_system, m.target_component)


def named_value_float(m: NamedValueFloat) -> Any:
    return _dialect.MAVLink_named_value_float_message(
        _ms(m.t), _chars(m.name, 10, "NAMED_VALUE_FLOAT name"), m.value
    )


def _debug_vect(t: float, name: str, v: Vec3) -> Any:
    return _dialect.MAVLink_debug_vect_message(
        _chars(name, 10, "DEBUG_VECT name"), _us(t), v[0], v[1], v[2]
    )


def debug_vect(m: DebugVect) -> Any:
    return _debug_vect(m.t, m.name, m.value)


def disturbance(m: DisturbanceEstimate) -> Any:
    return _debug_vect(m.t, DEBUG_VECT_NAME_DOBS, flu_to_frd(m.d_hat))


def bound(m: AdaptiveBoundEstimate) -> Any:
    return _debug_vect(m.t, DEBUG_VECT_NAME_ETA, m.eta_hat)


def radio_status(m: RadioStatus) -> Any:
    return _dialect.MAVLink_radio_status_message(
        m.rssi, m.remrssi, m.txbuf, m.noise, m.remnoise, m.rxerrors, m.fixed
    )
