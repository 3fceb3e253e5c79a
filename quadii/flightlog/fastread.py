"""A fast path for reading a few topics of a flight log (replay needs 20k+ frames per second).

mcap's Python stream reader builds an object per record, message indexes included,
and a flight log is mostly raw MAVLink frames the replay does not need. This walks
the file's records with ``struct.unpack_from`` itself: chunks are decompressed and
only the messages of the wanted channels are sliced out and JSON-decoded (a chunk's
messages of one topic in one ``json`` call, as one array); statistics and the rest of
the summary are skipped. Works on truncated files (stops at the last complete record).

:func:`read_topics` goes further on a file closed cleanly: the summary's Channel records
give every channel up front, and the Message Index records that follow each chunk give
the offsets of its messages per channel, so only the wanted messages are visited, not
every record of the chunk. A chunk whose index group is incomplete or missing (a file cut
short, a writer without message indexes), or names a channel the summary does not, is
walked record by record instead; an index offset that does not point at a message of its
channel makes the whole file be read by walking.

MCAP record layout used (spec, "Records"): ``opcode u8 | length u64 | body``; strings are
``u32 length + utf-8``; maps are ``u32 byte length + entries``.
Channel ``id u16 | schema_id u16 | topic | ...``; Message ``channel_id u16 | sequence u32 |
log_time u64 | publish_time u64 | data``; Chunk ``start u64 | end u64 | uncompressed_size u64 |
uncompressed_crc u32 | compression | records_length u64 | records``; Message Index
``channel_id u16 | records: u32 byte length + (log_time u64, offset u64)...`` (offsets into the
chunk's uncompressed records); Metadata ``name | map``; Footer ``summary_start u64 |
summary_offset_start u64 | summary_crc u32``, then the closing magic.
"""

from __future__ import annotations

import contextlib
import gc
import json
import os
import re
import struct
import threading
from collections.abc import Callable, Iterable, Iterator, Mapping
from operator import itemgetter
from typing import Any

from quadii.flightlog.errors import LogError
from quadii.flightlog.float32 import channel_float32_fields, restore_float32
from quadii.flightlog.reader import FlightLogData, TopicInfo

MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER = 0x01
_OP_FOOTER = 0x02
_OP_CHANNEL = 0x04
_OP_MESSAGE = 0x05
_OP_CHUNK = 0x06
_OP_MESSAGE_INDEX = 0x07
_OP_METADATA = 0x0C
_OP_DATA_END = 0x0F
_FOOTER_LEN = 1 + 8 + 20           # opcode, length, summary_start, summary_offset_start, summary_crc
_MESSAGE_DATA = 1 + 8 + 2 + 4 + 8 + 8   # from a Message record's opcode to its data
_U64 = struct.Struct("<Q").unpack_from
_U32 = struct.Struct("<I").unpack_from
_U16 = struct.Struct("<H").unpack_from
#: opcode, record length, channel_id, sequence, log_time of a Message record
_MESSAGE_HEAD = struct.Struct("<BQHIQ").unpack_from
_OP_AND_CHANNEL = itemgetter(0, 2)
_LOG_TIME = itemgetter(4)
#: str -> object without json.loads' per-call type checks and encoding detection (messages are UTF-8)
_DECODE = json.JSONDecoder().decode


def _stdlib_bulk(blob: bytes) -> Any:
    return _DECODE(blob.decode())


def _bulk_decoder() -> Callable[[bytes], Any]:
    """UTF-8 JSON bytes -> object for a batch of messages: orjson when installed (a dependency;
    faster than the standard library on a log's float-heavy messages, docs/benchmarks.md) and the
    same values (both parse numbers correctly rounded: the replay stays bit for bit;
    tests/test_replay.py), else the standard library's decoder."""
    try:
        import orjson
    except ImportError:
        return _stdlib_bulk
    loads: Callable[[bytes], Any] = orjson.loads
    return loads


_BULK_DECODE = _bulk_decoder()

Topics = dict[str, list[tuple[int, dict[str, Any]]]]


class _IndexMismatchError(Exception):
    """A message index offset that is not a message of its channel: read the file by walking."""


@contextlib.contextmanager
def gc_paused() -> Iterator[None]:
    """No automatic cyclic garbage collection inside the block (restored after it, nesting allowed).

    Decoding a long log allocates hundreds of thousands of dicts and lists that all stay alive:
    every 700 allocations the collector would scan the young ones and, again and again, the
    growing older generations, for nothing (JSON payloads hold no reference cycles). Pausing it
    makes that read markedly faster (docs/benchmarks.md). Reference counting still frees memory.
    """
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


#: one zstd decompressor per thread (not shareable between threads), made on first use: a new
#: context per chunk costs its allocation, 575 times for a 10-minute log
_ZSTD = threading.local()


def _decompress(compression: str, data: bytes | memoryview, size: int) -> bytes:
    if compression == "":
        return bytes(data)
    if compression == "zstd":
        decompressor = getattr(_ZSTD, "d", None)
        if decompressor is None:
            import zstandard

            decompressor = _ZSTD.d = zstandard.ZstdDecompressor()
        out: bytes = decompressor.decompress(data, max_output_size=size)
        return out
    if compression == "lz4":
        import lz4.frame

        lz4_out: bytes = lz4.frame.decompress(data)
        return lz4_out
    raise LogError(f"chunk compression {compression!r}: expected zstd, lz4 or none")


def _string(buf: bytes, o: int) -> tuple[str, int]:
    (n,) = _U32(buf, o)
    return buf[o + 4:o + 4 + n].decode(), o + 4 + n


MAX_LOG_BYTES = 4 * 1024**3
"""Largest log the fast reader reads whole into memory, bytes (4 GiB: hours of a full-content
flight; ``quadii log recover`` and :func:`quadii.flightlog.read_log` stream bigger ones)."""


def _read(path: str | os.PathLike[str]) -> bytes:
    """The whole file, after its magic was checked: a device such as /dev/zero is refused after 8
    bytes, and nothing reads more than MAX_LOG_BYTES."""
    try:
        with open(path, "rb") as f:
            head = f.read(len(MAGIC))
            if head != MAGIC:
                raise LogError(f"{path}: not an MCAP file (expected the MCAP magic bytes at the start)")
            data = head + f.read(MAX_LOG_BYTES + 1 - len(MAGIC))
    except OSError as err:
        raise LogError(f"{path}: cannot read: {err.strerror or err}") from err
    if len(data) > MAX_LOG_BYTES:
        raise LogError(f"{path}: larger than {MAX_LOG_BYTES} bytes: expected a flight log of at most "
                       f"{MAX_LOG_BYTES // 1024**3} GiB (or a regular file, not a device)")
    if len(data) > len(MAGIC) and data[len(MAGIC)] != _OP_HEADER:
        # every MCAP file starts with its Header record (a writer killed at once leaves the magic alone)
        raise LogError(f"{path}: damaged log: no MCAP header record after the magic (opcode "
                       f"0x{data[len(MAGIC)]:02x}): expected a flight log as quadii writes it")
    return data


@contextlib.contextmanager
def corrupt_as_log_error(path: str | os.PathLike[str]) -> Iterator[None]:
    """Turn any failure while parsing the bytes of ``path`` into one LogError naming the file.

    The bytes are untrusted (a bit flip, a foreign file behind the MCAP magic): a bad UTF-8
    string, a JSON payload that does not parse, a length past the end or a chunk that does not
    decompress must not escape as a traceback (UnicodeDecodeError, ZstdError, ...).
    """
    try:
        yield
    except LogError:
        raise
    except Exception as err:   # every parser failure on untrusted bytes means the same
        raise LogError(f"{path}: damaged log ({type(err).__name__}: {str(err)[:120]}): expected a flight "
                       "log as quadii writes it (`quadii log recover` keeps what precedes the damage)") from err


def _string_map(buf: bytes, p: int) -> dict[str, str]:
    (map_len,) = _U32(buf, p)
    p += 4
    stop = p + map_len
    out: dict[str, str] = {}
    while p < stop:
        key, p = _string(buf, p)
        value, p = _string(buf, p)
        out[key] = value
    return out


def _channel(buf: bytes, body: int, float32: dict[str, tuple[str, ...]]) -> tuple[int, str]:
    """(id, topic) of the Channel record at ``body``; its float32 fields (metadata) go into ``float32``."""
    (cid,) = _U16(buf, body)
    topic, p = _string(buf, body + 4)
    _encoding, p = _string(buf, p)
    fields = channel_float32_fields(_string_map(buf, p))
    if fields:
        float32[topic] = fields
    return cid, topic


def _metadata(data: bytes, body: int, metadata: dict[str, dict[str, str]]) -> None:
    name, p = _string(data, body)
    metadata.setdefault(name, {}).update(_string_map(data, p))


def iter_topic_messages(path: str | os.PathLike[str], topics: Iterable[str],
                        metadata: dict[str, dict[str, str]] | None = None
                        ) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """(topic, log_time_ns, payload) of the wanted topics, in file order (across topics too).

    ``metadata``, if given, is filled with the metadata records met on the way (name -> map).
    Raises LogError if the file cannot be read or is not MCAP. :func:`read_topics` is faster
    when the order across topics does not matter.
    """
    data = _read(path)
    with corrupt_as_log_error(path):
        yield from _iter_records(data, set(topics), metadata)


def _iter_records(data: bytes, wanted: set[str], metadata: dict[str, dict[str, str]] | None
                  ) -> Iterator[tuple[str, int, dict[str, Any]]]:
    channel_topic: dict[int, str] = {}
    float32: dict[str, tuple[str, ...]] = {}
    end = len(data)
    o = len(MAGIC)
    while o + 9 <= end:
        op = data[o]
        (length,) = _U64(data, o + 1)
        body = o + 9
        nxt = body + length
        if nxt > end:
            return                      # truncated: the last record is incomplete
        if op == _OP_CHUNK:
            if wanted:
                for name, t, payload in _walk(_chunk_records(data, body), wanted, channel_topic, float32):
                    if name in float32:
                        restore_float32((payload,), float32[name])
                    yield name, t, payload
        elif op == _OP_CHANNEL:
            cid, name = _channel(data, body, float32)
            channel_topic[cid] = name
        elif op == _OP_MESSAGE:
            topic = channel_topic.get(_U16(data, body)[0])
            if topic is not None and topic in wanted:
                payload = _DECODE(data[body + 22:nxt].decode())
                if topic in float32:
                    restore_float32((payload,), float32[topic])
                yield topic, _U64(data, body + 6)[0], payload
        elif op == _OP_METADATA and metadata is not None:
            _metadata(data, body, metadata)
        elif op == _OP_FOOTER:
            return
        o = nxt


def _chunk_records(data: bytes, body: int) -> bytes:
    """The uncompressed records of the Chunk record whose body starts at ``body``."""
    (size,) = _U64(data, body + 16)
    compression, p = _string(data, body + 28)
    (rec_len,) = _U64(data, p)
    # a view, not a copy of the compressed bytes
    return _decompress(compression, memoryview(data)[p + 8:p + 8 + rec_len], size)


def _walk(data: bytes, wanted: set[str], channel_topic: dict[int, str], float32: dict[str, tuple[str, ...]]
          ) -> Iterator[tuple[str, int, dict[str, Any]]]:
    end = len(data)
    o = 0
    u64, u16 = _U64, _U16
    decode = _DECODE
    while o + 9 <= end:
        op = data[o]
        (length,) = u64(data, o + 1)
        body = o + 9
        o = body + length
        if op == _OP_MESSAGE:
            topic = channel_topic.get(u16(data, body)[0])
            if topic in wanted:
                yield topic, u64(data, body + 6)[0], decode(data[body + 22:o].decode())
        elif op == _OP_CHANNEL:
            cid, topic = _channel(data, body, float32)
            channel_topic[cid] = topic


# -- per-topic bulk reading --------------------------------------------------------------

def _summary_channels(data: bytes, float32: dict[str, tuple[str, ...]] | None = None) -> dict[int, str] | None:
    """channel id -> topic from the summary of a cleanly closed file (None: no summary or no channels).

    The channels' float32 fields go into ``float32`` (topic -> fields).
    """
    end = len(data)
    foot = end - len(MAGIC) - _FOOTER_LEN
    if foot < len(MAGIC) or data[end - len(MAGIC):] != MAGIC or data[foot] != _OP_FOOTER:
        return None
    (summary_start,) = _U64(data, foot + 9)
    if not len(MAGIC) <= summary_start < foot:
        return None
    channels: dict[int, str] = {}
    float32 = {} if float32 is None else float32
    o = summary_start
    while o + 9 <= foot:
        op = data[o]
        (length,) = _U64(data, o + 1)
        body = o + 9
        if body + length > foot:
            return None
        if op == _OP_CHANNEL:
            cid, topic = _channel(data, body, float32)
            channels[cid] = topic
        o = body + length
    return channels or None


Skip = dict[str, "re.Pattern[bytes]"]


def _skip_pattern(fields: Iterable[str]) -> re.Pattern[bytes]:
    """Matches ``,"name":[numbers]`` of the fields (an array of numbers or nulls: no brackets,
    braces or quotes inside, so the match cannot run into a string or the next member)."""
    names = b"|".join(re.escape(json.dumps(f).encode()) for f in fields)
    return re.compile(rb",(?:" + names + rb"):\[[^\]\[{}\"]*\]")


def _add_batch(out: Topics, topic: str, times: list[int], raw: list[bytes], skip: Skip | None = None) -> None:
    """Decode one chunk's messages of one topic with a single json call (a JSON array of them).

    ``skip``: topic -> fields to cut out of the text before decoding (parsing a float64's 17
    digits is the cost of reading a log; the replay does not need the Euler angles).
    """
    if not raw:
        return
    blob = b"[" + b",".join(raw) + b"]"
    pattern = skip.get(topic) if skip else None
    if pattern is not None:
        blob = pattern.sub(b"", blob)
    try:
        payloads = _BULK_DECODE(blob)
    except ValueError:          # orjson's JSONDecodeError is one too
        payloads = None
    if not isinstance(payloads, list) or len(payloads) != len(raw):
        # one by one with the standard library: the same error as before, and what orjson
        # refuses that json takes (NaN literals of a foreign writer) is read as before
        payloads = [_DECODE(r.decode()) for r in raw]
    out.setdefault(topic, []).extend(zip(times, payloads, strict=True))


def _walk_chunk(records: bytes, wanted: set[str], channel_topic: dict[int, str], out: Topics,
                float32: dict[str, tuple[str, ...]], skip: Skip | None = None) -> None:
    """Every record of a chunk: register its channels, collect the wanted messages per topic."""
    end = len(records)
    o = 0
    u64, u16 = _U64, _U16
    batch: dict[str, tuple[list[int], list[bytes]]] = {}
    while o + 9 <= end:
        op = records[o]
        (length,) = u64(records, o + 1)
        body = o + 9
        o = body + length
        if op == _OP_MESSAGE:
            topic = channel_topic.get(u16(records, body)[0])
            if topic in wanted:
                times, raw = batch.setdefault(topic, ([], []))
                times.append(u64(records, body + 6)[0])
                raw.append(records[body + 22:o])
        elif op == _OP_CHANNEL:
            cid, topic = _channel(records, body, float32)
            channel_topic[cid] = topic
    for topic, (times, raw) in batch.items():
        _add_batch(out, topic, times, raw, skip)


def _indexed_chunk(records: bytes, offsets: dict[int, list[int]], wanted_ids: dict[int, str],
                   out: Topics, skip: Skip | None = None) -> None:
    """The wanted messages of a chunk, straight from its message indexes (channel -> offsets)."""
    head = _MESSAGE_HEAD
    n = len(records)
    for cid, offs in offsets.items():
        topic = wanted_ids.get(cid)
        if topic is None or not offs:
            continue
        offs.sort()                  # file order (the writer appends in order: already sorted)
        try:
            heads = [head(records, o) for o in offs]
        except struct.error as err:
            raise _IndexMismatchError from err
        # every offset is a Message record of this channel, and the last one ends inside the chunk
        if set(map(_OP_AND_CHANNEL, heads)) != {(_OP_MESSAGE, cid)} or offs[-1] + 9 + heads[-1][1] > n:
            raise _IndexMismatchError
        _add_batch(out, topic, list(map(_LOG_TIME, heads)),
                   [records[o + _MESSAGE_DATA:o + 9 + h[1]] for o, h in zip(offs, heads, strict=True)], skip)


def _read_topics(data: bytes, wanted: set[str], metadata: dict[str, dict[str, str]] | None,
                 use_index: bool, skip: Skip | None = None, raw_float32: set[str] | None = None,
                 float32: dict[str, tuple[str, ...]] | None = None) -> Topics:
    out: Topics = {}
    float32 = {} if float32 is None else float32
    summary = _summary_channels(data, float32) if use_index else None
    channel_topic: dict[int, str] = dict(summary) if summary else {}
    wanted_ids = {cid: t for cid, t in channel_topic.items() if t in wanted}
    end = len(data)
    o = len(MAGIC)
    pending: int | None = None          # body offset of a chunk whose message indexes are being gathered
    offsets: dict[int, list[int]] = {}
    index_ok = True                     # every index record of the pending chunk was well formed

    def finish_chunk(complete: bool) -> None:
        assert pending is not None
        records = _chunk_records(data, pending)
        if summary is not None and complete and index_ok and offsets and all(cid in channel_topic
                                                                               for cid in offsets):
            _indexed_chunk(records, offsets, wanted_ids, out, skip)
        else:
            _walk_chunk(records, wanted, channel_topic, out, float32, skip)

    while o + 9 <= end:
        op = data[o]
        (length,) = _U64(data, o + 1)
        body = o + 9
        nxt = body + length
        if nxt > end:
            break                       # truncated: the last record is incomplete
        if op == _OP_MESSAGE_INDEX and pending is not None:
            (cid,) = _U16(data, body)
            (n,) = _U32(data, body + 2)
            if length >= 6 + n and n % 16 == 0:
                offsets[cid] = list(struct.unpack_from(f"<{n // 8}Q", data, body + 6)[1::2])
            else:
                index_ok = False
            o = nxt
            continue
        if pending is not None:         # the chunk's index group ended with a complete record
            finish_chunk(True)
            pending, offsets, index_ok = None, {}, True
        if op == _OP_CHUNK:
            if wanted:
                pending = body
        elif op == _OP_CHANNEL:
            cid, name = _channel(data, body, float32)
            channel_topic.setdefault(cid, name)
        elif op == _OP_MESSAGE:
            topic = channel_topic.get(_U16(data, body)[0])
            if topic in wanted:
                out.setdefault(topic, []).append((_U64(data, body + 6)[0], _DECODE(data[body + 22:nxt].decode())))
        elif op == _OP_METADATA and metadata is not None:
            _metadata(data, body, metadata)
        elif op in (_OP_DATA_END, _OP_FOOTER):
            break
        o = nxt
    if pending is not None:             # the file ends after the chunk (or inside its indexes)
        finish_chunk(False)
    for topic, fields in float32.items():   # the values as flown (module quadii.flightlog.float32)
        if topic in out and topic not in (raw_float32 or ()):
            restore_float32((payload for _, payload in out[topic]), fields)
    return out


def read_topics(path: str | os.PathLike[str], topics: Iterable[str],
                metadata: dict[str, dict[str, str]] | None = None, *,
                skip_fields: Mapping[str, Iterable[str]] | None = None,
                raw_float32: Iterable[str] = (),
                float32_fields: dict[str, tuple[str, ...]] | None = None) -> Topics:
    """topic -> [(log_time_ns, payload), ...] of the wanted topics, each in file order.

    The same messages as :func:`iter_topic_messages` (and :func:`quadii.flightlog.read_log`),
    grouped by topic; on a cleanly closed file through the message indexes (module docstring).
    ``metadata``, if given, is filled with the metadata records (name -> map).
    ``skip_fields``: topic -> fields the caller does not need; where such a field is an array of
    numbers it is cut out of the message before decoding (faster), so payloads may lack it.
    ``raw_float32``: topics whose float32 fields are left as read (float32's digits as float64),
    for a caller that rounds them itself while converting them anyway (the replay, through
    :mod:`quadii.flightlog.float32`'s rule); ``float32_fields``, if given, is filled with every
    channel's float32 fields (topic -> fields) so that it knows which.
    Raises LogError if the file cannot be read or is not MCAP.
    """
    wanted = set(topics)
    raw = set(raw_float32)
    skip = {topic: _skip_pattern(fields) for topic, fields in (skip_fields or {}).items() if fields}
    data = _read(path)
    meta: dict[str, dict[str, str]] = {}
    with gc_paused(), corrupt_as_log_error(path):
        try:
            out = _read_topics(data, wanted, meta, use_index=True, skip=skip, raw_float32=raw,
                               float32=float32_fields)
        except _IndexMismatchError:
            meta = {}
            out = _read_topics(data, wanted, meta, use_index=False, skip=skip, raw_float32=raw,
                               float32=float32_fields)
    if metadata is not None:
        for name, record in meta.items():
            metadata.setdefault(name, {}).update(record)
    return out


def fast_read_log(path: str | os.PathLike[str], topics: Iterable[str]) -> FlightLogData:
    """:func:`quadii.flightlog.read_log` for a few topics, through the fast reader.

    Same messages (per topic, file order) and metadata; ``clean`` when the file ends with a
    footer and the closing magic; ``topics`` lists the wanted topics present (schemas not parsed).
    """
    from pathlib import Path

    p = Path(path)
    data = FlightLogData(path=p)
    try:
        data.file_size = p.stat().st_size
    except OSError as err:
        raise LogError(f"{p}: cannot read: {err.strerror or err}") from err
    data.messages = read_topics(p, topics, metadata=data.metadata)
    for topic in data.messages:
        data.topics[topic] = TopicInfo(topic=topic, message_encoding="json", schema_name="", schema_encoding="",
                                       schema=None)
    with open(p, "rb") as f:
        if data.file_size >= 2 * len(MAGIC):
            f.seek(-len(MAGIC), os.SEEK_END)
            data.clean = f.read() == MAGIC
    data.truncated = not data.clean
    data.error = None if data.clean else "file ends early"
    return data
