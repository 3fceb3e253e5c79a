"""Sans-I/O MAVLink 2 codec on pymavlink's generated ``common`` dialect.

``MavlinkCodec`` turns bytes into :class:`link.messages.Received` events and typed
messages into frames, h11 style::

    codec = MavlinkCodec(system_id=255, component_id=190)
    codec.receive_data(chunk)          # any split, garbage, corruption
    for rx in codec.events():          # Received(message=LocalPosition(...), sysid=1, ...)
        ...
    wire = codec.encode(SetAttitudeTarget(...))   # bytes of one MAVLink 2 frame

Design decisions, and the pymavlink traps they avoid:

* The dialect is pinned: ``pymavlink.dialects.v20.common`` is imported directly.
  ``mavutil`` is never imported (it sets ``MAVLINK_DIALECT``, starts in MAVLink 1 and its
  automatic switch to MAVLink 2 drops a signing setup).
* ``msg.pack(mav)`` does not advance ``mav.seq`` (only ``MAVLink.send`` does); the codec
  advances it itself after each frame, modulo 256.
* Framing is done here, not by pymavlink's ``parse_char``: pymavlink consumes a whole
  claimed frame length after a CRC failure (a corrupted length byte then swallows the
  good frames behind it) and raises on a bad prefix unless ``robust_parsing`` is set.
  This framer checks the CRC itself (with the dialect's CRC_EXTRA), and after a failure
  restarts the search one byte after the failed start, so every intact frame behind a
  corrupted one is recovered. A frame whose id is not in the dialect cannot be CRC
  checked; it is accepted (as :class:`link.messages.Unknown`) only when it starts right
  where a verified frame ended *and* the byte after it starts another frame (it is held
  until that byte arrives) *and* no CRC-verified frame starts inside it (it is held until
  any candidate inside can be checked); otherwise it is treated as noise: a random ``0xFD``
  almost always claims an unknown 24-bit id and would eat the real frames behind it, and
  noise right after a good frame can claim exactly the frames that follow. (A real
  unknown-id frame whose payload happens to hold a valid frame is given up for it.)
  The price of restarting inside a corrupted frame: a false start whose claimed length
  runs past the end of the buffered data holds the frames behind it until enough bytes
  arrive to refute it (at most 279 bytes, i.e. one telemetry burst later).
* Only verified frames are unpacked, with the dialect's own generated struct and message
  class exactly as pymavlink's ``MAVLink.decode`` unpacks them (zero padding of truncated
  MAVLink 2 payloads, field order, arrays, string stripping), but without ``decode``
  checking the CRC a second time: per-id specs are built once at import. Any exception
  while unpacking or converting is counted as a decode error and never escapes.
* Signing: outgoing frames are signed by pymavlink (``MAVLink.signing`` fields). Incoming
  signatures are checked here rather than in pymavlink, which records a stream's
  timestamp *before* checking the signature, so one forged frame with a future timestamp
  would make every later genuine frame look like a replay.
"""

from __future__ import annotations

import hashlib
import logging
import math
import operator
import re
import struct
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, replace
from typing import Any

from pymavlink.dialects.v20 import common as _dialect

from link.frames import (
    enu_to_ned,
    euler_enu_flu_to_ned_frd,
    euler_ned_frd_to_enu_flu,
    flu_to_frd,
    frd_to_flu,
    ned_to_enu,
    quat_enu_flu_to_ned_frd,
    quat_ned_frd_to_enu_flu,
)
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
    Received,
    SetAttitudeTarget,
    SetMode,
    StatusText,
    SysStatus,
    Timesync,
    Unknown,
)
from quadii.errors import QuadiiError
from quadii.types import Quat, Vec3

__all__ = [
    "DIALECT",
    "CodecCounters",
    "CodecError",
    "EncodeError",
    "MavlinkCodec",
    "SenderStats",
    "frame_length",
    "message_id_of",
    "message_name",
    "signing_timestamp",
    "whole_v2_frames",
]

logger = logging.getLogger(__name__)

#: The pinned dialect's name.
DIALECT: str = str(_dialect.DIALECT)

_STX_V2 = 0xFD
_STX_V1 = 0xFE
_HEADER_V2 = 10
_HEADER_V1 = 6
_CRC_LEN = 2
_SIGNATURE_LEN = 13
_IFLAG_SIGNED = 0x01
# Seconds between the Unix epoch and 2015-01-01 00:00:00 UTC (the signing epoch).
_SIGNING_EPOCH_UNIX = 1_420_070_400
# A new signed stream is accepted if its timestamp is at most one minute behind ours
# (MAVLink signing spec), in 10 us units.
_NEW_STREAM_WINDOW = 60 * 100_000

_MAP: dict[int, Any] = dict(_dialect.mavlink_map)
_STX_RE = re.compile(b"[\xfd\xfe]")


class CodecError(QuadiiError, ValueError):
    """The codec was used wrongly (bad signing key, bad ids)."""


class EncodeError(CodecError):
    """A message cannot be encoded: a value out of its wire range, a string too long,
    or a type with no encoder (:class:`link.messages.Unknown`)."""


def signing_timestamp(unix_time_s: float) -> int:
    """MAVLink signing timestamp (10 us units since 2015-01-01 UTC) of a Unix time in s.

    The codec takes the timestamp as an argument (sans-I/O); a runner calls this with
    ``time.time()`` once when setting up signing.
    """
    return max(0, int((unix_time_s - _SIGNING_EPOCH_UNIX) * 100_000))


def message_name(msg_id: int) -> str:
    """Dialect name of a message id (``"UNKNOWN_<id>"`` if not in ``common``)."""
    cls = _MAP.get(msg_id)
    return str(cls.msgname) if cls is not None else f"UNKNOWN_{msg_id}"


def frame_length(msg_id: int, *, signed: bool = False) -> int:
    """Largest MAVLink 2 frame of a message on the wire, bytes.

    10-byte header + payload with extensions + 2-byte CRC, + 13 when signed. MAVLink 2
    strips trailing zero bytes of the payload, so real frames may be shorter; this is
    the worst case a link budget must assume. SET_ATTITUDE_TARGET: 51, signed 64.
    """
    cls = _MAP.get(msg_id)
    if cls is None:
        raise CodecError(f"message id {msg_id} is not in the {DIALECT} dialect")
    payload = int(cls.unpacker.size)
    return _HEADER_V2 + payload + _CRC_LEN + (_SIGNATURE_LEN if signed else 0)


@dataclass(slots=True)
class CodecCounters:
    """Link statistics of one codec (a snapshot is returned by :attr:`MavlinkCodec.counters`).

    Attributes:
        frames_received: frames that passed CRC (and signing policy) and were delivered.
        bytes_received: all bytes fed to :meth:`MavlinkCodec.receive_data`.
        frames_dropped: frames missing according to sequence gaps, per (sysid, compid),
            modulo 256 (a gap of 300 frames reads as 44: MAVLink cannot tell).
        duplicates: frames repeating the previous sequence number of their sender.
        crc_errors: candidate frames with a bad CRC. A corrupted frame counts once, plus
            any false frame start found inside it while resynchronising.
        bad_frames: v2 headers with unknown incompatibility flags.
        garbage_bytes: bytes skipped while looking for a frame start.
        unknown_ids: delivered frames whose id is not in the dialect.
        decode_errors: frames with a valid CRC that pymavlink or the typed conversion
            could not decode.
        nonfinite_frames: delivered frames with a NaN or infinite float field.
        signature_errors: signed frames rejected for a bad signature (wrong key, forged).
        replayed: signed frames with a good signature rejected for their timestamp: not
            newer than the last one accepted from that (link id, sysid, compid) stream, or,
            for a stream not seen yet, more than a minute behind our own timestamp.
        unsigned_rejected: unsigned frames (MAVLink 1 included) rejected because signing
            is required for their message id.
        frames_sent, bytes_sent: frames produced by :meth:`MavlinkCodec.encode`.
    """

    frames_received: int = 0
    bytes_received: int = 0
    frames_dropped: int = 0
    duplicates: int = 0
    crc_errors: int = 0
    bad_frames: int = 0
    garbage_bytes: int = 0
    unknown_ids: int = 0
    decode_errors: int = 0
    nonfinite_frames: int = 0
    signature_errors: int = 0
    replayed: int = 0
    unsigned_rejected: int = 0
    frames_sent: int = 0
    bytes_sent: int = 0


@dataclass(frozen=True, slots=True)
class SenderStats:
    """Per-sender receive statistics (one (sysid, compid) pair)."""

    frames: int
    dropped: int
    last_seq: int


def whole_v2_frames(data: bytes) -> Iterator[bytes]:
    """The MAVLink 2 frames of a datagram written as whole frames back to back, in order.

    Walks the length bytes only (no CRC check, that is :class:`MavlinkCodec`'s job) and stops
    at the first byte that does not start a MAVLink 2 frame or at a frame cut short: the
    rest is not yielded. For checks that look at a sender's own datagrams (signing).
    """
    pos, n = 0, len(data)
    while pos + _HEADER_V2 + _CRC_LEN <= n and data[pos] == _STX_V2:
        total = _HEADER_V2 + data[pos + 1] + _CRC_LEN + (_SIGNATURE_LEN if data[pos + 2] & _IFLAG_SIGNED else 0)
        if pos + total > n:
            return
        yield data[pos:pos + total]
        pos += total


def message_id_of(message: Message) -> int:
    """MAVLink message id of a typed message (the id it encodes to)."""
    if isinstance(message, Unknown):
        return message.msg_id
    if isinstance(message, (DisturbanceEstimate, AdaptiveBoundEstimate)):
        return int(_dialect.MAVLINK_MSG_ID_DEBUG_VECT)
    return _MSG_IDS[type(message)]


# ------------------------------------------------------------------ typed decode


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


def _dec_heartbeat(m: Any) -> Message:
    return Heartbeat(
        type=int(m.type),
        autopilot=int(m.autopilot),
        base_mode=int(m.base_mode),
        custom_mode=int(m.custom_mode),
        system_status=int(m.system_status),
        mavlink_version=int(m.mavlink_version),
    )


def _dec_local_position(m: Any) -> Message:
    return LocalPosition(
        t=_s(m.time_boot_ms),
        position=ned_to_enu(_v3(m.x, m.y, m.z)),
        velocity=ned_to_enu(_v3(m.vx, m.vy, m.vz)),
    )


def _dec_attitude_quaternion(m: Any) -> Message:
    return AttitudeQuaternion(
        t=_s(m.time_boot_ms),
        attitude=quat_ned_frd_to_enu_flu((float(m.q1), float(m.q2), float(m.q3), float(m.q4))),
        body_rates=frd_to_flu(_v3(m.rollspeed, m.pitchspeed, m.yawspeed)),
    )


def _dec_attitude(m: Any) -> Message:
    phi, theta, psi = euler_ned_frd_to_enu_flu(float(m.roll), float(m.pitch), float(m.yaw))
    return Attitude(
        t=_s(m.time_boot_ms),
        roll=phi,
        pitch=theta,
        yaw=psi,
        body_rates=frd_to_flu(_v3(m.rollspeed, m.pitchspeed, m.yawspeed)),
    )


def _dec_attitude_target(m: Any) -> Message:
    return AttitudeTarget(
        t=_s(m.time_boot_ms),
        attitude=quat_ned_frd_to_enu_flu(_q4(m.q)),
        body_rates=frd_to_flu(_v3(m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate)),
        thrust=float(m.thrust),
        type_mask=int(m.type_mask),
    )


def _dec_set_attitude_target(m: Any) -> Message:
    return SetAttitudeTarget(
        t=_s(m.time_boot_ms),
        target_system=int(m.target_system),
        target_component=int(m.target_component),
        attitude=quat_ned_frd_to_enu_flu(_q4(m.q)),
        body_rates=frd_to_flu(_v3(m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate)),
        thrust=float(m.thrust),
        type_mask=int(m.type_mask),
    )


def _dec_command_long(m: Any) -> Message:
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


def _dec_command_ack(m: Any) -> Message:
    return CommandAck(
        command=int(m.command),
        result=int(m.result),
        progress=int(m.progress),
        result_param2=int(m.result_param2),
        target_system=int(m.target_system),
        target_component=int(m.target_component),
    )


def _dec_statustext(m: Any) -> Message:
    return StatusText(
        severity=int(m.severity),
        text=_text(m, "text"),
        id=int(m.id),
        chunk_seq=int(m.chunk_seq),
    )


def _dec_timesync(m: Any) -> Message:
    return Timesync(tc1=int(m.tc1), ts1=int(m.ts1))


def _dec_sys_status(m: Any) -> Message:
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


def _dec_extended_sys_state(m: Any) -> Message:
    return ExtendedSysState(landed_state=int(m.landed_state), vtol_state=int(m.vtol_state))


def _dec_home_position(m: Any) -> Message:
    return HomePosition(
        latitude=int(m.latitude) / 1e7,
        longitude=int(m.longitude) / 1e7,
        altitude=int(m.altitude) / 1000.0,
        position=ned_to_enu(_v3(m.x, m.y, m.z)),
        attitude=quat_ned_frd_to_enu_flu(_q4(m.q)),
        approach=ned_to_enu(_v3(m.approach_x, m.approach_y, m.approach_z)),
        t=int(m.time_usec) / 1e6,
    )


def _dec_autopilot_version(m: Any) -> Message:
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


def _dec_param_value(m: Any) -> Message:
    return ParamValue(
        param_id=_text(m, "param_id"),
        value=float(m.param_value),
        param_type=int(m.param_type),
        param_count=int(m.param_count),
        param_index=int(m.param_index),
    )


def _dec_param_set(m: Any) -> Message:
    return ParamSet(
        target_system=int(m.target_system),
        target_component=int(m.target_component),
        param_id=_text(m, "param_id"),
        value=float(m.param_value),
        param_type=int(m.param_type),
    )


def _dec_param_request_read(m: Any) -> Message:
    return ParamRequestRead(
        target_system=int(m.target_system),
        target_component=int(m.target_component),
        param_id=_text(m, "param_id"),
        param_index=int(m.param_index),
    )


def _dec_param_request_list(m: Any) -> Message:
    return ParamRequestList(
        target_system=int(m.target_system), target_component=int(m.target_component)
    )


def _dec_set_mode(m: Any) -> Message:
    return SetMode(
        target_system=int(m.target_system), base_mode=int(m.base_mode), custom_mode=int(m.custom_mode)
    )


def _dec_named_value_float(m: Any) -> Message:
    return NamedValueFloat(t=_s(m.time_boot_ms), name=_text(m, "name"), value=float(m.value))


def _dec_debug_vect(m: Any) -> Message:
    name = _text(m, "name")
    t = int(m.time_usec) / 1e6
    v = _v3(m.x, m.y, m.z)
    if name == DEBUG_VECT_NAME_DOBS:
        return DisturbanceEstimate(t=t, d_hat=frd_to_flu(v))
    if name == DEBUG_VECT_NAME_ETA:
        return AdaptiveBoundEstimate(t=t, eta_hat=v)
    return DebugVect(t=t, name=name, value=v)


def _dec_radio_status(m: Any) -> Message:
    return RadioStatus(
        rssi=int(m.rssi),
        remrssi=int(m.remrssi),
        txbuf=int(m.txbuf),
        noise=int(m.noise),
        remnoise=int(m.remnoise),
        rxerrors=int(m.rxerrors),
        fixed=int(m.fixed),
    )


_DECODERS: dict[int, Callable[[Any], Message]] = {
    int(_dialect.MAVLINK_MSG_ID_HEARTBEAT): _dec_heartbeat,
    int(_dialect.MAVLINK_MSG_ID_LOCAL_POSITION_NED): _dec_local_position,
    int(_dialect.MAVLINK_MSG_ID_ATTITUDE_QUATERNION): _dec_attitude_quaternion,
    int(_dialect.MAVLINK_MSG_ID_ATTITUDE): _dec_attitude,
    int(_dialect.MAVLINK_MSG_ID_ATTITUDE_TARGET): _dec_attitude_target,
    int(_dialect.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET): _dec_set_attitude_target,
    int(_dialect.MAVLINK_MSG_ID_COMMAND_LONG): _dec_command_long,
    int(_dialect.MAVLINK_MSG_ID_COMMAND_ACK): _dec_command_ack,
    int(_dialect.MAVLINK_MSG_ID_STATUSTEXT): _dec_statustext,
    int(_dialect.MAVLINK_MSG_ID_TIMESYNC): _dec_timesync,
    int(_dialect.MAVLINK_MSG_ID_SYS_STATUS): _dec_sys_status,
    int(_dialect.MAVLINK_MSG_ID_EXTENDED_SYS_STATE): _dec_extended_sys_state,
    int(_dialect.MAVLINK_MSG_ID_HOME_POSITION): _dec_home_position,
    int(_dialect.MAVLINK_MSG_ID_AUTOPILOT_VERSION): _dec_autopilot_version,
    int(_dialect.MAVLINK_MSG_ID_PARAM_VALUE): _dec_param_value,
    int(_dialect.MAVLINK_MSG_ID_PARAM_SET): _dec_param_set,
    int(_dialect.MAVLINK_MSG_ID_PARAM_REQUEST_READ): _dec_param_request_read,
    int(_dialect.MAVLINK_MSG_ID_PARAM_REQUEST_LIST): _dec_param_request_list,
    int(_dialect.MAVLINK_MSG_ID_SET_MODE): _dec_set_mode,
    int(_dialect.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT): _dec_named_value_float,
    int(_dialect.MAVLINK_MSG_ID_DEBUG_VECT): _dec_debug_vect,
    int(_dialect.MAVLINK_MSG_ID_RADIO_STATUS): _dec_radio_status,
}


# ------------------------------------------------------------------ typed encode


def _ms(t: float) -> int:
    return round(t * 1000.0)


def _us(t: float) -> int:
    return round(t * 1_000_000.0)


def _chars(value: str, size: int, field: str) -> bytes:
    raw = value.encode("utf-8")
    if len(raw) > size:
        raise EncodeError(f"{field} {value!r} is {len(raw)} bytes: expected at most {size}")
    return raw


def _enc_heartbeat(m: Heartbeat) -> Any:
    return _dialect.MAVLink_heartbeat_message(
        m.type, m.autopilot, m.base_mode, m.custom_mode, m.system_status, m.mavlink_version
    )


def _enc_local_position(m: LocalPosition) -> Any:
    x, y, z = enu_to_ned(m.position)
    vx, vy, vz = enu_to_ned(m.velocity)
    return _dialect.MAVLink_local_position_ned_message(_ms(m.t), x, y, z, vx, vy, vz)


def _enc_attitude_quaternion(m: AttitudeQuaternion) -> Any:
    q = quat_enu_flu_to_ned_frd(m.attitude)
    p, q_, r = flu_to_frd(m.body_rates)
    return _dialect.MAVLink_attitude_quaternion_message(
        _ms(m.t), q[0], q[1], q[2], q[3], p, q_, r, [0.0, 0.0, 0.0, 0.0]
    )


def _enc_attitude(m: Attitude) -> Any:
    roll, pitch, yaw = euler_enu_flu_to_ned_frd(m.roll, m.pitch, m.yaw)
    p, q, r = flu_to_frd(m.body_rates)
    return _dialect.MAVLink_attitude_message(_ms(m.t), roll, pitch, yaw, p, q, r)


def _enc_attitude_target(m: AttitudeTarget) -> Any:
    q = quat_enu_flu_to_ned_frd(m.attitude)
    p, q_, r = flu_to_frd(m.body_rates)
    return _dialect.MAVLink_attitude_target_message(
        _ms(m.t), m.type_mask, list(q), p, q_, r, m.thrust
    )


def _enc_set_attitude_target(m: SetAttitudeTarget) -> Any:
    q = quat_enu_flu_to_ned_frd(m.attitude)
    p, q_, r = flu_to_frd(m.body_rates)
    return _dialect.MAVLink_set_attitude_target_message(
        _ms(m.t), m.target_system, m.target_component, m.type_mask, list(q), p, q_, r, m.thrust
    )


def _enc_command_long(m: CommandLong) -> Any:
    return _dialect.MAVLink_command_long_message(
        m.target_system, m.target_component, m.command, m.confirmation, *m.params
    )


def _enc_command_ack(m: CommandAck) -> Any:
    return _dialect.MAVLink_command_ack_message(
        m.command, m.result, m.progress, m.result_param2, m.target_system, m.target_component
    )


def _enc_statustext(m: StatusText) -> Any:
    return _dialect.MAVLink_statustext_message(
        m.severity, _chars(m.text, 50, "STATUSTEXT text"), m.id, m.chunk_seq
    )


def _enc_timesync(m: Timesync) -> Any:
    return _dialect.MAVLink_timesync_message(m.tc1, m.ts1)


def _enc_sys_status(m: SysStatus) -> Any:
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


def _enc_extended_sys_state(m: ExtendedSysState) -> Any:
    return _dialect.MAVLink_extended_sys_state_message(m.vtol_state, m.landed_state)


def _enc_home_position(m: HomePosition) -> Any:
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


def _fixed_bytes(value: bytes, size: int, field: str) -> list[int]:
    if len(value) > size:
        raise EncodeError(f"{field} is {len(value)} bytes: expected at most {size}")
    return list(value.ljust(size, b"\x00"))


def _enc_autopilot_version(m: AutopilotVersion) -> Any:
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


def _enc_param_value(m: ParamValue) -> Any:
    return _dialect.MAVLink_param_value_message(
        _chars(m.param_id, 16, "param_id"), m.value, m.param_type, m.param_count, m.param_index
    )


def _enc_param_set(m: ParamSet) -> Any:
    return _dialect.MAVLink_param_set_message(
        m.target_system,
        m.target_component,
        _chars(m.param_id, 16, "param_id"),
        m.value,
        m.param_type,
    )


def _enc_param_request_read(m: ParamRequestRead) -> Any:
    return _dialect.MAVLink_param_request_read_message(
        m.target_system, m.target_component, _chars(m.param_id, 16, "param_id"), m.param_index
    )


def _enc_param_request_list(m: ParamRequestList) -> Any:
    return _dialect.MAVLink_param_request_list_message(m.target_system, m.target_component)


def _enc_set_mode(m: SetMode) -> Any:
    return _dialect.MAVLink_set_mode_message(m.target_system, m.base_mode, m.custom_mode)


def _enc_named_value_float(m: NamedValueFloat) -> Any:
    return _dialect.MAVLink_named_value_float_message(
        _ms(m.t), _chars(m.name, 10, "NAMED_VALUE_FLOAT name"), m.value
    )


def _debug_vect(t: float, name: str, v: Vec3) -> Any:
    return _dialect.MAVLink_debug_vect_message(
        _chars(name, 10, "DEBUG_VECT name"), _us(t), v[0], v[1], v[2]
    )


def _enc_debug_vect(m: DebugVect) -> Any:
    return _debug_vect(m.t, m.name, m.value)


def _enc_disturbance(m: DisturbanceEstimate) -> Any:
    return _debug_vect(m.t, DEBUG_VECT_NAME_DOBS, flu_to_frd(m.d_hat))


def _enc_bound(m: AdaptiveBoundEstimate) -> Any:
    return _debug_vect(m.t, DEBUG_VECT_NAME_ETA, m.eta_hat)


def _enc_radio_status(m: RadioStatus) -> Any:
    return _dialect.MAVLink_radio_status_message(
        m.rssi, m.remrssi, m.txbuf, m.noise, m.remnoise, m.rxerrors, m.fixed
    )


# Encoders are keyed by the exact dataclass type; each takes its own type (checked
# by the tests' round trip of every type), hence the Any-typed table.
_ENCODERS: dict[type, Callable[[Any], Any]] = {
    Heartbeat: _enc_heartbeat,
    LocalPosition: _enc_local_position,
    AttitudeQuaternion: _enc_attitude_quaternion,
    Attitude: _enc_attitude,
    AttitudeTarget: _enc_attitude_target,
    SetAttitudeTarget: _enc_set_attitude_target,
    CommandLong: _enc_command_long,
    CommandAck: _enc_command_ack,
    StatusText: _enc_statustext,
    Timesync: _enc_timesync,
    SysStatus: _enc_sys_status,
    ExtendedSysState: _enc_extended_sys_state,
    HomePosition: _enc_home_position,
    AutopilotVersion: _enc_autopilot_version,
    ParamValue: _enc_param_value,
    ParamSet: _enc_param_set,
    ParamRequestRead: _enc_param_request_read,
    ParamRequestList: _enc_param_request_list,
    SetMode: _enc_set_mode,
    NamedValueFloat: _enc_named_value_float,
    DebugVect: _enc_debug_vect,
    DisturbanceEstimate: _enc_disturbance,
    AdaptiveBoundEstimate: _enc_bound,
    RadioStatus: _enc_radio_status,
}

_MSG_IDS: dict[type, int] = {
    Heartbeat: int(_dialect.MAVLINK_MSG_ID_HEARTBEAT),
    LocalPosition: int(_dialect.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    AttitudeQuaternion: int(_dialect.MAVLINK_MSG_ID_ATTITUDE_QUATERNION),
    Attitude: int(_dialect.MAVLINK_MSG_ID_ATTITUDE),
    AttitudeTarget: int(_dialect.MAVLINK_MSG_ID_ATTITUDE_TARGET),
    SetAttitudeTarget: int(_dialect.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET),
    CommandLong: int(_dialect.MAVLINK_MSG_ID_COMMAND_LONG),
    CommandAck: int(_dialect.MAVLINK_MSG_ID_COMMAND_ACK),
    StatusText: int(_dialect.MAVLINK_MSG_ID_STATUSTEXT),
    Timesync: int(_dialect.MAVLINK_MSG_ID_TIMESYNC),
    SysStatus: int(_dialect.MAVLINK_MSG_ID_SYS_STATUS),
    ExtendedSysState: int(_dialect.MAVLINK_MSG_ID_EXTENDED_SYS_STATE),
    HomePosition: int(_dialect.MAVLINK_MSG_ID_HOME_POSITION),
    AutopilotVersion: int(_dialect.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
    ParamValue: int(_dialect.MAVLINK_MSG_ID_PARAM_VALUE),
    ParamSet: int(_dialect.MAVLINK_MSG_ID_PARAM_SET),
    ParamRequestRead: int(_dialect.MAVLINK_MSG_ID_PARAM_REQUEST_READ),
    ParamRequestList: int(_dialect.MAVLINK_MSG_ID_PARAM_REQUEST_LIST),
    SetMode: int(_dialect.MAVLINK_MSG_ID_SET_MODE),
    NamedValueFloat: int(_dialect.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT),
    DebugVect: int(_dialect.MAVLINK_MSG_ID_DEBUG_VECT),
    RadioStatus: int(_dialect.MAVLINK_MSG_ID_RADIO_STATUS),
}


# ---------------------------------------------------------------- receive specs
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
class _RxSpec:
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


def _build_rx_spec(cls: Any) -> _RxSpec:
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
    return _RxSpec(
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
_RX_SPECS: dict[int, _RxSpec] = {msg_id: _build_rx_spec(cls) for msg_id, cls in _MAP.items()}


def _unpack(spec: _RxSpec, frame: bytes, hlen: int, plen: int) -> tuple[Any, Any]:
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


def _frame_crc_x25(body: bytes, crc_extra: bytes) -> int:
    crc = _dialect.x25crc(body)
    crc.accumulate(crc_extra)
    return int(crc.crc)


def _frame_crc_fast(body: bytes, crc_extra: bytes) -> int:
    return int(_mcrf4xx(crc_extra, _mcrf4xx(body, 0xFFFF)))


# CRC-16/MCRF4XX of a frame's header and payload, then its CRC_EXTRA byte: pymavlink's
# x25crc, called straight through fastcrc when pymavlink found it (it then uses it too).
_mcrf4xx: Any = getattr(_dialect, "mcrf4xx", None)
_frame_crc: Callable[[bytes, bytes], int] = _frame_crc_x25 if _mcrf4xx is None else _frame_crc_fast


def _verified_frame_inside(buf: bytes, start: int, stop: int, n: int) -> int:
    """Does a CRC-verified frame of the dialect start at an offset in ``[start, stop)``?

    1 yes, 0 no, -1 cannot tell yet: a candidate there claims more bytes than the ``n``
    buffered. Used only to vet a frame with an id the dialect does not know (which has
    no CRC to check), so its cost stays off the hot path.
    """
    pending = False
    search = _STX_RE.search
    p = start
    while (match := search(buf, p, stop)) is not None:
        p = match.start()
        v2 = buf[p] == _STX_V2
        hlen = _HEADER_V2 if v2 else _HEADER_V1
        if p + hlen > n:
            pending = True
            p += 1
            continue
        iflags = buf[p + 2] if v2 else 0
        signed = bool(iflags & _IFLAG_SIGNED)
        msg_id = (buf[p + 7] | (buf[p + 8] << 8) | (buf[p + 9] << 16)) if v2 else buf[p + 5]
        spec = _RX_SPECS.get(msg_id)
        if spec is not None and not iflags & ~_IFLAG_SIGNED:
            plen = buf[p + 1]
            end = p + hlen + plen
            if end + _CRC_LEN + (_SIGNATURE_LEN if signed else 0) > n:
                pending = True
            elif _frame_crc(buf[p + 1 : end], spec.crc_extra) == buf[end] | (buf[end + 1] << 8):
                return 1
        p += 1
    return -1 if pending else 0


# ------------------------------------------------------------------------ codec


@dataclass(slots=True)
class _Sender:
    frames: int
    dropped: int
    last_seq: int


class MavlinkCodec:
    """MAVLink 2 bytes <-> typed messages, no I/O.

    Args:
        system_id: our system id in outgoing frames (ground 255, vehicle 1).
        component_id: our component id (ground 190 = MAV_COMP_ID_MISSIONPLANNER,
            vehicle 1 = MAV_COMP_ID_AUTOPILOT1).

    Not thread safe: one codec per link, driven by one runner.
    """

    def __init__(self, system_id: int, component_id: int) -> None:
        if not (1 <= system_id <= 255 and 0 <= component_id <= 255):
            raise CodecError(
                f"system_id={system_id}, component_id={component_id}: expected 1..255 and 0..255"
            )
        self.system_id = system_id
        self.component_id = component_id
        # Transmit side: pymavlink packs, we own the sequence number.
        self._tx: Any = _dialect.MAVLink(None, system_id, component_id)
        # Receive side: bytes held for an incomplete frame (or a frame start not yet
        # refuted), and whether the last byte consumed ended a verified frame.
        self._buf = b""
        self._in_sync = True
        self._events: deque[Received] = deque()
        self._counters = CodecCounters()
        self._senders: dict[tuple[int, int], _Sender] = {}
        # Signing (receive side state; transmit side lives in self._tx.signing).
        self._key: bytes | None = None
        self._allow_unsigned: Callable[[int], bool] | None = None
        self._stream_ts: dict[tuple[int, int, int], int] = {}
        self._clock: Callable[[], float] | None = None

    # ------------------------------------------------------------------ state

    @property
    def counters(self) -> CodecCounters:
        """A snapshot of the link statistics."""
        return replace(self._counters)

    def sender_stats(self, sysid: int, compid: int) -> SenderStats | None:
        """Receive statistics of one sender, or None if nothing came from it."""
        s = self._senders.get((sysid, compid))
        return None if s is None else SenderStats(s.frames, s.dropped, s.last_seq)

    @property
    def next_sequence(self) -> int:
        """Sequence number of the next frame :meth:`encode` produces (0..255)."""
        return int(self._tx.seq)

    @property
    def signing_enabled(self) -> bool:
        return self._key is not None

    @property
    def signing_timestamp(self) -> int:
        """Timestamp the next signed frame will carry (10 us units since 2015-01-01)."""
        return int(self._tx.signing.timestamp)

    # ---------------------------------------------------------------- signing

    def setup_signing(
        self,
        key: bytes,
        link_id: int = 0,
        initial_timestamp: int = 0,
        allow_unsigned: Callable[[int], bool] | None = None,
        *,
        sign_outgoing: bool = True,
        clock: Callable[[], float] | None = None,
    ) -> None:
        """Enable MAVLink 2 message signing.

        Args:
            key: the 32-byte secret key.
            link_id: our link id (0..255), written into each signature.
            initial_timestamp: first signing timestamp, 10 us units since 2015-01-01 UTC
                (see :func:`signing_timestamp`); must not go backwards across restarts.
            allow_unsigned: called with the message id of each unsigned incoming frame
                (including all MAVLink 1 frames); return True to accept it. None rejects
                every unsigned frame. Badly signed frames are always rejected.
            sign_outgoing: sign the frames :meth:`encode` produces.
            clock: Unix wall clock, s (``time.time``), or None. When given, the timestamp
                of each signed frame is at least the clock's (it still never goes
                backwards), as the signing spec asks of systems with a clock: a peer that
                restarts from its clock then still accepts our frames as a new stream.
                Without it the timestamp only counts frames up from
                ``initial_timestamp`` (and follows the newest timestamp received).
        """
        if len(key) != 32:
            raise CodecError(f"signing key is {len(key)} bytes: expected 32")
        if not 0 <= link_id <= 255:
            raise CodecError(f"link_id={link_id}: expected 0..255")
        if not 0 <= initial_timestamp < 1 << 48:
            raise CodecError(f"initial_timestamp={initial_timestamp}: expected 0..2^48-1")
        self._key = bytes(key)
        self._allow_unsigned = allow_unsigned
        self._clock = clock
        sig = self._tx.signing
        sig.secret_key = self._key
        sig.link_id = link_id
        sig.timestamp = initial_timestamp
        sig.sign_outgoing = sign_outgoing

    def _follow_clock(self) -> None:
        assert self._clock is not None
        now = signing_timestamp(self._clock())
        sig = self._tx.signing
        if now > sig.timestamp:
            sig.timestamp = now

    def disable_signing(self) -> None:
        """Stop signing and stop checking signatures."""
        self._key = None
        self._allow_unsigned = None
        self._clock = None
        sig = self._tx.signing
        sig.secret_key = None
        sig.sign_outgoing = False

    # ----------------------------------------------------------------- encode

    def encode(self, message: Message) -> bytes:
        """One MAVLink 2 frame for ``message`` (signed if signing is on); advances the
        sequence number. Raises :class:`EncodeError` for values the wire cannot carry."""
        encoder = _ENCODERS.get(type(message))
        if encoder is None:
            raise EncodeError(f"cannot encode {type(message).__name__}: no MAVLink encoder")
        if self._clock is not None:
            self._follow_clock()
        try:
            pm = encoder(message)
            frame = bytes(pm.pack(self._tx))
        except EncodeError:
            raise
        except (struct.error, OverflowError, TypeError, ValueError) as err:
            raise EncodeError(f"cannot encode {message!r}: {err}") from err
        # pack() does not advance the sequence number (only MAVLink.send() does).
        self._tx.seq = (int(self._tx.seq) + 1) % 256
        self._counters.frames_sent += 1
        self._counters.bytes_sent += len(frame)
        return frame

    def encode_all(self, messages: Iterable[Message]) -> bytes:
        """Frames of several messages, concatenated in order."""
        return b"".join(self.encode(m) for m in messages)

    # ---------------------------------------------------------------- receive

    def receive_data(self, data: bytes | bytearray | memoryview) -> None:
        """Feed received bytes (any amount, any split). Never raises on bad input."""
        if not data:
            return
        self._counters.bytes_received += len(data)
        chunk = data if type(data) is bytes else bytes(data)
        # Parse immutable bytes: a frame is then one slice (no copy at all when a datagram
        # is exactly one frame). What is held between calls is < 281 bytes.
        self._parse(self._buf + chunk if self._buf else chunk)

    def next_event(self) -> Received | None:
        """The oldest decoded frame not yet taken, or None."""
        return self._events.popleft() if self._events else None

    def events(self) -> list[Received]:
        """All decoded frames not yet taken, oldest first."""
        out = list(self._events)
        self._events.clear()
        return out

    def feed(self, data: bytes | bytearray | memoryview) -> list[Received]:
        """:meth:`receive_data` then :meth:`events`."""
        self.receive_data(data)
        return self.events()

    @property
    def buffered(self) -> int:
        """Bytes held waiting for the rest of a frame."""
        return len(self._buf)

    # ---------------------------------------------------------------- framing

    def _parse(self, buf: bytes) -> None:
        c = self._counters
        n = len(buf)
        pos = 0  # everything before pos is consumed
        in_sync = self._in_sync
        search = _STX_RE.search
        specs = _RX_SPECS
        try:
            while pos < n:
                stx = buf[pos]
                if stx == _STX_V2:
                    if n - pos < _HEADER_V2:
                        break
                    iflags = buf[pos + 2]
                    if iflags & ~_IFLAG_SIGNED:
                        c.bad_frames += 1
                        c.garbage_bytes += 1
                        pos += 1
                        in_sync = False
                        continue
                    hlen = _HEADER_V2
                    msg_id = buf[pos + 7] | (buf[pos + 8] << 8) | (buf[pos + 9] << 16)
                    signed = bool(iflags & _IFLAG_SIGNED)
                    version = 2
                elif stx == _STX_V1:
                    if n - pos < _HEADER_V1:
                        break
                    hlen = _HEADER_V1
                    msg_id = buf[pos + 5]
                    signed = False
                    version = 1
                else:
                    # One scan to the nearest start byte (two find() calls could each run
                    # to the end of a large buffer: quadratic on long garbage).
                    match = search(buf, pos)
                    nxt = match.start() if match is not None else n
                    c.garbage_bytes += nxt - pos
                    pos = nxt
                    in_sync = False
                    continue
                plen = buf[pos + 1]
                end = pos + hlen + plen  # the CRC's offset
                total = hlen + plen + _CRC_LEN + (_SIGNATURE_LEN if signed else 0)
                if n - pos < total:
                    break
                spec = specs.get(msg_id)
                if spec is None:
                    # No CRC_EXTRA, so no CRC check: trust the frame only if it starts where
                    # a verified frame ended and the next frame starts right after it (wait
                    # for that byte). While hunting for sync, a 0xFD almost always claims
                    # an unknown 24-bit id; accepting it would eat the real frames behind it.
                    if not in_sync or (
                        n - pos > total and buf[pos + total] != _STX_V2 and buf[pos + total] != _STX_V1
                    ):
                        c.garbage_bytes += 1
                        pos += 1
                        in_sync = False
                        continue
                    if n - pos == total:
                        break
                    # Noise right after a good frame can look like such a header and claim
                    # exactly the frames behind it: an intact frame inside it refutes it.
                    hidden = _verified_frame_inside(buf, pos + 1, pos + total, n)
                    if hidden < 0:
                        break       # a candidate inside runs past the data: wait for it
                    if hidden:
                        c.garbage_bytes += 1
                        pos += 1
                        in_sync = False
                        continue
                elif _frame_crc(buf[pos + 1 : end], spec.crc_extra) != buf[end] | (buf[end + 1] << 8):
                    c.crc_errors += 1
                    c.garbage_bytes += 1
                    pos += 1
                    in_sync = False
                    continue
                # The frame is well formed: consume it whatever happens next.
                frame = buf[pos : pos + total]
                pos += total
                in_sync = True
                self._deliver(frame, msg_id, version, hlen, plen, signed, spec)
        finally:
            # Also when a user callback (allow_unsigned) raised: resume after the frame.
            self._in_sync = in_sync
            self._buf = buf[pos:] if pos else buf

    def _check_signature(self, frame: bytes, sysid: int, compid: int) -> str:
        """'' if the signature and timestamp are good, else the rejection reason
        ("bad_signature" or "replayed")."""
        assert self._key is not None
        link_id = frame[-13]
        ts = int.from_bytes(frame[-12:-6], "little")
        digest = hashlib.sha256(self._key + frame[:-6]).digest()[:6]
        if digest != frame[-6:]:
            return "bad_signature"
        key = (link_id, sysid, compid)
        last = self._stream_ts.get(key)
        if last is not None:
            if ts <= last:
                return "replayed"
        else:
            # A new stream: at most a minute behind our own (clock-based) timestamp.
            if self._clock is not None:
                self._follow_clock()
            if ts + _NEW_STREAM_WINDOW < int(self._tx.signing.timestamp):
                return "replayed"
        self._stream_ts[key] = ts
        # Our next outgoing timestamp must not be behind what the peer has seen.
        if ts > int(self._tx.signing.timestamp):
            self._tx.signing.timestamp = ts
        return ""

    def _deliver(
        self,
        frame: bytes,
        msg_id: int,
        version: int,
        hlen: int,
        plen: int,
        signed: bool,
        spec: _RxSpec | None,
    ) -> None:
        c = self._counters
        if version == 2:
            seq, sysid, compid = frame[4], frame[5], frame[6]
        else:
            seq, sysid, compid = frame[2], frame[3], frame[4]
        verified = False
        link_id: int | None = None
        if self._key is not None:
            if signed:
                why = self._check_signature(frame, sysid, compid)
                if why:
                    if why == "replayed":
                        c.replayed += 1
                    else:
                        c.signature_errors += 1
                    logger.debug("rejected signed message %d from %d/%d: %s", msg_id, sysid, compid, why)
                    return
                verified = True
                link_id = frame[-13]
            elif self._allow_unsigned is None or not self._allow_unsigned(msg_id):
                c.unsigned_rejected += 1
                return
        self._track_sequence(sysid, compid, seq)

        nonfinite = False
        if spec is None:
            message: Message = Unknown(msg_id, f"UNKNOWN_{msg_id}")
            c.unknown_ids += 1
        else:
            try:
                pm, fields = _unpack(spec, frame, hlen, plen)
                decoder = _DECODERS.get(msg_id)
                message = decoder(pm) if decoder is not None else Unknown(msg_id, spec.name)
                nonfinite = spec.nonfinite(fields)
            except Exception as err:  # no bad frame may escape the codec
                c.decode_errors += 1
                logger.debug("cannot decode message id %d: %s", msg_id, err)
                return
        if nonfinite:
            c.nonfinite_frames += 1
        c.frames_received += 1
        self._events.append(
            Received(
                message=message,
                sysid=sysid,
                compid=compid,
                seq=seq,
                msg_id=msg_id,
                mavlink_version=version,
                signed=verified,
                link_id=link_id,
                raw=frame,
                nonfinite=nonfinite,
            )
        )

    def _track_sequence(self, sysid: int, compid: int, seq: int) -> None:
        s = self._senders.get((sysid, compid))
        if s is None:
            self._senders[(sysid, compid)] = _Sender(frames=1, dropped=0, last_seq=seq)
            return
        gap = (seq - s.last_seq - 1) % 256
        if gap == 255:
            # Same sequence number again: a duplicate (UDP, radio retransmit), not
            # 255 lost frames.
            self._counters.duplicates += 1
        else:
            s.dropped += gap
            self._counters.frames_dropped += gap
        s.frames += 1
        s.last_seq = seq
