"""The optimized receive path of MavlinkCodec against a straightforward reference.

``ReferenceCodec`` below is the codec's receive path as it was before the hot path was
optimized, kept deliberately plain: a bytearray buffer, one candidate frame at a time,
pymavlink's x25crc for the CRC check, pymavlink's own ``MAVLink.decode`` to unpack the
fields and a generic non-finite scan over the decoded message. It shares everything
else with :class:`MavlinkCodec` (the typed decoders in ``_DECODERS``, the signing and
sequence bookkeeping it owns are re-implemented here too).

Long seeded random streams (every typed message, untyped dialect messages, ids not in the
dialect, MAVLink 1, signed frames, oversized payloads, bad flags, NaN/inf fields,
garbage full of start bytes, corrupted and truncated frames, duplicates and gaps) are
fed whole, one byte at a time and in random chunks, to both codecs; every event
(``repr`` is exact for floats, NaN included), every counter, every sender's statistics
and the buffered byte count must be identical.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import random
import struct
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as dialect

from link import codec as codec_mod
from link import framing
from link.codec import MavlinkCodec, signing_timestamp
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
    Received,
    SetAttitudeTarget,
    SetMode,
    StatusText,
    SysStatus,
    Timesync,
    Unknown,
)

# ------------------------------------------------------------------- reference


def _ref_has_nonfinite(m: Any) -> bool:
    for name in m.get_fieldnames():
        value = getattr(m, name, None)
        if isinstance(value, float):
            if not math.isfinite(value):
                return True
        elif isinstance(value, list):
            for item in value:
                if isinstance(item, float) and not math.isfinite(item):
                    return True
    return False


def _ref_crc16(data: bytes) -> int:
    return int(dialect.x25crc(data).crc)


class ReferenceCodec(MavlinkCodec):
    """The plain receive path (the pre-optimization implementation), same public API."""

    def __init__(self, system_id: int, component_id: int) -> None:
        super().__init__(system_id, component_id)
        self._ref_mav = dialect.MAVLink(None)
        self._ref_buf = bytearray()
        self._ref_pos = 0
        self._ref_in_sync = True

    def receive_data(self, data: bytes | bytearray | memoryview) -> None:
        if not data:
            return
        self._counters.bytes_received += len(data)
        self._ref_buf += data
        self._ref_parse()

    @property
    def buffered(self) -> int:
        return len(self._ref_buf) - self._ref_pos

    def _ref_skip(self, n: int) -> None:
        self._ref_pos += n
        self._counters.garbage_bytes += n
        self._ref_in_sync = False

    def _ref_parse(self) -> None:
        buf = self._ref_buf
        c = self._counters
        while True:
            pos = self._ref_pos
            avail = len(buf) - pos
            if avail <= 0:
                break
            stx = buf[pos]
            if stx not in (0xFD, 0xFE):
                nxt = pos
                while nxt < len(buf) and buf[nxt] not in (0xFD, 0xFE):
                    nxt += 1
                self._ref_skip(nxt - pos)
                continue
            if stx == 0xFD:
                if avail < 10:
                    break
                plen = buf[pos + 1]
                iflags = buf[pos + 2]
                if iflags & ~0x01:
                    c.bad_frames += 1
                    self._ref_skip(1)
                    continue
                hlen = 10
                msg_id = buf[pos + 7] | (buf[pos + 8] << 8) | (buf[pos + 9] << 16)
                signed = bool(iflags & 0x01)
                total = hlen + plen + 2 + (13 if signed else 0)
                version = 2
            else:
                if avail < 6:
                    break
                plen = buf[pos + 1]
                hlen = 6
                msg_id = buf[pos + 5]
                known = codec_mod._MAP.get(msg_id)
                if known is not None and plen > int(known.unpacker.size):
                    c.bad_frames += 1          # MAVLink 1 has no extensions: no longer payload
                    self._ref_skip(1)
                    continue
                signed = False
                total = hlen + plen + 2
                version = 1
            if avail < total:
                break
            frame = bytes(buf[pos : pos + total])
            cls = codec_mod._MAP.get(msg_id)
            if cls is None:
                if not self._ref_in_sync:
                    self._ref_skip(1)
                    continue
                if avail == total:
                    break
                if buf[pos + total] not in (0xFD, 0xFE):
                    self._ref_skip(1)
                    continue
                inside = self._ref_verified_inside(pos + 1, pos + total)
                if inside is None:
                    break
                if inside:
                    self._ref_skip(1)
                    continue
            else:
                end = hlen + plen
                crc = frame[end] | (frame[end + 1] << 8)
                if _ref_crc16(frame[1:end] + bytes((int(cls.crc_extra),))) != crc:
                    c.crc_errors += 1
                    self._ref_skip(1)
                    continue
            self._ref_pos = pos + total
            self._ref_in_sync = True
            self._ref_deliver(frame, msg_id, version, signed, cls)
        if self._ref_pos:
            del buf[: self._ref_pos]
            self._ref_pos = 0

    def _ref_verified_inside(self, start: int, stop: int) -> bool | None:
        """A CRC-valid dialect frame starts in [start, stop): True, False, None = not enough data."""
        buf = self._ref_buf
        pending = False
        for p in range(start, stop):
            if buf[p] not in (0xFD, 0xFE):
                continue
            hlen = 10 if buf[p] == 0xFD else 6
            if p + hlen > len(buf):
                pending = True
                continue
            iflags = buf[p + 2] if hlen == 10 else 0
            msg_id = buf[p + 7] | (buf[p + 8] << 8) | (buf[p + 9] << 16) if hlen == 10 else buf[p + 5]
            cls = codec_mod._MAP.get(msg_id)
            if cls is None or iflags & ~0x01 or (hlen == 6 and buf[p + 1] > int(cls.unpacker.size)):
                continue
            end = p + hlen + buf[p + 1]
            if end + 2 + (13 if iflags & 0x01 else 0) > len(buf):
                pending = True
                continue
            if _ref_crc16(bytes(buf[p + 1 : end]) + bytes((int(cls.crc_extra),))) == buf[end] | (buf[end + 1] << 8):
                return True
        return None if pending else False

    def _ref_check_signature(self, frame: bytes, sysid: int, compid: int) -> str:
        assert self._key is not None
        link_id = frame[-13]
        ts = int.from_bytes(frame[-12:-6], "little")
        if hashlib.sha256(self._key + frame[:-6]).digest()[:6] != frame[-6:]:
            return "bad_signature"
        key = (link_id, sysid, compid)
        last = self._stream_ts.get(key)
        if last is not None:
            if ts <= last:
                return "replayed"
        elif ts + 60 * 100_000 < int(self._tx.signing.timestamp):
            return "replayed"
        self._stream_ts[key] = ts
        if ts > int(self._tx.signing.timestamp):
            self._tx.signing.timestamp = ts
        return ""

    def _ref_track(self, sysid: int, compid: int, seq: int) -> None:
        s = self._senders.get((sysid, compid))
        if s is None:
            self._senders[(sysid, compid)] = codec_mod._Sender(frames=1, dropped=0, last_seq=seq)
            return
        gap = (seq - s.last_seq - 1) % 256
        if gap == 255:
            self._counters.duplicates += 1
        else:
            s.dropped += gap
            self._counters.frames_dropped += gap
        s.frames += 1
        s.last_seq = seq

    def _ref_deliver(self, frame: bytes, msg_id: int, version: int, signed: bool, cls: Any) -> None:
        c = self._counters
        if version == 2:
            seq, sysid, compid = frame[4], frame[5], frame[6]
        else:
            seq, sysid, compid = frame[2], frame[3], frame[4]
        verified = False
        link_id: int | None = None
        if self._key is not None:
            if signed:
                why = self._ref_check_signature(frame, sysid, compid)
                if why == "replayed":
                    c.replayed += 1
                    return
                if why:
                    c.signature_errors += 1
                    return
                verified = True
                link_id = frame[-13]
            elif self._allow_unsigned is None or not self._allow_unsigned(msg_id):
                c.unsigned_rejected += 1
                return
        self._ref_track(sysid, compid, seq)
        nonfinite = False
        message: Message
        if cls is None:
            message = Unknown(msg_id, f"UNKNOWN_{msg_id}")
            c.unknown_ids += 1
        else:
            try:
                pm = self._ref_mav.decode(bytearray(frame))
                decoder = codec_mod._DECODERS.get(msg_id)
                message = decoder(pm) if decoder is not None else Unknown(msg_id, str(cls.msgname))
                nonfinite = _ref_has_nonfinite(pm)
            except Exception:
                c.decode_errors += 1
                return
        if nonfinite:
            c.nonfinite_frames += 1
        c.frames_received += 1
        self._events.append(
            Received(
                message=message, sysid=sysid, compid=compid, seq=seq, msg_id=msg_id,
                mavlink_version=version, signed=verified, link_id=link_id, raw=frame,
                nonfinite=nonfinite,
            )
        )


# ---------------------------------------------------------------- random input

SPECIAL_FLOATS = (math.nan, math.inf, -math.inf, -0.0, 0.0, 1e-45, 3.4e38)


def _f(rng: random.Random) -> float:
    if rng.random() < 0.04:
        return rng.choice(SPECIAL_FLOATS)
    return rng.uniform(-100.0, 100.0)


def _v(rng: random.Random) -> tuple[float, float, float]:
    return (_f(rng), _f(rng), _f(rng))


def _q(rng: random.Random) -> tuple[float, float, float, float]:
    return (_f(rng), _f(rng), _f(rng), _f(rng))


def _t(rng: random.Random) -> float:
    return rng.randrange(0, 2**32) / 1000.0


def _text(rng: random.Random, max_bytes: int) -> str:
    alphabet = "abcXYZ_09 °µ"
    while True:
        s = "".join(rng.choice(alphabet) for _ in range(rng.randrange(0, max_bytes + 1)))
        if len(s.encode()) <= max_bytes:
            return s


def _u(rng: random.Random, bits: int) -> int:
    return rng.randrange(0, 1 << bits)


def _i(rng: random.Random, bits: int) -> int:
    return rng.randrange(-(1 << (bits - 1)), 1 << (bits - 1))


MAKERS: list[Callable[[random.Random], Message]] = [
    lambda r: Heartbeat(_u(r, 8), _u(r, 8), _u(r, 8), _u(r, 32), _u(r, 8), _u(r, 8)),
    lambda r: LocalPosition(_t(r), _v(r), _v(r)),
    lambda r: AttitudeQuaternion(_t(r), _q(r), _v(r)),
    lambda r: Attitude(_t(r), _f(r), _f(r), _f(r), _v(r)),
    lambda r: AttitudeTarget(_t(r), _q(r), _v(r), _f(r), _u(r, 8)),
    lambda r: SetAttitudeTarget(_t(r), _u(r, 8), _u(r, 8), _q(r), _v(r), _f(r), _u(r, 8)),
    lambda r: CommandLong(_u(r, 8), _u(r, 8), _u(r, 16), _u(r, 8), *(_f(r) for _ in range(7))),
    lambda r: CommandAck(_u(r, 16), _u(r, 8), _u(r, 8), _i(r, 32), _u(r, 8), _u(r, 8)),
    lambda r: StatusText(_u(r, 8), _text(r, 50), _u(r, 16), _u(r, 8)),
    lambda r: Timesync(_i(r, 64), _i(r, 64)),
    lambda r: SysStatus(
        _u(r, 32), _u(r, 32), _u(r, 32), _u(r, 16) / 1000.0,
        r.choice([None, _u(r, 16) / 1000.0]), r.choice([None, _i(r, 15) / 100.0]),
        r.choice([None, r.randrange(0, 101)]), _u(r, 16) / 10000.0, _u(r, 16),
    ),
    lambda r: ExtendedSysState(_u(r, 8), _u(r, 8)),
    lambda r: HomePosition(
        _i(r, 32) / 1e7, _i(r, 32) / 1e7, _i(r, 32) / 1000.0, _v(r), _q(r), _v(r), _u(r, 63) / 1e6
    ),
    lambda r: GlobalPosition(
        _t(r), _i(r, 32) / 1e7, _i(r, 32) / 1e7, _i(r, 32) / 1000.0, _i(r, 32) / 1000.0,
        (_i(r, 16) / 100.0, _i(r, 16) / 100.0, _i(r, 16) / 100.0), r.choice([None, r.randrange(36000) / 100.0]),
    ),
    lambda r: GpsRaw(
        _u(r, 63) / 1e6, _u(r, 8), _i(r, 32) / 1e7, _i(r, 32) / 1e7, _i(r, 32) / 1000.0,
        *(r.choice([None, r.randrange(0xFFFF) / 100.0]) for _ in range(3)),
        r.choice([None, r.randrange(36000) / 100.0]), r.choice([None, r.randrange(255)]),
    ),
    lambda r: AutopilotVersion(
        _u(r, 64), _u(r, 32), _u(r, 32), _u(r, 32), _u(r, 32), _u(r, 16), _u(r, 16), _u(r, 64),
        r.randbytes(r.randrange(9)), r.randbytes(r.randrange(9)), r.randbytes(r.randrange(9)),
        r.randbytes(r.randrange(19)),
    ),
    lambda r: ParamValue(_text(r, 16), _f(r), _u(r, 8), _u(r, 16), _u(r, 16)),
    lambda r: ParamSet(_u(r, 8), _u(r, 8), _text(r, 16), _f(r), _u(r, 8)),
    lambda r: ParamRequestRead(_u(r, 8), _u(r, 8), _text(r, 16), _i(r, 16)),
    lambda r: ParamRequestList(_u(r, 8), _u(r, 8)),
    lambda r: SetMode(_u(r, 8), _u(r, 8), _u(r, 32)),
    lambda r: NamedValueFloat(_t(r), _text(r, 10), _f(r)),
    lambda r: DebugVect(_u(r, 63) / 1e6, r.choice(["DOBS", "ETA", "FOO", _text(r, 10)]), _v(r)),
    lambda r: DisturbanceEstimate(_u(r, 63) / 1e6, _v(r)),
    lambda r: AdaptiveBoundEstimate(_u(r, 63) / 1e6, _v(r)),
    lambda r: RadioStatus(_u(r, 8), _u(r, 8), _u(r, 8), _u(r, 8), _u(r, 8), _u(r, 16), _u(r, 16)),
]

DIALECT_IDS = sorted(dialect.mavlink_map)


def test_makers_cover_every_typed_message() -> None:
    rng = random.Random(0)
    assert {type(make(rng)) for make in MAKERS} == set(codec_mod._ENCODERS)


def craft(
    msg_id: int,
    payload: bytes,
    *,
    seq: int = 0,
    sysid: int = 1,
    compid: int = 1,
    crc_extra: int | None = None,
    iflags: int = 0,
    v1: bool = False,
    signature: bytes = b"",
) -> bytes:
    """A frame with any payload, its CRC computed with the dialect's CRC_EXTRA (if any)."""
    if crc_extra is None:
        cls = dialect.mavlink_map.get(msg_id)
        crc_extra = None if cls is None else int(cls.crc_extra)
    if v1:
        header = struct.pack("<BBBBBB", 0xFE, len(payload), seq, sysid, compid, msg_id)
    else:
        header = struct.pack(
            "<BBBBBBBHB", 0xFD, len(payload), iflags, 0, seq, sysid, compid, msg_id & 0xFFFF, msg_id >> 16
        )
    body = header[1:] + payload + (bytes((crc_extra,)) if crc_extra is not None else b"")
    return header + payload + struct.pack("<H", dialect.x25crc(body).crc) + signature


def random_payload(rng: random.Random, msg_id: int) -> bytes:
    """Random payload bytes for a dialect message, of any length (short, exact, too long),
    with float32 NaN/inf patterns sprinkled in."""
    size = int(dialect.mavlink_map[msg_id].unpacker.size)
    n = rng.choice([size, size, rng.randrange(0, size + 1), min(255, size + rng.randrange(1, 20))])
    out = bytearray(rng.randbytes(n))
    for _ in range(rng.randrange(3)):
        if n >= 4:
            at = rng.randrange(0, n - 3)
            out[at : at + 4] = rng.choice([b"\x00\x00\xc0\x7f", b"\x00\x00\x80\x7f", b"\x00\x00\x80\xff"])
    if rng.random() < 0.3:
        out = out.rstrip(b"\x00")  # what a MAVLink 2 sender does
    return bytes(out)


def garbage(rng: random.Random) -> bytes:
    kind = rng.randrange(5)
    n = rng.randrange(1, 40)
    if kind == 0:
        return rng.randbytes(n)
    if kind == 1:  # start bytes galore
        return bytes(rng.choice([0xFD, 0xFE, 0x00, rng.randrange(256)]) for _ in range(n))
    if kind == 2:  # a false v2 start claiming a long payload and an unknown id
        return bytes([0xFD, rng.randrange(256), 0, 0, 0, 1, 1]) + rng.randbytes(3 + rng.randrange(5))
    if kind == 3:  # a false v1 start
        return bytes([0xFE, rng.randrange(256), 0, 1, 1, rng.randrange(256)])
    return b"\x00" * n


class Sender:
    """One MAVLink sender: a codec for typed messages plus its own sequence number."""

    def __init__(self, sysid: int, compid: int, key: bytes | None = None, ts: int = 0) -> None:
        self.codec = MavlinkCodec(sysid, compid)
        if key is not None:
            self.codec.setup_signing(key, link_id=sysid % 7, initial_timestamp=ts)
        self.sysid, self.compid = sysid, compid

    def seq(self) -> int:
        return self.codec.next_sequence

    def bump(self) -> None:
        """Use up one sequence number (after a crafted frame, or to make a gap)."""
        self.codec.encode(Heartbeat(0, 0, 0, 0, 0))


def random_stream(seed: int, n_pieces: int, *, signing_key: bytes | None = None) -> bytes:
    rng = random.Random(seed)
    ts0 = signing_timestamp(1_700_000_000.0)
    senders = [Sender(1, 1), Sender(255, 190), Sender(2, 1), Sender(51, 68)]
    if signing_key is not None:
        senders += [Sender(1, 1, signing_key, ts0), Sender(3, 1, signing_key, ts0 + 5),
                    Sender(4, 1, bytes(32), ts0 + 10**9)]  # the last one has a wrong key
    out = bytearray()
    last_frame = b""
    for _ in range(n_pieces):
        s = rng.choice(senders)
        roll = rng.random()
        frame: bytes
        if roll < 0.50:
            try:
                frame = s.codec.encode(rng.choice(MAKERS)(rng))
            except codec_mod.EncodeError:
                continue
        elif roll < 0.62:  # a dialect message quadii has no type for, or a typed one, raw
            msg_id = rng.choice(DIALECT_IDS)
            frame = craft(msg_id, random_payload(rng, msg_id), seq=s.seq(), sysid=s.sysid, compid=s.compid)
            s.bump()
        elif roll < 0.66:  # MAVLink 1
            msg_id = rng.choice([i for i in DIALECT_IDS if i < 256])
            frame = craft(msg_id, random_payload(rng, msg_id), seq=s.seq(), sysid=s.sysid,
                          compid=s.compid, v1=True)
            s.bump()
        elif roll < 0.70:  # an id not in the dialect
            msg_id = rng.choice([42424, 0xFFFFFF, 300, 5000])
            frame = craft(msg_id, rng.randbytes(rng.randrange(0, 40)), seq=s.seq(), sysid=s.sysid,
                          compid=s.compid)
            s.bump()
        elif roll < 0.72:  # unknown incompatibility flags
            frame = craft(0, bytes(9), seq=s.seq(), iflags=rng.choice([0x02, 0x81, 0xFF]))
            s.bump()
        elif roll < 0.74:  # a signed-looking frame with a random signature block
            frame = craft(0, bytes(9), seq=s.seq(), iflags=0x01, signature=rng.randbytes(13))
            s.bump()
        elif roll < 0.78 and last_frame:  # a duplicate (radio retransmit)
            frame = last_frame
        elif roll < 0.80:  # a lost frame: the sequence jumps
            for _ in range(rng.randrange(1, 5)):
                s.bump()
            continue
        else:
            out += garbage(rng)
            continue
        last_frame = frame
        if rng.random() < 0.08:  # corrupt a byte
            bad = bytearray(frame)
            bad[rng.randrange(len(bad))] ^= rng.randrange(1, 256)
            frame = bytes(bad)
        elif rng.random() < 0.03:  # truncated
            frame = frame[: rng.randrange(1, len(frame))]
        out += frame
    # A clean tail so held false starts are resolved the same way at the end.
    tail = Sender(9, 9)
    for i in range(25):
        out += tail.codec.encode(Heartbeat(2, 12, 0, i, 4))
    return bytes(out)


def chunkings(data: bytes, rng: random.Random) -> Iterator[tuple[str, list[bytes]]]:
    yield "whole", [data]
    yield "bytewise", [data[i : i + 1] for i in range(len(data))]
    for label, hi in (("small", 8), ("datagrams", 300), ("large", 5000)):
        chunks, i = [], 0
        while i < len(data):
            k = rng.randrange(1, hi + 1)
            chunks.append(data[i : i + k])
            i += k
        yield label, chunks


Outcome = tuple[list[str], dict[str, int], list[tuple[int, int, tuple[int, int, int]]], int, int]


def run_codec(codec: MavlinkCodec, chunks: list[bytes], rng: random.Random) -> Outcome:
    events: list[Received] = []
    for chunk in chunks:
        # Feed bytes, bytearrays and memoryviews alike; take events at random moments.
        kind = rng.randrange(3)
        piece: bytes | bytearray | memoryview = (
            chunk if kind == 0 else bytearray(chunk) if kind == 1 else memoryview(chunk)
        )
        codec.receive_data(piece)
        if rng.random() < 0.5:
            events += codec.events()
        elif rng.random() < 0.5:
            rx = codec.next_event()
            if rx is not None:
                events.append(rx)
    events += codec.events()
    stats = []
    for sysid in range(256):
        for compid in range(256):
            st = codec.sender_stats(sysid, compid)
            if st is not None:
                stats.append((sysid, compid, (st.frames, st.dropped, st.last_seq)))
    return ([repr(e) for e in events], dataclasses.asdict(codec.counters), stats, codec.buffered,
            codec.signing_timestamp)


def assert_same(got: Outcome, want: Outcome, label: str) -> None:
    g_ev, w_ev = got[0], want[0]
    assert len(g_ev) == len(w_ev), label
    for i, (a, b) in enumerate(zip(g_ev, w_ev, strict=True)):
        assert a == b, f"{label}: event {i} differs"
    assert got[1:] == want[1:], label


# ----------------------------------------------------------------------- tests


@pytest.mark.parametrize("seed", range(6))
def test_random_stream_matches_reference_for_every_split(seed: int) -> None:
    data = random_stream(seed, 1500)
    want = run_codec(ReferenceCodec(255, 190), [data], random.Random(0))
    assert len(want[0]) > 500  # the stream is mostly good frames
    c = want[1]
    assert c["crc_errors"] and c["garbage_bytes"] and c["bad_frames"] and c["unknown_ids"]
    assert c["nonfinite_frames"] and c["duplicates"] and c["frames_dropped"]
    rng = random.Random(seed)
    for label, chunks in chunkings(data, rng):
        feed_rng = random.Random(seed * 1000 + len(chunks))
        got = run_codec(MavlinkCodec(255, 190), chunks, random.Random(feed_rng.random()))
        ref = run_codec(ReferenceCodec(255, 190), chunks, random.Random(feed_rng.random()))
        assert_same(ref, want, f"seed {seed}: reference, {label} vs whole")
        assert_same(got, want, f"seed {seed}: optimized, {label}")


@pytest.mark.parametrize("seed", range(3))
def test_signed_random_stream_matches_reference(seed: int) -> None:
    key = bytes(range(32))
    data = random_stream(100 + seed, 1200, signing_key=key)

    def setup(codec: MavlinkCodec) -> MavlinkCodec:
        codec.setup_signing(
            key, link_id=2, initial_timestamp=signing_timestamp(1_700_000_000.0),
            allow_unsigned=lambda msg_id: msg_id in (0, 109) or msg_id % 3 == 0,
        )
        return codec

    want = run_codec(setup(ReferenceCodec(255, 190)), [data], random.Random(0))
    c = want[1]
    assert c["signature_errors"] and c["unsigned_rejected"]
    assert any("signed=True" in e for e in want[0])
    rng = random.Random(seed)
    for label, chunks in chunkings(data, rng):
        got = run_codec(setup(MavlinkCodec(255, 190)), chunks, random.Random(seed))
        assert_same(got, want, f"signed seed {seed}: optimized, {label}")
    # Without a key, signed frames pass unverified: also identical.
    want = run_codec(ReferenceCodec(1, 1), [data], random.Random(0))
    got = run_codec(MavlinkCodec(1, 1), [data], random.Random(0))
    assert_same(got, want, f"signed seed {seed}: no key")


def test_raising_allow_unsigned_callback_leaves_the_same_state() -> None:
    data = random_stream(7, 600)

    def picky(msg_id: int) -> bool:
        if msg_id == 32:
            raise RuntimeError("policy failed")
        return True

    def feed(codec: MavlinkCodec, chunks: list[bytes]) -> tuple[list[str], dict[str, int], int]:
        codec.setup_signing(bytes(32), allow_unsigned=picky)
        raised = 0
        events: list[str] = []
        for chunk in chunks:
            try:
                codec.receive_data(chunk)
            except RuntimeError:
                raised += 1
            events += [repr(e) for e in codec.events()]
        return events, dataclasses.asdict(codec.counters), raised

    rng = random.Random(3)
    for _label, chunks in chunkings(data, rng):
        if len(chunks) > 5000:
            continue  # bytewise: slow and covered above
        got, want = feed(MavlinkCodec(255, 190), chunks), feed(ReferenceCodec(255, 190), chunks)
        assert got == want
        assert got[2] > 0


def test_every_dialect_message_unpacks_like_pymavlink(monkeypatch: pytest.MonkeyPatch) -> None:
    """Field values handed to the typed decoders are pymavlink's own, for every message of
    the dialect, short, exact and oversized payloads, v1 and v2, NaN/inf included."""
    captured: list[str] = []

    def capture(pm: Any) -> Message:
        fields = {name: getattr(pm, name) for name in pm.get_fieldnames()}
        raws = {k: v for k, v in vars(pm).items() if k.endswith("_raw")}
        captured.append(repr((type(pm).__name__, fields, raws)))
        return Unknown(int(pm.get_msgId()), "captured")

    for msg_id in DIALECT_IDS:
        monkeypatch.setitem(codec_mod._DECODERS, msg_id, capture)

    rng = random.Random(42)
    frames = []
    for seq, msg_id in enumerate(DIALECT_IDS * 4):
        v1 = msg_id < 256 and rng.random() < 0.2
        payload = random_payload(rng, msg_id)
        if v1:  # a MAVLink 1 payload longer than its message is refuted by the framer
            payload = payload[: int(dialect.mavlink_map[msg_id].unpacker.size)]
        frames.append(craft(msg_id, payload, seq=seq % 256, v1=v1))
    data = b"".join(frames)

    want = run_codec(ReferenceCodec(255, 190), [data], random.Random(0))
    ref_captured, captured[:] = list(captured), []
    got = run_codec(MavlinkCodec(255, 190), [data], random.Random(0))
    assert_same(got, want, "every dialect message")
    assert len(captured) == len(ref_captured) == len(frames) - want[1]["decode_errors"]
    for a, b in zip(captured, ref_captured, strict=True):
        assert a == b
    # And directly against MAVLink.decode, independent of the reference codec.
    mav = dialect.MAVLink(None)
    direct = []
    for frame in frames:
        pm = mav.decode(bytearray(frame))
        fields = {name: getattr(pm, name) for name in pm.get_fieldnames()}
        raws = {k: v for k, v in vars(pm).items() if k.endswith("_raw")}
        direct.append(repr((type(pm).__name__, fields, raws)))
    assert captured == direct
    assert want[1]["nonfinite_frames"] > 0


def test_nonfinite_flag_matches_a_generic_scan_for_every_dialect_message() -> None:
    rng = random.Random(5)
    mav = dialect.MAVLink(None)
    for msg_id in DIALECT_IDS:
        for _ in range(6):
            frame = craft(msg_id, random_payload(rng, msg_id))
            (rx,) = MavlinkCodec(255, 190).feed(frame)
            assert rx.nonfinite == _ref_has_nonfinite(mav.decode(bytearray(frame))), msg_id


def test_pure_python_crc_fallback_gives_the_same_results(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without fastcrc the codec checks CRCs with pymavlink's x25crc: same bits, same stream."""
    rng = random.Random(9)
    for _ in range(300):
        body, extra = rng.randbytes(rng.randrange(0, 280)), bytes((rng.randrange(256),))
        assert framing._frame_crc_x25(body, extra) == framing._frame_crc(body, extra)
    monkeypatch.setattr(framing, "_frame_crc", framing._frame_crc_x25)
    data = random_stream(11, 800)
    want = run_codec(ReferenceCodec(255, 190), [data], random.Random(0))
    got = run_codec(MavlinkCodec(255, 190), [data], random.Random(0))
    assert_same(got, want, "x25crc fallback")
