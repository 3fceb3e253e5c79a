"""Sans-I/O MAVLink 2 codec on pymavlink's generated ``common`` dialect.

``MavlinkCodec`` turns bytes into :class:`link.messages.Received` events and typed
messages into frames, h11 style::

    codec = MavlinkCodec(system_id=255, component_id=190)
    codec.receive_data(chunk)          # any split, garbage, corruption
    for rx in codec.events():          # Received(message=LocalPosition(...), sysid=1, ...)
        ...
    wire = codec.encode(SetAttitudeTarget(...))   # bytes of one MAVLink 2 frame

It puts together the framer (:mod:`link.framing`: where the frames are, CRC, bounded work
on garbage), the system filter, the signature check, sequence tracking, and the typed
decoding and encoding of the catalogue's messages (:mod:`link.catalogue`). Design
decisions, and the pymavlink traps they avoid:

* The dialect is pinned (:mod:`link.wire`); ``mavutil`` is never imported.
* ``msg.pack(mav)`` does not advance ``mav.seq`` (only ``MAVLink.send`` does); the codec
  advances it itself after each frame, modulo 256.
* Only verified frames are unpacked, with the dialect's own generated struct and message
  class exactly as pymavlink's ``MAVLink.decode`` unpacks them (:mod:`link.decoding`),
  without ``decode`` checking the CRC a second time. Any exception while unpacking or
  converting is counted as a decode error and never escapes.
* Signing: outgoing frames are signed by pymavlink (``MAVLink.signing`` fields). Incoming
  signatures are checked here rather than in pymavlink, which records a stream's
  timestamp *before* checking the signature, so one forged frame with a future timestamp
  would make every later genuine frame look like a replay.
* Other systems' frames can be dropped before the signature check and any decoding
  (:meth:`MavlinkCodec.accept_only_system`): a flood from another system costs framing.
"""

from __future__ import annotations

import hashlib
import logging
import struct
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, replace
from typing import Any

from pymavlink.dialects.v20 import common as _dialect

from link.catalogue import DECODERS as _DECODERS
from link.catalogue import ENCODERS as _ENCODERS
from link.catalogue import MsgId, message_id_of
from link.decoding import RxSpec
from link.decoding import unpack as _unpack
from link.framing import Framer
from link.messages import Message, Received, Unknown
from link.wire import (
    DIALECT,
    DIALECT_MAP,
    NEW_STREAM_WINDOW,
    CodecCounters,
    CodecError,
    EncodeError,
    SenderStats,
    frame_length,
    message_name,
    signing_timestamp,
    whole_v2_frames,
)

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

#: message id -> the dialect's generated class (kept here for the tests and tools that
#: read it from the codec).
_MAP: dict[int, Any] = DIALECT_MAP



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
        # Receive side: the framer (what it holds between calls), the decoded frames.
        self._counters = CodecCounters()
        self._framer = Framer(self._counters)
        self._events: deque[Received] = deque()
        self._senders: dict[tuple[int, int], _Sender] = {}
        # Signing (receive side state; transmit side lives in self._tx.signing).
        self._key: bytes | None = None
        self._allow_unsigned: Callable[[int], bool] | None = None
        self._stream_ts: dict[tuple[int, int, int], int] = {}
        self._clock: Callable[[], float] | None = None
        # System filter (accept_only_system): the one system decoded, the HEARTBEAT rate
        # left to the others, when each last had one through, and what was dropped.
        self._only: int | None = None
        self._foreign_hb_period = 1.0
        self._foreign_hb_last: dict[int, float] = {}
        self._foreign: dict[int, int] = {}
        self._now: float | None = None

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

    # ---------------------------------------------------------- system filter

    def accept_only_system(self, sysid: int | None, *, heartbeat_period_s: float = 1.0) -> None:
        """Decode only the frames of system ``sysid`` (None: of every system, the default).

        A CRC-valid frame of any other system (our own echoed frames included) is counted
        per system (:attr:`foreign_dropped`) and dropped before the signature check, the
        sequence tracking and any decoding: a flood from another system costs framing
        only. Exception: one HEARTBEAT per other system per ``heartbeat_period_s`` (s of
        the ``now`` given to :meth:`receive_data`; none without it) is let through, so that
        the user can still be told that another vehicle is on the link.
        """
        if sysid is not None and not 0 <= sysid <= 255:
            raise CodecError(f"accept_only_system({sysid}): expected a system id 0..255 or None")
        if not heartbeat_period_s > 0.0:
            raise CodecError(f"heartbeat_period_s={heartbeat_period_s!r}: expected a number > 0 (s)")
        self._only = sysid
        self._foreign_hb_period = heartbeat_period_s

    @property
    def accepted_system(self) -> int | None:
        """The one system decoded (:meth:`accept_only_system`), None for all."""
        return self._only

    @property
    def foreign_dropped(self) -> dict[int, int]:
        """Frames dropped by the system filter, per system id (a copy)."""
        return dict(self._foreign)

    def _drop_foreign(self, sysid: int, msg_id: int) -> bool:
        """Whether the system filter drops a frame of ``sysid`` (counting it if so)."""
        if msg_id == MsgId.HEARTBEAT and self._now is not None:
            last = self._foreign_hb_last.get(sysid)
            if last is None or not self._now - last < self._foreign_hb_period:
                self._foreign_hb_last[sysid] = self._now
                return False
        self._counters.foreign_dropped += 1
        self._foreign[sysid] = self._foreign.get(sysid, 0) + 1
        return True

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

    @property
    def stream_timestamps(self) -> dict[tuple[int, int, int], int]:
        """Last signing timestamp accepted per (link id, sysid, compid) stream (a copy)."""
        return dict(self._stream_ts)

    @property
    def stream_count(self) -> int:
        """Number of signed streams accepted so far (cheap: for a persister to notice a new one)."""
        return len(self._stream_ts)

    def restore_stream_timestamps(self, streams: Mapping[tuple[int, int, int], int]) -> None:
        """Treat each stream's frames up to the given timestamp as seen (as after a restart,
        from a state file): only newer ones are accepted. Never lowers a timestamp."""
        for stream, ts in streams.items():
            if ts > self._stream_ts.get(stream, -1):
                self._stream_ts[stream] = int(ts)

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

    def receive_data(self, data: bytes | bytearray | memoryview, now: float | None = None) -> None:
        """Feed received bytes (any amount, any split). Never raises on bad input.

        ``now``: the receive time, s of any monotonic clock; used only by the system
        filter's HEARTBEAT rate (:meth:`accept_only_system`).
        """
        if not data:
            return
        self._now = now
        self._counters.bytes_received += len(data)
        self._framer.feed(data if type(data) is bytes else bytes(data), self._deliver)

    def next_event(self) -> Received | None:
        """The oldest decoded frame not yet taken, or None."""
        return self._events.popleft() if self._events else None

    def events(self) -> list[Received]:
        """All decoded frames not yet taken, oldest first."""
        out = list(self._events)
        self._events.clear()
        return out

    def feed(self, data: bytes | bytearray | memoryview, now: float | None = None) -> list[Received]:
        """:meth:`receive_data` then :meth:`events`."""
        self.receive_data(data, now)
        return self.events()

    @property
    def buffered(self) -> int:
        """Bytes held waiting for the rest of a frame."""
        return self._framer.buffered

    # ---------------------------------------------------------------- framing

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
            if ts + NEW_STREAM_WINDOW < int(self._tx.signing.timestamp):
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
        spec: RxSpec | None,
    ) -> None:
        c = self._counters
        if version == 2:
            seq, sysid, compid = frame[4], frame[5], frame[6]
        else:
            seq, sysid, compid = frame[2], frame[3], frame[4]
        if self._only is not None and sysid != self._only and self._drop_foreign(sysid, msg_id):
            return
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
