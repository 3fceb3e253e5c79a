"""The MCAP flight log writer: non-blocking for the control loop, crash safe.

:class:`FlightLogWriter` takes messages from any thread (:meth:`~FlightLogWriter.write`,
:meth:`~FlightLogWriter.write_raw_frame`) and puts them on a bounded :class:`queue.Queue`
without ever blocking: when the queue is full the message is dropped and counted. One
background thread serializes (JSON) and writes them with :class:`mcap.writer.Writer`.

Crash safety: at least every ``flush_interval_s`` (0.25 s; the timer runs at 0.9 x that, so
that a late wake-up stays within it) the thread closes the MCAP chunk in
progress (``mcap.writer.Writer.flush()``: finish the chunk, write it, flush the stream) so
everything handed to the writer up to then is in the operating system's file: a process
killed with SIGKILL loses at most the last ``flush_interval_s`` (plus whatever is still
waiting in the queue if the writer has fallen behind, which then also shows up as drops).
``os.fsync`` (protection against a power loss or kernel crash, not needed for a killed
process) runs every ``fsync_interval_s`` (1 s) on the writer thread, which releases the
GIL while it waits. A killed writer leaves a file without summary and footer; the reader
(:func:`quadii.flightlog.reader.read_log`) reads it up to the last complete chunk, and
:func:`quadii.flightlog.reader.recover_log` rewrites it as a complete file (PlotJuggler
needs the summary).

Time: ``log_time`` and ``publish_time`` are the ground's wall clock (Unix epoch, ns) when
``write()`` was called (``clock``, ``time.time_ns`` by default), or the frame's receive/send
time for raw frames. Vehicle time stays inside payloads as ``t_s``. The MCAP ``sequence``
of a message is the writer's call counter (all topics, modulo 2**32): a gap in the file
means a message was dropped before it reached the file.

Payloads are serialized later, on the writer thread: do not mutate a payload after
passing it to ``write()`` (quadii's payloads are fresh dicts of floats and tuples; numpy
arrays and scalars are accepted and converted, ``bytes`` become base64 strings).
"""

from __future__ import annotations

import atexit
import contextlib
import itertools
import logging
import math
import os
import queue
import threading
import time
import weakref
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Literal, cast

from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter

from quadii import __version__ as quadii_version
from quadii.flightlog.errors import LogError
from quadii.flightlog.json_payload import PayloadEncoder
from quadii.flightlog.metadata import (
    LOG_FORMAT,
    MetadataArg,
    default_quadii_record,
    flight_metadata,
    mcap_version,
    metadata_value,
    normalize_metadata,
)
from quadii.flightlog.sink import BinarySink, Opener, fsync_sink, open_log_file
from quadii.flightlog.topics import (
    FLOAT32_FIELDS_KEY,
    FOXGLOVE_LEVEL_WARNING,
    LOG_STATS_TOPIC,
    LOG_TOPIC,
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    TOPICS,
    TopicSpec,
)

__all__ = ["LOG_FORMAT", "BinarySink", "FlightLogWriter", "LogStats", "Opener", "flight_metadata"]

logger = logging.getLogger(__name__)

# queue item kinds
_MSG = 0
_FRAME = 1
_META = 2
_STOP = 3

_DROP_WARNING_INTERVAL_S = 5.0
_SEQ_MASK = 0xFFFFFFFF
_FLUSH_AIM = 0.9  # the flush timer runs at 0.9 x flush_interval_s
_U64_MAX = 2**64 - 1
_LIVE: weakref.WeakSet[FlightLogWriter] = weakref.WeakSet()


@atexit.register
def _close_live_writers() -> None:
    """At interpreter exit, close writers still open (the thread is a daemon)."""
    for writer in list(_LIVE):
        writer.close(timeout_s=5.0)


try:  # mcap >= 1.6 has Writer.flush() (finish the open chunk); older ones: write unchunked
    _HAS_CHUNK_FLUSH = callable(McapWriter.flush)
except AttributeError:  # pragma: no cover - depends on the installed mcap
    _HAS_CHUNK_FLUSH = False


@dataclass(frozen=True, slots=True)
class LogStats:
    """A snapshot of the writer's counters.

    Attributes:
        written: messages flushed to the operating system's file (lags by up to one flush).
        dropped: messages lost, all reasons (the sum of the ``dropped_*`` counts).
        dropped_queue_full: dropped by ``write()`` because the queue was full.
        dropped_invalid: dropped because the payload was not JSON-serializable.
        dropped_error: lost to a write error, or written after the error.
        dropped_closed: ``write()`` called after ``close()``.
        nonfinite: NaN/inf numbers written as ``null``.
        queued: messages waiting in the queue.
        bytes: bytes in the file so far.
        flushes: flushes to the operating system so far.
        last_flush_s: ground wall clock (Unix epoch) of the last flush, s; ``None`` before.
        max_flush_gap_s: longest time between two flushes, s.
        writer_cpu_s: CPU time the writer thread has used so far, s (updated at each flush).
        error: the write error that stopped logging, ``None`` if none.
        closed: ``close()`` has completed.
    """

    written: int
    dropped: int
    dropped_queue_full: int
    dropped_invalid: int
    dropped_error: int
    dropped_closed: int
    nonfinite: int
    queued: int
    bytes: int
    flushes: int
    last_flush_s: float | None
    max_flush_gap_s: float
    writer_cpu_s: float
    error: str | None
    closed: bool


class FlightLogWriter:
    """Writes a quadii flight log (MCAP, JSON messages) from a background thread.

    Args:
        path: the ``.mcap`` file to create (see
            :func:`quadii.flightlog.reader.default_log_path`). Its directory is created if
            missing (``create_dirs``); an existing file is not overwritten (``overwrite``).
        metadata: metadata records. Either a record per name (``{"quadii": {...},
            "config": {...}}``, e.g. from :func:`flight_metadata`), or flat ``str`` values,
            which go into the ``quadii`` record; both may be mixed. The writer adds
            ``format``, ``software_version``, ``start_time_utc``, ``log_time_clock``,
            ``frames`` and library versions to ``quadii`` (the caller's keys win).
        queue_size: capacity of the queue between callers and the writer thread, messages
            (10000 = several seconds of a whole flight's traffic).
        flush_interval_s: the longest time, s, between two flushes of the data to the
            operating system (the crash-loss window; the timer aims at 0.9 x this so that a
            late wake-up stays within it). At most 0.25 s is the requirement.
        clock: the ground wall clock, ns since the Unix epoch (``time.time_ns``); the
            default ``log_time`` of messages and the start time.
        topics: the topic catalogue (default :data:`quadii.flightlog.topics.TOPICS`).
        fsync_interval_s: ``os.fsync`` the file at most this often, s (``None``: only at
            close; ``0``: at every flush).
        stats_interval_s: write :data:`~quadii.flightlog.topics.LOG_STATS_TOPIC` this often,
            s (``None``: never).
        compression: chunk compression, ``"zstd"`` (default), ``"lz4"`` or ``"none"``.
        create_dirs: create the log directory if it does not exist.
        overwrite: replace an existing file instead of refusing.
        opener: ``path -> binary file`` (tests: a file that blocks or fails); default
            ``open(path, "xb")`` (``"wb"`` with ``overwrite``).
        chunked: write MCAP chunks (compressed, indexed) closed at every flush; ``False``
            writes unchunked records. ``None``: chunked when the installed ``mcap`` has
            ``Writer.flush()`` (mcap >= 1.6).
        on_error: called once, on the writer thread, with a one-line description of the write
            error that stopped logging (e.g. a full disk). It must not block. With it the owner
            tells the user (``quadii fly`` shows one line on its console), so the writer logs the
            error and the drop count at close at INFO level instead of ERROR / WARNING; without
            it they are logged at ERROR / WARNING.
        message_indexes: write MCAP Message Index records after each chunk (16 bytes per
            message, uncompressed; readers use them to find one topic's messages without
            walking the chunk). ``False`` for a compact log: every reader still reads it (they
            are optional in MCAP; quadii's readers walk the chunks, Foxglove seeks by the chunk
            indexes, which are kept).

    Raises:
        LogError: the directory cannot be created, the file cannot be created or the
            header and metadata cannot be written (the message names the path and the
            operating system's reason).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        metadata: MetadataArg | None = None,
        queue_size: int = 10000,
        flush_interval_s: float = 0.25,
        clock: Callable[[], int] = time.time_ns,
        topics: Mapping[str, TopicSpec] = TOPICS,
        fsync_interval_s: float | None = 1.0,
        stats_interval_s: float | None = 1.0,
        compression: Literal["zstd", "lz4", "none"] = "zstd",
        create_dirs: bool = True,
        overwrite: bool = False,
        opener: Opener | None = None,
        chunked: bool | None = None,
        on_error: Callable[[str], None] | None = None,
        message_indexes: bool = True,
    ) -> None:
        _check_intervals(queue_size, flush_interval_s)
        self.path = Path(path)
        self._on_error = on_error
        self._topics = topics
        self._clock = clock
        self._flush_interval = float(flush_interval_s)
        self._fsync_interval = fsync_interval_s
        self._stats_interval = stats_interval_s
        self._chunked = _HAS_CHUNK_FLUSH if chunked is None else chunked
        if self._chunked and not _HAS_CHUNK_FLUSH:
            raise ValueError("chunked=True needs mcap >= 1.6 (Writer.flush())")
        self._init_caller_state(queue_size)
        self._init_writer_state()

        start_ns = int(clock())
        self._stream = open_log_file(self.path, create_dirs, overwrite, opener)
        self._start_file(metadata, start_ns, compression, message_indexes)
        self._last_flush_mono = time.monotonic()
        self._last_fsync_mono = self._last_flush_mono
        self._last_stats_mono = self._last_flush_mono
        self._thread = threading.Thread(target=self._run, name=f"flightlog:{self.path.name}", daemon=True)
        self._thread.start()
        _LIVE.add(self)

    def _init_caller_state(self, queue_size: int) -> None:
        """The queue and the counters callers touch (guarded by ``_lock`` where several threads may)."""
        self._queue: queue.Queue[tuple[Any, ...]] = queue.Queue(maxsize=queue_size)
        self._seq = itertools.count()
        self._lock = threading.Lock()
        self._closed = False
        self._failed = False
        self._drop_full = 0
        self._drop_closed = 0
        self._drop_failed = 0  # write() after a write error
        self._last_drop_warning = -math.inf
        self._drops_at_warning = 0
        self._close_lock = threading.Lock()
        self._close_done = False

    def _init_writer_state(self) -> None:
        """The counters and MCAP registrations only the writer thread changes."""
        self._written = 0
        self._pending = 0
        self._drop_invalid = 0
        self._drop_error = 0
        self._bytes = 0
        self._flushes = 0
        self._last_flush_wall: float | None = None
        self._max_flush_gap = 0.0
        self._cpu_s = 0.0
        self._error: str | None = None
        self._channels: dict[str, int] = {}
        self._schemas: dict[tuple[str, bytes], int] = {}
        self._invalid_topics: set[str] = set()
        self._payloads = PayloadEncoder()

    def _start_file(self, metadata: MetadataArg | None, start_ns: int,
                    compression: Literal["zstd", "lz4", "none"], message_indexes: bool) -> None:
        """Write the MCAP header and the metadata records, and flush them to the file.

        Raises:
            LogError: they cannot be written (the file is closed again).
        """
        try:
            self._mcap = McapWriter(
                cast(IO[bytes], self._stream),
                compression={"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                             "none": CompressionType.NONE}[compression],
                use_chunking=self._chunked,
                index_types=IndexType.ALL if message_indexes else IndexType.ALL & ~IndexType.MESSAGE,
            )
            self._mcap_flush: Callable[[], object] = getattr(self._mcap, "flush", self._stream.flush)
            self._mcap.start(profile="", library=f"quadii/{quadii_version} mcap-python/{mcap_version()}")
            records = normalize_metadata(metadata)
            records["quadii"] = {**default_quadii_record(start_ns, self._flush_interval), **records["quadii"]}
            for name, data in records.items():
                self._mcap.add_metadata(name, data)
            self._stream.flush()
            self._bytes = self._stream.tell()
        except Exception as err:
            with contextlib.suppress(Exception):
                self._stream.close()
            reason = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
            raise LogError(f"cannot write the flight log {self.path}: {reason}") from err

    # ------------------------------------------------------------------ caller side

    def write(self, topic: str, payload: Mapping[str, Any], log_time_ns: int | None = None) -> bool:
        """Queue one message; never blocks.

        Args:
            topic: a topic of the catalogue (e.g. ``"/vehicle/local_position"``).
            payload: the message, a mapping matching the topic's schema (serialized later on
                the writer thread: do not mutate it afterwards).
            log_time_ns: the message's ground wall-clock time, ns since the Unix epoch
                (default: ``clock()`` now).

        Returns:
            True if queued; False if dropped (queue full, writer closed or failed), which is
            counted in :attr:`stats`.

        Raises:
            ValueError: ``topic`` is not in the catalogue (a programming error).
        """
        if topic not in self._topics:
            raise ValueError(f"unknown flight log topic {topic!r} (not in the catalogue)")
        t = int(self._clock() if log_time_ns is None else log_time_ns)
        return self._put((_MSG, topic, t, next(self._seq), payload))

    def write_raw_frame(
        self,
        direction: Literal["rx", "tx"],
        frame: bytes,
        wall_time_s: float,
        *,
        msg_id: int,
        msg_name: str,
        sysid: int,
        compid: int,
        seq: int,
        vehicle_time_s: float | None = None,
    ) -> bool:
        """Queue one raw MAVLink frame for ``/mavlink/rx`` or ``/mavlink/tx``; never blocks.

        Args:
            direction: ``"rx"`` (received) or ``"tx"`` (sent).
            frame: the frame's exact bytes (header to CRC/signature).
            wall_time_s: ground wall clock (Unix epoch) when it was received or sent, s; also
                the message's ``log_time``.
            msg_id, sysid, compid, seq: the frame's header fields.
            msg_name: the message's name; not written (it follows from ``msg_id``; readers
                name it again), kept in the signature for callers that have it.
            vehicle_time_s: the vehicle time it carries, s, if any.

        Returns:
            True if queued, False if dropped.
        """
        if direction == "rx":
            topic = "/mavlink/rx"
        elif direction == "tx":
            topic = "/mavlink/tx"
        else:
            raise ValueError(f"direction = {direction!r}: expected 'rx' or 'tx'")
        log_time = round(wall_time_s * 1e9) if math.isfinite(wall_time_s) else int(self._clock())
        return self._put((_FRAME, topic, log_time, next(self._seq),
                          (bytes(frame), vehicle_time_s, msg_id, sysid, compid, seq)))

    def add_metadata(self, name: str, data: Mapping[str, Any]) -> bool:
        """Queue a further metadata record (e.g. a flight summary at the end); never blocks."""
        return self._put((_META, name, 0, 0, {str(k): metadata_value(v) for k, v in data.items()}))

    def _put(self, item: tuple[Any, ...]) -> bool:
        if self._closed or self._failed:
            with self._lock:
                if self._closed:
                    self._drop_closed += 1
                else:
                    self._drop_failed += 1
            return False
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self._count_full_drop()
            return False
        return True

    def _count_full_drop(self) -> None:
        now = time.monotonic()
        with self._lock:
            self._drop_full += 1
            due = now - self._last_drop_warning >= _DROP_WARNING_INTERVAL_S
            if due:
                since = self._drop_full - self._drops_at_warning
                self._drops_at_warning = self._drop_full
                self._last_drop_warning = now
                total = self._drop_full
        if due:  # at most once per interval: cheap enough for the control loop
            logger.warning("flight log %s: queue full, dropped %d message(s) (%d in total)",
                           self.path, since, total)

    @property
    def stats(self) -> LogStats:
        """A snapshot of the counters (safe from any thread)."""
        with self._lock:
            full, closed, failed = self._drop_full, self._drop_closed, self._drop_failed
        invalid, error = self._drop_invalid, self._drop_error + failed
        return LogStats(
            written=self._written,
            dropped=full + closed + invalid + error,
            dropped_queue_full=full,
            dropped_invalid=invalid,
            dropped_error=error,
            dropped_closed=closed,
            nonfinite=self._payloads.nonfinite,
            queued=self._queue.qsize(),
            bytes=self._bytes,
            flushes=self._flushes,
            last_flush_s=self._last_flush_wall,
            max_flush_gap_s=self._max_flush_gap,
            writer_cpu_s=self._cpu_s,
            error=self._error,
            closed=self._close_done,
        )

    @property
    def closed(self) -> bool:
        """``close()`` was called."""
        return self._closed

    def close(self, timeout_s: float = 10.0) -> LogStats:
        """Write what is queued, the summary and the footer, and close the file.

        Idempotent and safe from any thread. Waits at most ``timeout_s`` for the writer
        thread (a stuck disk): then it gives up, logs an error and leaves the file as a
        killed process would.

        Returns:
            The final :attr:`stats`.
        """
        with self._close_lock:
            if not self._closed:
                self._closed = True
                with contextlib.suppress(queue.Full):
                    self._queue.put_nowait((_STOP, "", 0, 0, None))
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                logger.error("flight log %s: the writer thread did not finish within %.1f s; "
                             "the file may lack its summary", self.path, timeout_s)
                return self.stats
            if not self._close_done:
                self._close_done = True
                _LIVE.discard(self)
                late = 0  # put by a thread racing with close(), after the writer thread ended
                while True:
                    try:
                        self._queue.get_nowait()
                    except queue.Empty:
                        break
                    late += 1
                with self._lock:
                    self._drop_closed += late
                s = self.stats
                if s.dropped:
                    # the owner that took on_error reports the counts itself (one line, not two)
                    logger.log(logging.INFO if self._on_error is not None else logging.WARNING,
                               "flight log %s: closed; %d message(s) written, %d dropped "
                               "(queue full %d, invalid %d, write error %d, after close %d)",
                               self.path, s.written, s.dropped, s.dropped_queue_full,
                               s.dropped_invalid, s.dropped_error, s.dropped_closed)
                else:
                    logger.info("flight log %s: closed; %d message(s), %d bytes", self.path,
                                s.written, s.bytes)
            return self.stats

    def __enter__(self) -> FlightLogWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # ------------------------------------------------------------------ writer thread

    def _run(self) -> None:
        q = self._queue
        handle = self._handle
        # aim early so that a late wake-up (GIL, scheduler) still flushes within flush_interval_s
        interval = self._flush_interval * _FLUSH_AIM
        monotonic = time.monotonic
        next_flush = self._last_flush_mono + interval
        stopping = False
        while True:
            now = monotonic()
            if now >= next_flush:
                self._periodic(now)
                next_flush = now + interval
            try:
                item = q.get_nowait() if stopping else q.get(timeout=max(0.0, next_flush - now))
            except queue.Empty:
                if stopping or self._closed:
                    break
                continue
            kind = item[0]
            if kind == _STOP:
                stopping = True
                continue
            if self._failed:
                self._drop_error += 1
                continue
            try:
                handle(item)
            except Exception as err:  # the writer thread must never die silently
                self._fail(err)
                self._drop_error += 1
        self._finish()

    def _handle(self, item: tuple[Any, ...]) -> None:
        kind, topic, log_time, seq, payload = item
        if kind == _MSG:
            self._write_message(topic, log_time, seq, payload)
        elif kind == _FRAME:
            # the time is the message's log_time, the name follows from msg_id, the length from
            # the bytes: not repeated in every frame (a flight log is mostly raw frames)
            frame, vtime, msg_id, sysid, compid, fseq = payload
            self._write_message(topic, log_time, seq, {
                "vehicle_time_s": vtime, "msg_id": msg_id, "sysid": sysid, "compid": compid, "seq": fseq,
                "data_b64": frame})
        elif kind == _META:
            self._mcap.add_metadata(topic, payload)

    def _write_message(self, topic: str, log_time: int, seq: int, payload: Mapping[str, Any]) -> None:
        if not 0 <= log_time <= _U64_MAX:  # would corrupt the chunk half-way through the record
            self._invalid(topic, ValueError(f"log time {log_time} ns out of range"))
            return
        spec = self._topics[topic]
        try:
            data = self._payloads.payload_bytes(payload, spec.float32_fields)
        except (TypeError, ValueError) as err:
            self._invalid(topic, err)
            return
        channel = self._channels.get(topic)
        if channel is None:
            channel = self._register(topic)
        self._mcap.add_message(channel, log_time, data, log_time, seq & _SEQ_MASK)
        self._pending += 1
        if spec.log_line is not None:
            self._mirror(spec, topic, log_time, payload)

    def _mirror(self, spec: TopicSpec, topic: str, log_time: int, payload: Mapping[str, Any]) -> None:
        try:
            line = spec.log_line(payload) if spec.log_line is not None else None
        except Exception as err:  # a broken formatter must not cost the original message
            line = (FOXGLOVE_LEVEL_WARNING, f"(unformattable {topic} event: {err})")
        if line is not None:
            self._log_record(line[0], line[1], topic, log_time)

    def _log_record(self, level: int, text: str, name: str, log_time: int) -> None:
        if LOG_TOPIC not in self._topics:
            return
        payload = {"timestamp": {"sec": log_time // 1_000_000_000, "nsec": log_time % 1_000_000_000},
                   "level": level, "message": text, "name": name, "file": "", "line": 0}
        channel = self._channels.get(LOG_TOPIC) or self._register(LOG_TOPIC)
        self._mcap.add_message(channel, log_time, self._payloads.encode(payload).encode("utf-8"), log_time, 0)
        self._pending += 1

    def _register(self, topic: str) -> int:
        spec = self._topics[topic]
        data = spec.schema_bytes()
        key = (spec.schema_name, data)
        schema_id = self._schemas.get(key)
        if schema_id is None:
            schema_id = self._mcap.register_schema(spec.schema_name, SCHEMA_ENCODING, data)
            self._schemas[key] = schema_id
        # the float32 fields in the channel's metadata: a reader needs nothing else to read them back
        meta = {FLOAT32_FIELDS_KEY: ",".join(spec.float32_fields)} if spec.float32_fields else {}
        channel: int = self._mcap.register_channel(topic, MESSAGE_ENCODING, schema_id, meta)
        self._channels[topic] = channel
        return channel

    def _invalid(self, topic: str, err: Exception) -> None:
        self._drop_invalid += 1
        if topic not in self._invalid_topics:
            self._invalid_topics.add(topic)
            logger.warning("flight log %s: dropped a %s message that is not JSON-serializable (%s); "
                           "further ones on this topic are dropped silently (counted)", self.path, topic, err)

    def _periodic(self, now: float) -> None:
        """Flush (and fsync, and write the stats) if due; called by the writer thread."""
        if self._failed:
            return
        try:
            if self._stats_interval is not None and now - self._last_stats_mono >= self._stats_interval:
                self._last_stats_mono = now
                self._write_stats()
            self._flush(now)
            if self._fsync_interval is not None and now - self._last_fsync_mono >= self._fsync_interval:
                self._last_fsync_mono = now
                fsync_sink(self._stream)
        except Exception as err:
            self._fail(err)

    def _write_stats(self) -> None:
        if LOG_STATS_TOPIC not in self._topics:
            return
        s = self.stats
        self._write_message(LOG_STATS_TOPIC, int(self._clock()), 0, {
            "written": s.written + self._pending, "dropped": s.dropped,
            "dropped_queue_full": s.dropped_queue_full, "dropped_invalid": s.dropped_invalid,
            "nonfinite": s.nonfinite, "queued": s.queued, "bytes": s.bytes, "flushes": s.flushes,
            "max_flush_gap_s": s.max_flush_gap_s})

    def _flush(self, now: float) -> None:
        if self._chunked:
            self._mcap_flush()  # finish the open chunk, write it, flush the stream
        else:
            self._stream.flush()
        self._written += self._pending
        self._pending = 0
        self._flushes += 1
        self._max_flush_gap = max(self._max_flush_gap, now - self._last_flush_mono)
        self._last_flush_mono = now
        self._last_flush_wall = time.time()
        self._bytes = self._stream.tell()
        self._cpu_s = time.thread_time()

    def _fail(self, err: Exception) -> None:
        """Stop logging after a write error: count what is lost, report once."""
        if self._error is None:
            reason = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
            self._error = f"{type(err).__name__}: {reason}"
            logger.log(logging.INFO if self._on_error is not None else logging.ERROR,
                       "flight log %s: write failed (%s); logging stopped, further messages are "
                       "dropped and counted", self.path, self._error, exc_info=not isinstance(err, OSError))
            if self._on_error is not None:
                try:
                    self._on_error(f"flight log {self.path}: write failed ({reason})")
                except Exception:  # a broken callback must not kill the writer thread
                    logger.exception("flight log %s: on_error callback failed", self.path)
        self._failed = True
        self._drop_error += self._pending
        self._pending = 0
        with contextlib.suppress(Exception):
            self._stream.close()

    def _finish(self) -> None:
        """Drain done: final stats, summary, footer, fsync, close (writer thread)."""
        if self._failed:
            return
        try:
            if self._stats_interval is not None:
                self._write_stats()
            finish: Callable[[], object] = self._mcap.finish  # (untyped in mcap)
            finish()
            self._stream.flush()
            self._written += self._pending
            self._pending = 0
            self._flushes += 1
            self._bytes = self._stream.tell()
            self._last_flush_wall = time.time()
            fsync_sink(self._stream)
            self._stream.close()
        except Exception as err:
            self._fail(err)
        self._cpu_s = time.thread_time()


def _check_intervals(queue_size: int, flush_interval_s: float) -> None:
    if queue_size < 1:
        raise ValueError(f"queue_size = {queue_size}: expected >= 1")
    if not flush_interval_s > 0:
        raise ValueError(f"flush_interval_s = {flush_interval_s}: expected > 0 (s)")
