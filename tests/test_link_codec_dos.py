"""The framer's work is bounded per input byte, whatever the garbage (issue #12, item 5).

Work is counted, not timed: every CRC the framer computes goes through
``link.framing._frame_crc``, which these tests wrap with a counter. A flood of start bytes
or a frame start that keeps the framer waiting must cost at most a few CRCs per byte
received, however the bytes are split; the results stay exactly those of the plain
reference framer of test_link_codec_perf_equivalence.py. Timings against pymavlink are in
benchmarks/bench_link_garbage.py.
"""

from __future__ import annotations

import dataclasses
import random
import struct
from collections.abc import Callable

import pytest
from pymavlink.dialects.v20 import common as dialect

from link import framing
from link.codec import MavlinkCodec
from link.messages import Heartbeat, LocalPosition

from .test_link_codec_perf_equivalence import ReferenceCodec, craft, random_stream

FLOOD = 65536


@pytest.fixture()
def crc_calls(monkeypatch: pytest.MonkeyPatch) -> Callable[[], int]:
    """Counts the CRCs the framer computes from now on."""
    count = [0]
    real = framing._frame_crc

    def counting(body: bytes, extra: bytes) -> int:
        count[0] += 1
        return real(body, extra)

    monkeypatch.setattr(framing, "_frame_crc", counting)
    return lambda: count[0]


def _telemetry(n: int) -> bytes:
    tx = MavlinkCodec(1, 1)
    return b"".join(tx.encode(LocalPosition(t=0.01 * i, position=(0.1 * i, 0.0, 1.0), velocity=(0.0, 0.0, 0.0)))
                    for i in range(n))


def _feed(codec: MavlinkCodec, data: bytes, chunk: int) -> list[str]:
    events: list[str] = []
    for i in range(0, len(data), chunk):
        codec.receive_data(data[i:i + chunk])
        events += [repr(e) for e in codec.events()]
    return events


@pytest.mark.parametrize("byte", [0xFE, 0xFD])
def test_a_flood_of_start_bytes_costs_no_crc_per_byte(byte: int, crc_calls: Callable[[], int]) -> None:
    good = _telemetry(5)
    data = bytes([byte]) * FLOOD + good
    codec = MavlinkCodec(255, 190)
    codec.receive_data(data)
    events = codec.events()
    assert len(events) == 5                         # the frames behind the flood are all there
    assert codec.counters.garbage_bytes == FLOOD
    assert crc_calls() <= 10 + 2 * len(events), crc_calls()     # was one CRC per 0xFE byte


def test_a_perturbed_flood_of_0xfe_costs_no_crc_per_byte(crc_calls: Callable[[], int]) -> None:
    """Runs of 0xFE cut every 200 bytes (no long run to skip at once): each 0xFE claims a
    254-byte MAVLink 1 payload for a 9-byte message and is refuted by its header."""
    data = bytearray(b"\xfe" * FLOOD)
    data[::200] = bytes(len(data[::200]))
    codec = MavlinkCodec(255, 190)
    codec.receive_data(bytes(data) + _telemetry(3))
    assert len(codec.events()) == 3
    assert crc_calls() <= FLOOD // 100, crc_calls()      # was one per 0xFE byte


def _vetting_attack(rng: random.Random) -> bytes:
    """A verified frame, then a frame start with an id the dialect does not know (no CRC to
    check it by: it is vetted for verified frames inside it), whose payload holds one long
    candidate that waits for 265 bytes and 30 short false MAVLink 1 HEARTBEATs."""
    hb = MavlinkCodec(1, 1).encode(Heartbeat(2, 12, 0, 0, 3))
    long_start = struct.pack("<BBBBBBBHB", 0xFD, 255, 0, 0, 0, 1, 1, 0, 0)     # HEARTBEAT id, 255 bytes
    shorts = b"".join(bytes([0xFE, 0, rng.randrange(256), 1, 1, 0, rng.randrange(256), rng.randrange(256)])
                      for _ in range(30))
    payload = (long_start + shorts).ljust(255, b"\x00")
    unknown = struct.pack("<BBBBBBBHB", 0xFD, 255, 0, 0, 0, 1, 1, 0x4242, 0x42) + payload + b"\x00\x00"
    return hb + unknown + hb + bytes(300) + hb


def test_vetting_an_unknown_id_fed_a_byte_at_a_time_is_linear(crc_calls: Callable[[], int]) -> None:
    """Each byte received used to re-run the vetting over the whole payload: 30 CRCs per byte."""
    data = _vetting_attack(random.Random(1)) * 3
    got = _feed(MavlinkCodec(255, 190), data, 1)
    assert crc_calls() <= len(data) // 4, (crc_calls(), len(data))
    want = _feed(ReferenceCodec(255, 190), data, 1)
    assert got == want and len(got) >= 6


def _hostile_stream(seed: int) -> bytes:
    """Realistic frames between floods: long and cut runs of 0xFD/0xFE, 0xFD 0x00 pairs
    (valid flags), oversized MAVLink 1 claims, and the vetting attack."""
    rng = random.Random(seed)
    pieces = [random_stream(seed, 60)]
    for _ in range(12):
        kind = rng.randrange(6)
        n = rng.randrange(1, 3000)
        if kind == 0:
            pieces.append(bytes([rng.choice([0xFD, 0xFE])]) * n)
        elif kind == 1:
            pieces.append(bytes(rng.choice([0xFD, 0xFE]) for _ in range(n)))
        elif kind == 2:
            pieces.append(b"\xfd\x00" * (n // 2))
        elif kind == 3:
            pieces.append(bytes([0xFE, 0xF0, 0, 1, 1, 0]) * (n // 6))
        elif kind == 4:
            pieces.append(_vetting_attack(rng))
        else:
            cls = dialect.mavlink_map[0]
            pieces.append(craft(0, bytes(int(cls.unpacker.size) + 3), v1=True))   # oversized v1, CRC good
        pieces.append(random_stream(seed * 100 + len(pieces), 20))
    # and a tail of start bytes: what the framer holds at the end must be the same too
    pieces.append(bytes(rng.choice([0xFD, 0xFE, 0x00, 0x02]) for _ in range(40)))
    return b"".join(pieces)


@pytest.mark.parametrize("whole", [False, True], ids=["chunks", "whole"])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_floods_give_exactly_the_reference_framers_results(seed: int, whole: bool) -> None:
    """In 2000 random chunks (short buffers: the regex skips garbage) and in one piece (a
    buffer this large is skipped through numpy's index of the plausible starts)."""
    data = _hostile_stream(seed)
    rng = random.Random(seed)
    cuts = [] if whole else sorted(rng.sample(range(1, len(data)), 2000))
    chunks = [data[a:b] for a, b in zip([0, *cuts], [*cuts, len(data)], strict=True)]
    results = []
    for codec in (MavlinkCodec(255, 190), ReferenceCodec(255, 190)):
        events: list[str] = []
        for chunk in chunks:
            codec.receive_data(chunk)
            events += [repr(e) for e in codec.events()]
        results.append((events, dataclasses.asdict(codec.counters), codec.buffered))
    assert results[0] == results[1]
    assert results[0][1]["bad_frames"] > 1000


def test_an_oversized_mavlink1_start_does_not_hold_the_frames_behind_it() -> None:
    """A 0xFE claiming a 255-byte payload for a 9-byte HEARTBEAT is refuted by its header at
    once; the frames right behind it come out without waiting for 263 more bytes."""
    codec = MavlinkCodec(255, 190)
    good = _telemetry(2)
    events = codec.feed(bytes([0xFE, 0xFF, 0, 1, 1, 0]) + good)
    assert len(events) == 2 and codec.buffered == 0
    assert codec.counters.bad_frames == 1
