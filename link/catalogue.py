"""The message catalogue: one entry per MAVLink message the link types, in one place.

Each :class:`MessageSpec` ties a message of the pinned dialect (its name and id) to the
typed dataclass(es) of :mod:`link.messages`, the decoder (pymavlink message -> typed,
:mod:`link.decoding`) and the encoder (typed -> pymavlink message, :mod:`link.encoding`).
The codec's tables (:data:`DECODERS`, :data:`ENCODERS`, :data:`MSG_IDS`) are derived from
it, and every other module asks it for message ids instead of writing the integers::

    from link.catalogue import MsgId
    if rx.msg_id == MsgId.LOCAL_POSITION_NED: ...

quadii's flight log adds its side (the topic and the payload of each message) in
:mod:`quadii.flightlog.message_topics`, keyed by these entries. Adding a message: a
dataclass in :mod:`link.messages`, a decoder and an encoder, a :class:`MsgId` member and
an entry here.

DEBUG_VECT carries three typed messages, told apart by its ``name`` field: the
simulator's disturbance estimate ("DOBS"), its adaptive bound ("ETA") and any other
(:class:`link.messages.DebugVect`).
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as _dialect

from link import decoding as dec
from link import encoding as enc
from link.messages import (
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
    Unknown,
)

__all__ = ["CATALOGUE", "DECODERS", "ENCODERS", "MSG_IDS", "MessageSpec", "MsgId", "message_id_of", "spec_of"]


def _id(name: str) -> int:
    return int(getattr(_dialect, f"MAVLINK_MSG_ID_{name}"))


class MsgId(enum.IntEnum):
    """Ids of the messages in the catalogue (values from the pinned dialect)."""

    HEARTBEAT = _id("HEARTBEAT")
    SYS_STATUS = _id("SYS_STATUS")
    PARAM_REQUEST_READ = _id("PARAM_REQUEST_READ")
    PARAM_REQUEST_LIST = _id("PARAM_REQUEST_LIST")
    SET_MODE = _id("SET_MODE")
    PARAM_VALUE = _id("PARAM_VALUE")
    PARAM_SET = _id("PARAM_SET")
    ATTITUDE = _id("ATTITUDE")
    ATTITUDE_QUATERNION = _id("ATTITUDE_QUATERNION")
    LOCAL_POSITION_NED = _id("LOCAL_POSITION_NED")
    SET_ATTITUDE_TARGET = _id("SET_ATTITUDE_TARGET")
    ATTITUDE_TARGET = _id("ATTITUDE_TARGET")
    RADIO_STATUS = _id("RADIO_STATUS")
    TIMESYNC = _id("TIMESYNC")
    AUTOPILOT_VERSION = _id("AUTOPILOT_VERSION")
    HOME_POSITION = _id("HOME_POSITION")
    GLOBAL_POSITION_INT = _id("GLOBAL_POSITION_INT")
    GPS_RAW_INT = _id("GPS_RAW_INT")
    EXTENDED_SYS_STATE = _id("EXTENDED_SYS_STATE")
    DEBUG_VECT = _id("DEBUG_VECT")
    NAMED_VALUE_FLOAT = _id("NAMED_VALUE_FLOAT")
    STATUSTEXT = _id("STATUSTEXT")
    COMMAND_LONG = _id("COMMAND_LONG")
    COMMAND_ACK = _id("COMMAND_ACK")


@dataclass(frozen=True, slots=True)
class MessageSpec:
    """One MAVLink message of the catalogue.

    Attributes:
        msg_id: its id (a :class:`MsgId`); ``name`` is the dialect's name of it.
        types: the typed dataclasses that encode to it (what decoding gives is one of them).
        decode: pymavlink message of the dialect -> typed message (ENU/FLU).
        encode: typed message (any of ``types``) -> pymavlink message (NED/FRD).
    """

    msg_id: MsgId
    types: tuple[type[Message], ...]
    decode: Callable[[Any], Message]
    encode: Callable[[Any], Any]

    @property
    def name(self) -> str:
        return self.msg_id.name


_DEBUG_VECT_ENCODERS: dict[type, Callable[[Any], Any]] = {
    DebugVect: enc.debug_vect, DisturbanceEstimate: enc.disturbance, AdaptiveBoundEstimate: enc.bound,
}


def _encode_debug_vect(m: DebugVect | DisturbanceEstimate | AdaptiveBoundEstimate) -> Any:
    return _DEBUG_VECT_ENCODERS[type(m)](m)


#: Every message the link types, by id.
CATALOGUE: tuple[MessageSpec, ...] = (
    MessageSpec(MsgId.HEARTBEAT, (Heartbeat,), dec.heartbeat, enc.heartbeat),
    MessageSpec(MsgId.SYS_STATUS, (SysStatus,), dec.sys_status, enc.sys_status),
    MessageSpec(MsgId.PARAM_REQUEST_READ, (ParamRequestRead,), dec.param_request_read, enc.param_request_read),
    MessageSpec(MsgId.PARAM_REQUEST_LIST, (ParamRequestList,), dec.param_request_list, enc.param_request_list),
    MessageSpec(MsgId.SET_MODE, (SetMode,), dec.set_mode, enc.set_mode),
    MessageSpec(MsgId.PARAM_VALUE, (ParamValue,), dec.param_value, enc.param_value),
    MessageSpec(MsgId.PARAM_SET, (ParamSet,), dec.param_set, enc.param_set),
    MessageSpec(MsgId.ATTITUDE, (Attitude,), dec.attitude, enc.attitude),
    MessageSpec(MsgId.ATTITUDE_QUATERNION, (AttitudeQuaternion,), dec.attitude_quaternion, enc.attitude_quaternion),
    MessageSpec(MsgId.LOCAL_POSITION_NED, (LocalPosition,), dec.local_position, enc.local_position),
    MessageSpec(MsgId.SET_ATTITUDE_TARGET, (SetAttitudeTarget,), dec.set_attitude_target, enc.set_attitude_target),
    MessageSpec(MsgId.ATTITUDE_TARGET, (AttitudeTarget,), dec.attitude_target, enc.attitude_target),
    MessageSpec(MsgId.RADIO_STATUS, (RadioStatus,), dec.radio_status, enc.radio_status),
    MessageSpec(MsgId.TIMESYNC, (Timesync,), dec.timesync, enc.timesync),
    MessageSpec(MsgId.AUTOPILOT_VERSION, (AutopilotVersion,), dec.autopilot_version, enc.autopilot_version),
    MessageSpec(MsgId.HOME_POSITION, (HomePosition,), dec.home_position, enc.home_position),
    MessageSpec(MsgId.GLOBAL_POSITION_INT, (GlobalPosition,), dec.global_position, enc.global_position),
    MessageSpec(MsgId.GPS_RAW_INT, (GpsRaw,), dec.gps_raw, enc.gps_raw),
    MessageSpec(MsgId.EXTENDED_SYS_STATE, (ExtendedSysState,), dec.extended_sys_state, enc.extended_sys_state),
    MessageSpec(MsgId.DEBUG_VECT, (DebugVect, DisturbanceEstimate, AdaptiveBoundEstimate), dec.debug_vect,
                _encode_debug_vect),
    MessageSpec(MsgId.NAMED_VALUE_FLOAT, (NamedValueFloat,), dec.named_value_float, enc.named_value_float),
    MessageSpec(MsgId.STATUSTEXT, (StatusText,), dec.statustext, enc.statustext),
    MessageSpec(MsgId.COMMAND_LONG, (CommandLong,), dec.command_long, enc.command_long),
    MessageSpec(MsgId.COMMAND_ACK, (CommandAck,), dec.command_ack, enc.command_ack),
)

_BY_ID: dict[int, MessageSpec] = {int(s.msg_id): s for s in CATALOGUE}
#: message id -> decoder (the codec's table; derived from :data:`CATALOGUE`).
DECODERS: dict[int, Callable[[Any], Message]] = {int(s.msg_id): s.decode for s in CATALOGUE}
#: typed dataclass -> encoder (exact type; derived from :data:`CATALOGUE`). A type's own
#: encoder, not the DEBUG_VECT dispatcher, so the codec's hot path looks up once.
ENCODERS: dict[type, Callable[[Any], Any]] = {
    t: _DEBUG_VECT_ENCODERS.get(t, s.encode) for s in CATALOGUE for t in s.types
}
#: typed dataclass -> the id it encodes to.
MSG_IDS: dict[type, int] = {t: int(s.msg_id) for s in CATALOGUE for t in s.types}


def spec_of(msg_id: int) -> MessageSpec | None:
    """The catalogue's entry of a message id (None: not typed by the link)."""
    return _BY_ID.get(msg_id)


def message_id_of(message: Message) -> int:
    """MAVLink message id of a typed message (the id it encodes to)."""
    if isinstance(message, Unknown):
        return message.msg_id
    return MSG_IDS[type(message)]
