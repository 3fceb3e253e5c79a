"""Fuzzing the MAVLink receiver (:class:`link.codec.MavlinkCodec`) with hypothesis.

Random bytes; valid frames of every message of the pinned dialect with random field values
(random payload bytes: any value of every field, out-of-enum integers, NaNs with any bit
pattern, plus NaN / inf / float32 and float64 extremes / denormals written into float
fields), built by hand as MAVLink 2 frames (CRC with the dialect's CRC_EXTRA) or packed by
pymavlink's generated code as MAVLink 1 frames; typed messages (NaN, inf, huge, negative,
out-of-range ids and enums) through the codec's own encoder; and streams of valid frames with
truncated, bit-flipped and garbage frames mixed in. Everything is fed in random chunks
(one byte to all at once). The properties:

* nothing raises (``receive_data``/``feed``/``events``), and ``encode`` raises only
  :class:`link.codec.EncodeError`;
* every byte is accounted for: ``bytes_received`` = garbage bytes + bytes of the delivered
  frames + bytes still buffered (no frame is silently dropped or invented);
* every intact valid frame is delivered, exactly once, in order, byte for byte, and only
  corrupted frames are missing; a corrupted frame is never delivered as a typed message;
  bad frames show in ``crc_errors`` / ``bad_frames`` / ``garbage_bytes`` (or, for a
  flipped id byte the dialect does not know, ``unknown_ids``);
* decoded float fields are Python floats; NaN/inf are kept and flagged by
  ``Received.nonfinite`` exactly when the frame carries one (checked against
  pymavlink's own decoder) and counted in ``nonfinite_frames``.

Noise right after a good frame that looks like a header with an id the dialect does not
know must not swallow the intact frames it claims (last test; was a known bug).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import struct
from collections.abc import Iterable
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as dialect

from link.codec import EncodeError, MavlinkCodec
from link.messages import (
    AttitudeQuaternion,
    AttitudeTarget,
    CommandAck,
    CommandLong,
    DebugVect,
    Heartbeat,
    LocalPosition,
    NamedValueFloat,
    ParamSet,
    ParamValue,
    Received,
    SetAttitudeTarget,
    StatusText,
    Unknown,
)

# ---------------------------------------------------------------------------- values

F32_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]
F32_TINY = struct.unpack("<f", b"\x01\x00\x00\x00")[0]  # smallest denormal
SPECIAL_FLOATS = [math.nan, math.inf, -math.inf, F32_MAX, -F32_MAX, F32_TINY, -0.0, 0.0, 1.0, -1.0, 1e30]

#: any float32 (NaN and inf included) plus the values a fuzzer should try first
FLOAT32 = st.one_of(st.sampled_from(SPECIAL_FLOATS), st.floats(width=32))
#: any double, for DOUBLE fields
FLOAT64 = st.one_of(st.sampled_from([*SPECIAL_FLOATS, 1e300, -1e300]), st.floats())

INT_RANGES: dict[str, tuple[int, int]] = {
    "uint8_t": (0, 2**8 - 1), "int8_t": (-(2**7), 2**7 - 1),
    "uint16_t": (0, 2**16 - 1), "int16_t": (-(2**15), 2**15 - 1),
    "uint32_t": (0, 2**32 - 1), "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1), "int64_t": (-(2**63), 2**63 - 1),
}

MESSAGE_CLASSES = sorted(dialect.mavlink_map.values(), key=lambda c: c.id)


def _int_value(ftype: str) -> st.SearchStrategy[int]:
    lo, hi = INT_RANGES[ftype]
    # the bounds first: wrong enums and "not sent" markers (UINT16_MAX, -1, ...)
    return st.one_of(st.sampled_from([lo, hi, 0, 1, min(hi, 255)]), st.integers(lo, hi))


def _field(ftype: str, length: int) -> st.SearchStrategy[Any]:
    if ftype == "char":
        return st.binary(max_size=max(length, 1))
    if ftype in ("float", "double"):
        one = FLOAT32 if ftype == "float" else FLOAT64
    else:
        one = _int_value(ftype)
    if length:
        return st.lists(one, min_size=length, max_size=length)
    return one


#: a few messages also sent as MAVLink 1 frames (built by pymavlink, fields drawn one by one)
V1_CLASSES = [dialect.mavlink_map[i] for i in (0, 1, 22, 23, 30, 31, 32, 76, 77, 82, 83, 253)]


@st.composite
def pymavlink_message(draw: st.DrawFn, classes: list[Any] = V1_CLASSES) -> Any:
    """A message object, every field random within its C type's range (wrong enums included)."""
    cls = draw(st.sampled_from(classes))
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    args = [draw(_field(ftype, lengths[name])) for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True)]
    return cls(*args)


def _float_offsets(fmt: str) -> list[tuple[int, str]]:
    """(offset, 'f' or 'd') of every float in a little-endian struct format such as ``<I4fffBB``."""
    out, offset, count = [], 0, ""
    for ch in fmt.lstrip("<"):
        if ch.isdigit():
            count += ch
            continue
        n = int(count or 1)
        count = ""
        size = struct.calcsize("<" + ch)
        for _ in range(1 if ch == "s" else n):
            if ch in "fd":
                out.append((offset, ch))
            offset += n * size if ch == "s" else size
    return out


FLOAT_OFFSETS = {c.id: _float_offsets(c.unpacker.format) for c in MESSAGE_CLASSES}


@st.composite
def random_payload(draw: st.DrawFn) -> tuple[Any, bytes]:
    """(message class, payload): random bytes of the full payload size (every value of every
    field, wrong enums, NaNs with any payload bits), with special floats written into some
    float fields (NaN, inf, float32/64 extremes, denormals, -0)."""
    cls = draw(st.sampled_from(MESSAGE_CLASSES))
    payload = bytearray(draw(st.binary(min_size=cls.unpacker.size, max_size=cls.unpacker.size)))
    offsets = FLOAT_OFFSETS[cls.id]
    if offsets:
        for i in draw(st.lists(st.integers(0, len(offsets) - 1), max_size=4)):
            offset, code = offsets[i]
            struct.pack_into("<" + code, payload, offset, draw(st.sampled_from(SPECIAL_FLOATS)))
    return cls, bytes(payload)


@dataclasses.dataclass
class Sender:
    """One (sysid, compid) sending frames with its own sequence numbers."""

    sysid: int
    compid: int
    seq: int

    def _next_seq(self) -> int:
        seq = self.seq
        self.seq = (seq + 1) % 256
        return seq

    def v2(self, cls: Any, payload: bytes) -> bytes:
        """A MAVLink 2 frame built by hand (trailing zeros stripped, CRC with CRC_EXTRA)."""
        plen = len(payload)
        while plen > 1 and payload[plen - 1] == 0:
            plen -= 1
        body = struct.pack("<BBBBBBHB", plen, 0, 0, self._next_seq(), self.sysid, self.compid,
                           cls.id & 0xFFFF, cls.id >> 16) + payload[:plen]
        crc = dialect.x25crc(body)
        crc.accumulate(bytes([cls.crc_extra]))
        return b"\xfd" + body + struct.pack("<H", crc.crc)

    def v1(self, msg: Any) -> bytes:
        """A MAVLink 1 frame packed by pymavlink."""
        mav = dialect.MAVLink(None, self.sysid, self.compid)
        mav.seq = self._next_seq()
        return bytes(msg.pack(mav, force_mavlink1=True))


@st.composite
def valid_frames(draw: st.DrawFn, min_size: int = 1, max_size: int = 20) -> list[bytes]:
    """Frames of any message of the dialect from 1-3 senders (random ids, each with continuous
    sequence numbers); one in six is a MAVLink 1 frame."""
    addresses = draw(st.lists(st.tuples(st.integers(1, 255), st.integers(0, 255)), min_size=1, max_size=3,
                              unique=True))
    senders = [Sender(sysid, compid, draw(st.integers(0, 255))) for sysid, compid in addresses]
    frames = []
    for _ in range(draw(st.integers(min_size, max_size))):
        sender = draw(st.sampled_from(senders))
        if draw(st.integers(0, 5)) == 0:
            frames.append(sender.v1(draw(pymavlink_message())))
        else:
            frames.append(sender.v2(*draw(random_payload())))
    return frames


@st.composite
def chunked(draw: st.DrawFn, data: bytes) -> list[bytes]:
    """``data`` split at random points (sizes from 1 byte to everything at once)."""
    if not data:
        return []
    cuts = sorted(set(draw(st.lists(st.integers(1, max(1, len(data) - 1)), max_size=12))))
    bounds = [0, *cuts, len(data)]
    return [data[a:b] for a, b in itertools.pairwise(bounds) if b > a]


def feed_all(codec: MavlinkCodec, chunks: Iterable[bytes]) -> list[Received]:
    out: list[Received] = []
    for c in chunks:
        out += codec.feed(c)
    return out


def pymavlink_floats(frame: bytes) -> list[float]:
    """Every float field of a frame as pymavlink's own decoder reads it (the reference)."""
    mav = dialect.MAVLink(None)
    msg = mav.decode(bytearray(frame))
    values: list[float] = []
    for name, ftype in zip(msg.fieldnames, msg.fieldtypes, strict=True):
        if ftype in ("float", "double"):
            v = getattr(msg, name)
            values += list(v) if isinstance(v, (list, tuple)) else [v]
    return values


def float_leaves(message: object) -> list[object]:
    """Values of the typed message's float-typed fields (``float``, ``Vec3``, ``Quat``...)."""
    out: list[object] = []
    for f in dataclasses.fields(message):  # type: ignore[arg-type]
        t = str(f.type)
        if "float" in t or t in ("Vec3", "Quat"):
            v = getattr(message, f.name)
            if v is None and "None" in t:
                continue
            out += list(v) if isinstance(v, tuple) else [v]
    return out


def assert_accounted(codec: MavlinkCodec, delivered: list[Received]) -> None:
    """Every byte fed is garbage, part of a delivered frame, or still buffered."""
    c = codec.counters
    assert c.frames_received == len(delivered)
    assert c.nonfinite_frames == sum(rx.nonfinite for rx in delivered)
    assert c.unknown_ids == sum(1 for rx in delivered if rx.msg_id not in dialect.mavlink_map)
    assert c.decode_errors == 0
    assert c.bytes_received == c.garbage_bytes + sum(len(rx.raw) for rx in delivered) + codec.buffered


# ------------------------------------------------------------------------ properties

@settings(max_examples=150, deadline=None)
@given(st.binary(max_size=2000), st.data())
def test_random_bytes_are_all_accounted_for(data: bytes, draw: st.DataObject) -> None:
    codec = MavlinkCodec(255, 190)
    delivered = feed_all(codec, draw.draw(chunked(data)))
    assert codec.counters.bytes_received == len(data)
    assert_accounted(codec, delivered)
    assert codec.buffered <= 280 + 13


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(valid_frames(), st.data())
def test_valid_frames_with_random_fields_are_all_delivered(frames: list[bytes], draw: st.DataObject) -> None:
    codec = MavlinkCodec(255, 190)
    delivered = feed_all(codec, draw.draw(chunked(b"".join(frames))))
    assert [rx.raw for rx in delivered] == frames
    c = codec.counters
    assert (c.crc_errors, c.bad_frames, c.garbage_bytes, c.unknown_ids, c.decode_errors) == (0, 0, 0, 0, 0)
    assert (c.frames_dropped, c.duplicates) == (0, 0)
    assert codec.buffered == 0
    assert_accounted(codec, delivered)
    for rx, frame in zip(delivered, frames, strict=True):
        assert rx.mavlink_version == (1 if frame[0] == 0xFE else 2)
        assert rx.msg_id in dialect.mavlink_map
        # a wrong enum or an out-of-range value never turns a known frame into something else
        name = dialect.mavlink_map[rx.msg_id].msgname
        assert not isinstance(rx.message, Unknown) or rx.message.name == name
        for v in float_leaves(rx.message):
            assert type(v) is float, (rx.message, v)
        # NaN / inf anywhere in the frame (pymavlink's decode is the reference) <=> flagged
        assert rx.nonfinite == (not all(math.isfinite(v) for v in pymavlink_floats(frame)))
        if not rx.nonfinite:
            assert all(math.isfinite(v) for v in float_leaves(rx.message))  # type: ignore[arg-type]


# -- typed messages through the codec's own encoder

VEC3 = st.tuples(FLOAT32, FLOAT32, FLOAT32)
QUAT = st.tuples(FLOAT32, FLOAT32, FLOAT32, FLOAT32)
#: vehicle times: up to the uint32 ms range, plus negative / NaN / huge ones that cannot be encoded
TIME = st.one_of(st.integers(0, 2**32 - 1).map(lambda ms: ms / 1000.0),
                 st.sampled_from([-1.0, math.nan, math.inf, 1e300, 2**32 / 1000.0]))
U8 = st.integers(-1, 256)  # one either side of the range: EncodeError
NAME = st.text(max_size=20).filter(lambda s: s not in ("DOBS", "ETA"))

TYPED = st.one_of(
    st.builds(LocalPosition, TIME, VEC3, VEC3),
    st.builds(AttitudeQuaternion, TIME, QUAT, VEC3),
    st.builds(AttitudeTarget, TIME, QUAT, VEC3, FLOAT32, U8),
    st.builds(SetAttitudeTarget, TIME, U8, U8, QUAT, VEC3, FLOAT32, U8),
    st.builds(CommandLong, U8, U8, st.integers(-1, 70000), U8, FLOAT32, FLOAT32, FLOAT32, FLOAT32, FLOAT32,
              FLOAT32, FLOAT32),
    st.builds(CommandAck, st.integers(0, 70000), U8, U8, st.integers(-(2**31), 2**31), U8, U8),
    st.builds(Heartbeat, U8, U8, U8, st.integers(-1, 2**32), U8, U8),
    st.builds(ParamSet, U8, U8, st.text(max_size=17), FLOAT32, U8),
    st.builds(ParamValue, st.text(max_size=17), FLOAT32, U8, st.integers(0, 70000), st.integers(0, 70000)),
    st.builds(StatusText, st.integers(0, 255), st.text(max_size=52), st.integers(0, 2**16), U8),
    st.builds(NamedValueFloat, TIME, st.text(max_size=11), FLOAT32),
    st.builds(DebugVect, st.integers(0, 2**40).map(lambda us: us / 1e6), NAME, VEC3),
)


@settings(max_examples=300, deadline=None)
@given(st.lists(TYPED, min_size=1, max_size=10), st.data())
def test_typed_messages_encode_or_raise_encode_error_and_decode_flagged(messages: list[Any],
                                                                         draw: st.DataObject) -> None:
    vehicle = MavlinkCodec(1, 1)
    sent: list[tuple[Any, bytes]] = []
    for m in messages:
        try:
            sent.append((m, vehicle.encode(m)))
        except EncodeError:
            continue      # a value the wire cannot carry: refused with the codec's own error
    ground = MavlinkCodec(255, 190)
    delivered = feed_all(ground, draw.draw(chunked(b"".join(f for _, f in sent))))
    assert [rx.raw for rx in delivered] == [f for _, f in sent]
    assert_accounted(ground, delivered)
    for rx, (m, _) in zip(delivered, sent, strict=True):
        assert type(rx.message) is type(m)
        got = float_leaves(rx.message)
        assert all(type(v) is float for v in got)
        want_nonfinite = not all(math.isfinite(v) for v in float_leaves(m))  # type: ignore[arg-type]
        assert rx.nonfinite == want_nonfinite
        assert (not all(math.isfinite(v) for v in got)) == want_nonfinite  # type: ignore[arg-type]
        # the integers that matter to the receivers come through unchanged
        for name in ("target_system", "target_component", "command", "type_mask", "result", "custom_mode"):
            if hasattr(m, name):
                assert getattr(rx.message, name) == getattr(m, name)


# -- corrupted streams

@st.composite
def damaged_stream(draw: st.DrawFn) -> tuple[list[bytes], bytes, int]:
    """(the intact frames, the stream, number of frames corrupted past their header).

    Each frame is kept, truncated, bit-flipped (1-3 bits anywhere), replaced by random
    bytes, or preceded by random bytes (magic bytes likely, so false frame starts happen).
    """
    frames = draw(valid_frames(min_size=1, max_size=12))
    intact: list[bytes] = []
    out = b""
    payload_flips = 0
    for f in frames:
        op = draw(st.sampled_from(["keep", "keep", "truncate", "flip", "replace", "prefix"]))
        if op == "keep":
            intact.append(f)
            out += f
        elif op == "truncate":
            out += f[: draw(st.integers(0, len(f) - 1))]
        elif op == "flip":
            bad = bytearray(f)
            positions = draw(st.lists(st.integers(0, len(f) * 8 - 1), min_size=1, max_size=3, unique=True))
            for p in positions:
                bad[p // 8] ^= 1 << (p % 8)
            hlen = 10 if f[0] == 0xFD else 6
            if all(p // 8 >= hlen for p in positions):
                payload_flips += 1      # header intact: the codec must see a CRC error here
            out += bytes(bad)
        elif op == "replace":
            out += draw(st.binary(min_size=1, max_size=40))
        else:
            junk = st.lists(st.sampled_from([0x00, 0x01, 0xFD, 0xFE, 0xFF, 0x55]) | st.integers(0, 255),
                            min_size=1, max_size=30)
            out += bytes(draw(junk))
            intact.append(f)
            out += f
    # enough non-frame bytes at the end to refute any false frame start (a frame is < 281 bytes)
    return intact, out + bytes(300), payload_flips


@pytest.mark.integration
@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(damaged_stream(), st.data())
def test_corrupted_frames_are_counted_and_never_hide_intact_ones(case: tuple[list[bytes], bytes, int],
                                                                  draw: st.DataObject) -> None:
    # derandomize: a CRC-16 lets one random corruption in 65536 through; with a fixed set of
    # examples that is decided once, not as a rare flaky failure.
    intact, stream, payload_flips = case
    codec = MavlinkCodec(255, 190)
    delivered = feed_all(codec, draw.draw(chunked(stream)))
    c = codec.counters
    typed = [rx for rx in delivered if rx.msg_id in dialect.mavlink_map]
    # every intact frame, in order, byte for byte; a corrupted frame never passes as a known one
    assert [rx.raw for rx in typed] == intact
    # the rest of what was delivered: a flipped id byte the dialect does not know (not CRC-checkable)
    assert all(isinstance(rx.message, Unknown) for rx in delivered if rx.msg_id not in dialect.mavlink_map)
    assert codec.buffered == 0
    assert_accounted(codec, delivered)
    assert c.crc_errors >= payload_flips
    corrupted = len(stream) - 300 - sum(len(f) for f in intact)
    assert (c.garbage_bytes - 300) + sum(len(rx.raw) for rx in delivered if rx not in typed) == corrupted


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(min_size=1, max_size=400), valid_frames(max_size=6), st.data())
def test_parser_resyncs_after_random_garbage(junk: bytes, frames: list[bytes], draw: st.DataObject) -> None:
    # A codec that already verified one frame (as on a running link), then noise, then frames.
    lead = Sender(42, 42, 0).v1(dialect.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))
    codec = MavlinkCodec(255, 190)
    # the noise is not followed by a frame start right away: a 0xFD at its start would be an
    # acceptable (if unlikely) unknown-id frame when in sync; the 300 zeros refute everything
    stream = lead + b"\x00" + junk + bytes(300) + b"".join(frames) + bytes(300)
    delivered = feed_all(codec, draw.draw(chunked(stream)))
    assert delivered[0].raw == lead
    assert [rx.raw for rx in delivered if rx.msg_id in dialect.mavlink_map][-len(frames):] == frames
    assert_accounted(codec, delivered)


@pytest.mark.parametrize("chunk", [1, 7, 64, 100_000])
def test_truncated_frame_at_every_length_then_intact_frames(chunk: int) -> None:
    """Deterministic companion of the fuzz above: each prefix of a frame, then good frames."""
    mav = dialect.MAVLink(None, 1, 1)
    victim = bytes(dialect.MAVLink_set_attitude_target_message(
        1, 1, 1, 0, [math.nan, 1.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5).pack(mav))
    tail = []
    for i in range(25):
        mav.seq = i + 1
        tail.append(bytes(dialect.MAVLink_local_position_ned_message(i, *[float(i)] * 6).pack(mav)))
    for k in range(len(victim)):
        stream = victim[:k] + b"".join(tail) + bytes(300)
        codec = MavlinkCodec(255, 190)
        delivered = feed_all(codec, [stream[i:i + chunk] for i in range(0, len(stream), chunk)])
        assert [rx.raw for rx in delivered if rx.msg_id in dialect.mavlink_map] == tail, k
        assert_accounted(codec, delivered)


@pytest.mark.parametrize("version", [1, 2])
def test_noise_after_a_good_frame_does_not_swallow_the_next_intact_frame(version: int) -> None:
    """Found by test_corrupted_frames_are_counted_and_never_hide_intact_ones (random mode)."""
    vehicle = MavlinkCodec(1, 1)
    frames = [vehicle.encode(Heartbeat(2, 12, 0, i, 3)) for i in range(3)]
    # 6 / 10 bytes of noise: a v1 / v2 header from sender 0/0 with unknown id 255 / 0x332211
    # and a payload length that makes the fake frame end exactly where frames[2] starts
    if version == 1:
        noise = bytes([0xFE, len(frames[1]) - 2, 0, 0, 0, 255])
    else:
        noise = bytes([0xFD, len(frames[1]) - 2, 0, 0, 0, 0, 0, 0x11, 0x22, 0x33])
    ground = MavlinkCodec(255, 190)
    delivered = ground.feed(frames[0] + noise + frames[1] + frames[2])
    assert [rx.raw for rx in delivered if not isinstance(rx.message, Unknown)] == frames
