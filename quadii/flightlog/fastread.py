"""A fast path for reading a few topics of a flight log (replay needs 20k+ frames per second).

mcap's Python stream reader builds an object per record, message indexes included,
and a flight log is mostly raw MAVLink frames the replay does not need. This walks
the file's records with ``struct.unpack_from`` itself: chunks are decompressed and
only the messages of the wanted channels are sliced out and JSON-decoded; message
indexes, statistics and the summary are skipped. Works on truncated files (stops at
the last complete record).

MCAP record layout used (spec, "Records"): ``opcode u8 | length u64 | body``; strings are
``u32 length + utf-8``; maps are ``u32 byte length + entries``.
Channel ``id u16 | schema_id u16 | topic | ...``; Message ``channel_id u16 | sequence u32 |
log_time u64 | publish_time u64 | data``; Chunk ``start u64 | end u64 | uncompressed_size u64 |
uncompressed_crc u32 | compression | records_length u64 | records``; Metadata ``name | map``.
"""

from __future__ import annotations

import json
import os
import struct
from collections.abc import Iterable, Iterator
from typing import Any

from quadii.flightlog.errors import LogError
from quadii.flightlog.reader import FlightLogData, TopicInfo

MAGIC = b"\x89MCAP0\r\n"
_OP_CHANNEL = 0x04
_OP_MESSAGE = 0x05
_OP_CHUNK = 0x06
_OP_METADATA = 0x0C
_OP_FOOTER = 0x02
_U64 = struct.Struct("<Q").unpack_from
_U32 = struct.Struct("<I").unpack_from
_U16 = struct.Struct("<H").unpack_from
#: str -> object without json.loads' per-call type checks and encoding detection (messages are UTF-8)
_DECODE = json.JSONDecoder().decode


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        out: bytes = lz4.frame.decompress(data)
        return out
    raise LogError(f"chunk compression {compression!r}: expected zstd, lz4 or none")


def _string(buf: bytes, o: int) -> tuple[str, int]:
    (n,) = _U32(buf, o)
    return buf[o + 4:o + 4 + n].decode(), o + 4 + n


def iter_topic_messages(path: str | os.PathLike[str], topics: Iterable[str],
                        metadata: dict[str, dict[str, str]] | None = None
                        ) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """(topic, log_time_ns, payload) of the wanted topics, in file order.

    ``metadata``, if given, is filled with the metadata records met on the way (name -> map).
    Raises LogError if the file cannot be read or is not MCAP.
    """
    wanted = set(topics)
    channel_topic: dict[int, str] = {}
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as err:
        raise LogError(f"{path}: cannot read: {err.strerror or err}") from err
    if not data.startswith(MAGIC):
        raise LogError(f"{path}: not an MCAP file (expected the MCAP magic bytes at the start)")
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
                (size,) = _U64(data, body + 16)
                compression, p = _string(data, body + 28)
                (rec_len,) = _U64(data, p)
                records = _decompress(compression, data[p + 8:p + 8 + rec_len], size)
                yield from _walk(records, wanted, channel_topic)
        elif op == _OP_CHANNEL:
            (cid,) = _U16(data, body)
            channel_topic[cid] = _string(data, body + 4)[0]
        elif op == _OP_MESSAGE:
            topic = channel_topic.get(_U16(data, body)[0])
            if topic in wanted:
                yield topic, _U64(data, body + 6)[0], _DECODE(data[body + 22:nxt].decode())
        elif op == _OP_METADATA and metadata is not None:
            name, p = _string(data, body)
            (map_len,) = _U32(data, p)
            p += 4
            stop = p + map_len
            record: dict[str, str] = {}
            while p < stop:
                key, p = _string(data, p)
                value, p = _string(data, p)
                record[key] = value
            metadata.setdefault(name, {}).update(record)
        elif op == _OP_FOOTER:
            return
        o = nxt


def _walk(data: bytes, wanted: set[str], channel_topic: dict[int, str]) -> Iterator[tuple[str, int, dict[str, Any]]]:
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
            channel_topic[u16(data, body)[0]] = _string(data, body + 4)[0]


def fast_read_log(path: str | os.PathLike[str], topics: Iterable[str]) -> FlightLogData:
    """:func:`quadii.flightlog.read_log` for a few topics, through the fast walker.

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
    for topic, log_ns, payload in iter_topic_messages(p, topics, metadata=data.metadata):
        data.messages.setdefault(topic, []).append((log_ns, payload))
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
