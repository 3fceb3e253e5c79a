"""The MAVLink 2 wire format of the pinned dialect: constants, errors, counters, frame sizes.

The dialect is pinned: ``pymavlink.dialects.v20.common`` is imported directly. ``mavutil``
is never imported (it sets ``MAVLINK_DIALECT``, starts in MAVLink 1 and its automatic
switch to MAVLink 2 drops a signing setup). Shared by :mod:`link.framing`,
:mod:`link.decoding`, :mod:`link.encoding`, :mod:`link.catalogue` and :mod:`link.codec`.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as _dialect

from link.errors import QuadiiError

__all__ = [
    "CRC_LEN",
    "DIALECT",
    "DIALECT_MAP",
    "HEADER_V1",
    "HEADER_V2",
    "IFLAG_SIGNED",
    "NEW_STREAM_WINDOW",
    "SIGNATURE_LEN",
    "SIGNING_EPOCH_UNIX",
    "STX_V1",
    "STX_V2",
    "CodecCounters",
    "CodecError",
    "EncodeError",
    "SenderStats",
    "frame_length",
    "message_name",
    "signing_timestamp",
    "whole_v2_frames",
]

#: The pinned dialect's name.
DIALECT: str = str(_dialect.DIALECT)

STX_V2 = 0xFD
STX_V1 = 0xFE
HEADER_V2 = 10
HEADER_V1 = 6
CRC_LEN = 2
SIGNATURE_LEN = 13
IFLAG_SIGNED = 0x01
# Seconds between the Unix epoch and 2015-01-01 00:00:00 UTC (the signing epoch).
SIGNING_EPOCH_UNIX = 1_420_070_400
# A new signed stream is accepted if its timestamp is at most one minute behind ours
# (MAVLink signing spec), in 10 us units.
NEW_STREAM_WINDOW = 60 * 100_000

#: message id -> the dialect's generated message class.
DIALECT_MAP: dict[int, Any] = dict(_dialect.mavlink_map)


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
    return max(0, int((unix_time_s - SIGNING_EPOCH_UNIX) * 100_000))


def message_name(msg_id: int) -> str:
    """Dialect name of a message id (``"UNKNOWN_<id>"`` if not in ``common``)."""
    cls = DIALECT_MAP.get(msg_id)
    return str(cls.msgname) if cls is not None else f"UNKNOWN_{msg_id}"


def frame_length(msg_id: int, *, signed: bool = False) -> int:
    """Largest MAVLink 2 frame of a message on the wire, bytes.

    10-byte header + payload with extensions + 2-byte CRC, + 13 when signed. MAVLink 2
    strips trailing zero bytes of the payload, so real frames may be shorter; this is
    the worst case a link budget must assume. SET_ATTITUDE_TARGET: 51, signed 64.
    """
    cls = DIALECT_MAP.get(msg_id)
    if cls is None:
        raise CodecError(f"message id {msg_id} is not in the {DIALECT} dialect")
    payload = int(cls.unpacker.size)
    return HEADER_V2 + payload + CRC_LEN + (SIGNATURE_LEN if signed else 0)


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
        bad_frames: headers that cannot start a frame: MAVLink 2 with unknown
            incompatibility flags, MAVLink 1 with a payload longer than its message.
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
        foreign_dropped: CRC-valid frames of a system other than the one accepted (see
            :meth:`MavlinkCodec.accept_only_system`), dropped before the signature check
            and any decoding; per system in :attr:`MavlinkCodec.foreign_dropped`.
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
    foreign_dropped: int = 0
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
    while pos + HEADER_V2 + CRC_LEN <= n and data[pos] == STX_V2:
        total = HEADER_V2 + data[pos + 1] + CRC_LEN + (SIGNATURE_LEN if data[pos + 2] & IFLAG_SIGNED else 0)
        if pos + total > n:
            return
        yield data[pos:pos + total]
        pos += total
