"""Reading quadii flight logs, complete or cut short by a crash.

:func:`read_log` scans the file front to back (mcap's non-seeking
:class:`~mcap.stream_reader.StreamReader`), so it reads a complete file and a file whose
writer was killed alike: a killed writer leaves no summary or footer and maybe half a
chunk at the end; reading stops at the first incomplete or corrupt record without raising
and says so (``truncated=True``, ``error``). Every complete chunk before it is read (chunk
CRCs are checked).

:func:`recover_log` rewrites such a file as a complete MCAP (summary, indexes, footer),
which tools that need the summary (PlotJuggler) then open. :func:`default_log_path` names
new logs ``logs/YYYYMMDD-HHMMSS-<vehicle>.mcap``.
"""

from __future__ import annotations

import base64
import json
import math
import os
import re
import struct
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import IO, Any

from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import Writer as McapWriter

from quadii.flightlog.errors import LogError
from quadii.flightlog.float32 import channel_float32_fields, restore_float32

__all__ = [
    "FlightLogData",
    "RawFrame",
    "TopicInfo",
    "default_log_path",
    "read_log",
    "recover_log",
    "topic_counts",
]

_MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True, slots=True)
class TopicInfo:
    """A topic's channel in the file.

    Attributes:
        topic: the topic name.
        message_encoding: e.g. ``"json"``.
        schema_name: the MCAP schema name (the JSON Schema's title).
        schema_encoding: e.g. ``"jsonschema"``.
        schema: the parsed JSON Schema (``None`` if not JSON).
    """

    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema: dict[str, Any] | None


@dataclass(frozen=True, slots=True)
class RawFrame:
    """A logged raw MAVLink frame.

    Attributes:
        log_time_ns: the message's log time, ns (ground wall clock).
        wall_time_s: ground wall clock when received or sent, s (NaN if it was not finite).
        vehicle_time_s: vehicle time it carries, s, or None.
        msg_id, msg_name, sysid, compid, seq: header fields as logged.
        data: the frame's bytes.
    """

    log_time_ns: int
    wall_time_s: float
    vehicle_time_s: float | None
    msg_id: int
    msg_name: str
    sysid: int
    compid: int
    seq: int
    data: bytes


@dataclass
class FlightLogData:
    """What :func:`read_log` found.

    Attributes:
        path: the file read.
        messages: topic -> list of ``(log_time_ns, payload)`` in file order (the writer
            thread's order; log_time is the ground wall clock, ns since the Unix epoch).
        metadata: metadata record name -> key/value strings (``quadii``, ``config``, ...).
        topics: topic -> :class:`TopicInfo` for every channel seen.
        clean: the writer closed the file (summary, footer and closing magic present).
        truncated: the file ends early (a killed writer, a full disk): ``not clean``.
        has_summary: the file has a summary section (statistics, indexes).
        error: why reading stopped early (``None`` for a clean file).
        decode_errors: messages whose data was not valid JSON (skipped).
        library: the writer's library string from the MCAP header.
        statistics_message_count: total messages according to the summary (None without).
        file_size: bytes.
    """

    path: Path
    messages: dict[str, list[tuple[int, dict[str, Any]]]] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    topics: dict[str, TopicInfo] = field(default_factory=dict)
    clean: bool = False
    truncated: bool = True
    has_summary: bool = False
    error: str | None = None
    decode_errors: int = 0
    library: str = ""
    statistics_message_count: int | None = None
    file_size: int = 0

    def payloads(self, topic: str) -> list[dict[str, Any]]:
        """The payloads of ``topic`` in file order (empty if none)."""
        return [p for _, p in self.messages.get(topic, [])]

    def log_times_ns(self, topic: str) -> list[int]:
        """The log times of ``topic``'s messages, ns."""
        return [t for t, _ in self.messages.get(topic, [])]

    def counts(self) -> dict[str, int]:
        """topic -> number of messages read."""
        return {topic: len(msgs) for topic, msgs in self.messages.items()}

    @property
    def message_count(self) -> int:
        """Messages read, all topics."""
        return sum(len(m) for m in self.messages.values())

    @property
    def damage(self) -> str:
        """What is wrong beyond being cut short, '' if nothing (see :func:`log_damage`)."""
        return log_damage(self.clean, self.error, self.decode_errors, self.message_count)

    def last_log_time_ns(self) -> int | None:
        """The latest log time of any message read, ns (None if no message)."""
        return max((t for msgs in self.messages.values() for t, _ in msgs), default=None)

    def frames(self, direction: str) -> list[RawFrame]:
        """The raw MAVLink frames of ``/mavlink/rx`` (``"rx"``) or ``/mavlink/tx`` (``"tx"``).

        Log format 2 writes neither the time (it is the log time) nor the name (it follows from
        ``msg_id``) into each frame: they are filled in here (``wall_time_s`` = log time, s).
        """
        from link.codec import message_name  # (link is quadii's MAVLink layer; imported when needed)

        names: dict[int, str] = {}
        out = []
        for t, p in self.messages.get(f"/mavlink/{direction}", []):
            try:
                msg_id = int(p["msg_id"])
                name = p.get("msg_name")
                if name is None:
                    name = names.get(msg_id)
                    if name is None:
                        name = names[msg_id] = message_name(msg_id)
                wall = p["wall_time_s"] if "wall_time_s" in p else t / 1e9
                out.append(RawFrame(
                    log_time_ns=t, wall_time_s=math.nan if wall is None else float(wall),
                    vehicle_time_s=p.get("vehicle_time_s"),
                    msg_id=msg_id, msg_name=str(name), sysid=int(p["sysid"]),
                    compid=int(p["compid"]), seq=int(p["seq"]), data=base64.b64decode(p["data_b64"], validate=True)))
            except (KeyError, TypeError, ValueError, AttributeError):   # binascii.Error is a ValueError
                self.decode_errors += 1       # a damaged payload that still parsed as JSON: skipped, counted
        return out


def log_damage(clean: bool, error: str | None, decode_errors: int, messages: int) -> str:
    """What is wrong with a log beyond being cut short, '' if nothing (clean, or readable up to its end).

    A crash-cut log (``file ends early``) reads up to the cut and ``quadii log recover`` completes it;
    a log with nothing readable after the magic, a corrupt chunk or undecodable messages is damaged.
    """
    if clean and not decode_errors:
        return ""
    if messages == 0 and not clean:
        return f"nothing readable after the MCAP magic ({error or 'no records'})"
    if decode_errors:
        return f"{decode_errors} message(s) undecodable" + (f", {error}" if error and not clean else "")
    if error and error.startswith("corrupt"):
        return error
    return ""


def _open_for_reading(path: Path) -> IO[bytes]:
    try:
        return open(path, "rb")
    except OSError as err:
        raise LogError(f"cannot read the flight log {path}: {err.strerror or err}") from err


def _records(f: IO[bytes], size: int, state: FlightLogData) -> Iterator[Any]:
    """Every record of the file, chunks opened; stops at truncation, noting it in ``state``."""
    head = f.read(len(_MCAP_MAGIC))
    if len(head) < len(_MCAP_MAGIC):
        state.error = "the file ends before the MCAP magic (empty log)" if not head else \
            "the file ends inside the MCAP magic"
        return
    if head != _MCAP_MAGIC:
        raise LogError(f"{state.path} is not an MCAP file (bad magic {head!r})")
    stream = StreamReader(f, skip_magic=True, emit_chunks=True, record_size_limit=max(size, 1))
    it = stream.records
    footer_seen = False
    while True:
        try:
            record = next(it)
        except StopIteration:
            break
        except (McapError, struct.error, ValueError, EOFError, OSError) as err:
            where = "after the footer, without the closing magic" if footer_seen else "early"
            state.error = f"file ends {where} ({type(err).__name__}: {err or 'end of file'})"
            return
        if isinstance(record, Chunk):
            try:
                inner = breakup_chunk(record, validate_crc=True)
            except Exception as err:  # any decompression/parse failure: a corrupt chunk
                state.error = f"corrupt chunk ({type(err).__name__}: {err})"
                return
            yield from inner
            continue
        if isinstance(record, Footer):
            footer_seen = True
        yield record
    # StreamReader ends only after the footer and the closing magic
    state.clean = footer_seen


OnRecord = Callable[["Channel | None", "Schema | None", "Message | Metadata"], None]


def _scan(path: str | os.PathLike[str], *, decode: bool, topics: Iterable[str] | None = None,
          on_message: OnRecord | None = None) -> tuple[FlightLogData, dict[str, int]]:
    p = Path(path)
    state = FlightLogData(path=p)
    wanted = None if topics is None else set(topics)
    counts: dict[str, int] = {}
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    with _open_for_reading(p) as f:
        try:
            state.file_size = os.fstat(f.fileno()).st_size
        except OSError:
            state.file_size = 0
        in_summary = False
        for record in _records(f, state.file_size, state):
            if isinstance(record, Message):
                ch = channels.get(record.channel_id)
                if ch is None:
                    state.decode_errors += 1
                    continue
                topic = ch.topic
                if wanted is not None and topic not in wanted:
                    continue
                counts[topic] = counts.get(topic, 0) + 1
                if on_message is not None:
                    on_message(ch, schemas.get(ch.schema_id), record)
                if decode:
                    try:
                        payload = json.loads(record.data)
                    except ValueError:
                        state.decode_errors += 1
                        continue
                    state.messages.setdefault(topic, []).append((record.log_time, payload))
            elif isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                if in_summary and record.id in channels:
                    continue
                channels[record.id] = record
                sch = schemas.get(record.schema_id)
                parsed: dict[str, Any] | None = None
                if sch is not None and sch.encoding == "jsonschema":
                    try:
                        parsed = json.loads(sch.data)
                    except ValueError:
                        parsed = None
                state.topics[record.topic] = TopicInfo(
                    topic=record.topic, message_encoding=record.message_encoding,
                    schema_name=sch.name if sch else "", schema_encoding=sch.encoding if sch else "",
                    schema=parsed)
            elif isinstance(record, Metadata):
                if on_message is not None:
                    on_message(None, None, record)
                state.metadata.setdefault(record.name, {}).update(record.metadata)
            elif isinstance(record, Header):
                state.library = record.library
            elif isinstance(record, DataEnd):
                in_summary = True
            elif isinstance(record, Statistics):
                state.has_summary = True
                state.statistics_message_count = record.message_count
            elif isinstance(record, Footer):
                state.has_summary = state.has_summary or record.summary_start != 0
    # float32 fields back to the values as flown (quadii.flightlog.float32; log format 2)
    float32 = {ch.topic: channel_float32_fields(ch.metadata) for ch in channels.values()}
    for topic, msgs in state.messages.items():
        if float32.get(topic):
            restore_float32((payload for _, payload in msgs), float32[topic])
    state.truncated = not state.clean
    if state.clean:
        state.error = None
    elif state.error is None:
        state.error = "file ends early"
    return state, counts


def read_log(path: str | os.PathLike[str], topics: Iterable[str] | None = None) -> FlightLogData:
    """Read a flight log (complete or truncated) into memory.

    Args:
        path: the ``.mcap`` file.
        topics: only these topics' messages (default: all).

    Returns:
        The messages per topic, metadata, topic infos and whether the file was closed
        cleanly (``clean``) or ends early (``truncated``, with the reason in ``error``).

    Raises:
        LogError: the file cannot be opened or is not an MCAP file.
    """
    data, _ = _scan(path, decode=True, topics=topics)
    return data


def topic_counts(path: str | os.PathLike[str]) -> dict[str, int]:
    """topic -> number of messages in the file (complete or truncated), without decoding them."""
    _, counts = _scan(path, decode=False)
    return counts


def recover_log(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> FlightLogData:
    """Rewrite a (possibly truncated) flight log as a complete MCAP file.

    Copies every schema, channel, message (times and sequence numbers kept) and metadata
    record that can be read from ``src`` into a new file ``dst`` with summary, indexes and
    footer (zstd chunks), and adds a ``recovery`` metadata record naming the source and
    why it ended. ``dst`` must not exist.

    Returns:
        What was read from ``src`` (without the decoded messages).
    """
    out_path = Path(dst)
    try:
        out = open(out_path, "xb")  # noqa: SIM115 - closed below
    except OSError as err:
        raise LogError(f"cannot create {out_path}: {err.strerror or err}") from err
    with out:
        writer = McapWriter(out)
        writer.start(profile="", library="quadii flightlog recover")
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}

        def copy(ch: Channel | None, sch: Schema | None, record: Message | Metadata) -> None:
            if isinstance(record, Metadata):
                writer.add_metadata(record.name, record.metadata)
                return
            assert ch is not None
            if ch.id not in channel_ids:
                sid = 0
                if sch is not None:
                    if sch.id not in schema_ids:
                        schema_ids[sch.id] = writer.register_schema(sch.name, sch.encoding, sch.data)
                    sid = schema_ids[sch.id]
                channel_ids[ch.id] = writer.register_channel(ch.topic, ch.message_encoding, sid, ch.metadata)
            writer.add_message(channel_ids[ch.id], record.log_time, record.data, record.publish_time,
                               record.sequence)

        state, _ = _scan(src, decode=False, on_message=copy)
        writer.add_metadata("recovery", {"source": str(src), "source_clean": str(state.clean).lower(),
                                         "source_error": state.error or ""})
        finish: Callable[[], object] = writer.finish  # (untyped in mcap)
        finish()
    return state


_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


def default_log_path(log_dir: str | os.PathLike[str], vehicle_name: str, now: datetime | None = None) -> Path:
    """``<log_dir>/YYYYMMDD-HHMMSS-<vehicle>.mcap``.

    Args:
        log_dir: the log directory (``"logs"`` by default in ``quadii fly``).
        vehicle_name: the vehicle's name; characters other than letters, digits, ``.``,
            ``_`` and ``-`` become ``_``, leading dots and dashes are removed, at most 64
            characters are kept (``"vehicle"`` if nothing is left).
        now: the start time (default: the local time now).
    """
    stamp = (now or datetime.now()).strftime("%Y%m%d-%H%M%S")
    name = _UNSAFE.sub("_", vehicle_name.strip()).lstrip(".-_")[:64].rstrip(".") or "vehicle"
    return Path(log_dir) / f"{stamp}-{name}.mcap"
