"""Latency and CPU cost of the ground loop in a real-time MAVLink flight (``quadii fly --sim``, not lockstep).

Command (from the repository root)::

    python benchmarks/bench_ground.py [--duration 60] [--rates 100,250] [--repeat 1] [--compare-no-log]
        [--json out.json]

Targets (from the issue): the ground loop's latency from a telemetry frame's arrival to
the setpoint leaving, over a 60 s real-time flight at 100 Hz and at 250 Hz telemetry,
p99 <= 2 ms; and the ground process uses <= 25 % of one core at 100 Hz, with logging
on. Nothing is asserted: a miss prints ``MISS`` and the exit code is 0. The default
run takes about 2.5 min (two flights of about 70 s); ``--duration 20`` is a quick run.

What runs, per rate:

* the vehicle: ``python -m quadii.cli sim --connect udpin:127.0.0.1:PORT --speed 1
  --scenario configs/scenarios/paper-case1-realistic.yaml --stop-with-parent``, a child
  process on its own core, simulating 1 kHz physics in real time;
* the ground, in this process: ``FlightDirector`` + ``GroundRunner`` with
  ``configs/ground.yaml``, ``telemetry_hz`` set to the rate (the director asks the
  vehicle for LOCAL_POSITION_NED and ATTITUDE_QUATERNION at it with
  SET_MESSAGE_INTERVAL; the sim sends them every round(1000 / rate) physics steps, i.e.
  every 10 or 4 steps, and the director's preflight check wants >= 80 % of the rate),
  the ``paper-case1`` trajectory for ``--duration`` vehicle seconds, and **logging on**:
  the real MCAP ``FlightRecorder`` (into a temp dir), wrapped by a thin recorder that
  also takes timestamps.

How the latency is measured (``time.perf_counter_ns``): the ground's transport is
wrapped in a ``Transport`` subclass that delegates to the real ``udpout`` transport and
stamps the moment a ``recv`` returns bytes (**arrival**: the datagram's bytes are in the
ground's hands; time it may have waited in the socket buffer while the loop was busy is
not seen) and the moment a frame is handed to ``send`` (**leaving**). The thin recorder
notes, for each LOCAL_POSITION_NED, the arrival stamp of its datagram, and for each
SET_ATTITUDE_TARGET the stamp of its ``send``; the two are matched by ``time_boot_ms``
(the director stamps a setpoint with the vehicle time of the telemetry sample it answers).
Latency = leaving - arrival: decoding the datagram (position + attitude frames), the
log's ``frame_in``, the director (trajectory, I&I law, thrust/attitude mapping), encoding.

Printed per rate, for all answered samples of the flight (``flight``: stream, arm,
offboard, take-off, trajectory, land, disarm) and for the trajectory phase alone:

* ``frames``: LOCAL_POSITION_NED frames received; ``answered``: those matched to a setpoint;
* ``median`` / ``p90`` / ``p99`` / ``max``: latency in ms; ``p99 verdict``: PASS when p99 <= 2 ms;
* ``CPU``: user + sys CPU seconds of this process (``getrusage(RUSAGE_SELF)``) over the
  flight (``GroundRunner.run``) or over the trajectory phase, per wall second, in % of one
  core. It **includes the MCAP log writer thread** (``writer CPU``: that thread's own CPU
  from ``LogStats.writer_cpu_s``, over the writer's life, about the flight) and the
  benchmark's own stamping (a dict entry and two ``perf_counter_ns`` calls per frame);
  ``CPU verdict``: PASS when <= 25 % at 100 Hz (no CPU target at other rates).

Then, per rate: the telemetry rate the ground saw in the preflight window and in the
trajectory phase, the achieved simulation speed (vehicle s / wall s over the trajectory
phase, 1.00 = real time), the preflight result, the vehicle child's CPU (``/proc``),
setpoints and log drops; and the latency split into its parts (median and p99 of each):
``decode`` (arrival -> the recorder's ``frame_in`` is called, i.e. ``codec.feed`` of the
datagram), ``log in`` (the FlightRecorder's ``frame_in``), ``director+encode``
(``FlightDirector.on_frame`` and ``codec.encode``), and, after the setpoint was handed to
``send``, ``sendto`` (the system call, not part of the latency). Garbage-collector pauses
during the flight are counted (``gc.callbacks``; runs over 1 ms with their generation and
thread) since they land on the p99; for the
samples over 2 ms the table says which part took longest and how many had a GC run
inside, and it gives this process's voluntary / involuntary context switches over the
flight (involuntary: the OS preempted it, e.g. for another job on the shared machine), and
the busy and steal time of all cpus (``/proc/stat``).

What the latency cannot see: a datagram that waits in the socket while the loop is busy, or
while the loop's thread cannot get the GIL back (a garbage collection or the log writer
thread running while the loop sits in ``poll``), is stamped only when ``recv`` returns it.
So on Linux the wrapper also reads each datagram's kernel receive time (SO_TIMESTAMPNS,
peeked with ``recvmsg(MSG_PEEK)`` on a duplicate descriptor after waiting for readability
with ``poll`` itself, then ``inner.recv(0)`` reads the datagram as usual) and prints
``kernel->recv`` (kernel queued it -> ``recv`` returned it) and the latency from the kernel's
receive time to the setpoint handed to ``send``: closer to what the vehicle sees, minus the
wire. These are extra columns; the verdict uses the ``recv``-based latency defined above.

The distributions are over thousands of frames, so the median and p99 are already robust
statistics; with ``--repeat N`` each rate is flown N times and every flight is a row (plus
the median over the flights). ``--compare-no-log`` also flies every rate without the flight
log (same stamping, no recorder behind it): reference rows that show what the log costs; the
targets are judged on the logged flights only.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import math
import os
import platform
import resource
import select
import signal
import socket
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from a checkout without `pip install -e .`
    sys.path.insert(0, str(REPO))

from link.messages import LocalPosition, Message, Received, SetAttitudeTarget  # noqa: E402
from link.transport import Transport, open_transport  # noqa: E402
from quadii.control.gains import load_controller_config  # noqa: E402
from quadii.ground.config import GroundConfig, load_ground_config  # noqa: E402
from quadii.ground.flight import FlightDirector, FlightEvent  # noqa: E402
from quadii.ground.flight_recorder import FlightRecorder, open_flight_recorder  # noqa: E402
from quadii.ground.runner import GroundRunner, Recorder  # noqa: E402
from quadii.model.params import load_vehicle  # noqa: E402
from quadii.sim.scenario import load_scenario  # noqa: E402
from quadii.trajectory import named_trajectory  # noqa: E402

CONFIGS = REPO / "configs"
SCENARIO = CONFIGS / "scenarios" / "paper-case1-realistic.yaml"
VEHICLE = CONFIGS / "vehicles" / "paper-table1.yaml"
CONTROLLER = CONFIGS / "controllers" / "paper-section5.yaml"
GROUND_YAML = CONFIGS / "ground.yaml"
TRAJECTORY = "paper-case1"
TARGET_P99_MS = 2.0
TARGET_CPU_PCT = 25.0
CPU_TARGET_HZ = 100.0
CLK_TCK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


# --------------------------------------------------------------------------------------
# stamping: the transport and the recorder
# --------------------------------------------------------------------------------------
#: Linux SO_TIMESTAMPNS / SCM_TIMESTAMPNS (the socket module does not export them)
SO_TIMESTAMPNS = 35


class TimedTransport(Transport):
    """Delegates to ``inner``; stamps when ``recv`` returned bytes and when a frame was handed to ``send``.

    With ``kernel_stamps`` (Linux UDP) it also learns when the kernel queued each datagram: it waits
    for the socket to become readable itself (``poll``, as the UDP transport does), peeks at the head
    datagram's SO_TIMESTAMPNS receive time (``recvmsg(MSG_PEEK)`` on a duplicate of the socket's
    descriptor, which leaves the datagram queued), and then lets ``inner.recv(0)`` read that datagram
    as usual. ``kernel_rx_ns`` is 0 when unknown.
    """

    def __init__(self, inner: Transport, kernel_stamps: bool = True) -> None:
        super().__init__(inner.description)
        self.inner = inner
        self.rx_ns = 0          # the latest datagram's bytes returned by recv
        self.kernel_rx_ns = 0   # ... and when the kernel queued it (perf_counter_ns clock), 0 if unknown
        self.tx_ns = 0          # the latest frame handed to send
        self.sent_ns = 0        # ... and its send returned
        self._peek: socket.socket | None = None
        self._poller: Any = None
        fd = inner.fileno()
        if kernel_stamps and sys.platform.startswith("linux") and fd is not None and hasattr(select, "poll"):
            try:
                peek = socket.socket(fileno=os.dup(fd))
                peek.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
            except OSError:
                pass
            else:
                self._peek = peek
                self._poller = select.poll()
                self._poller.register(fd, select.POLLIN | select.POLLPRI)

    @property
    def kernel_stamps(self) -> bool:
        return self._peek is not None

    def fileno(self) -> int | None:
        return self.inner.fileno()

    def _send(self, data: bytes) -> bool:
        self.tx_ns = time.perf_counter_ns()
        self.inner.send(data)
        self.sent_ns = time.perf_counter_ns()
        return True

    def _kernel_time(self) -> int:
        """The head datagram's kernel receive time on the perf_counter_ns clock, 0 if none."""
        assert self._peek is not None
        try:
            _, anc, _, _ = self._peek.recvmsg(1, socket.CMSG_SPACE(16), socket.MSG_PEEK | socket.MSG_DONTWAIT)
        except OSError:
            return 0
        for level, kind, payload in anc:
            if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(payload) >= 16:
                sec, nsec = struct.unpack("qq", payload[:16])
                # realtime -> monotonic, with the two clocks read back to back now
                return int(sec) * 1_000_000_000 + int(nsec) - (time.time_ns() - time.perf_counter_ns())
        return 0

    def _recv(self, timeout: float) -> bytes:
        if self._peek is None:
            data = self.inner.recv(timeout)
            if data:
                self.rx_ns = time.perf_counter_ns()
                self.kernel_rx_ns = 0
            return data
        self._poller.poll(math.ceil(timeout * 1000.0) if timeout > 0 else 0)
        kernel = self._kernel_time()
        data = self.inner.recv(0.0)
        if data:
            self.rx_ns = time.perf_counter_ns()
            self.kernel_rx_ns = kernel
        return data

    def _close(self) -> None:
        if self._peek is not None:
            self._peek.close()
        self.inner.close()


@dataclass
class Sample:
    phase: str
    t_ms: int
    kernel_ns: int          # 0 if unknown
    rx_ns: int
    in_ns: int
    logged_ns: int
    tx_ns: int
    sent_ns: int

    @property
    def latency_ns(self) -> int:
        return self.tx_ns - self.rx_ns


class NullRecorder:
    """No flight log (``--compare-no-log``: the reference flights)."""

    def frame_in(self, rx: Received, wall_s: float) -> None:
        pass

    def frame_out(self, frame: bytes, message: Message, wall_s: float) -> None:
        pass

    def after_frame(self, director: FlightDirector, rx: Received, wall_s: float) -> None:
        pass

    def event(self, event: FlightEvent) -> None:
        pass


class TimingRecorder:
    """The real FlightRecorder, plus the stamps of every LOCAL_POSITION_NED and of the setpoint answering it."""

    def __init__(self, inner: Recorder, transport: TimedTransport, director: FlightDirector) -> None:
        self.inner = inner
        self.transport = transport
        self.director = director
        self.pending: dict[int, tuple[int, int, int, int]] = {}   # time_boot_ms -> (kernel, rx, in, logged)
        self.samples: list[Sample] = []
        self.positions: dict[str, int] = {}                    # LOCAL_POSITION_NED frames per phase
        self.unmatched_setpoints = 0

    def frame_in(self, rx: Received, wall_s: float) -> None:
        m = rx.message
        if isinstance(m, LocalPosition):
            t_in = time.perf_counter_ns()
            self.inner.frame_in(rx, wall_s)
            phase = self.director.phase.value
            self.positions[phase] = self.positions.get(phase, 0) + 1
            self.pending[m.time_boot_ms] = (self.transport.kernel_rx_ns, self.transport.rx_ns, t_in,
                                            time.perf_counter_ns())
            return
        self.inner.frame_in(rx, wall_s)

    def frame_out(self, frame: bytes, message: Message, wall_s: float) -> None:
        if isinstance(message, SetAttitudeTarget):
            got = self.pending.pop(message.time_boot_ms, None)
            if got is None:
                self.unmatched_setpoints += 1       # e.g. stale-telemetry descent setpoints
            else:
                self.samples.append(Sample(self.director.phase.value, message.time_boot_ms, *got,
                                           self.transport.tx_ns, self.transport.sent_ns))
        self.inner.frame_out(frame, message, wall_s)

    def after_frame(self, director: FlightDirector, rx: Received, wall_s: float) -> None:
        self.inner.after_frame(director, rx, wall_s)

    def event(self, event: FlightEvent) -> None:
        self.inner.event(event)


class GcPauses:
    """Counts the garbage collector's runs and their durations while installed."""

    def __init__(self) -> None:
        self.pauses_ms: list[float] = []
        self.intervals: list[tuple[int, int]] = []      # (start, end) perf_counter_ns
        self.long: list[tuple[float, int, str]] = []     # runs over 1 ms: (ms, generation, thread name)
        self._t0 = 0

    def __call__(self, phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            self._t0 = time.perf_counter_ns()
        else:
            t1 = time.perf_counter_ns()
            ms = (t1 - self._t0) / 1e6
            self.pauses_ms.append(ms)
            self.intervals.append((self._t0, t1))
            if ms > 1.0:
                self.long.append((ms, int(info.get("generation", -1)), threading.current_thread().name))

    def overlaps(self, t0: int, t1: int) -> bool:
        return any(a < t1 and b > t0 for a, b in self.intervals)


# --------------------------------------------------------------------------------------
# the vehicle
# --------------------------------------------------------------------------------------
def proc_cpu_s(pid: int) -> float | None:
    """user + sys CPU seconds of a process from Linux ``/proc/PID/stat`` (None where unavailable)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            rest = f.read().rsplit(")", 1)[1].split()   # fields from 3 on; utime = 14, stime = 15
    except OSError:
        return None
    return (int(rest[11]) + int(rest[12])) / CLK_TCK


def machine_ticks() -> tuple[int, int, int] | None:
    """(busy, total, steal) clock ticks of all cpus from Linux ``/proc/stat`` (None where unavailable)."""
    try:
        with open("/proc/stat") as f:
            fields = [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)      # idle + iowait
    total = sum(fields[:8])                                       # guest time is already in user
    return total - idle, total, fields[7] if len(fields) > 7 else 0


def busy_pct(a: tuple[int, int, int] | None, b: tuple[int, int, int] | None) -> tuple[float, float] | None:
    """(busy, steal) in % of one cpu between two ``machine_ticks`` (so 200 % = both of 2 cpus busy)."""
    if a is None or b is None or b[1] <= a[1]:
        return None
    n = os.cpu_count() or 1
    total = (b[1] - a[1]) / n
    return 100.0 * (b[0] - a[0]) / total, 100.0 * (b[2] - a[2]) / total


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@dataclass
class Child:
    connection: str
    pid: int
    report: list[str] = field(default_factory=list)


@contextlib.contextmanager
def child_vehicle(scenario: Path, speed: float = 1.0) -> Iterator[Child]:
    """``quadii sim --speed`` (real time) as a child process on a free UDP port; SIGINT on exit."""
    port = free_udp_port()
    cmd = [sys.executable, "-m", "quadii.cli", "sim", "--connect", f"udpin:127.0.0.1:{port}",
           "--scenario", str(scenario), "--speed", f"{speed:g}", "--stop-with-parent"]
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    out = tempfile.TemporaryFile(mode="w+")  # noqa: SIM115 (closed in the finally below)
    err = tempfile.TemporaryFile(mode="w+")  # noqa: SIM115
    child = subprocess.Popen(cmd, stdout=out, stderr=err, cwd=REPO, env=env, start_new_session=True)
    handle = Child(f"udpout:127.0.0.1:{port}", child.pid)
    try:
        deadline = time.monotonic() + 20.0
        while True:                      # ready when it has printed its banner (socket bound)
            out.seek(0)
            if "quadii sim: vehicle" in out.read():
                break
            if child.poll() is not None or time.monotonic() > deadline:
                err.seek(0)
                raise RuntimeError(f"the simulated vehicle did not start: {err.read().strip()}")
            time.sleep(0.02)
        yield handle
    finally:
        if child.poll() is None:
            child.send_signal(signal.SIGINT)
            try:
                child.wait(timeout=10)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
        out.seek(0)
        lines = [ln for ln in out.read().splitlines() if ln.strip()]
        handle.report[:] = lines[-1:]
        out.close()
        err.close()


# --------------------------------------------------------------------------------------
# one flight
# --------------------------------------------------------------------------------------
def _pctl(values: Sequence[float], q: float) -> float:
    """The q-quantile (0..1) by linear interpolation; NaN for no values."""
    if not values:
        return math.nan
    s = sorted(values)
    pos = q * (len(s) - 1)
    lo = math.floor(pos)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (pos - lo)


@dataclass
class Dist:
    n: int
    median: float
    p90: float
    p99: float
    max: float

    @classmethod
    def of(cls, values_ms: Sequence[float]) -> Dist:
        return cls(len(values_ms), _pctl(values_ms, 0.5), _pctl(values_ms, 0.9), _pctl(values_ms, 0.99),
                   max(values_ms) if values_ms else math.nan)

    def as_dict(self) -> dict[str, float]:
        return {"n": self.n, "median_ms": self.median, "p90_ms": self.p90, "p99_ms": self.p99, "max_ms": self.max}


@dataclass
class Flight:
    rate_hz: float
    logged: bool
    outcome: str
    frames: dict[str, int]               # LOCAL_POSITION_NED per scope ("flight", "trajectory")
    latency: dict[str, Dist]             # per scope
    cpu_pct: dict[str, float]            # per scope
    parts: dict[str, Dist]               # decode, log in, director+encode, sendto (flight scope)
    writer_cpu_pct: float
    wall_s: float
    preflight_hz: float
    trajectory_hz: float
    sim_speed: float
    preflight: str
    vehicle_cpu_pct: float | None
    setpoints_sent: int
    unmatched_setpoints: int
    unanswered: int
    log_bytes: int
    log_dropped: int
    gc_pauses: int
    gc_max_ms: float
    gc_over_1ms: int
    gc_long: list[tuple[float, int, str]]
    kernel_wait: Dist                          # kernel queued the datagram -> recv returned it
    kernel_latency: Dist                       # kernel queued the datagram -> setpoint handed to send
    over_target: int
    worst: list[tuple[float, str, float]]      # (latency ms, phase, vehicle s), slowest first
    slow_parts: dict[str, int]                 # samples over target by their largest part
    slow_with_gc: int                          # samples over target with a GC run inside
    voluntary_switches: int
    involuntary_switches: int
    machine: tuple[float, float] | None        # (busy, steal) % of one cpu, all processes
    vehicle_report: str

    def as_dict(self) -> dict[str, Any]:
        return {
            "rate_hz": self.rate_hz, "log": self.logged, "outcome": self.outcome, "frames": self.frames,
            "latency": {k: v.as_dict() for k, v in self.latency.items()}, "cpu_pct": self.cpu_pct,
            "parts": {k: v.as_dict() for k, v in self.parts.items()}, "writer_cpu_pct": self.writer_cpu_pct,
            "flight_wall_s": self.wall_s, "preflight_telemetry_hz": self.preflight_hz,
            "trajectory_telemetry_hz": self.trajectory_hz, "sim_speed": self.sim_speed,
            "preflight": self.preflight, "vehicle_cpu_pct": self.vehicle_cpu_pct,
            "setpoints_sent": self.setpoints_sent, "unmatched_setpoints": self.unmatched_setpoints,
            "unanswered_positions": self.unanswered, "log_bytes": self.log_bytes, "log_dropped": self.log_dropped,
            "gc_collections": self.gc_pauses, "gc_max_ms": self.gc_max_ms, "gc_over_1ms": self.gc_over_1ms,
            "gc_runs_over_1ms": [{"ms": a, "generation": b, "thread": c} for a, b, c in self.gc_long],
            "kernel_to_recv": self.kernel_wait.as_dict(), "kernel_to_send": self.kernel_latency.as_dict(),
            "samples_over_target": self.over_target, "slow_samples_by_largest_part": self.slow_parts,
            "slow_samples_with_gc": self.slow_with_gc, "voluntary_context_switches": self.voluntary_switches,
            "involuntary_context_switches": self.involuntary_switches,
            "machine_busy_pct": self.machine[0] if self.machine else None,
            "machine_steal_pct": self.machine[1] if self.machine else None,
            "worst": [{"latency_ms": a, "phase": b, "t_vehicle_s": c} for a, b, c in self.worst],
            "vehicle_report": self.vehicle_report,
            "targets": {"p99_ms": TARGET_P99_MS, "cpu_pct": TARGET_CPU_PCT if self.rate_hz == CPU_TARGET_HZ
                        else None},
        }


def kernel_dists(samples: Sequence[Sample]) -> tuple[Dist, Dist]:
    """(kernel -> recv returned, kernel -> setpoint handed to send) in ms, over samples with a kernel stamp."""
    known = [x for x in samples if x.kernel_ns]
    return (Dist.of([(x.rx_ns - x.kernel_ns) / 1e6 for x in known]),
            Dist.of([(x.tx_ns - x.kernel_ns) / 1e6 for x in known]))


def _cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def _switches() -> tuple[int, int]:
    """(voluntary, involuntary) context switches of this process so far."""
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_nvcsw, ru.ru_nivcsw


def _phase_walls(director: FlightDirector) -> dict[str, tuple[float, float | None]]:
    """First (wall, vehicle) time of every phase in the director's record."""
    out: dict[str, tuple[float, float | None]] = {}
    for name, wall, vt in director.record.phases:
        out.setdefault(name, (wall, vt))
    return out


def fly_once(rate_hz: float, duration: float, log_dir: Path, logged: bool = True) -> Flight:
    config = load_ground_config(GROUND_YAML) if GROUND_YAML.exists() else GroundConfig()
    config = replace(config, trajectory_duration_s=duration, telemetry_hz=rate_hz)
    nominal = load_vehicle(VEHICLE)
    controller = load_controller_config(CONTROLLER)
    director = FlightDirector(config, nominal, controller, named_trajectory(TRAJECTORY))
    director.flight_duration_s = duration
    director.mb_true = load_scenario(SCENARIO).true.mass_over_thrust
    events: list[FlightEvent] = []
    traj_cpu: dict[str, tuple[float, float]] = {}

    def on_event(ev: FlightEvent) -> None:
        events.append(ev)
        if ev.kind == "phase":
            name = ev.text.partition(":")[0]
            if name == "trajectory" and "start" not in traj_cpu:
                traj_cpu["start"] = (time.perf_counter(), _cpu())
            elif name == "land" and "start" in traj_cpu and "end" not in traj_cpu:
                traj_cpu["end"] = (time.perf_counter(), _cpu())

    log_path = log_dir / f"bench-ground-{rate_hz:g}hz.mcap"
    gcp = GcPauses()
    with child_vehicle(SCENARIO) as child:
        transport = TimedTransport(open_transport(child.connection))
        try:
            real: FlightRecorder | None = None
            if logged:
                real = open_flight_recorder(str(log_path), director, nominal, controller, child.connection,
                                            argv=sys.argv)
            recorder = TimingRecorder(real if real is not None else NullRecorder(), transport, director)
            runner = GroundRunner(transport, director, recorder=recorder, on_event=on_event)
            veh0 = proc_cpu_s(child.pid)
            gc.callbacks.append(gcp)
            m0 = machine_ticks()
            w0, c0, sw0 = time.perf_counter(), _cpu(), _switches()
            try:
                outcome = runner.run(max_wall_s=duration + 120.0)
            finally:
                w1, c1, sw1 = time.perf_counter(), _cpu(), _switches()
                m1 = machine_ticks()
                gc.callbacks.remove(gcp)
                veh1 = proc_cpu_s(child.pid)
                stats = real.writer.close() if real is not None else None
        finally:
            transport.close()
    with contextlib.suppress(OSError):
        log_path.unlink()

    wall = w1 - w0
    samples = recorder.samples
    traj = [s for s in samples if s.phase == "trajectory"]
    lat = {"flight": Dist.of([s.latency_ns / 1e6 for s in samples]),
           "trajectory": Dist.of([s.latency_ns / 1e6 for s in traj])}
    cpu = {"flight": 100.0 * (c1 - c0) / wall if wall > 0 else math.nan, "trajectory": math.nan}
    if "start" in traj_cpu and "end" in traj_cpu:
        (tw0, tc0), (tw1, tc1) = traj_cpu["start"], traj_cpu["end"]
        cpu["trajectory"] = 100.0 * (tc1 - tc0) / (tw1 - tw0) if tw1 > tw0 else math.nan
    parts = {
        "decode": Dist.of([(s.in_ns - s.rx_ns) / 1e6 for s in samples]),
        "log in": Dist.of([(s.logged_ns - s.in_ns) / 1e6 for s in samples]),
        "director+encode": Dist.of([(s.tx_ns - s.logged_ns) / 1e6 for s in samples]),
        "sendto": Dist.of([(s.sent_ns - s.tx_ns) / 1e6 for s in samples]),
    }
    kdist = kernel_dists(samples)
    slow = [x for x in samples if x.latency_ns > TARGET_P99_MS * 1e6]
    slow_parts: dict[str, int] = {}
    for x in slow:
        spans = {"decode": x.in_ns - x.rx_ns, "log in": x.logged_ns - x.in_ns,
                 "director+encode": x.tx_ns - x.logged_ns}
        part = max(spans, key=lambda k: spans[k])
        slow_parts[part] = slow_parts.get(part, 0) + 1
    ph = _phase_walls(director)
    pos = recorder.positions
    preflight_hz = trajectory_hz = sim_speed = math.nan
    if "preflight" in ph and "stream" in ph:
        span = ph["stream"][0] - ph["preflight"][0]
        preflight_hz = pos.get("preflight", 0) / span if span > 0 else math.nan
    if "trajectory" in ph and "land" in ph:
        (tw0, tv0), (tw1, tv1) = ph["trajectory"], ph["land"]
        if tw1 > tw0:
            trajectory_hz = pos.get("trajectory", 0) / (tw1 - tw0)
            if tv0 is not None and tv1 is not None:
                sim_speed = (tv1 - tv0) / (tw1 - tw0)
    pre = [e.text for e in events if "preflight" in e.text and e.kind in ("info", "error")]
    vcpu = 100.0 * (veh1 - veh0) / wall if veh0 is not None and veh1 is not None and wall > 0 else None
    return Flight(
        rate_hz=rate_hz, logged=logged, outcome=outcome.name.lower(),
        frames={"flight": sum(pos.values()), "trajectory": pos.get("trajectory", 0)},
        latency=lat, cpu_pct=cpu, parts=parts,
        writer_cpu_pct=100.0 * stats.writer_cpu_s / wall if stats is not None and wall > 0 else 0.0, wall_s=wall,
        preflight_hz=preflight_hz, trajectory_hz=trajectory_hz, sim_speed=sim_speed,
        preflight=pre[-1] if pre else "(no preflight event)", vehicle_cpu_pct=vcpu,
        setpoints_sent=director.stats.setpoints_sent, unmatched_setpoints=recorder.unmatched_setpoints,
        unanswered=len(recorder.pending), log_bytes=int(stats.bytes) if stats else 0,
        log_dropped=int(stats.dropped) if stats else 0,
        gc_pauses=len(gcp.pauses_ms), gc_max_ms=max(gcp.pauses_ms, default=0.0),
        gc_over_1ms=sum(1 for p in gcp.pauses_ms if p > 1.0), gc_long=sorted(gcp.long, reverse=True),
        kernel_wait=kdist[0], kernel_latency=kdist[1],
        over_target=len(slow),
        worst=[(x.latency_ns / 1e6, x.phase, x.t_ms / 1000.0)
               for x in sorted(samples, key=lambda x: x.latency_ns, reverse=True)[:3]],
        slow_parts=slow_parts, slow_with_gc=sum(1 for x in slow if gcp.overlaps(x.rx_ns, x.tx_ns)),
        voluntary_switches=sw1[0] - sw0[0], involuntary_switches=sw1[1] - sw0[1], machine=busy_pct(m0, m1),
        vehicle_report=child.report[0] if child.report else "")


# --------------------------------------------------------------------------------------
# printing
# --------------------------------------------------------------------------------------
def _v(ok: bool) -> str:
    return "PASS" if ok else "MISS"


def _label(f: Flight) -> str:
    return f"{f.rate_hz:g} Hz" + ("" if f.logged else " no log")


def print_main(flights: list[Flight]) -> None:
    print(f"ground latency: LOCAL_POSITION_NED datagram returned by recv -> its SET_ATTITUDE_TARGET handed to "
          f"send (ms), real-time flight, MCAP log on; targets p99 <= {TARGET_P99_MS:g} ms, CPU <= "
          f"{TARGET_CPU_PCT:g} % of one core at {CPU_TARGET_HZ:g} Hz")
    head = (f"{'flight':<15}{'scope':<11}{'frames':>8}{'answered':>10}{'median':>8}{'p90':>8}{'p99':>8}{'max':>8}"
            f"  {'p99 verdict':<12}{'CPU':>7}{'writer':>8}  {'CPU verdict':<12}{'outcome':<10}")
    print(head)
    print("-" * len(head))
    for f in flights:
        for scope in ("flight", "trajectory"):
            d = f.latency[scope]
            cpu = f.cpu_pct[scope]
            if not f.logged:
                cpu_v = "(reference)"
            elif f.rate_hz == CPU_TARGET_HZ and math.isfinite(cpu):
                cpu_v = _v(cpu <= TARGET_CPU_PCT)
            else:
                cpu_v = "(no target)" if f.rate_hz != CPU_TARGET_HZ else "n/a"
            writer = f"{f.writer_cpu_pct:.1f}%" if scope == "flight" and f.logged else ""
            p99_v = (_v(d.p99 <= TARGET_P99_MS) if f.logged else "(reference)") if d.n else "n/a"
            print(f"{_label(f):<15}{scope:<11}{f.frames[scope]:>8}{d.n:>10}{d.median:>8.3f}{d.p90:>8.3f}"
                  f"{d.p99:>8.3f}{d.max:>8.2f}  {p99_v:<12}{cpu:>6.1f}%{writer:>8}  {cpu_v:<12}{f.outcome:<10}")
    for f in flights:
        k = f.kernel_latency
        if k.n:
            print(f"{_label(f):<15}{'from kernel':<11}{'':>8}{k.n:>10}{k.median:>8.3f}{k.p90:>8.3f}{k.p99:>8.3f}"
                  f"{k.max:>8.2f}  {'(' + _v(k.p99 <= TARGET_P99_MS) + ')':<12}")
    print("(frames: LOCAL_POSITION_NED received in the scope; answered: matched to a setpoint by time_boot_ms;"
          " CPU: getrusage of this process per wall second, incl. the log writer thread, whose own share"
          " is 'writer'; 'no log' rows (--compare-no-log) are references: the targets are with the log on;"
          " 'from kernel': the same flight from the kernel's receive time of the datagram (SO_TIMESTAMPNS) instead"
          " of recv's return, verdict in brackets as it is not the target's definition)")
    print()


def print_checks(flights: list[Flight]) -> None:
    print("the flights: telemetry rate seen by the ground, simulation speed, preflight, vehicle")
    head = (f"{'flight':<15}{'preflight Hz':>12}{'traj Hz':>9}{'sim speed':>11}{'flight s':>10}{'veh CPU':>9}"
            f"{'setpoints':>11}{'unmatched':>11}{'unanswered':>12}{'log MB':>8}{'drops':>7}{'gc runs':>9}"
            f"{'gc max ms':>11}{'gc >1ms':>9}")
    print(head)
    print("-" * len(head))
    for f in flights:
        vcpu = f"{f.vehicle_cpu_pct:.0f}%" if f.vehicle_cpu_pct is not None else "n/a"
        print(f"{_label(f):<15}{f.preflight_hz:>12.1f}{f.trajectory_hz:>9.1f}{f.sim_speed:>11.3f}{f.wall_s:>10.1f}"
              f"{vcpu:>9}{f.setpoints_sent:>11}{f.unmatched_setpoints:>11}{f.unanswered:>12}"
              f"{f.log_bytes / 1e6:>8.1f}{f.log_dropped:>7}{f.gc_pauses:>9}{f.gc_max_ms:>11.2f}{f.gc_over_1ms:>9}")
    for f in flights:
        worst = ", ".join(f"{a:.2f} ms ({b}, t = {c:.2f} s)" for a, b, c in f.worst)
        print(f"  {_label(f)}: {f.preflight}; {f.vehicle_report.replace('quadii sim: ', 'vehicle ')}")
        parts = ", ".join(f"{k} {v}" for k, v in sorted(f.slow_parts.items(), key=lambda kv: -kv[1]))
        print(f"         {f.over_target} samples over {TARGET_P99_MS:g} ms (largest part: {parts or '-'}; "
              f"{f.slow_with_gc} with a GC run inside); slowest: {worst}")
        mach = (f"; all cpus busy {f.machine[0]:.0f}% of one cpu (this process {f.cpu_pct['flight']:.0f}%, the vehicle "
                f"{f.vehicle_cpu_pct or 0:.0f}%, the rest other jobs), steal {f.machine[1]:.1f}%") if f.machine else ""
        if f.gc_long:
            runs = ", ".join(f"{a:.1f} ms (gen {b}, {c})" for a, b, c in f.gc_long[:4])
            print(f"         GC runs over 1 ms: {runs}")
        print(f"         context switches of this process during the flight: {f.voluntary_switches} voluntary, "
              f"{f.involuntary_switches} involuntary (preempted: another job or thread wanted the cpu){mach}")
    print("(preflight Hz: LOCAL_POSITION_NED per wall second during the preflight phase, which must reach"
          " 80 % of the rate; sim speed: vehicle s / wall s over the trajectory phase, 1.000 = real time;"
          " unmatched: setpoints answering no received sample (stale-telemetry descent); unanswered: samples"
          " never answered (connect/preflight phases, where the ground sends no setpoints))")
    print()


def print_parts(flights: list[Flight]) -> None:
    print("the latency split into its parts, all answered samples of the flight (ms)")
    names = ("decode", "log in", "director+encode", "sendto")
    head = (f"{'flight':<15}" + "".join(f"{n + ' med':>21}{'p99':>8}" for n in names)
            + f"{'kernel->recv med':>18}{'p99':>8}{'max':>8}")
    print(head)
    print("-" * len(head))
    for f in flights:
        w = f.kernel_wait
        print(f"{_label(f):<15}" + "".join(f"{f.parts[n].median:>21.3f}{f.parts[n].p99:>8.3f}" for n in names)
              + f"{w.median:>18.3f}{w.p99:>8.3f}{w.max:>8.2f}")
    print("(decode: recv returned -> recorder.frame_in called (codec.feed of the whole datagram); log in: the"
          " FlightRecorder's frame_in; director+encode: FlightDirector.on_frame + codec.encode; sendto: after"
          " the setpoint was handed to send, not part of the latency; kernel->recv: from the kernel queuing the"
          " datagram (SO_TIMESTAMPNS) to recv returning it, not part of the latency either)")
    print()


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--duration", type=float, default=60.0,
                    help="vehicle seconds of the trajectory phase per flight (default 60; 20 for a quick run)")
    ap.add_argument("--rates", default="100,250", help="telemetry rates to fly, Hz, comma separated")
    ap.add_argument("--repeat", type=int, default=1, help="flights per rate (default 1)")
    ap.add_argument("--compare-no-log", action="store_true",
                    help="also fly every rate without the flight log (reference rows; doubles the run time)")
    ap.add_argument("--json", metavar="PATH", help="also write the numbers to this JSON file")
    args = ap.parse_args(argv)
    try:
        rates = [float(x) for x in args.rates.split(",") if x.strip()]
    except ValueError:
        ap.error(f"--rates {args.rates!r}: expected numbers like 100,250")
    if not args.duration > 0 or args.repeat < 1 or not rates or any(not 1 <= r <= 1000 for r in rates):
        ap.error("--duration must be > 0, --repeat >= 1, rates in 1..1000 Hz")

    load0 = os.getloadavg()
    started = time.perf_counter()
    print(f"quadii ground-loop benchmark: python {platform.python_version()}, {os.cpu_count()} cpus, "
          f"load average {load0[0]:.2f} at start; scenario {SCENARIO.name}, trajectory {TRAJECTORY}, "
          f"{args.duration:g} s per flight, rates {', '.join(f'{r:g}' for r in rates)} Hz, real time, log on")
    print()
    flights: list[Flight] = []
    with tempfile.TemporaryDirectory(prefix="bench_ground-") as tmp:
        for rep in range(args.repeat):
            for rate in rates:
                for logged in (True, False) if args.compare_no_log else (True,):
                    f = fly_once(rate, args.duration, Path(tmp), logged)
                    flights.append(f)
                    d = f.latency["flight"]
                    print(f"  flight {rep + 1}/{args.repeat} {_label(f)}: {f.outcome}, {d.n} samples, p99 "
                          f"{d.p99:.3f} ms, CPU {f.cpu_pct['flight']:.1f}%", flush=True)
    print()
    print_main(flights)
    print_checks(flights)
    print_parts(flights)
    if args.repeat > 1:
        for label in dict.fromkeys(_label(f) for f in flights):
            mine = [f for f in flights if _label(f) == label]
            p99 = statistics.median(f.latency["flight"].p99 for f in mine)
            cpu = statistics.median(f.cpu_pct["flight"] for f in mine)
            print(f"median of {len(mine)} flights, {label}: p99 {p99:.3f} ms, CPU {cpu:.1f}%")
        print()
    load1 = os.getloadavg()
    total = time.perf_counter() - started
    print(f"done in {total:.0f} s; load average {load1[0]:.2f} at the end (above ~1 another job shared the "
          f"{os.cpu_count()} cpus, which shows up in the p99 and max columns)")
    if args.json:
        out = {"benchmark": "bench_ground", "python": platform.python_version(), "cpus": os.cpu_count(),
               "loadavg_start": load0[0], "loadavg_end": load1[0], "duration_s": args.duration,
               "rates_hz": rates, "repeat": args.repeat, "target_p99_ms": TARGET_P99_MS,
               "target_cpu_pct": TARGET_CPU_PCT, "cpu_target_hz": CPU_TARGET_HZ,
               "flights": [f.as_dict() for f in flights], "total_wall_s": total}
        Path(args.json).write_text(json.dumps(out, indent=2, allow_nan=True) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
