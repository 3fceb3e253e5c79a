"""``quadii replay LOG --serve CONN``: play a logged flight's vehicle-side MAVLink to a live peer.

The frames the ground received during the flight (``/mavlink/rx``: the vehicle's telemetry,
heartbeats, status texts, exactly as they arrived) are sent again to a UDP, TCP or serial
peer at their recorded timing, so QGroundControl, MAVProxy or Foxglove (over MAVLink) see
the flight as if it were live. Whatever the peer sends (heartbeats, parameter requests,
commands) is read, counted and ignored: a replay cannot answer.

Two layers:

* :class:`FramePacer`: the pure pacing core. It takes ``(time_s, frame_bytes)`` records and an
  injected ``clock``/``sleep`` pair (like python-can's ``MessageSync``) and yields each frame
  when it is due: record ``i`` is due at ``start + (t_i - t_0) / speed`` on ``clock``, with an
  absolute schedule (a late frame does not delay the ones after it), and with ``loop`` the
  records start over after ``loop_gap_s`` of recorded time. No I/O: tests drive it with a
  fake clock.
* :func:`serve`: the I/O. It reads the log (:func:`load_serve_records`), opens the link
  (:func:`link.transport.open_transport`), waits on the link while a frame is not yet due (so
  the peer's frames are read and counted while waiting), sends each frame as one packet
  (one datagram on UDP) and returns :class:`ServeStats`.

**Which clock is "recorded timing".** ``wall``: the ground's receive time of each frame
(``wall_time_s``, Unix s). ``vehicle``: the flight's vehicle time (telemetry timestamps,
``vehicle_time_s``), interpolated over the receive times for frames that carry none (heartbeats,
SYS_STATUS, ...). They are the same for a real-time flight; a ``quadii fly --sim --lockstep``
flight runs several times faster than real time on the wall clock, so its frames are paced by
vehicle time to look like the real flight. ``auto`` (the default) picks ``vehicle`` when the
log's command line has ``--lockstep`` or its vehicle time ran more than 25 % faster than its wall
clock, else ``wall``.

The lead wires it into ``quadii replay`` with :func:`add_serve_arguments` and
:func:`run_serve`; ``python -m quadii.tools.serve_replay LOG --serve CONN`` runs it alone.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from link.codec import MavlinkCodec, message_name
from link.transport import TcpServer, Transport, UdpIn, open_transport
from quadii import exitcodes
from quadii.errors import ConfigError, LinkError, QuadiiError
from quadii.flightlog import LogError, RawFrame, read_log

__all__ = [
    "FramePacer",
    "PacedFrame",
    "ServeRecords",
    "ServeStats",
    "Timing",
    "add_serve_arguments",
    "load_serve_records",
    "main",
    "run_serve",
    "serve",
]

Timing = Literal["auto", "wall", "vehicle"]
Clock = Callable[[], float]
Sleep = Callable[[float], None]

#: The topic of the vehicle-side frames in a quadii log.
RX_TOPIC = "/mavlink/rx"
#: Message ids whose vehicle time is the flight's clock (time_boot_ms of LOCAL_POSITION_NED,
#: ATTITUDE_QUATERNION, ATTITUDE, ATTITUDE_TARGET); used to map receive times to vehicle time.
_CLOCK_MSG_IDS = frozenset({30, 31, 32, 83})
#: ``auto`` timing: vehicle time running this much faster than the wall clock means lockstep.
_LOCKSTEP_RATIO = 1.25
#: Longest single wait on the link, s (the peer's frames are drained at least this often).
_MAX_WAIT_S = 0.05
#: The link's wait (``poll``) takes whole milliseconds, rounded up, s.
_POLL_RESOLUTION_S = 0.001


# ----------------------------------------------------------------------------- pacing core


@dataclass(frozen=True, slots=True)
class PacedFrame:
    """A frame the pacer released.

    Attributes:
        index: position of the record in the records given to the pacer.
        pass_index: 0 for the first pass through the records, 1 for the first repeat, ...
        time_s: the record's time, s (recorded clock).
        data: the frame's bytes.
        due_s: when it was due on the pacer's clock, s.
        late_s: how late it was released, s (clock at release minus ``due_s``; >= 0).
    """

    index: int
    pass_index: int
    time_s: float
    data: bytes
    due_s: float
    late_s: float


class FramePacer:
    """Releases ``(time_s, frame_bytes)`` records at their recorded pace; no I/O of its own.

    Args:
        records: ``(time_s, data)`` in sending order; times in s on any clock (only the
            differences matter). A time that is not finite or goes backwards is taken as the
            previous record's time, so the order is kept and nothing is sent "in the past".
        speed: recorded seconds per second of ``clock``; 2.0 plays twice as fast. Finite, > 0.
        loop: start over after the last record (until :meth:`stop` or ``max_passes``).
        clock: the pacing clock, s (``time.monotonic``); injected in tests.
        sleep: waits about the given seconds (``time.sleep``); may return early (the pacer
            checks the clock again), e.g. when it waits on a link that received data.
        loop_gap_s: recorded seconds between the last record of a pass and the first of the
            next (so a looped flight does not restart in the same instant), s, >= 0.
        max_passes: with ``loop``, stop after this many passes (``None``: endless).

    Iterating yields :class:`PacedFrame` objects, each as soon as it is due; iterate once.
    The schedule is absolute: record ``i`` of pass ``k`` is due at
    ``start + (t_i - t_0 + k * (span + loop_gap_s)) / speed``, where ``start`` is the clock
    when iteration began, so lateness never accumulates.
    """

    def __init__(
        self,
        records: Sequence[tuple[float, bytes]],
        *,
        speed: float = 1.0,
        loop: bool = False,
        clock: Clock = time.monotonic,
        sleep: Sleep = time.sleep,
        loop_gap_s: float = 0.5,
        max_passes: int | None = None,
    ) -> None:
        if not (math.isfinite(speed) and speed > 0.0):
            raise ConfigError(f"replay speed = {speed!r}: expected a finite number > 0 (1 = recorded pace)")
        if not (math.isfinite(loop_gap_s) and loop_gap_s >= 0.0):
            raise ConfigError(f"loop gap = {loop_gap_s!r} s: expected a finite number >= 0 (s)")
        if max_passes is not None and max_passes < 1:
            raise ConfigError(f"max_passes = {max_passes}: expected >= 1")
        self._data = [bytes(d) for _, d in records]
        self._offsets = _offsets([t for t, _ in records])
        self.speed = float(speed)
        self.loop = loop
        self.loop_gap_s = float(loop_gap_s)
        self.max_passes = max_passes if loop else 1
        self._clock = clock
        self._sleep = sleep
        self._stopped = False
        #: Passes completed so far (a pass ends when its last record was released).
        self.passes_done = 0
        #: The largest ``late_s`` released so far, s.
        self.max_late_s = 0.0

    @property
    def span_s(self) -> float:
        """Recorded time from the first to the last record, s."""
        return self._offsets[-1] if self._offsets else 0.0

    def __len__(self) -> int:
        return len(self._data)

    def stop(self) -> None:
        """Stop releasing frames (takes effect before the next frame; safe from a callback)."""
        self._stopped = True

    def __iter__(self) -> Iterator[PacedFrame]:
        if not self._data:
            return
        clock, sleep, speed = self._clock, self._sleep, self.speed
        period = self.span_s + self.loop_gap_s
        start = clock()
        pass_index = 0
        while not self._stopped and (self.max_passes is None or pass_index < self.max_passes):
            base = pass_index * period
            for i, offset in enumerate(self._offsets):
                due = start + (base + offset) / speed
                while True:
                    if self._stopped:
                        return
                    now = clock()
                    remaining = due - now
                    if remaining <= 0.0:
                        break
                    sleep(remaining)
                late = max(0.0, now - due)
                self.max_late_s = max(self.max_late_s, late)
                yield PacedFrame(i, pass_index, self._offsets[i], self._data[i], due, late)
            pass_index += 1
            self.passes_done = pass_index


def _offsets(times: Sequence[float]) -> list[float]:
    """Record times as non-decreasing offsets from the first finite time, s."""
    out: list[float] = []
    first: float | None = None
    prev = 0.0
    for t in times:
        if first is None and math.isfinite(t):
            first = t
        value = (t - first) if (first is not None and math.isfinite(t)) else prev
        prev = max(prev, value)
        out.append(prev)
    return out


# ----------------------------------------------------------------------------- the log side


@dataclass(frozen=True)
class ServeRecords:
    """The frames to serve and how their times were chosen.

    Attributes:
        records: ``(time_s, data)`` in file order (times on the ``timing`` clock, s).
        timing: ``"wall"`` or ``"vehicle"`` (what ``auto`` resolved to).
        reason: why that timing (one line).
        sysids: sender system ids of the frames -> count.
    """

    records: list[tuple[float, bytes]]
    timing: Literal["wall", "vehicle"]
    reason: str
    sysids: dict[int, int]


def load_serve_records(
    log_path: str | Path,
    *,
    timing: Timing = "auto",
    start_s: float = 0.0,
    duration_s: float | None = None,
) -> ServeRecords:
    """The vehicle-side frames (``/mavlink/rx``) of a quadii flight log, with their times.

    Args:
        log_path: the ``.mcap`` log (complete or cut short by a crash).
        timing: ``"wall"`` (receive times), ``"vehicle"`` (vehicle time) or ``"auto"`` (see the
            module docstring).
        start_s: skip the frames of the first ``start_s`` seconds (on the chosen clock), s.
        duration_s: keep only ``duration_s`` seconds from there (``None``: to the end), s.

    Raises:
        LogError: the file cannot be read, is not MCAP, or has no ``/mavlink/rx`` frames.
    """
    path = Path(log_path)
    data = read_log(path, topics=[RX_TOPIC])
    frames = data.frames("rx")
    if data.damage:     # serving a damaged recording would feed a ground station garbage: refuse it
        raise LogError(f"{path}: damaged: {data.damage}: expected a flight log as quadii writes it "
                       "(`quadii log recover` keeps what precedes the damage)")
    if not frames:
        content = data.metadata.get("quadii", {}).get("log_content", "")
        if RX_TOPIC in data.metadata.get("quadii", {}).get("log_left_out", "").split(","):
            # recorded without the raw frames on purpose: say so, and how to get a log that has them
            raise LogError(f"{path}: recorded with --log-content {content}, which leaves out the raw MAVLink "
                           f"frames ({RX_TOPIC}) that --serve sends; fly with --log-content compact or full "
                           "to serve a flight")
        raise LogError(f"{path}: no vehicle-side MAVLink frames ({RX_TOPIC}) to serve; expected a quadii "
                       "flight log recorded by quadii fly or made by quadii log import")
    wall = [f.wall_time_s if math.isfinite(f.wall_time_s) else f.log_time_ns / 1e9 for f in frames]
    resolved, reason = _resolve_timing(timing, data.metadata.get("quadii", {}).get("command_line", ""),
                                       frames, wall)
    times = _vehicle_times(frames, wall) if resolved == "vehicle" else wall
    records = [(t, f.data) for t, f in zip(times, frames, strict=True)]
    if start_s or duration_s is not None:
        offs = _offsets([t for t, _ in records])
        end = math.inf if duration_s is None else start_s + duration_s
        records = [r for r, o in zip(records, offs, strict=True) if start_s <= o <= end]
        if not records:
            raise LogError(f"{path}: no frames between {start_s:g} s and {end:g} s of the flight "
                           f"({offs[-1]:.1f} s long)")
    sysids: dict[int, int] = {}
    for f in frames:
        sysids[f.sysid] = sysids.get(f.sysid, 0) + 1
    return ServeRecords(records, resolved, reason, sysids)


def _resolve_timing(timing: Timing, command_line: str, frames: Sequence[RawFrame],
                    wall: Sequence[float]) -> tuple[Literal["wall", "vehicle"], str]:
    if timing == "wall":
        return "wall", "receive times: --serve-timing wall"
    if timing == "vehicle":
        return "vehicle", "vehicle time: --serve-timing vehicle"
    if timing != "auto":
        raise ConfigError(f"serve timing = {timing!r}: expected 'auto', 'wall' or 'vehicle'")
    if "--lockstep" in command_line.split():
        return "vehicle", "vehicle time: the flight ran in lockstep"
    points = _clock_points(frames, wall)
    if len(points) >= 2:
        w_span = points[-1][0] - points[0][0]
        v_span = points[-1][1] - points[0][1]
        if w_span > 0 and v_span > _LOCKSTEP_RATIO * w_span:
            return "vehicle", (f"vehicle time: it ran {v_span / w_span:.1f}x faster than the wall clock "
                               "(lockstep or a fast simulation)")
    return "wall", "receive times"


def _clock_points(frames: Sequence[RawFrame], wall: Sequence[float]) -> list[tuple[float, float]]:
    """(wall, vehicle) pairs of the clock-carrying frames, both non-decreasing."""
    pts: list[tuple[float, float]] = []
    for f, w in zip(frames, wall, strict=True):
        vt = f.vehicle_time_s
        if f.msg_id not in _CLOCK_MSG_IDS or not isinstance(vt, (int, float)):
            continue
        if not (math.isfinite(vt) and math.isfinite(w)):
            continue
        if pts and (vt < pts[-1][1] or w < pts[-1][0]):
            continue  # a reboot, a stray timestamp: keep the clock monotonic
        pts.append((w, float(vt)))
    return pts


def _vehicle_times(frames: Sequence[RawFrame], wall: Sequence[float]) -> list[float]:
    """Each frame's vehicle time: piecewise linear in its receive time through the clock points.

    Before the first and after the last point the vehicle clock is taken to run at the wall
    clock's rate (the sim runs in real time until the ground answers).
    """
    pts = _clock_points(frames, wall)
    if len(pts) < 2:
        return list(wall)
    pw = np.array([p[0] for p in pts])
    pv = np.array([p[1] for p in pts])
    w = np.array(wall, dtype=float)
    v = np.interp(w, pw, pv)
    v = np.where(w < pw[0], pv[0] - (pw[0] - w), v)
    v = np.where(w > pw[-1], pv[-1] + (w - pw[-1]), v)
    return [float(x) for x in np.maximum.accumulate(v)]


# ----------------------------------------------------------------------------- the link side


@dataclass
class ServeStats:
    """What :func:`serve` did.

    Attributes:
        frames_sent: frames handed to the link (packets; UDP: datagrams).
        bytes_sent: their bytes.
        frames_dropped: frames the link dropped (no peer yet on ``udpin``/``tcpin``, a full
            socket buffer).
        peer_frames: MAVLink frames received from the peer (read and ignored).
        peer_bytes: bytes received from the peer.
        peer_messages: the peer's frames by message name -> count.
        passes: complete passes through the log (> 1 with ``loop``).
        recorded_s: recorded time of one pass, s (first to last frame served).
        wall_duration_s: from the first frame due to the end, s (the pacing clock).
        max_late_s: the latest a frame was sent after it was due, s.
        timing: ``"wall"`` or ``"vehicle"``: the clock the records were paced on.
        interrupted: stopped by Ctrl-C (or the ``stop`` callback) before the end.
    """

    frames_sent: int = 0
    bytes_sent: int = 0
    frames_dropped: int = 0
    peer_frames: int = 0
    peer_bytes: int = 0
    peer_messages: dict[str, int] = field(default_factory=dict)
    passes: int = 0
    recorded_s: float = 0.0
    wall_duration_s: float = 0.0
    max_late_s: float = 0.0
    timing: str = "wall"
    interrupted: bool = False


class _PeerReader:
    """Reads what the peer sends and counts it (one MAVLink codec, never answers)."""

    def __init__(self, transport: Transport, stats: ServeStats) -> None:
        self.transport = transport
        self.stats = stats
        self.codec = MavlinkCodec(system_id=1, component_id=1)

    def read(self, timeout: float) -> bool:
        """Wait at most ``timeout`` s for the peer's bytes; count their frames. True if any came."""
        data = self.transport.recv(timeout=timeout)
        if not data:
            return False
        self.stats.peer_bytes += len(data)
        for rx in self.codec.feed(data):
            self.stats.peer_frames += 1
            name = message_name(rx.msg_id)
            self.stats.peer_messages[name] = self.stats.peer_messages.get(name, 0) + 1
        return True

    def drain(self) -> None:
        """Read everything already waiting, without blocking."""
        while self.read(0.0):
            pass


def _has_no_peer(transport: Transport) -> bool:
    if isinstance(transport, UdpIn):
        return transport.peer is None
    if isinstance(transport, TcpServer):
        return transport.client_address is None
    return False


def serve(
    log_path: str | Path,
    conn: str,
    speed: float = 1.0,
    loop: bool = False,
    clock: Clock = time.monotonic,
    sleep: Sleep | None = None,
    *,
    timing: Timing = "auto",
    start_s: float = 0.0,
    duration_s: float | None = None,
    baud: int | None = None,
    wait_for_peer_s: float | None = None,
    max_passes: int | None = None,
    transport: Transport | None = None,
    on_start: Callable[[ServeRecords, Transport], None] | None = None,
    stop: Callable[[], bool] | None = None,
) -> ServeStats:
    """Send a log's vehicle-side MAVLink frames to a peer at their recorded timing.

    Args:
        log_path: the quadii flight log (``.mcap``).
        conn: connection string (``udpout:127.0.0.1:14550`` for QGroundControl,
            ``udpin:0.0.0.0:14550`` to wait for a peer, ``tcpin:...``, ``/dev/ttyUSB0:57600``).
        speed: recorded seconds per wall second (2.0 = twice as fast), finite and > 0.
        loop: start over at the end until interrupted (or ``max_passes``).
        clock: the pacing clock, s (``time.monotonic``).
        sleep: waits the given seconds; ``None`` (default) waits *on the link* instead (in real
            time, so ``clock`` must then be a real clock), so the peer's frames are read while
            waiting. With an injected ``sleep`` the link is polled without blocking after each frame.
        timing: ``"auto"``, ``"wall"`` or ``"vehicle"`` (see the module docstring).
        start_s, duration_s: serve only this slice of the flight, s (on the chosen clock).
        baud: serial baud rate when ``conn`` has none.
        wait_for_peer_s: on ``udpin``/``tcpin``, how long to wait for a peer before the first
            frame, s (``None``: until one comes). Sends before a peer exists would be dropped.
        max_passes: with ``loop``, stop after this many passes.
        transport: an open transport to use instead of opening ``conn`` (not closed here).
        on_start: called once with the records and the transport before waiting for a peer.
        stop: polled between frames; returning True ends the replay (``interrupted``).

    Returns:
        The counters; ``wall_duration_s`` is measured on ``clock``.

    Raises:
        LogError: the log cannot be read or has no ``/mavlink/rx`` frames.
        LinkError: the link cannot be opened or dies.
        ConfigError: a bad ``speed`` or ``timing``.
    """
    if not (math.isfinite(speed) and speed > 0.0):
        raise ConfigError(f"--speed {speed!r}: expected a finite number > 0 (1 = recorded pace)")
    recs = load_serve_records(log_path, timing=timing, start_s=start_s, duration_s=duration_s)
    link = transport if transport is not None else open_transport(conn, baud=baud)
    stats = ServeStats(timing=recs.timing)
    peer = _PeerReader(link, stats)
    try:
        if on_start is not None:
            on_start(recs, link)
        try:
            _wait_for_peer(link, peer, clock, wait_for_peer_s)
            pacer = FramePacer(recs.records, speed=speed, loop=loop, clock=clock,
                               sleep=sleep if sleep is not None else _waiter_on_link(peer), max_passes=max_passes)
            _send_paced(link, pacer, peer, stats, clock, drain_each=sleep is not None, stop=stop)
            peer.drain()
        except KeyboardInterrupt:
            stats.interrupted = True
    finally:
        if transport is None:
            link.close()
    return stats


def _waiter_on_link(peer: _PeerReader) -> Sleep:
    """A ``sleep`` that reads the peer's frames while it waits (real time)."""
    def wait_on_link(dt: float) -> None:
        # the link's wait (poll) rounds up to whole ms: wait on it only for all but the
        # last ms, then sleep the rest (the pacer calls again until the frame is due)
        if dt > 2 * _POLL_RESOLUTION_S:
            peer.read(min(dt - _POLL_RESOLUTION_S, _MAX_WAIT_S))
        else:
            time.sleep(dt)

    return wait_on_link


def _send_paced(link: Transport, pacer: FramePacer, peer: _PeerReader, stats: ServeStats, clock: Clock, *,
                drain_each: bool, stop: Callable[[], bool] | None) -> None:
    """Send every frame the pacer yields, counting into ``stats`` (also when interrupted).

    ``drain_each``: read the peer's frames without blocking after each send (the pacer's
    ``sleep`` does not read the link). ``stop`` is polled after each send; True ends the replay.
    """
    stats.recorded_s = pacer.span_s
    dropped0 = link.stats.dropped_tx
    t0 = clock()
    try:
        for frame in pacer:
            link.send(frame.data)
            stats.frames_sent += 1
            stats.bytes_sent += len(frame.data)
            if drain_each:
                peer.drain()
            if stop is not None and stop():
                stats.interrupted = True
                pacer.stop()
    finally:
        stats.wall_duration_s = clock() - t0
        stats.passes = pacer.passes_done
        stats.max_late_s = pacer.max_late_s
        stats.frames_dropped = link.stats.dropped_tx - dropped0


def _wait_for_peer(link: Transport, peer: _PeerReader, clock: Clock, timeout_s: float | None) -> None:
    if not _has_no_peer(link):
        return
    deadline = math.inf if timeout_s is None else clock() + timeout_s
    while _has_no_peer(link):
        remaining = deadline - clock()
        if remaining <= 0.0:
            raise LinkError(f"{link.description}: no peer within {timeout_s:g} s; nothing was served")
        peer.read(min(0.2, remaining))


# ----------------------------------------------------------------------------- command line


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a number > 0") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"{text!r}: expected a finite number > 0")
    return value


def add_serve_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--serve CONN``, ``--speed X``, ``--loop`` and ``--serve-timing`` to ``quadii replay``'s parser.

    An option the parser already has (e.g. a ``--speed`` of its own) is left as it is; :func:`run_serve`
    reads ``args.speed`` either way.
    """
    have = set(getattr(parser, "_option_string_actions", {}))
    if "--serve" not in have:
        parser.add_argument("--serve", metavar="CONN",
                            help="send the log's vehicle-side MAVLink frames to a peer at their recorded timing "
                                 "(udpout:127.0.0.1:14550 for QGroundControl, udpin:0.0.0.0:14550 to wait for one, "
                                 "tcpin:HOST:PORT, /dev/ttyUSB0:57600); the peer's frames are ignored and counted")
    if "--speed" not in have:
        parser.add_argument("--speed", type=_positive_float, default=1.0,
                            help="recorded seconds per wall second (default 1; 2 = twice as fast)")
    if "--loop" not in have:
        parser.add_argument("--loop", action="store_true", help="with --serve: start over at the end (Ctrl-C stops)")
    if "--serve-timing" not in have:
        parser.add_argument("--serve-timing", choices=["auto", "wall", "vehicle"], default="auto",
                            help="with --serve: pace by the frames' receive times (wall), by vehicle time, or "
                                 "auto: vehicle time for lockstep flights, else wall (default)")


def _log_arg(args: argparse.Namespace) -> str:
    for name in ("log", "log_path", "path", "file"):
        value = getattr(args, name, None)
        if isinstance(value, (str, Path)):
            return str(value)
    raise ConfigError("replay --serve: no LOG given")


def run_serve(args: argparse.Namespace) -> int:
    """Run ``quadii replay LOG --serve CONN``: serve, print a one-line summary, return an exit code.

    Reads ``args.log`` (the replay parser's LOG), ``args.serve``, ``args.speed``, ``args.loop``,
    ``args.serve_timing`` (``auto`` if absent) and ``args.baud`` (if present). Exit code 0
    when the log was served (or ``--loop`` was stopped with Ctrl-C), 130 when Ctrl-C stopped
    a single pass. Errors are raised (:class:`LogError`, :class:`~quadii.errors.LinkError`,
    :class:`ConfigError`) for the cli to print as one line.
    """
    log_path = _log_arg(args)
    conn = str(args.serve)
    speed = float(getattr(args, "speed", 1.0) or 1.0)
    loop = bool(getattr(args, "loop", False))
    timing_arg = str(getattr(args, "serve_timing", "auto") or "auto")
    timings: dict[str, Timing] = {"auto": "auto", "wall": "wall", "vehicle": "vehicle"}
    if timing_arg not in timings:
        raise ConfigError(f"--serve-timing {timing_arg!r}: expected auto, wall or vehicle")
    timing = timings[timing_arg]
    baud = getattr(args, "baud", None)

    def announce(recs: ServeRecords, link: Transport) -> None:
        waiting = " waiting for a peer;" if _has_no_peer(link) else ""
        span = _offsets([t for t, _ in recs.records])[-1]
        print(f"quadii replay: serving {len(recs.records)} frames ({span:.1f} s of flight; paced by "
              f"{recs.reason}) from {log_path} to {link.description} at x{speed:g}"
              f"{', looping' if loop else ''};{waiting} Ctrl-C to stop", flush=True)

    stats = serve(log_path, conn, speed=speed, loop=loop, timing=timing, baud=baud, on_start=announce)
    peer = ", ".join(f"{name} {n}" for name, n in sorted(stats.peer_messages.items(), key=lambda kv: -kv[1]))
    dropped = f", {stats.frames_dropped} dropped by the link" if stats.frames_dropped else ""
    print(f"quadii replay: sent {stats.frames_sent} frames ({stats.bytes_sent} bytes{dropped}) in "
          f"{stats.wall_duration_s:.1f} s, {stats.passes} pass(es), max {1000 * stats.max_late_s:.1f} ms late; "
          f"peer frames ignored: {stats.peer_frames}{f' ({peer})' if peer else ''}"
          f"{'; interrupted' if stats.interrupted else ''}", flush=True)
    if stats.interrupted and not loop:
        return exitcodes.INTERRUPTED
    return exitcodes.OK


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m quadii.tools.serve_replay LOG --serve CONN [--speed X] [--loop]`` (without the quadii cli)."""
    parser = argparse.ArgumentParser(prog="python -m quadii.tools.serve_replay",
                                     description="Serve a quadii flight log's vehicle-side MAVLink frames.")
    parser.add_argument("log", help="quadii flight log (.mcap)")
    add_serve_arguments(parser)
    args = parser.parse_args(argv)
    if not args.serve:
        parser.error("--serve CONN is required")
    try:
        return run_serve(args)
    except (LogError, ConfigError) as err:
        print(f"quadii: {err}", file=sys.stderr)
        return exitcodes.BAD_INPUT
    except LinkError as err:
        print(f"quadii: link error: {err}", file=sys.stderr)
        return exitcodes.LINK_ERROR
    except QuadiiError as err:
        print(f"quadii: {err}", file=sys.stderr)
        return exitcodes.RUN_FAILED


if __name__ == "__main__":
    sys.exit(main())
