"""Where the bytes of a flight log go, and what other writer settings would make of it.

Command::

    python benchmarks/sample_log_size.py [LOG]      # default: logs/samples/paper-case1-sim.mcap

Prints, for the log as written: its records by kind (chunks compressed / uncompressed, message
indexes, schemas, ...); per topic the messages' JSON bytes and what zstd makes of each topic's
messages alone (level 3, the writer's, and level 19). Then it re-encodes the same messages with
mcap's writer (same topics, times and sequence numbers; the chunks cut after the same number of
messages as the file's) with other settings: zstd level, one chunk instead of many, no message
indexes, without the derived topics (``/vehicle/pose``, ``/ground/reference_pose``) or the raw
MAVLink frames, and prints the sizes ("as written": with the file's own choice of message
indexes). Nothing is written to disk.
"""

from __future__ import annotations

import io
import sys
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import zstandard
from mcap import writer as mcap_writer
from mcap.reader import make_reader
from mcap.writer import IndexType, Writer

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "logs" / "samples" / "paper-case1-sim.mcap"
DERIVED = ("/vehicle/pose", "/ground/reference_pose")
RAW = ("/mavlink/rx", "/mavlink/tx")
_NAMES = {0x01: "header", 0x02: "footer", 0x03: "schema", 0x04: "channel", 0x06: "chunk",
          0x07: "message index", 0x08: "chunk index", 0x0A: "statistics", 0x0B: "metadata",
          0x0C: "metadata", 0x0D: "metadata index", 0x0E: "summary offset", 0x0F: "data end"}


def records_by_kind(data: bytes) -> tuple[Counter[str], list[tuple[int, int]]]:
    """Bytes per record kind, and (compressed, uncompressed) bytes of each chunk."""
    sizes: Counter[str] = Counter()
    chunks = []
    o = 8
    while o + 9 <= len(data):
        op, length = data[o], int.from_bytes(data[o + 1:o + 9], "little")
        body = o + 9
        if op == 0x06:
            uncompressed = int.from_bytes(data[body + 16:body + 24], "little")
            n = int.from_bytes(data[body + 28:body + 32], "little")
            p = body + 32 + n
            chunks.append((int.from_bytes(data[p:p + 8], "little"), uncompressed))
        sizes[_NAMES.get(op, f"opcode {op:#x}")] += 9 + length
        if op == 0x02:
            break
        o = body + length
    return sizes, chunks


def reencode(messages: Sequence[tuple[Any, Any, Any]], per_chunk: int, *, level: int = 3,
             drop: Sequence[str] = (), message_indexes: bool = True) -> int:
    """Size of the messages written again by mcap's writer with these settings, bytes."""
    level_compress: Callable[[bytes], bytes] = zstandard.ZstdCompressor(level=level).compress
    plain = mcap_writer.zstandard.compress
    mcap_writer.zstandard.compress = level_compress     # mcap's writer has no level setting
    try:
        out = io.BytesIO()
        index = IndexType.ALL if message_indexes else IndexType.ALL & ~IndexType.MESSAGE
        w = Writer(out, index_types=index)
        w.start()
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        kept = [m for m in messages if m[1].topic not in drop]
        for i, (schema, channel, message) in enumerate(kept):
            if channel.id not in channels:
                if schema.id not in schemas:
                    schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
                channels[channel.id] = w.register_channel(channel.topic, channel.message_encoding,
                                                          schemas[schema.id])
            w.add_message(channels[channel.id], message.log_time, message.data, message.publish_time,
                          message.sequence)
            if (i + 1) % per_chunk == 0:
                w.flush()
        w.finish()
        return len(out.getvalue())
    finally:
        mcap_writer.zstandard.compress = plain


def main(argv: Sequence[str]) -> int:
    path = Path(argv[0]) if argv else SAMPLE
    data = path.read_bytes()
    sizes, chunks = records_by_kind(data)
    print(f"{path}: {len(data):,} bytes; {len(chunks)} chunks: {sum(c for c, _ in chunks):,} bytes compressed "
          f"from {sum(u for _, u in chunks):,} ({sum(u for _, u in chunks) / max(1, sum(c for c, _ in chunks)):.1f}x)")
    for kind, n in sizes.most_common():
        print(f"  {kind:<16}{n:>12,} bytes")
    with open(path, "rb") as f:
        messages = list(make_reader(f).iter_messages(log_time_order=False))
    per_topic: dict[str, list[bytes]] = {}
    for _, channel, message in messages:
        per_topic.setdefault(channel.topic, []).append(bytes(message.data))
    print(f"\n{len(messages):,} messages; per topic: JSON bytes, and zstd of that topic's messages alone")
    print(f"  {'topic':<30}{'messages':>9}{'JSON':>12}{'zstd 3':>10}{'zstd 19':>10}")
    for topic, items in sorted(per_topic.items(), key=lambda kv: -sum(map(len, kv[1]))):
        raw = b"\n".join(items)
        z3 = len(zstandard.ZstdCompressor(level=3).compress(raw))
        z19 = len(zstandard.ZstdCompressor(level=19).compress(raw))
        print(f"  {topic:<30}{len(items):>9,}{len(raw):>12,}{z3:>10,}{z19:>10,}")
    per_chunk = len(messages) // max(1, len(chunks)) + 1
    print(f"\nthe same messages written again ({per_chunk} messages per chunk unless one chunk):")
    indexed = sizes["message index"] > 0      # a compact log (quadii fly --log-content compact) has none
    variants: list[tuple[str, dict[str, Any]]] = [
        ("zstd 3 (as written)", {"message_indexes": indexed}),
        ("zstd 3, with message indexes" if not indexed else "zstd 3, no message indexes",
         {"message_indexes": not indexed}),
        ("zstd 19", {"level": 19}),
        ("zstd 19, one chunk", {"level": 19, "per_chunk": len(messages) + 1}),
        ("zstd 19, no message indexes", {"level": 19, "message_indexes": False}),
        ("zstd 19, without the derived poses", {"level": 19, "drop": DERIVED}),
        ("  ... and no message indexes", {"level": 19, "drop": DERIVED, "message_indexes": False}),
        ("  ... and without the raw MAVLink frames", {"level": 19, "drop": DERIVED + RAW,
                                                      "message_indexes": False}),
    ]
    for name, kw in variants:
        n = kw.pop("per_chunk", per_chunk)
        print(f"  {name:<44}{reencode(messages, n, **kw):>12,} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
