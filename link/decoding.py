"""Typed decoding of verified MAVLink frames: wire values (NED/FRD) -> link.messages (ENU/FLU).

Two parts:

* the receive specs: per message id, everything the receive path needs, worked out once
  from the dialect's generated class at import (the CRC_EXTRA byte, the payload struct,
  where each constructor argument sits in the unpacked tuple, which are NUL-padded
  strings, which items are floats). :func:`unpack` of a verified frame gives exactly the
  field values ``MAVLink.decode`` gives (same struct, zero padding of truncated MAVLink 2
  payloads, field order, arrays and string stripping) without checking the CRC again;
* one function per typed message, from the pymavlink message to the typed dataclass,
  with the frame conversions of :mod:`link.frames`. Which function serves which id is
  the catalogue's (:mod:`link.catalogue`).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from link.frames import euler_ned_frd_to_enu_flu, frd_to_flu, ned_to_enu, quat_ned_frd_to_enu_flu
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
    Message,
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
from link.types import Quat, Vec3
from link.wire import DIALECT_MAP

__all__ = ["RX_SPECS", "RxSpec", "unpack"]


def _s(t_ms: Any) -> float:
    return int(t_ms) / 1000.0


def _v3(a: Any, b: Any, c: Any) -> Vec3:
    return (float(a), float(b), float(c))


def _q4(q: Any) -> Quat:
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def _text(msg: Any, field: str) -> str:
    # pymavlink decodes char arrays as ASCII with replacement; PX4 sends UTF-8 (degree
    # signs...), so decode the raw bytes when pymavlink kept them.
    raw = getattr(msg, f"_{field}_raw", None)
    if isinstance(raw, (bytes, bytearray)):
        return bytes(raw).split(b"\x00", 1)[0].decode("utf-8", errors="replace")
    value = getattr(msg, field)
    if isinstance(value, (bytes, bytearray)):
        return bytes(value).split(b"\x00", 1)[0].decode("utf-8", errors="replace")
    return str(value)


def _u8s(values: Any) -> bytes:
    return bytes(int(v) & 0xFF for v in values)


def heartbeat(m: Any) -> Message:
    return Heartbeat(
        type=int(m.type),
        autopilot=int(m.autopilot),
        base_mode=int(m.base_mode),
        custom_mode=int(m.custom_mode),
        system_status=int(m.system_status),
        mavlink_version=int(m.mavlink_version),
    )


def local_position(m: Any) -> Message:
    return LocalPosition(
        t=_s(m.time_boot_ms),
        position=ned_to_enu(_v3(m.x, m.y, m.z)),
        velocity=ned_to_enu(_v3(m.vx, m.vy, m.vz)),
    )


def attitude_quaternion(m: Any) -> Message:
    return AttitudeQuaternion(
        t=_s(m.time_boot_ms),
        attitude=quat_ned_frd_to_enu_flu((float(m.q1), float(m.q2), float(m.q3), float(m.q4))),
        body_rates=frd_to_flu(_v3(m.rollspeed, m.pitchspeed, m.yawspeed)),
    )


def attitude(m: Any) -> Message:
    phi, theta, psi = euler_ned_frd_to_enu_flu(float(m.roll), float(m.pitch), float(m.yaw))
    return Attitude(
        t=_s(m.time_boot_ms),
        roll=phi,
        pitch=theta,
        yaw=psi,
        body_rates=frd_to_flu(_v3(m.rollspeed, m.pitchspeed, m.yawspeed)),
    )


def attitude_target(m: Any) -> Message:
    return AttitudeTarget(
        t=_s(m.time_boot_ms),
        attitude=quat_ned_frd_to_enu_flu(_q4(m.q)),
        body_rates=frd_to_flu(_v3(m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate)),
        thrust=float(m.thrust),
        type_mask=int(m.type_mask),
    )


def set_attitude_target(m: Any) -> Message:
    return SetAttitudeTarget(
        t=_s(m.time_boot_ms),
        target_system=int(m.target_system),
        target_component=int(m.target_component),
        attitude=quat_ned_frd_to_enu_flu(_q4(m.q)),
        body_rates=frd_to_flu(_v3(m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate)),
        thrust=float(m.thrust),
        type_mask=int(m.type_mask),
    )


def command_long(m: Any) -> Message:
    return CommandLong(
        target_system=int(m.target_system),
        target_component=int(m.target_component),
        command=int(m.command),
        confirmation=int(m.confirmation),
        param1=float(m.param1),
        param2=float(m.param2),
        param3=float(m.param3),
        param4=float(m.param4),
        param5=float(m.param5),
        param6=float(m.param6),
        param7=float(m.param7),
    )


def command_ack(m: Any) -> Message:
    return CommandAck(
        command=int(m.command),
        result=int(m.result),
        progress=int(m.progress),
        result_param2=int(m.result_param2),
        target_system=int(m.target_system),
        target_component=int(m.target_component),
    )


def statustext(m: Any) -> Message:
    return StatusText(
        severity=int(m.severity),
        text=_text(m, "text"),
        id=int(m.id),
        chunk_seq=int(m.chunk_seq),
    )


def timesync(m: Any) -> Message:
    return Timesync(tc1=int(m.tc1), ts1=int(m.ts1))


def sys_status(m: Any) -> Message:
    mv = int(m.voltage_battery)
    ca = int(m.current_battery)
    rem = int(m.battery_remaining)
    return SysStatus(
        sensors_present=int(m.onboard_control_sensors_present),
        sensors_enabled=int(m.onboard_control_sensors_enabled),
        sensors_health=int(m.onboard_control_sensors_health),
        load=int(m.load) / 1000.0,
        battery_voltage=None if mv == 0xFFFF else mv / 1000.0,
        battery_current=None if ca == -1 else ca / 100.0,
        battery_remaining=None if rem == -1 else rem,
        drop_rate_comm=int(m.drop_rate_comm) / 10000.0,
        errors_comm=int(m.errors_comm),
    )


def extended_sys_state(m: Any) -> Message:
    return ExtendedSysState(landed_state=int(m.landed_state), vtol_state=int(m.vtol_state))


def home_position(m: Any) -> Message:
    return HomePosition(
        latitude=int(m.latitude) / 1e7,
        longitude=int(m.longitude) / 1e7,
        altitude=int(m.altitude) / 1000.0,
        position=ned_to_enu(_v3(m.x, m.y, m.z)),
        attitude=quat_ned_frd_to_enu_flu(_q4(m.q)),
        approach=ned_to_enu(_v3(m.approach_x, m.approach_y, m.approach_z)),
        t=int(m.time_usec) / 1e6,
    )


def global_position(m: Any) -> Message:
    hdg = int(m.hdg)
    return GlobalPosition(
        t=int(m.time_boot_ms) / 1000.0,
        latitude=int(m.lat) / 1e7,
        longitude=int(m.lon) / 1e7,
        altitude=int(m.alt) / 1000.0,
        relative_altitude=int(m.relative_alt) / 1000.0,
        velocity=ned_to_enu(_v3(int(m.vx) / 100.0, int(m.vy) / 100.0, int(m.vz) / 100.0)),
        heading_deg=None if hdg == 0xFFFF else hdg / 100.0,
    )


def _u16(value: Any, scale: float) -> float | None:
    raw = int(value)
    return None if raw == 0xFFFF else raw / scale


def gps_raw(m: Any) -> Message:
    sats = int(m.satellites_visible)
    return GpsRaw(
        t=int(m.time_usec) / 1e6,
        fix_type=int(m.fix_type),
        latitude=int(m.lat) / 1e7,
        longitude=int(m.lon) / 1e7,
        altitude=int(m.alt) / 1000.0,
        hdop=_u16(m.eph, 100.0),
        vdop=_u16(m.epv, 100.0),
        ground_speed=_u16(m.vel, 100.0),
        course_deg=_u16(m.cog, 100.0),
        satellites_visible=None if sats == 255 else sats,
    )


def autopilot_version(m: Any) -> Message:
    return AutopilotVersion(
        capabilities=int(m.capabilities),
        flight_sw_version=int(m.flight_sw_version),
        middleware_sw_version=int(m.middleware_sw_version),
        os_sw_version=int(m.os_sw_version),
        board_version=int(m.board_version),
        vendor_id=int(m.vendor_id),
        product_id=int(m.product_id),
        uid=int(m.uid),
        flight_custom_version=_u8s(m.flight_custom_version),
        middleware_custom_version=_u8s(m.middleware_custom_version),
        os_custom_version=_u8s(m.os_custom_version),
        uid2=_u8s(m.uid2),
    )


def param_value(m: Any) -> Message:
    return ParamValue(
        param_id=_text(m, "param_id"),
        value=float(m.param_value),
        param_type=int(m.param_type),
        param_count=int(m.param_count),
        param_index=int(m.param_index),
    )


def param_set(m: Any) -> Message:
    return ParamSet(
        target_system=int(m.target_system),
        target_component=int(m.target_component),
        param_id=_text(m, "param_id"),
        value=float(m.param_value),
        param_type=int(m.param_type),
    )


def param_request_read(m: Any) -> Message:
    return ParamRequestRead(
        target_system=int(m.target_system),
        target_component=int(m.target_component),
        param_id=_text(m, "param_id"),
        param_index=int(m.param_index),
    )


def set_mode(m: Any) -> Message:
    return SetMode(target_system=int(m.target_system), base_mode=int(m.base_mode), custom_mode=int(m.custom_mode))


def param_request_list(m: Any) -> Message:
    return ParamRequestList(
        target_system=int(m.target_system), target_component=int(m.target_component)
    )


def named_value_float(m: Any) -> Message:
    return NamedValueFloat(t=_s(m.time_boot_ms), name=_text(m, "name"), value=float(m.value))


def debug_vect(m: Any) -> Message:
    name = _text(m, "name")
    t = int(m.time_usec) / 1e6
    v = _v3(m.x, m.y, m.z)
    if name == DEBUG_VECT_NAME_DOBS:
        return DisturbanceEstimate(t=t, d_hat=frd_to_flu(v))
    if name == DEBUG_VECT_NAME_ETA:
        return AdaptiveBoundEstimate(t=t, eta_hat=v)
    return DebugVect(t=t, name=name, value=v)


def radio_status(m: Any) -> Message:
    return RadioStatus(
        rssi=int(m.rssi),
        remrssi=int(m.remrssi),
        txbuf=int(m.txbuf),
        noise=int(m.noise),
        remnoise=int(m.remnoise),
        rxerrors=int(m.rxerrors),
        fixed=int(m.fixed),
    )


# Per message id, everything the receive path needs, worked out once from the dialect's
# generated class: the CRC_EXTRA byte, the payload struct, where each constructor
# argument sits in the unpacked tuple, which of them are NUL-padded strings and which
# tuple items are floats. Unpacking a verified frame with it gives exactly the field
# values ``MAVLink.decode`` gives (same struct, same zero padding of truncated MAVLink 2
# payloads, same field order, arrays and string stripping; the tests check this for
# every message of the dialect), without ``decode`` checking the CRC a second time and
# re-parsing the header.


def _never_nonfinite(t: tuple[Any, ...]) -> bool:
    return False


@dataclass(frozen=True, slots=True)
class RxSpec:
    cls: Any
    name: str
    #: the one-byte CRC_EXTRA the frame CRC is seeded with after the header and payload
    crc_extra: bytes
    #: payload size of the struct (longer payloads are cut, shorter ones zero padded)
    size: int
    unpack: Callable[[bytes], tuple[Any, ...]]
    #: constructor arguments (pymavlink's field order) from the unpacked tuple
    args: Callable[[tuple[Any, ...]], Any]
    #: positions of NUL-padded ``char[]`` arguments (pymavlink strips trailing NULs)
    strip: tuple[int, ...]
    #: whether any float in the unpacked tuple is NaN or infinite
    nonfinite: Callable[[tuple[Any, ...]], bool]


def _argument_getter(keys: list[int | slice]) -> Callable[[tuple[Any, ...]], Any]:
    if all(isinstance(k, int) for k in keys):
        idx = [k for k in keys if isinstance(k, int)]
        if len(idx) == 1:
            only = idx[0]
            return lambda t: (t[only],)
        return operator.itemgetter(*idx)
    return lambda t: [t[k] if k.__class__ is int else list(t[k]) for k in keys]


def _build_rx_spec(cls: Any) -> RxSpec:
    unpacker = cls.unpacker
    size = int(unpacker.size)
    # Item types of a struct are fixed by its format: unpack zeros once to learn them.
    sample = unpacker.unpack(bytes(size))
    orders, lengths = list(cls.orders), list(cls.lengths)
    keys: list[int | slice] = []
    if sum(lengths) == len(lengths):
        keys = list(orders)  # no arrays: argument i is item orders[i]
    else:
        for order in orders:  # as MAVLink.decode: arrays become lists, char[] stay bytes
            n = lengths[order]
            tip = sum(lengths[:order])
            keys.append(tip if n == 1 or isinstance(sample[tip], bytes) else slice(tip, tip + n))
    strip = tuple(i for i, k in enumerate(keys) if isinstance(k, int) and isinstance(sample[k], bytes))
    floats = [i for i, v in enumerate(sample) if isinstance(v, float)]
    nonfinite: Callable[[tuple[Any, ...]], bool]
    if not floats:
        nonfinite = _never_nonfinite
    elif len(floats) == 1:
        one = floats[0]
        nonfinite = lambda t: not math.isfinite(t[one])  # noqa: E731
    else:
        pick = operator.itemgetter(*floats)
        nonfinite = lambda t: not all(map(math.isfinite, pick(t)))  # noqa: E731
    return RxSpec(
        cls=cls,
        name=str(cls.msgname),
        crc_extra=bytes((int(cls.crc_extra),)),
        size=size,
        unpack=unpacker.unpack,
        args=_argument_getter(keys),
        strip=strip,
        nonfinite=nonfinite,
    )


#: Every message of the dialect (a few ms at import; the tests build and check them all).
RX_SPECS: dict[int, RxSpec] = {msg_id: _build_rx_spec(cls) for msg_id, cls in DIALECT_MAP.items()}


def unpack(spec: RxSpec, frame: bytes, hlen: int, plen: int) -> tuple[Any, Any]:
    """(pymavlink message, unpacked tuple) of a verified frame, as ``MAVLink.decode``."""
    size = spec.size
    # MAVLink 2 strips trailing zero bytes: put them back (and cut an oversized payload).
    payload = frame[hlen : hlen + size] if plen >= size else frame[hlen : hlen + plen] + bytes(size - plen)
    t = spec.unpack(payload)
    args = spec.args(t)
    if spec.strip:
        args = list(args)
        for i in spec.strip:
            args[i] = args[i].rstrip(b"\x00")
    return spec.cls(*args), t
