"""What the log importers share: the result record, the throttled writer sink, and frames
synthesized for ``/mavlink/rx`` (:mod:`quadii.tools.log_import`, :mod:`quadii.tools.ulog_import`)."""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from link.codec import MavlinkCodec, message_name
from link.messages import Message
from quadii.flightlog import FlightLogWriter, LogError

__all__ = ["ImportResult", "ImportSink", "SourceFormat", "default_output", "finish_import", "open_writer",
           "synth_frame"]

SourceFormat = Literal["tlog", "ulog"]

#: Writer queue: throttle the import when this many messages wait (the writer never blocks).
_QUEUE_SIZE = 50_000
_QUEUE_HIGH = 20_000
_QUEUE_LOW = 2_000


@dataclass
class ImportResult:
    """What an import wrote.

    Attributes:
        source: the file imported.
        output: the MCAP written.
        format: ``"tlog"`` or ``"ulog"``.
        counts: topic -> messages written.
        unmapped: message type / ULog topic not mapped to a decoded topic -> count (for a tlog,
            ``"NAME"`` for the vehicle's frames, ``"NAME (from the ground)"`` and
            ``"NAME (from system N)"`` for others' frames; all are still in ``/mavlink/*``).
        notes: one-line remarks (vehicle chosen, time base, corrupt records, ...).
        vehicle: the vehicle's description in the ``quadii`` metadata record.
        first_time_s, last_time_s: log time of the first and last message, s since the Unix epoch.
    """

    source: Path
    output: Path
    format: SourceFormat
    counts: dict[str, int] = field(default_factory=dict)
    unmapped: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    vehicle: str = ""
    first_time_s: float | None = None
    last_time_s: float | None = None

    @property
    def message_count(self) -> int:
        """Messages written, all topics."""
        return sum(self.counts.values())


def default_output(src: Path) -> Path:
    return src.with_suffix(".mcap")


class ImportSink:
    """The writer plus counting and throttling (the writer's queue never blocks: it drops)."""

    def __init__(self, writer: FlightLogWriter) -> None:
        self.writer = writer
        self.counts: dict[str, int] = {}
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        self._since_check = 0

    def _note(self, topic: str, t_ns: int) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + 1
        if self.first_ns is None or t_ns < self.first_ns:
            self.first_ns = t_ns
        if self.last_ns is None or t_ns > self.last_ns:
            self.last_ns = t_ns
        self._since_check += 1
        if self._since_check >= 1000:
            self._since_check = 0
            self._throttle()

    def _throttle(self) -> None:
        if self.writer.stats.queued < _QUEUE_HIGH:
            return
        while True:
            s = self.writer.stats
            if s.queued < _QUEUE_LOW or s.error is not None:
                return
            time.sleep(0.005)

    def write(self, topic: str, payload: Mapping[str, Any], t_ns: int) -> None:
        if not self.writer.write(topic, payload, log_time_ns=t_ns):
            why = self.writer.stats.error or "queue full"
            raise LogError(f"{self.writer.path}: the writer dropped a message ({why})")
        self._note(topic, t_ns)

    def frame(self, direction: Literal["rx", "tx"], frame: bytes, t_ns: int, *, msg_id: int, sysid: int,
              compid: int, seq: int, vehicle_time_s: float | None) -> None:
        ok = self.writer.write_raw_frame(direction, frame, t_ns / 1e9, msg_id=msg_id, msg_name=message_name(msg_id),
                                         sysid=sysid, compid=compid, seq=seq, vehicle_time_s=vehicle_time_s)
        if not ok:
            why = self.writer.stats.error or "queue full"
            raise LogError(f"{self.writer.path}: the writer dropped a frame ({why})")
        self._note(f"/mavlink/{direction}", t_ns)

    def close(self) -> None:
        s = self.writer.close(timeout_s=120.0)
        if s.error is not None or s.dropped:
            raise LogError(f"writing {self.writer.path} failed: {s.error or f'{s.dropped} message(s) dropped'}")


def open_writer(dst: Path, overwrite: bool, start_ns: int, quadii: Mapping[str, str]) -> FlightLogWriter:
    if dst.exists() and not overwrite:
        raise LogError(f"{dst} exists: refusing to overwrite it (choose another -o, or --force)")
    return FlightLogWriter(dst, metadata={"quadii": dict(quadii)}, queue_size=_QUEUE_SIZE,
                           clock=lambda: start_ns, stats_interval_s=None, fsync_interval_s=None,
                           overwrite=overwrite)


def finish_import(sink: ImportSink, result: ImportResult) -> None:
    result.first_time_s = None if sink.first_ns is None else sink.first_ns / 1e9
    result.last_time_s = None if sink.last_ns is None else sink.last_ns / 1e9
    sink.writer.add_metadata("import", {
        "source": str(result.source), "format": result.format, "vehicle": result.vehicle,
        "mapped": json.dumps(result.counts, sort_keys=True), "unmapped": json.dumps(result.unmapped),
        "notes": json.dumps(result.notes), "imported_by": "quadii log import",
    })
    sink.close()


def synth_frame(sink: ImportSink, codec: MavlinkCodec, message: Message, t_ns: int) -> None:
    seq = codec.next_sequence
    frame = codec.encode(message)
    msg_id = frame[7] | frame[8] << 8 | frame[9] << 16
    vt = getattr(message, "t", None)
    sink.frame("rx", frame, t_ns, msg_id=msg_id, sysid=codec.system_id, compid=codec.component_id, seq=seq,
               vehicle_time_s=float(vt) if isinstance(vt, float) else None)
