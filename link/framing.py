"""Framing: where the MAVLink frames are in a byte stream of any split, garbage included.

pymavlink's ``parse_char`` is not used: it consumes a whole claimed frame length after a
CRC failure (a corrupted length byte then swallows the good frames behind it) and raises
on a bad prefix unless ``robust_parsing`` is set. :class:`Framer`:

* checks the CRC itself (with the dialect's CRC_EXTRA), and after a failure restarts the
  search one byte after the failed start, so every intact frame behind a corrupted one is
  recovered. The price: a false start whose claimed length runs past the end of the
  buffered data holds the frames behind it until enough bytes arrive to refute it (at
  most 279 bytes, i.e. one telemetry burst later);
* accepts a frame whose id is not in the dialect (it cannot be CRC checked) only when it
  starts right where a verified frame ended *and* the byte after it starts another frame
  (it is held until that byte arrives) *and* no CRC-verified frame starts inside it (it is
  held until any candidate inside can be checked); otherwise it is noise: a random 0xFD
  almost always claims an unknown 24-bit id and would eat the real frames behind it, and
  noise right after a good frame can claim exactly the frames that follow. (A real
  unknown-id frame whose payload happens to hold a valid frame is given up for it.)
* bounds its work per input byte, whatever the garbage (a flood must not buy a stalled
  ground loop): a header refuted by its own bytes (a 0xFD with unknown incompatibility
  flags; a 0xFE claiming a MAVLink 1 payload longer than its message, which no sender
  makes since MAVLink 1 has no extensions) costs no CRC and no Python step: such starts
  are skipped in C (a regex in a short buffer, an index of the plausible starts built by
  numpy in a long one, a run of 0xFE in one step); every other candidate start costs at most one CRC over
  at most 279 bytes, and each start is examined once, however the bytes are split: the
  vetting of an unknown-id frame remembers the candidates inside it that wait for data.
"""

from __future__ import annotations

import bisect
import re
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as _dialect

from link.decoding import RX_SPECS, RxSpec
from link.wire import (
    CRC_LEN,
    HEADER_V1,
    HEADER_V2,
    IFLAG_SIGNED,
    SIGNATURE_LEN,
    STX_V1,
    STX_V2,
    CodecCounters,
)

__all__ = ["Deliver", "Framer"]

_STX_RE = re.compile(b"[\xfd\xfe]")
_STX_V2_BYTE = b"\xfd"
# Where a frame may start: any 0xFE, and a 0xFD whose incompatibility flags (2 bytes on)
# are 0 or 1. Every other 0xFD starts a header with unknown flags, except within the last
# 9 bytes of the data, where the framer waits for the rest of the header (see _skip).
_CANDIDATE_RE = re.compile(b"\xfe|\xfd(?=[\x00-\xff][\x00\x01])")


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


_FE_RUN = re.compile(b"\xfe+")
_STX_V1_BYTE = b"\xfe"
# From this many bytes on, skipping garbage uses an index of the plausible starts built by
# numpy over the whole buffer (a few vector operations; below it, the regex is cheaper).
_INDEX_MIN_BYTES = 256
# MAVLink 1 payload size of each id (0..255) in the dialect; 256 (no limit) for an id not in it.
_V1_MAX_PAYLOAD = np.array([RX_SPECS[i].size if i in RX_SPECS else 256 for i in range(256)], dtype=np.int16)


def _plausible_starts(buf: bytes) -> list[int]:
    """Offsets of every byte of ``buf`` that the framer cannot refute by its header alone:
    a 0xFD with incompatibility flags 0 or 1, a 0xFE whose MAVLink 1 payload length fits its
    message (or whose id is not in the dialect), and any start byte whose header is not
    complete yet (the framer waits for it). The same rules as the framer's, vectorized."""
    b = np.frombuffer(buf, dtype=np.uint8)
    n = len(b)
    pos = np.arange(n)
    fd = b == STX_V2
    fe = b == STX_V1
    flags = np.zeros(n, dtype=np.uint8)
    flags[:-2] = b[2:]
    plen = np.zeros(n, dtype=np.int16)
    plen[:-1] = b[1:]
    v1_id = np.zeros(n, dtype=np.uint8)
    v1_id[:-5] = b[5:]
    ok_v2 = fd & ((pos > n - HEADER_V2) | ((flags & ~np.uint8(IFLAG_SIGNED)) == 0))
    ok_v1 = fe & ((pos > n - HEADER_V1) | (plen <= _V1_MAX_PAYLOAD[v1_id]))
    return np.flatnonzero(ok_v2 | ok_v1).tolist()  # type: ignore[no-any-return]


def _same_start_run(buf: bytes, pos: int, span: int) -> int:
    """How many 0xFE bytes right after ``pos`` begin the same ``span`` bytes as ``pos``.

    ``buf[pos]`` is a 0xFE whose candidate was just refuted by its first ``span`` bytes
    alone. Inside a run of 0xFE, every later start whose ``span`` bytes still lie in the
    run reads the same bytes and is refuted the same way: they are counted in one step
    (one regex match in C for a whole flood). 0 when ``buf[pos + 1]`` is not 0xFE.
    """
    if pos + 1 >= len(buf) or buf[pos + 1] != STX_V1:
        return 0
    match = _FE_RUN.match(buf, pos)
    assert match is not None
    return max(0, match.end() - span - pos)


class _InsideVetting:
    """Does a CRC-verified frame start inside an unknown-id frame? With memory across calls.

    Used only to vet a frame with an id the dialect does not know (no CRC to check it by).
    A candidate inside it that needs bytes not yet received is remembered with the stream
    offset it needs, and is checked again only once that many bytes are there: fed a byte
    at a time, each candidate is checked at most three times (header, frame, verdict), not
    once per byte received (which made the vetting quadratic in the frame's length).
    """

    def __init__(self) -> None:
        self._start = -1                           # stream offset of the frame vetted
        self._pending: list[tuple[int, int]] = []  # (stream offset needed, candidate offset)

    def verified_frame_inside(self, buf: bytes, base: int, pos: int, stop: int, n: int) -> int:
        """1 if a verified frame of the dialect starts in ``buf[pos + 1 : stop]``, 0 if none
        does, -1 if it cannot tell yet (a candidate there claims more than the ``n`` bytes
        buffered). ``base`` is the stream offset of ``buf[0]``."""
        if base + pos != self._start:
            self._start = base + pos
            self._pending = []
            candidates: Iterable[int] = (m.start() for m in _STX_RE.finditer(buf, pos + 1, stop))
        else:
            ready = [p - base for need, p in self._pending if need <= base + n]
            if not ready:
                return -1
            self._pending = [(need, p) for need, p in self._pending if need > base + n]
            candidates = ready
        for p in candidates:
            verdict = _check_candidate(buf, p, n)
            if verdict > 0:
                self._start = -1
                return 1
            if verdict < 0:
                self._pending.append((base - verdict, base + p))
        return -1 if self._pending else 0


def _check_candidate(buf: bytes, p: int, n: int) -> int:
    """1: a CRC-verified frame of the dialect starts at ``buf[p]`` (a start byte); 0: no;
    -(offset into ``buf`` needed) when the ``n`` bytes buffered cannot tell yet."""
    v2 = buf[p] == STX_V2
    hlen = HEADER_V2 if v2 else HEADER_V1
    if p + hlen > n:
        return -(p + hlen)
    iflags = buf[p + 2] if v2 else 0
    msg_id = (buf[p + 7] | (buf[p + 8] << 8) | (buf[p + 9] << 16)) if v2 else buf[p + 5]
    spec = RX_SPECS.get(msg_id)
    if spec is None or iflags & ~IFLAG_SIGNED or (not v2 and buf[p + 1] > spec.size):
        return 0
    end = p + hlen + buf[p + 1]
    need = end + CRC_LEN + (SIGNATURE_LEN if iflags & IFLAG_SIGNED else 0)
    if need > n:
        return -need
    return 1 if _frame_crc(buf[p + 1 : end], spec.crc_extra) == buf[end] | (buf[end + 1] << 8) else 0

Deliver = Callable[[bytes, int, int, int, int, bool, "RxSpec | None"], None]
"""Called with each well-formed frame: (frame, msg_id, version 1/2, header length, payload
length, signed, the receive spec of its id or None for an id not in the dialect)."""


class Framer:
    """Finds the well-formed MAVLink frames in a byte stream (see the module docstring).

    Args:
        counters: where the framing counters go (``garbage_bytes``, ``crc_errors``,
            ``bad_frames``): the codec's, shared.
    """

    def __init__(self, counters: CodecCounters) -> None:
        self._counters = counters
        # Bytes held for an incomplete frame (or a frame start not yet refuted), and
        # whether the last byte consumed ended a verified frame.
        self._buf = b""
        self._in_sync = True
        # Stream offset of self._buf[0] (bytes consumed so far), and the vetting of an
        # unknown-id frame start that is waiting for data (kept across calls by offset).
        self._offset = 0
        self._vetting = _InsideVetting()
        # Of a large buffer full of garbage: where a frame may start (see _plausible_starts).
        self._index: list[int] = []
        self._index_of: bytes | None = None

    @property
    def buffered(self) -> int:
        """Bytes held waiting for the rest of a frame."""
        return len(self._buf)

    def feed(self, chunk: bytes, deliver: Deliver) -> None:
        """Frame ``chunk`` (after what is held) and hand each frame to ``deliver``, in order.
        If ``deliver`` raises, the frame counts as consumed and the exception propagates."""
        # Parse immutable bytes: a frame is then one slice (no copy at all when a datagram
        # is exactly one frame). What is held between calls is < 600 bytes.
        self._parse(self._buf + chunk if self._buf else chunk, deliver)

    def _parse(self, buf: bytes, deliver: Deliver) -> None:
        c = self._counters
        n = len(buf)
        pos = 0  # everything before pos is consumed
        in_sync = self._in_sync
        specs = RX_SPECS
        try:
            while pos < n:
                stx = buf[pos]
                if stx == STX_V2:
                    if n - pos < HEADER_V2:
                        break
                    iflags = buf[pos + 2]
                    if iflags & ~IFLAG_SIGNED:
                        pos = self._skip(buf, pos, pos + 1)
                        in_sync = False
                        continue
                    hlen = HEADER_V2
                    msg_id = buf[pos + 7] | (buf[pos + 8] << 8) | (buf[pos + 9] << 16)
                    signed = bool(iflags & IFLAG_SIGNED)
                    version = 2
                    spec = specs.get(msg_id)
                elif stx == STX_V1:
                    if n - pos < HEADER_V1:
                        break
                    hlen = HEADER_V1
                    msg_id = buf[pos + 5]
                    signed = False
                    version = 1
                    spec = specs.get(msg_id)
                    if spec is not None and buf[pos + 1] > spec.size:
                        # MAVLink 1 has no extensions: no sender makes a payload longer than
                        # the message. Refuted by the header alone, as is every start of a
                        # run of 0xFE whose header lies in the run.
                        if n >= _INDEX_MIN_BYTES:
                            pos = self._skip(buf, pos, pos + 1)
                        else:
                            k = 1 + _same_start_run(buf, pos, HEADER_V1)
                            c.bad_frames += k
                            c.garbage_bytes += k
                            pos += k
                        in_sync = False
                        continue
                else:
                    pos = self._skip(buf, pos, pos)
                    in_sync = False
                    continue
                plen = buf[pos + 1]
                end = pos + hlen + plen  # the CRC's offset
                total = hlen + plen + CRC_LEN + (SIGNATURE_LEN if signed else 0)
                if n - pos < total:
                    break
                if spec is None:
                    verdict = self._trust_unknown(buf, pos, total, in_sync)
                    if verdict < 0:
                        break       # wait for more data
                    if not verdict:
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
                deliver(frame, msg_id, version, hlen, plen, signed, spec)
        finally:
            # Also when deliver raised (a user callback of the codec): resume after the frame.
            self._in_sync = in_sync
            self._offset += pos
            self._buf = buf[pos:] if pos else buf
            self._index_of = None          # (do not keep a large buffer alive)
            self._index = []

    def _trust_unknown(self, buf: bytes, pos: int, total: int, in_sync: bool) -> int:
        """Whether the whole frame at ``pos`` with an id not in the dialect is one: 1 yes,
        0 no (noise), -1 cannot tell yet (wait for more data)."""
        n = len(buf)
        # No CRC_EXTRA, so no CRC check: trust the frame only if it starts where a verified
        # frame ended and the next frame starts right after it (wait for that byte). While
        # hunting for sync, a 0xFD almost always claims an unknown 24-bit id; accepting it
        # would eat the real frames behind it.
        if not in_sync or (n - pos > total and buf[pos + total] != STX_V2 and buf[pos + total] != STX_V1):
            return 0
        if n - pos == total:
            return -1
        # Noise right after a good frame can look like such a header and claim exactly the
        # frames behind it: an intact frame inside it refutes it (-1: a candidate inside
        # runs past the data).
        hidden = self._vetting.verified_frame_inside(buf, self._offset, pos, pos + total, n)
        return -1 if hidden < 0 else 1 - hidden

    def _skip(self, buf: bytes, pos: int, frm: int) -> int:
        """Skip from ``pos`` to the next byte at or after ``frm`` that may start a frame;
        count what was skipped: every 0xFD skipped is a header with unknown incompatibility
        flags, every 0xFE one claiming a MAVLink 1 payload longer than its message
        (bad_frames), refuted in C rather than one by one in Python. ``buf[pos]`` is either
        not a start byte or a start refuted by its header."""
        n = len(buf)
        if n >= _INDEX_MIN_BYTES:
            if self._index_of is not buf:
                self._index = _plausible_starts(buf)
                self._index_of = buf
            i = bisect.bisect_left(self._index, frm)
            nxt = self._index[i] if i < len(self._index) else n
            self._counters.garbage_bytes += nxt - pos
            self._counters.bad_frames += buf.count(_STX_V2_BYTE, pos, nxt) + buf.count(_STX_V1_BYTE, pos, nxt)
            return nxt
        match = _CANDIDATE_RE.search(buf, frm)
        nxt = match.start() if match is not None else n
        tail = n - HEADER_V2 + 1       # a start from here on has no whole header yet
        if nxt > tail:
            match = _STX_RE.search(buf, max(frm, tail))
            if match is not None:
                nxt = min(nxt, match.start())
        self._counters.garbage_bytes += nxt - pos
        self._counters.bad_frames += buf.count(_STX_V2_BYTE, pos, nxt)
        return nxt
