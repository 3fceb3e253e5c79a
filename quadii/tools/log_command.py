"""``quadii log``: look into, export, recover and import flight logs.

::

    quadii log info LOG [--json]                       what is in a log
    quadii log export LOG --csv DIR [--topic T ...] [--bytes hex|base64]
    quadii log recover LOG [-o OUT] [--force]          a crash-cut log -> a clean, indexed MCAP
    quadii log import FLIGHT.tlog|FLIGHT.ulg [-o OUT] [--format tlog|ulog] [--sysid N] [--force]

* ``info``: duration (ground wall clock and vehicle time), vehicle, controller, every topic with
  its count and rates (per wall second and, where the payloads carry vehicle time, per vehicle
  second: a lockstep flight runs faster than the wall clock), the flight phases and failsafes,
  the messages the writer dropped (its own ``/ground/log_stats`` count and the gaps in the MCAP
  sequence numbers), whether the file was closed cleanly, and for imported logs what could not be
  mapped. Exit code 0: closed cleanly; 1: cut short (a crash; ``recover`` completes it); 2: damaged
  (nothing readable after the magic, a corrupt chunk, undecodable messages), with one line on stderr.
* ``export`` of a damaged log writes what it could read, then says so on stderr (exit code 2).
* ``export``: one CSV per topic in DIR (``/vehicle/local_position`` ->
  ``vehicle_local_position.csv``), columns ``log_time_ns``, ``log_time_s`` (Unix s) and the
  payload flattened: nested objects as ``pose.position.x``, 3-vectors as ``.x .y .z``
  (``euler_rad`` as ``.phi .theta .psi``), ``q_wxyz`` as ``.w .x .y .z``, other arrays as
  ``.0 .1 ...``; ``null`` is an empty cell; raw frames' bytes as ``data_hex`` (``--bytes hex``,
  default) or ``data_b64``. Existing CSV files of the same names are replaced.
* ``recover``: rewrites a log cut short by a crash (no summary, half a chunk at the end) into a
  complete, indexed MCAP with everything that reached the disk, via
  :func:`quadii.flightlog.recover_log`; default output ``<stem>.recovered.mcap`` beside it.
* ``import``: see :mod:`quadii.tools.log_import`.

The lead wires it into the cli with :func:`add_log_parser`; errors are :class:`LogError` with a
one-line message naming the file and what was expected.
"""

from __future__ import annotations

import argparse
import base64
import bisect
import contextlib
import csv
import itertools
import json
import math
import os
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import IO, Any

from mcap.records import Channel, Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from quadii import exitcodes, jsonout
from quadii.flightlog import FlightLogData, LogError, read_log, recover_log
from quadii.flightlog.reader import log_damage
from quadii.flightlog.topics import LOG_STATS_TOPIC, LOG_TOPIC

__all__ = [
    "LogInfo",
    "TopicSummary",
    "add_log_parser",
    "check_mcap_file",
    "export_csv",
    "format_info",
    "log_info",
    "main",
    "recover",
    "run_log",
]

_MCAP_MAGIC = b"\x89MCAP0\r\n"


def check_mcap_file(path: str | os.PathLike[str]) -> Path:
    """``path`` if it is a readable, non-empty file starting with the MCAP magic.

    Raises:
        LogError: missing, not a file, empty, or not MCAP (the message names the file and says
            a quadii flight log ``.mcap`` was expected).
    """
    p = Path(path)
    if not p.exists():
        raise LogError(f"{p}: no such file (expected a quadii flight log, .mcap)")
    if not p.is_file():
        raise LogError(f"{p} is not a file (expected a quadii flight log, .mcap)")
    try:
        with open(p, "rb") as f:
            head = f.read(len(_MCAP_MAGIC))
    except OSError as err:
        raise LogError(f"cannot read {p}: {err.strerror or err}") from err
    if not head:
        raise LogError(f"{p} is empty (0 bytes): expected a quadii flight log (MCAP)")
    if head != _MCAP_MAGIC:
        hint = " (quadii log import converts .tlog and .ulg files)" if p.suffix.lower() in (".tlog", ".ulg") else ""
        raise LogError(f"{p} is not an MCAP file (starts with {head.hex()}): expected a quadii flight log{hint}")
    return p


# ----------------------------------------------------------------------------- info


@dataclass
class TopicSummary:
    """One topic of a log.

    Attributes:
        topic: the topic name.
        schema: its MCAP schema name.
        count: messages read.
        first_s, last_s: log time of its first and last message from the log's first message, s.
        rate_hz: messages per second of the ground wall clock (log time), Hz (None for < 2).
        vehicle_rate_hz: messages per second of vehicle time, Hz: from the payloads' vehicle time
            (``t_s``, or ``vehicle_time_s`` of raw frames) where they carry it, else from the log
            times mapped to vehicle time through ``/vehicle/local_position``; None without either.
    """

    topic: str
    schema: str
    count: int
    first_s: float
    last_s: float
    rate_hz: float | None
    vehicle_rate_hz: float | None


@dataclass
class LogInfo:
    """What :func:`log_info` found (also printed by ``quadii log info --json``).

    Attributes:
        path, size_bytes: the file and its size.
        clean: closed cleanly by its writer (summary, footer, closing magic).
        has_summary: it has a summary section (what PlotJuggler needs).
        end_error: why reading stopped early, for a file that was not closed cleanly.
        library: the MCAP header's library string.
        start_utc: log time of the first message, ISO 8601 UTC ("" if no message).
        duration_s: first to last message, ground wall clock (log time), s.
        vehicle_duration_s: first to last vehicle time ``t_s`` in the payloads, s (None if none).
        vehicle, controller, attitude_law, source_format, software_version, command_line: from
            the ``quadii`` metadata record ("" if absent).
        message_count: messages read, all topics.
        topics: per topic.
        phases: ``/ground/phase`` events: ``t_s`` (vehicle time), ``at_s`` (log time from the
            start), ``phase``, ``previous``, ``reason``, ``duration_s`` (vehicle time to the next).
        failsafes: ``/ground/failsafe`` events: ``t_s``, ``at_s``, ``kind``, ``reason``, ``action``.
        dropped_by_writer: the writer's own count in its last ``/ground/log_stats`` (None if none).
        sequence_gaps: messages missing according to the MCAP sequence numbers (drops before
            the file; drops after the last message written, and the tail of a file cut short,
            leave no gap).
        decode_errors: messages whose JSON could not be read.
        metadata: record names.
        unmapped: for an imported log, what could not be mapped (name -> count).
        log_format: the ``format`` of the ``quadii`` metadata record, e.g. ``quadii-flightlog/2``.
        content: ``quadii fly --log-content`` (``full``, ``compact``, ``minimal``; "" if not recorded).
        left_out: what that content left out of the log (topics, fields, rates), as recorded.
    """

    path: str
    size_bytes: int
    clean: bool
    has_summary: bool
    end_error: str | None
    library: str
    start_utc: str
    duration_s: float
    vehicle_duration_s: float | None
    vehicle: str
    controller: str
    attitude_law: str
    source_format: str
    software_version: str
    command_line: str
    message_count: int
    topics: list[TopicSummary] = field(default_factory=list)
    phases: list[dict[str, Any]] = field(default_factory=list)
    failsafes: list[dict[str, Any]] = field(default_factory=list)
    dropped_by_writer: int | None = None
    sequence_gaps: int = 0
    decode_errors: int = 0
    metadata: list[str] = field(default_factory=list)
    log_format: str = ""
    content: str = ""
    left_out: list[str] = field(default_factory=list)
    unmapped: dict[str, int] = field(default_factory=dict)


def _vehicle_time(payload: Mapping[str, Any]) -> float | None:
    for key in ("t_s", "vehicle_time_s"):
        v = payload.get(key)
        if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
            return float(v)
    return None


def _vehicle_clock(data: FlightLogData) -> Callable[[int], float] | None:
    """log time (ns) -> vehicle time (s), piecewise linear through ``/vehicle/local_position``.

    Outside the samples the vehicle clock runs at the wall clock's rate. None without 2 samples.
    """
    pts: list[tuple[int, float]] = []
    for t, p in data.messages.get("/vehicle/local_position", []):
        v = _vehicle_time(p)
        if v is not None and (not pts or (t >= pts[-1][0] and v >= pts[-1][1])):
            pts.append((t, v))
    if len(pts) < 2:
        return None
    xs = [t for t, _ in pts]

    def to_vehicle(t_ns: int) -> float:
        if t_ns <= xs[0]:
            return pts[0][1] - (xs[0] - t_ns) / 1e9
        if t_ns >= xs[-1]:
            return pts[-1][1] + (t_ns - xs[-1]) / 1e9
        i = bisect.bisect_right(xs, t_ns)
        (t0, v0), (t1, v1) = pts[i - 1], pts[i]
        return v0 if t1 == t0 else v0 + (v1 - v0) * (t_ns - t0) / (t1 - t0)

    return to_vehicle


def _rate(n: int, span: float) -> float | None:
    return (n - 1) / span if n >= 2 and span > 0 else None


def _sequence_gaps(path: Path, size: int, from_zero: bool) -> int:
    """Messages missing from the MCAP sequence numbers (the writer's call counter), all topics.

    ``/log`` mirror records and ``/ground/log_stats`` carry sequence 0 and are left out. Counted
    from 0 (``from_zero``: quadii's writer starts there) or from the smallest number seen, to the
    largest: messages dropped after the last one that was written leave no trace. Reading stops
    quietly at the first incomplete record (a file cut short).
    """
    seqs: set[int] = set()
    skip: set[int] = set()
    try:
        with open(path, "rb") as f:
            reader = StreamReader(f, skip_magic=False, emit_chunks=True, record_size_limit=max(size, 1))
            for record in reader.records:
                inner: Iterable[Any] = (breakup_chunk(record, validate_crc=True) if isinstance(record, Chunk)
                                        else (record,))
                for r in inner:
                    if isinstance(r, Channel) and r.topic in (LOG_TOPIC, LOG_STATS_TOPIC):
                        skip.add(r.id)
                    elif isinstance(r, Message) and r.channel_id not in skip:
                        seqs.add(int(r.sequence))
    except Exception:  # a truncated or corrupt tail: count what was read
        pass
    if not seqs:
        return 0
    return max(seqs) - (0 if from_zero else min(seqs)) + 1 - len(seqs)


def log_info(path: str | os.PathLike[str]) -> LogInfo:
    """Summarize a flight log (complete or cut short).

    Raises:
        LogError: the file is missing, empty or not MCAP.
    """
    p = check_mcap_file(path)
    data = read_log(p)
    first_ns = min((msgs[0][0] for msgs in data.messages.values() if msgs), default=None)
    last_ns = data.last_log_time_ns()
    t0 = first_ns or 0
    md = data.metadata.get("quadii", {})
    topics: list[TopicSummary] = []
    vt_min, vt_max = math.inf, -math.inf
    to_vehicle = _vehicle_clock(data)
    for topic, msgs in sorted(data.messages.items()):
        times = [t for t, _ in msgs]
        vts = [v for v in (_vehicle_time(pl) for _, pl in msgs) if v is not None]
        lo, hi = min(times), max(times)
        if len(vts) >= 2:
            vrate = _rate(len(vts), max(vts) - min(vts))
        elif to_vehicle is not None and len(msgs) >= 2:  # no vehicle time of its own: map its log times
            vrate = _rate(len(msgs), to_vehicle(hi) - to_vehicle(lo))
        else:
            vrate = None
        if vts and topic not in ("/mavlink/tx",):
            vt_min, vt_max = min(vt_min, min(vts)), max(vt_max, max(vts))
        info = data.topics.get(topic)
        topics.append(TopicSummary(topic, info.schema_name if info else "", len(msgs), (lo - t0) / 1e9,
                                   (hi - t0) / 1e9, _rate(len(msgs), (hi - lo) / 1e9), vrate))
    phases = _events(data, "/ground/phase", ("phase", "previous", "reason"), t0)
    for a, b in itertools.pairwise(phases):
        if a["t_s"] is not None and b["t_s"] is not None:
            a["duration_s"] = b["t_s"] - a["t_s"]
    stats = data.payloads(LOG_STATS_TOPIC)
    imp = data.metadata.get("import", {})
    unmapped: dict[str, int] = {}
    if imp.get("unmapped"):
        with contextlib.suppress(ValueError, TypeError):
            unmapped = {str(k): int(v) for k, v in json.loads(imp["unmapped"]).items()}
    return LogInfo(
        path=str(p), size_bytes=data.file_size, clean=data.clean, has_summary=data.has_summary,
        end_error=None if data.clean else data.error, library=data.library,
        start_utc=datetime.fromtimestamp(first_ns / 1e9, tz=timezone.utc).isoformat(timespec="milliseconds")
        if first_ns is not None else "",
        duration_s=((last_ns or t0) - t0) / 1e9,
        vehicle_duration_s=(vt_max - vt_min) if vt_max >= vt_min else None,
        vehicle=md.get("vehicle", ""),
        controller=md.get("controller_law", ""), attitude_law=md.get("attitude_law", ""),
        source_format=md.get("source_format", "quadii" if md.get("format") else ""),
        software_version=md.get("software_version", ""), command_line=md.get("command_line", ""),
        message_count=data.message_count, topics=topics, phases=phases,
        failsafes=_events(data, "/ground/failsafe", ("kind", "reason", "action"), t0),
        dropped_by_writer=int(stats[-1].get("dropped", 0)) if stats else None,
        sequence_gaps=_sequence_gaps(p, data.file_size, md.get("format", "").startswith("quadii-flightlog")),
        decode_errors=data.decode_errors,
        metadata=sorted(data.metadata), unmapped=unmapped,
        log_format=md.get("format", ""), content=md.get("log_content", ""),
        left_out=[x for x in md.get("log_left_out", "").split(",") if x],
    )


def _events(data: FlightLogData, topic: str, keys: Sequence[str], t0: int) -> list[dict[str, Any]]:
    out = []
    for t, p in data.messages.get(topic, []):
        ev: dict[str, Any] = {"t_s": p.get("t_s"), "at_s": (t - t0) / 1e9}
        ev.update({k: p.get(k, "") or "" for k in keys})
        out.append(ev)
    return out


def _fmt_rate(r: float | None) -> str:
    if r is None:
        return "-"
    return f"{r:.2f}" if r < 1 else f"{r:.1f}" if r < 1000 else f"{r:.0f}"


def _fmt_t(t: Any) -> str:
    return f"{t:8.2f}" if isinstance(t, (int, float)) else "       -"


def format_info(info: LogInfo) -> str:
    """The human-readable ``quadii log info`` text."""
    lines = [f"{info.path}  ({info.size_bytes / 1e6:.2f} MB, {info.message_count} messages)"]
    if info.clean:
        lines.append("closed cleanly: yes (summary and index present)")
    else:
        lines.append(f"closed cleanly: NO - {info.end_error or 'the file ends early'}; "
                     f"'quadii log recover {info.path}' rewrites it as a complete, indexed MCAP")
    src = f" (imported from {info.source_format})" if info.source_format not in ("", "quadii") else ""
    lines.append(f"vehicle: {info.vehicle or '-'}{src}   controller: {info.controller or '-'}"
                 f"{' + ' + info.attitude_law if info.attitude_law else ''}")
    vd = f", vehicle time {info.vehicle_duration_s:.2f} s" if info.vehicle_duration_s is not None else ""
    lines.append(f"start: {info.start_utc or '-'}   duration: {info.duration_s:.2f} s wall clock{vd}")
    if info.command_line:
        lines.append(f"recorded by: {info.command_line}")
    if info.content:
        what = f" (left out: {', '.join(info.left_out)})" if info.left_out else " (every topic)"
        lines.append(f"log content: {info.content}{what}; format {info.log_format}")
    gaps = f"{info.sequence_gaps} missing sequence number(s)"
    writer = "no /ground/log_stats" if info.dropped_by_writer is None else f"{info.dropped_by_writer} by the writer"
    lines.append(f"dropped log messages: {writer}, {gaps}"
                 + (f"; {info.decode_errors} undecodable" if info.decode_errors else ""))
    lines.append("")
    width = max([len(t.topic) for t in info.topics] + [5])
    lines.append(f"{'topic':<{width}}  {'count':>7}  {'Hz wall':>8}  {'Hz veh':>8}  schema")
    for t in info.topics:
        lines.append(f"{t.topic:<{width}}  {t.count:>7}  {_fmt_rate(t.rate_hz):>8}  "
                     f"{_fmt_rate(t.vehicle_rate_hz):>8}  {t.schema}")
    if info.phases:
        lines += ["", "phases (t = vehicle time, s; +wall s from the start):"]
        for ph in info.phases:
            dur = f"  {ph['duration_s']:6.2f} s" if "duration_s" in ph else "          "
            reason = f"  ({ph['reason']})" if ph.get("reason") else ""
            lines.append(f"  t {_fmt_t(ph['t_s'])}  +{ph['at_s']:7.2f}  {ph['phase']:<11}{dur}{reason}")
    lines += ["", f"failsafes: {len(info.failsafes) or 'none'}"]
    for fs in info.failsafes:
        lines.append(f"  t {_fmt_t(fs['t_s'])}  +{fs['at_s']:7.2f}  {fs['kind']}: {fs['reason']} -> {fs['action']}")
    if info.unmapped:
        lines += ["", f"not mapped by the import ({len(info.unmapped)}):"]
        lines += [f"  {name}: {n}" for name, n in info.unmapped.items()]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- export

_AXES = ("x", "y", "z")
_QUAT = ("w", "x", "y", "z")
_EULER = ("phi", "theta", "psi")


def _element_names(key: str, n: int) -> Sequence[str]:
    leaf = key.rsplit(".", 1)[-1]
    if leaf.startswith("q_wxyz") and n == 4:
        return _QUAT
    if leaf.startswith("euler") and n == 3:
        return _EULER
    if n == 3:
        return _AXES
    return [str(i) for i in range(n)]


def _flatten(prefix: str, value: Any, out: dict[str, Any], binary: str) -> None:
    if isinstance(value, Mapping):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out, binary)
    elif isinstance(value, list):
        for name, v in zip(_element_names(prefix, len(value)), value, strict=True):
            _flatten(f"{prefix}.{name}", v, out, binary)
    elif binary == "hex" and prefix.endswith("_b64") and isinstance(value, str):
        try:
            out[prefix[:-4] + "_hex"] = base64.b64decode(value).hex()
        except ValueError:
            out[prefix] = value
    else:
        out[prefix] = value


def _cell(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    return v


def _csv_name(topic: str, taken: set[str]) -> str:
    stem = "".join(c if c.isalnum() or c in "._-" else "_" for c in topic.strip("/")) or "root"
    name, i = f"{stem}.csv", 1
    while name in taken:
        i += 1
        name = f"{stem}_{i}.csv"
    taken.add(name)
    return name


def export_csv(path: str | os.PathLike[str], out_dir: str | os.PathLike[str], *,
               topics: Iterable[str] | None = None, binary: str = "hex",
               problems: list[str] | None = None) -> dict[str, tuple[Path, int]]:
    """Write one CSV per topic of a flight log into ``out_dir`` (created if missing).

    Args:
        path: the log.
        out_dir: the directory for the CSV files.
        topics: only these topics (default: all).
        binary: raw bytes (``*_b64`` fields) as ``"hex"`` (column ``*_hex``) or ``"base64"``.
        problems: if given, what is wrong with a damaged log is appended (:func:`quadii.flightlog.reader.log_damage`);
            what could be read is exported all the same.

    Returns:
        topic -> (CSV path, rows).

    Raises:
        LogError: the log is missing, empty or not MCAP; a topic asked for is not in it; the
            directory cannot be written.
    """
    if binary not in ("hex", "base64"):
        raise LogError(f"--bytes {binary!r}: expected hex or base64")
    p = check_mcap_file(path)
    wanted = None if topics is None else list(topics)
    data = read_log(p, topics=wanted)
    if data.damage and problems is not None:
        problems.append(data.damage)
    if wanted is not None:
        missing = [t for t in wanted if t not in data.messages]
        if missing:
            raise LogError(f"{p} has no messages on {', '.join(missing)} "
                           f"(topics: {', '.join(sorted(data.topics)) or 'none'})")
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise LogError(f"cannot create the CSV directory {out}: {err.strerror or err}") from err
    written: dict[str, tuple[Path, int]] = {}
    taken: set[str] = set()
    for topic, msgs in sorted(data.messages.items()):
        rows = []
        columns: dict[str, None] = {"log_time_ns": None, "log_time_s": None}
        for t, payload in msgs:
            flat: dict[str, Any] = {"log_time_ns": t, "log_time_s": t / 1e9}
            _flatten("", payload, flat, binary)
            columns.update(dict.fromkeys(flat))
            rows.append(flat)
        target = out / _csv_name(topic, taken)
        try:
            with open(target, "w", newline="", encoding="utf-8") as f:
                w = csv.writer(f)
                w.writerow(columns)
                for row in rows:
                    w.writerow([_cell(row.get(c)) for c in columns])
        except OSError as err:
            raise LogError(f"cannot write {target}: {err.strerror or err}") from err
        written[topic] = (target, len(rows))
    return written


# ----------------------------------------------------------------------------- recover


def default_recovered_path(path: Path) -> Path:
    """``<stem>.recovered.mcap`` beside ``path``."""
    return path.with_name(f"{path.stem}.recovered.mcap")


def recover(path: str | os.PathLike[str], out: str | os.PathLike[str] | None = None, *,
            overwrite: bool = False) -> tuple[FlightLogData, FlightLogData]:
    """Rewrite a (crash-cut) log as a complete, indexed MCAP; returns (source, output) as read.

    Raises:
        LogError: the source is missing, empty or not MCAP; the output exists (without
            ``overwrite``), is the source, or cannot be written.
    """
    src = check_mcap_file(path)
    dst = Path(out) if out is not None else default_recovered_path(src)
    with contextlib.suppress(OSError):
        if dst.exists() and dst.samefile(src):
            raise LogError(f"{dst}: the output would overwrite the log being recovered; choose another -o")
    if dst.exists():
        if not overwrite:
            raise LogError(f"{dst} exists: refusing to overwrite it (choose another -o, or --force)")
        try:
            dst.unlink()
        except OSError as err:
            raise LogError(f"cannot replace {dst}: {err.strerror or err}") from err
    try:
        source = recover_log(src, dst)
    except BaseException:
        with contextlib.suppress(OSError):
            if dst.exists() and dst.stat().st_size < 1024:
                dst.unlink()
        raise
    return source, read_log(dst)


# ----------------------------------------------------------------------------- command line


def add_log_parser(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``quadii log`` (info, export, recover, import) with ``func=run_log``."""
    log = subparsers.add_parser("log", help="flight logs: info, export to CSV, recover a crash-cut log, "
                                            "import .tlog/.ulg",
                                description="Look into, export, recover and import flight logs (MCAP).")
    sub = log.add_subparsers(dest="log_command", metavar="SUBCOMMAND")
    sub.required = True

    info = sub.add_parser("info", help="duration, vehicle, controller, topics with counts and rates, phases, "
                                       "failsafes, drops, clean close (exit code 0 clean, 1 cut short, 2 damaged)")
    info.add_argument("log", help="flight log (.mcap)")
    info.add_argument("--json", action="store_true", help="print one JSON object")

    exp = sub.add_parser("export", help="one CSV per topic")
    exp.add_argument("log", help="flight log (.mcap)")
    exp.add_argument("--csv", required=True, metavar="DIR", help="directory for the CSV files (created if missing)")
    exp.add_argument("--topic", action="append", metavar="TOPIC", help="only this topic (repeatable)")
    exp.add_argument("--bytes", choices=["hex", "base64"], default="hex",
                     help="raw MAVLink frames' bytes as hex (data_hex, default) or base64 (data_b64)")

    rec = sub.add_parser("recover", help="rewrite a log cut short by a crash as a complete, indexed MCAP")
    rec.add_argument("log", help="flight log (.mcap), e.g. from a killed quadii fly")
    rec.add_argument("-o", "--output", help="output file (default <stem>.recovered.mcap beside the log)")
    rec.add_argument("--force", action="store_true", help="replace the output if it exists")

    imp = sub.add_parser("import", help="MAVLink .tlog (QGroundControl, MAVProxy) or PX4 .ulg -> quadii MCAP")
    imp.add_argument("log", metavar="FLIGHT", help="the .tlog or .ulg file")
    imp.add_argument("-o", "--output", help="output file (default FLIGHT with the suffix .mcap)")
    imp.add_argument("--format", choices=["tlog", "ulog"], help="source format (default: from the content)")
    imp.add_argument("--sysid", type=int, help="tlog: the vehicle's system id (default: the first autopilot's)")
    imp.add_argument("--force", action="store_true", help="replace the output if it exists")
    log.set_defaults(func=run_log)


def run_log(args: argparse.Namespace) -> int:
    """Run a ``quadii log`` subcommand; prints to stdout, raises :class:`LogError` on bad input."""
    cmd = getattr(args, "log_command", None)
    if cmd == "info":
        info = log_info(args.log)
        if args.json:
            print(jsonout.dumps(asdict(info)))
        else:
            print(format_info(info))
        damage = log_damage(info.clean, info.end_error, info.decode_errors, info.message_count)
        if damage:    # the report above shows what could be read; the exit code says it is damaged
            print(f"quadii: log error: {info.path}: damaged: {damage}", file=sys.stderr)
            return exitcodes.BAD_INPUT
        return exitcodes.OK if info.clean else exitcodes.RUN_FAILED    # 1: cut short (log recover)
    if cmd == "export":
        if sys.stderr.isatty():     # seconds for a long flight: say so at a terminal (a script's stderr stays clean)
            print(f"quadii log export: reading {args.log} ...", file=sys.stderr, flush=True)
        problems: list[str] = []
        written = export_csv(args.log, args.csv, topics=args.topic, binary=args.bytes, problems=problems)
        print(f"quadii log export: {len(written)} CSV file(s) in {args.csv}")
        for topic, (target, rows) in written.items():
            print(f"  {target.name:<34} {rows:>7} rows  ({topic})")
        if problems:
            print(f"quadii: log error: {args.log}: damaged: {problems[0]} (exported what could be read)",
                  file=sys.stderr)
            return exitcodes.BAD_INPUT
        return exitcodes.OK
    if cmd == "recover":
        source, out = recover(args.log, args.output, overwrite=args.force)
        how = "was closed cleanly (rewritten anyway)" if source.clean else f"ended early ({source.error})"
        last = out.last_log_time_ns()
        first = min((m[0][0] for m in out.messages.values() if m), default=None)
        span = f", {(last - first) / 1e9:.1f} s" if last is not None and first is not None else ""
        print(f"quadii log recover: {args.log} {how}")
        print(f"  wrote {out.path}: {out.message_count} messages on {len(out.messages)} topics{span}, "
              f"{len(out.metadata)} metadata records; {'complete and indexed' if out.clean else 'NOT clean'}")
        return exitcodes.OK if out.clean else exitcodes.RUN_FAILED
    if cmd == "import":
        from quadii.tools.log_import import import_log

        result = import_log(args.log, args.output, fmt=args.format, overwrite=args.force, sysid=args.sysid)
        kind = "MAVLink telemetry log" if result.format == "tlog" else "PX4 ULog"
        print(f"quadii log import: {result.source} ({kind}, {result.vehicle}) -> {result.output}: "
              f"{result.message_count} messages")
        for topic, n in sorted(result.counts.items()):
            print(f"  {topic:<30} {n:>8}")
        for note in result.notes:
            print(f"  note: {note}")
        if result.unmapped:
            print(f"  not mapped ({len(result.unmapped)}; stored in the 'import' metadata record):")
            for name, n in result.unmapped.items():
                print(f"    {name}: {n}")
        else:
            print("  not mapped: nothing")
        return exitcodes.OK
    raise LogError("quadii log: expected a subcommand: info, export, recover or import")


def main(argv: Sequence[str] | None = None, *, stderr: IO[str] | None = None) -> int:
    """``python -m quadii.tools.log_command SUBCOMMAND ...`` (without the quadii cli): one-line errors."""
    from quadii.errors import QuadiiError

    parser = argparse.ArgumentParser(prog="python -m quadii.tools.log_command")
    add_log_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["log", *(sys.argv[1:] if argv is None else argv)])
    try:
        return run_log(args)
    except QuadiiError as err:
        print(f"quadii: log error: {err}", file=stderr or sys.stderr)
        return exitcodes.BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
