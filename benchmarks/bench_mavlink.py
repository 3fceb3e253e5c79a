"""Speed of a lockstep closed-loop flight over MAVLink on UDP loopback (``quadii fly --sim --lockstep``).

Command (from the repository root)::

    python benchmarks/bench_mavlink.py [--duration 30] [--repeat 3] [--json out.json]
        [--profile auto|always|never] [--profile-top 15]

Target (from the issue): a lockstep closed-loop flight over UDP loopback runs at
>= 20x real time (simulated seconds per wall second) with 100 Hz telemetry and
1 kHz physics. Nothing is asserted: a miss prints ``MISS`` and the exit code is 0.
The default run takes about 1.5 min on the 2-core machine, the profile (taken when a
child-process variant misses, the logged one so far) included.

What runs is the real code path of ``quadii fly --sim --lockstep``:

* the vehicle: ``python -m quadii.cli sim --connect udpin:127.0.0.1:PORT --lockstep
  --scenario configs/scenarios/paper-case1-realistic.yaml --stop-with-parent`` as a
  **child process** (a fresh one per flight), so vehicle and ground use both cores;
* the ground, in this process: ``FlightDirector`` + ``GroundRunner`` over
  ``open_transport("udpout:127.0.0.1:PORT")`` with ``configs/ground.yaml``, the
  ``paper-case1`` trajectory (two sinusoids) and ``trajectory_duration_s = --duration``;
  with or without the MCAP flight log (``open_flight_recorder`` into a temp dir).

For comparison the same flight also runs with the vehicle in a **thread** of this
process (``SimulatedWorld`` + ``SimAutopilot`` + ``SimVehicleRunner(lockstep=True)``
behind ``udpin:127.0.0.1:0``, as ``tests/mavlink_harness.py`` does): one process, one GIL,
so the two halves of a lockstep cycle cannot overlap there (the vehicle's pipeline and its
deferred second datagram, :mod:`quadii.simvehicle.runner`, only pay off between processes).

Variants run interleaved (round r runs every variant once, in rotating order), so a
burst of load on the shared machine hits them alike. Printed per variant:

* ``sim s``: vehicle seconds of the trajectory phase, from the director's phase record
  (vehicle time of the ``land`` entry minus that of the ``trajectory`` entry);
* ``wall best`` / ``wall med``: ground wall (monotonic) seconds between the same two
  entries, best and median of ``--repeat`` flights;
* ``RTF best`` / ``RTF med``: sim s / wall s; ``verdict``: PASS when the best-of-N RTF
  reaches 20x (best-of-N: noise on a shared machine only ever slows a run);
* ``ms/cycle``: wall milliseconds per 10 ms telemetry cycle (one LOCAL_POSITION_NED +
  ATTITUDE_QUATERNION datagram, its SET_ATTITUDE_TARGET answer, 10 physics steps) in the
  best run; 20x allows 0.5 ms;
* ``gnd CPU`` / ``veh CPU``: CPU time (user + sys) of the ground and of the vehicle per
  wall second of the trajectory phase, in the best run, in % of one core. Ground: this
  process's ``getrusage`` (it includes the log writer thread); in the thread variant the
  vehicle thread's CPU (``/proc/self/task/TID/stat``) is subtracted and shown as ``veh``.
  Child vehicle: ``/proc/PID/stat`` (10 ms clock ticks). In lockstep the two sides
  mostly take turns, so gnd + veh well below 100 % means time goes to waiting/hand-offs.
  The sys (kernel) part is in brackets; ``writer``: the MCAP log writer thread's own CPU
  (``/proc/self/task/TID/stat``), part of ``gnd``;
* ``all cpus``: busy time of every cpu of the machine over the same span (``/proc/stat``,
  in % of one cpu, so 200 % is both of 2 cpus): what is above gnd + veh is other jobs;
* ``cycles``: control steps in the trajectory phase (expected 100 x sim s);
* ``RMS x/y/z``: measured position minus reference (``FlightDirector.summary()``, from
  10 s into the trajectory phase), to show every variant flew the same flight;
* ``log MB`` / ``drops``: size of the MCAP file and messages the log writer dropped;
* ``gnd path`` / ``veh path``: where a cycle's wall time goes, medians over the trajectory
  phase of the best flight, in microseconds, timed on the ground's transport
  (:class:`RelayProbe`): ``gnd`` from the return of the ``recv`` that brought a
  LOCAL_POSITION_NED to the return of the ``send`` of the SET_ATTITUDE_TARGET answering it
  (decode, controller, encode; the lockstep's ground half), ``veh`` from there to the return
  of the next such ``recv`` (the vehicle's half: its decode, 10 physics steps, telemetry,
  encode, plus both hand-offs through the kernel). ``gnd cpu``: the ground main thread's CPU
  time over its half (``time.thread_time``), so ``gnd path - gnd cpu`` is time it was ready
  but not running (another job had the cpu).

Like ``quadii fly``, the ground runs with the objects built before the flight frozen out of
the garbage collector's way (``gc.collect(); gc.freeze()``); ``quadii sim`` does the same.

When a child-process variant misses 20x (``--profile auto``, the default), one more
flight of it is profiled: cProfile on the ground (this process, main thread only, enabled
from the ``trajectory`` phase event to the ``land`` event; the log writer thread is not
in it) and on the child (``python -m cProfile -o FILE -m quadii.cli sim ...``, the whole
child process life: its idle waits before lockstep engages and after the flight are in the
``poll`` rows). The tables list the top functions by own time and the own time summed per
source file, as % of the profile's total and microseconds per control cycle (profiler
overhead inflates the absolute numbers; the shares are what to read).
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import gc
import json
import logging
import math
import os
import platform
import pstats
import resource
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from a checkout without `pip install -e .`
    sys.path.insert(0, str(REPO))

from link.transport import Transport, open_transport  # noqa: E402
from quadii.control.gains import load_controller_config  # noqa: E402
from quadii.ground.config import GroundConfig, load_ground_config  # noqa: E402
from quadii.ground.flight import FlightDirector, FlightEvent  # noqa: E402
from quadii.ground.flight_recorder import FlightRecorder, open_flight_recorder  # noqa: E402
from quadii.ground.runner import GroundRunner  # noqa: E402
from quadii.model.params import load_vehicle  # noqa: E402
from quadii.sim.scenario import load_scenario  # noqa: E402
from quadii.sim.world import SimulatedWorld  # noqa: E402
from quadii.simvehicle.autopilot import SimAutopilot  # noqa: E402
from quadii.simvehicle.runner import SimVehicleRunner  # noqa: E402
from quadii.trajectory import named_trajectory  # noqa: E402

CONFIGS = REPO / "configs"
SCENARIO = CONFIGS / "scenarios" / "paper-case1-realistic.yaml"
VEHICLE = CONFIGS / "vehicles" / "paper-table1.yaml"
CONTROLLER = CONFIGS / "controllers" / "paper-section5.yaml"
GROUND_YAML = CONFIGS / "ground.yaml"
TRAJECTORY = "paper-case1"
TARGET_RTF = 20.0
TELEMETRY_HZ = 100.0
#: wall ms one 10 ms telemetry cycle may take at the target
BUDGET_MS_PER_CYCLE = 1000.0 / TELEMETRY_HZ / TARGET_RTF
SCORE_AFTER_S = 10.0
#: what the vehicle's heartbeat supervisor logs when the ground's 1 Hz (wall) HEARTBEAT has not come
#: for 3 s of *simulated* time, which lockstep at > 3x real time makes routine (counted, not shown)
GCS_LOST = "peer 255/190 lost"
CLK_TCK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100

#: (name, vehicle in a child process, MCAP log on)
VARIANTS: tuple[tuple[str, bool, bool], ...] = (
    ("child process, no log", True, False),
    ("child process, MCAP log", True, True),
    ("thread, no log", False, False),
    ("thread, MCAP log", False, True),
)


# --------------------------------------------------------------------------------------
# CPU clocks
# --------------------------------------------------------------------------------------
def proc_cpu_s(stat_path: str) -> tuple[float, float] | None:
    """(user, sys) CPU seconds from a Linux ``/proc/.../stat`` file (None where unavailable)."""
    try:
        with open(stat_path) as f:
            text = f.read()
    except OSError:
        return None
    rest = text.rsplit(")", 1)[1].split()    # fields from 3 (state) on; utime = 14, stime = 15
    return int(rest[11]) / CLK_TCK, int(rest[12]) / CLK_TCK


def self_cpu_s() -> tuple[float, float]:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime, ru.ru_stime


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


def writer_thread_cpu_s() -> float | None:
    """CPU seconds of this process's MCAP log writer thread (named ``flightlog:...``), None if none."""
    for th in threading.enumerate():
        if th.name.startswith("flightlog:") and th.native_id is not None:
            got = proc_cpu_s(f"/proc/self/task/{th.native_id}/stat")
            return sum(got) if got is not None else None
    return None


@dataclass
class Snapshot:
    wall: float
    process_cpu: tuple[float, float]
    vehicle_cpu: tuple[float, float] | None
    writer_cpu: float | None
    machine: tuple[int, int, int] | None


# --------------------------------------------------------------------------------------
# the vehicle: child process or thread
# --------------------------------------------------------------------------------------
def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@dataclass
class Vehicle:
    """Where the ground connects, and how to read the vehicle's CPU clock."""

    connection: str
    cpu: Callable[[], tuple[float, float] | None]
    #: the vehicle thread's lockstep counters (thread variant only)
    runner: SimVehicleRunner | None = None
    #: the child's last stdout line (its setpoint counters), filled in on exit
    report: list[str] = field(default_factory=list)
    #: the vehicle's "peer 255/190 lost" warnings (its GCS heartbeat check, see GCS_LOST)
    gcs_lost: list[int] = field(default_factory=list)


@contextlib.contextmanager
def child_vehicle(scenario: Path, *, lockstep: bool = True, speed: float = 1.0,
                  profile_to: Path | None = None) -> Iterator[Vehicle]:
    """``quadii sim`` as a child process on a free UDP port; stopped with SIGINT on exit."""
    port = free_udp_port()
    cmd = [sys.executable]
    if profile_to is not None:
        cmd += ["-m", "cProfile", "-o", str(profile_to)]
    cmd += ["-m", "quadii.cli", "sim", "--connect", f"udpin:127.0.0.1:{port}", "--scenario", str(scenario),
            "--stop-with-parent"]
    cmd += ["--lockstep"] if lockstep else ["--speed", f"{speed:g}"]
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    out = tempfile.TemporaryFile(mode="w+")  # noqa: SIM115 (closed in the finally below)
    err = tempfile.TemporaryFile(mode="w+")  # noqa: SIM115
    # its own session, as quadii fly does: a Ctrl-C of the benchmark stops the ground first
    child = subprocess.Popen(cmd, stdout=out, stderr=err, cwd=REPO, env=env, start_new_session=True)
    vehicle = Vehicle(f"udpout:127.0.0.1:{port}", lambda: proc_cpu_s(f"/proc/{child.pid}/stat"))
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
        yield vehicle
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
        vehicle.report[:] = lines[-1:]
        err.seek(0)
        vehicle.gcs_lost[:] = [err.read().count(GCS_LOST)]
        out.close()
        err.close()


class CountLost(logging.Filter):
    """Counts (and hides) the vehicle thread's GCS-lost warnings of ``link.heartbeat``."""

    def __init__(self) -> None:
        super().__init__()
        self.count = 0

    def filter(self, record: logging.LogRecord) -> bool:
        if GCS_LOST in record.getMessage():
            self.count += 1
            return False
        return True


@contextlib.contextmanager
def thread_vehicle(scenario: Path) -> Iterator[Vehicle]:
    """The vehicle in a thread of this process behind ``udpin:127.0.0.1:0`` (like tests/mavlink_harness.py)."""
    transport = open_transport("udpin:127.0.0.1:0")
    port = transport.local_address[1]  # type: ignore[attr-defined]
    world = SimulatedWorld(load_scenario(scenario))
    runner = SimVehicleRunner(transport, SimAutopilot(world), lockstep=True)
    stop = threading.Event()
    errors: list[BaseException] = []

    def body() -> None:
        try:
            runner.run(stop=stop)
        except BaseException as e:  # reported after the flight
            errors.append(e)

    th = threading.Thread(target=body, name="sim-vehicle", daemon=True)
    th.start()
    vehicle = Vehicle(f"udpout:127.0.0.1:{port}",
                      lambda: proc_cpu_s(f"/proc/self/task/{th.native_id}/stat"), runner=runner)
    lost = CountLost()
    hb_log = logging.getLogger("link.heartbeat")
    hb_log.addFilter(lost)
    try:
        yield vehicle
    finally:
        stop.set()
        th.join(timeout=5)
        transport.close()
        hb_log.removeFilter(lost)
        vehicle.gcs_lost[:] = [lost.count]
        if errors:
            raise RuntimeError(f"the vehicle thread failed: {errors[0]!r}")


# --------------------------------------------------------------------------------------
# the lockstep relay, timed on the ground's transport
# --------------------------------------------------------------------------------------
MSG_LOCAL_POSITION_NED = 32
MSG_SET_ATTITUDE_TARGET = 82


def frame_ids(data: bytes) -> Iterator[int]:
    """Message ids of the whole MAVLink 2 frames in one datagram (walked by their lengths, no CRC check)."""
    pos, n = 0, len(data)
    while pos + 10 <= n and data[pos] == 0xFD:
        yield data[pos + 7] | data[pos + 8] << 8 | data[pos + 9] << 16
        pos += 12 + data[pos + 1] + (13 if data[pos + 2] & 1 else 0)


class RelayProbe:
    """Times the two halves of each lockstep cycle on the ground's transport (see the module docstring).

    Wraps the transport's ``send`` and ``recv`` (instance attributes shadowing the methods): about
    a microsecond per call, on the ground's own half only. Samples are kept only while ``active``.
    """

    def __init__(self, transport: Transport) -> None:
        self.active = False
        self.ground_us: list[float] = []
        self.ground_cpu_us: list[float] = []
        self.vehicle_us: list[float] = []
        self._position_at: tuple[int, int] | None = None     # (perf ns, thread cpu ns) of its arrival
        self._answered_at: int | None = None                 # perf ns the answer left
        self._recv, self._send = transport.recv, transport.send
        setattr(transport, "recv", self.recv)   # noqa: B010 (an instance attribute, not the class's)
        setattr(transport, "send", self.send)   # noqa: B010

    def recv(self, timeout: float = 0.0) -> bytes:
        data = self._recv(timeout)
        if data and MSG_LOCAL_POSITION_NED in frame_ids(data):
            now = time.perf_counter_ns()
            if self.active and self._answered_at is not None:
                self.vehicle_us.append((now - self._answered_at) / 1e3)
            self._position_at, self._answered_at = (now, time.thread_time_ns()), None
        return data

    def send(self, data: bytes) -> None:
        self._send(data)
        if self._position_at is not None and MSG_SET_ATTITUDE_TARGET in frame_ids(data):
            now = time.perf_counter_ns()
            if self.active:
                self.ground_us.append((now - self._position_at[0]) / 1e3)
                self.ground_cpu_us.append((time.thread_time_ns() - self._position_at[1]) / 1e3)
            self._position_at, self._answered_at = None, now

    @staticmethod
    def median(values: list[float]) -> float | None:
        return statistics.median(values) if values else None


# --------------------------------------------------------------------------------------
# one flight
# --------------------------------------------------------------------------------------
@dataclass
class Flight:
    variant: str
    outcome: str
    sim_s: float
    wall_s: float
    cycles: int
    ground_cpu_pct: float | None
    ground_sys_pct: float | None
    writer_cpu_pct: float | None
    vehicle_cpu_pct: float | None
    vehicle_sys_pct: float | None
    machine_busy_pct: float | None
    rms_m: list[float]
    log_bytes: int | None
    log_dropped: int | None
    lockstep_waits: int | None
    lockstep_timeouts: int | None
    vehicle_report: str
    gcs_lost: int | None
    #: medians of the relay halves, us (RelayProbe)
    ground_path_us: float | None = None
    ground_path_cpu_us: float | None = None
    vehicle_path_us: float | None = None

    @property
    def rtf(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else math.nan

    @property
    def ms_per_cycle(self) -> float:
        return 1000.0 * self.wall_s / self.cycles if self.cycles else math.nan

    def as_dict(self) -> dict[str, Any]:
        return {"variant": self.variant, "outcome": self.outcome, "sim_s": self.sim_s, "wall_s": self.wall_s,
                "rtf": self.rtf, "cycles": self.cycles, "ms_per_cycle": self.ms_per_cycle,
                "ground_cpu_pct": self.ground_cpu_pct, "ground_sys_pct": self.ground_sys_pct,
                "log_writer_cpu_pct": self.writer_cpu_pct,
                "vehicle_cpu_pct": self.vehicle_cpu_pct, "vehicle_sys_pct": self.vehicle_sys_pct,
                "machine_busy_pct": self.machine_busy_pct,
                "rms_error_m": self.rms_m, "log_bytes": self.log_bytes, "log_dropped": self.log_dropped,
                "lockstep_waits": self.lockstep_waits, "lockstep_timeouts": self.lockstep_timeouts,
                "vehicle_report": self.vehicle_report, "vehicle_gcs_lost_warnings": self.gcs_lost,
                "ground_path_us": self.ground_path_us, "ground_path_cpu_us": self.ground_path_cpu_us,
                "vehicle_path_us": self.vehicle_path_us}


def trajectory_span(director: FlightDirector) -> tuple[float, float]:
    """(vehicle s, wall s) from the ``trajectory`` phase entry to the next ``land`` entry; NaN if missing."""
    phases = director.record.phases
    start = next((k for k, p in enumerate(phases) if p[0] == "trajectory"), None)
    if start is None:
        return math.nan, math.nan
    end = next((k for k in range(start + 1, len(phases)) if phases[k][0] == "land"), None)
    if end is None:
        return math.nan, math.nan
    _, w0, v0 = phases[start]
    _, w1, v1 = phases[end]
    if v0 is None or v1 is None:
        return math.nan, math.nan
    return v1 - v0, w1 - w0


def make_director(duration: float) -> tuple[FlightDirector, Any, Any]:
    config = load_ground_config(GROUND_YAML) if GROUND_YAML.exists() else GroundConfig()
    config = replace(config, trajectory_duration_s=duration, telemetry_hz=TELEMETRY_HZ)
    nominal = load_vehicle(VEHICLE)
    controller = load_controller_config(CONTROLLER)
    director = FlightDirector(config, nominal, controller, named_trajectory(TRAJECTORY))
    director.flight_duration_s = duration
    director.mb_true = load_scenario(SCENARIO).true.mass_over_thrust
    return director, nominal, controller


def fly_once(variant: str, in_child: bool, logged: bool, duration: float, log_dir: Path,
             ground_profile: cProfile.Profile | None = None, child_profile: Path | None = None) -> Flight:
    director, nominal, controller = make_director(duration)
    snaps: dict[str, Snapshot] = {}
    vehicle_box: list[Vehicle] = []
    probe_box: list[RelayProbe] = []

    def snapshot(name: str) -> None:
        veh = vehicle_box[0].cpu() if vehicle_box else None
        snaps[name] = Snapshot(time.perf_counter(), self_cpu_s(), veh, writer_thread_cpu_s(), machine_ticks())

    def on_event(ev: FlightEvent) -> None:
        if ev.kind != "phase":
            return
        name = ev.text.partition(":")[0]
        if name == "trajectory" and "start" not in snaps:
            snapshot("start")
            for probe in probe_box:
                probe.active = True
            if ground_profile is not None:
                ground_profile.enable()
        elif name == "land" and "start" in snaps and "end" not in snaps:
            if ground_profile is not None:
                ground_profile.disable()
            for probe in probe_box:
                probe.active = False
            snapshot("end")

    vehicle_cm = child_vehicle(SCENARIO, lockstep=True, profile_to=child_profile) if in_child \
        else thread_vehicle(SCENARIO)
    recorder: FlightRecorder | None = None
    log_path = log_dir / f"bench-{'child' if in_child else 'thread'}.mcap"
    with vehicle_cm as vehicle:
        vehicle_box.append(vehicle)
        transport: Transport = open_transport(vehicle.connection)
        probe_box.append(RelayProbe(transport))
        try:
            if logged:
                recorder = open_flight_recorder(str(log_path), director, nominal, controller,
                                                vehicle.connection, argv=sys.argv)
            runner = GroundRunner(transport, director, recorder=recorder, on_event=on_event)
            # as quadii fly does: what lives for the whole flight out of the collector's way
            gc.collect()
            gc.freeze()
            try:
                outcome = runner.run(max_wall_s=duration + 120.0)
            finally:
                if ground_profile is not None:
                    ground_profile.disable()
                log_bytes = log_dropped = None
                if recorder is not None:
                    stats = recorder.writer.close()
                    log_bytes, log_dropped = int(stats.bytes), int(stats.dropped)
        finally:
            transport.close()
        waits = vehicle.runner.stats.lockstep_waits if vehicle.runner else None
        timeouts = vehicle.runner.stats.lockstep_timeouts if vehicle.runner else None
    gc.unfreeze()           # the next flight builds its own objects (frozen ones are never collected)
    with contextlib.suppress(OSError):
        log_path.unlink()
    sim_s, wall_s = trajectory_span(director)
    gnd = gnd_sys = veh = veh_sys = writer = None
    machine = None
    if "start" in snaps and "end" in snaps:
        a, b = snaps["start"], snaps["end"]
        w = b.wall - a.wall
        pu, ps = b.process_cpu[0] - a.process_cpu[0], b.process_cpu[1] - a.process_cpu[1]
        if a.vehicle_cpu is not None and b.vehicle_cpu is not None and w > 0:
            vu, vs = b.vehicle_cpu[0] - a.vehicle_cpu[0], b.vehicle_cpu[1] - a.vehicle_cpu[1]
            if not in_child:
                pu, ps = pu - vu, ps - vs      # the vehicle thread shares this process's rusage
            veh, veh_sys = 100.0 * (vu + vs) / w, 100.0 * vs / w
        if w > 0:
            gnd, gnd_sys = 100.0 * (pu + ps) / w, 100.0 * ps / w
            if a.writer_cpu is not None and b.writer_cpu is not None:
                writer = 100.0 * (b.writer_cpu - a.writer_cpu) / w
        got = busy_pct(a.machine, b.machine)
        machine = got[0] if got else None
    s = director.summary(score_after_s=SCORE_AFTER_S)
    rms = s["rms_error_m"]
    return Flight(variant, outcome.name.lower(), sim_s, wall_s, director.record.trajectory_steps, gnd, gnd_sys,
                  writer, veh, veh_sys, machine,
                  [float(x) for x in rms] if isinstance(rms, list) else [math.nan] * 3,
                  log_bytes, log_dropped, waits, timeouts, vehicle.report[0] if vehicle.report else "",
                  vehicle.gcs_lost[0] if vehicle.gcs_lost else None,
                  RelayProbe.median(probe_box[0].ground_us), RelayProbe.median(probe_box[0].ground_cpu_us),
                  RelayProbe.median(probe_box[0].vehicle_us))


# --------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------
@dataclass
class Row:
    variant: str
    flights: list[Flight]

    @property
    def ok(self) -> list[Flight]:
        return [f for f in self.flights if math.isfinite(f.rtf)]

    @property
    def best(self) -> Flight | None:
        ok = self.ok
        return max(ok, key=lambda f: f.rtf) if ok else None

    @property
    def rtf_median(self) -> float:
        ok = self.ok
        return statistics.median(f.rtf for f in ok) if ok else math.nan

    @property
    def wall_median(self) -> float:
        ok = self.ok
        return statistics.median(f.wall_s for f in ok) if ok else math.nan

    @property
    def verdict(self) -> str:
        b = self.best
        return "PASS" if b is not None and b.rtf >= TARGET_RTF else "MISS"

    def as_dict(self) -> dict[str, Any]:
        b = self.best
        return {"variant": self.variant, "rtf_best": b.rtf if b else None, "rtf_median": self.rtf_median,
                "wall_best_s": b.wall_s if b else None, "wall_median_s": self.wall_median,
                "target_rtf": TARGET_RTF, "verdict": self.verdict,
                "flights": [f.as_dict() for f in self.flights]}


def _pct(v: float | None, sys_part: float | None) -> str:
    if v is None:
        return "n/a"
    return f"{v:.0f}% ({sys_part:.0f})" if sys_part is not None else f"{v:.0f}%"


def _us(v: float | None, cpu: float | None) -> str:
    if v is None:
        return "n/a"
    return f"{v:.0f} ({cpu:.0f})" if cpu is not None else f"{v:.0f}"


def print_table(rows: list[Row], repeat: int) -> None:
    print(f"lockstep flight over UDP loopback, trajectory phase only; best of {repeat} flights per variant"
          " (shared machine: best-of-N is the speed, the median shows the noise)")
    head = (f"{'variant':<25}{'sim s':>7}{'wall best':>11}{'wall med':>10}{'RTF best':>10}{'RTF med':>9}"
            f"{'target':>8}  {'verdict':<8}{'ms/cycle':>9}{'gnd CPU (sys)':>15}{'writer':>8}{'veh CPU (sys)':>15}"
            f"{'all cpus':>10}{'cycles':>8}{'RMS(cm) x     y     z':>23}{'log MB':>8}{'drops':>7}"
            f"{'gnd path (cpu)':>16}{'veh path':>10}")
    print(head)
    print("-" * len(head))
    for r in rows:
        b = r.best
        if b is None:
            outcomes = ", ".join(f.outcome for f in r.flights)
            print(f"{r.variant:<25} no complete trajectory phase (outcomes: {outcomes})")
            continue
        rms = " ".join(f"{100 * x:5.2f}" for x in b.rms_m)
        mb = f"{b.log_bytes / 1e6:.1f}" if b.log_bytes is not None else "-"
        drops = str(b.log_dropped) if b.log_dropped is not None else "-"
        logged = b.log_bytes is not None
        print(f"{r.variant:<25}{b.sim_s:>7.1f}{b.wall_s:>10.3f}s{r.wall_median:>9.3f}s{b.rtf:>9.1f}x"
              f"{r.rtf_median:>8.1f}x{'>=' + f'{TARGET_RTF:.0f}x':>8}  {r.verdict:<8}{b.ms_per_cycle:>9.3f}"
              f"{_pct(b.ground_cpu_pct, b.ground_sys_pct):>15}{_pct(b.writer_cpu_pct, None) if logged else '-':>8}"
              f"{_pct(b.vehicle_cpu_pct, b.vehicle_sys_pct):>15}{_pct(b.machine_busy_pct, None):>10}"
              f"{b.cycles:>8}{rms:>23}{mb:>8}{drops:>7}{_us(b.ground_path_us, b.ground_path_cpu_us):>16}"
              f"{_us(b.vehicle_path_us, None):>10}")
    print(f"(ms/cycle: wall per 10 ms telemetry cycle, budget {BUDGET_MS_PER_CYCLE:.2f} ms at {TARGET_RTF:g}x;"
          " CPU: user+sys in % of one core per wall second of the trajectory phase, the sys part in brackets;"
          " ground incl. the log writer thread, whose own share is 'writer'; all cpus: every process on the machine"
          f" (/proc/stat, of one cpu: {os.cpu_count()} cpus = {100 * (os.cpu_count() or 1)}%), gnd + veh + other"
          " jobs; columns after 'verdict' are from the best flight; gnd/veh path: median us of the ground's and the"
          " vehicle's half of a lockstep cycle, as the ground's transport sees it, the ground's CPU in brackets)")
    for r in rows:
        b = r.best
        if b is None:
            continue
        bad = [f for f in r.flights if f.outcome != "completed"]
        notes = []
        if bad:
            notes.append("outcomes " + ", ".join(f.outcome for f in r.flights))
        if b.lockstep_timeouts is not None:
            notes.append(f"lockstep waits {b.lockstep_waits}, timeouts {b.lockstep_timeouts}")
        if b.vehicle_report:
            notes.append(b.vehicle_report.replace("quadii sim: ", "vehicle: "))
        if b.gcs_lost:
            notes.append(f"vehicle logged '{GCS_LOST}' {b.gcs_lost}x")
        need = b.ms_per_cycle - BUDGET_MS_PER_CYCLE
        verdict = (f"MISS by {TARGET_RTF / b.rtf:.2f}x ({need:.3f} ms per cycle over)" if r.verdict == "MISS"
                   else f"PASS ({-need:.3f} ms per cycle to spare)")
        print(f"  {r.variant}: {verdict}" + (f"; {'; '.join(notes)}" if notes else ""))
    print()


# --------------------------------------------------------------------------------------
# profile
# --------------------------------------------------------------------------------------
def _where(key: tuple[str, int, str]) -> str:
    file, line, func = key
    if file == "~":
        return func
    try:
        rel = str(Path(file).resolve().relative_to(REPO))
    except ValueError:
        parts = Path(file).parts
        rel = "/".join(parts[-2:]) if len(parts) >= 2 else file
    return f"{rel}:{line}({func})"


def _file(key: tuple[str, int, str]) -> str:
    file, _, func = key
    if file == "~":
        return f"builtin {func}"
    try:
        return str(Path(file).resolve().relative_to(REPO))
    except ValueError:
        parts = Path(file).parts
        if "site-packages" in parts:
            i = parts.index("site-packages")
            return "/".join(parts[i + 1:])
        return "/".join(parts[-2:])


def profile_tables(stats: pstats.Stats, cycles: int, top: int) -> dict[str, Any]:
    raw: dict[tuple[str, int, str], tuple[int, int, float, float, Any]] = stats.stats  # type: ignore[attr-defined]
    total = sum(v[2] for v in raw.values())
    funcs = sorted(raw.items(), key=lambda kv: kv[1][2], reverse=True)[:top]
    by_file: dict[str, float] = {}
    for key, v in raw.items():
        by_file[_file(key)] = by_file.get(_file(key), 0.0) + v[2]
    files = sorted(by_file.items(), key=lambda kv: kv[1], reverse=True)[:top]
    n = max(1, cycles)
    return {
        "total_s": total, "cycles": cycles,
        "functions": [{"where": _where(k), "ncalls": v[1], "tottime_s": v[2], "cumtime_s": v[3],
                       "pct": 100.0 * v[2] / total if total else 0.0, "us_per_cycle": 1e6 * v[2] / n}
                      for k, v in funcs],
        "files": [{"file": f, "tottime_s": t, "pct": 100.0 * t / total if total else 0.0,
                   "us_per_cycle": 1e6 * t / n} for f, t in files],
    }


def print_profile(title: str, prof: dict[str, Any]) -> None:
    print(f"{title}: {prof['total_s']:.2f} s of own time in the profile, {prof['cycles']} control cycles")
    head = f"  {'own time per source file':<64}{'%':>7}{'us/cycle':>10}"
    print(head)
    for f in prof["files"]:
        print(f"  {f['file'][:64]:<64}{f['pct']:>6.1f}%{f['us_per_cycle']:>10.1f}")
    head = f"  {'top functions by own time':<86}{'calls':>9}{'calls/cycle':>12}{'%':>7}{'us/cycle':>10}{'cum s':>8}"
    print(head)
    n = max(1, prof["cycles"])
    for f in prof["functions"]:
        print(f"  {f['where'][:86]:<86}{f['ncalls']:>9}{f['ncalls'] / n:>12.2f}{f['pct']:>6.1f}%"
              f"{f['us_per_cycle']:>10.1f}{f['cumtime_s']:>8.2f}")
    print("  (calls/cycle well below 1: start-up work such as imports, not the trajectory phase)")
    print()


def run_profile(variant: str, logged: bool, duration: float, log_dir: Path, top: int) -> dict[str, Any]:
    gp = cProfile.Profile()
    child_out = log_dir / "vehicle.prof"
    flight = fly_once(variant + " (profiled)", True, logged, duration, log_dir, ground_profile=gp,
                      child_profile=child_out)
    out: dict[str, Any] = {"variant": variant, "flight": flight.as_dict()}
    print(f"profile of one '{variant}' flight: RTF {flight.rtf:.1f}x under the profilers "
          f"({flight.ms_per_cycle:.3f} ms per cycle)")
    print()
    gstats = pstats.Stats(gp)
    out["ground"] = profile_tables(gstats, flight.cycles, top)
    print_profile("[ground] cProfile of the main thread, trajectory phase only", out["ground"])
    if child_out.exists():
        cstats = pstats.Stats(str(child_out))
        out["vehicle"] = profile_tables(cstats, flight.cycles, top)
        print_profile("[vehicle] cProfile of the child process, its whole life (incl. idle waits"
                      " before and after lockstep)", out["vehicle"])
        child_out.unlink()
    else:
        print("[vehicle] no profile written by the child")
        print()
    return out


# --------------------------------------------------------------------------------------
def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--duration", type=float, default=30.0,
                    help="vehicle seconds of the trajectory phase (default 30)")
    ap.add_argument("--repeat", type=int, default=3, help="flights per variant (best and median, default 3)")
    ap.add_argument("--profile", choices=("auto", "always", "never"), default="auto",
                    help="profile one child-process flight: when it misses the target (auto), always, never")
    ap.add_argument("--profile-top", type=int, default=15, help="rows of the profile tables")
    ap.add_argument("--json", metavar="PATH", help="also write the numbers to this JSON file")
    args = ap.parse_args(argv)
    if not args.duration > 0 or args.repeat < 1:
        ap.error("--duration must be > 0 and --repeat >= 1")

    load0 = os.getloadavg()
    started = time.perf_counter()
    print(f"quadii lockstep MAVLink benchmark: python {platform.python_version()}, {os.cpu_count()} cpus, "
          f"load average {load0[0]:.2f} at start; scenario {SCENARIO.name}, trajectory {TRAJECTORY}, "
          f"{args.duration:g} s, {TELEMETRY_HZ:g} Hz telemetry, 1 kHz physics")
    print()
    rows = [Row(name, []) for name, _, _ in VARIANTS]
    with tempfile.TemporaryDirectory(prefix="bench_mavlink-") as tmp:
        log_dir = Path(tmp)
        for r in range(args.repeat):
            order = list(range(len(VARIANTS)))
            order = order[r % len(order):] + order[:r % len(order)]
            for i in order:
                name, in_child, logged = VARIANTS[i]
                f = fly_once(name, in_child, logged, args.duration, log_dir)
                rows[i].flights.append(f)
                print(f"  round {r + 1}/{args.repeat} {name:<25} {f.outcome:<10} RTF {f.rtf:6.1f}x "
                      f"({f.sim_s:.1f} sim s in {f.wall_s:.3f} wall s)", flush=True)
        print()
        print_table(rows, args.repeat)

        profile: dict[str, Any] | None = None
        child_rows = [(rows[i], VARIANTS[i]) for i in range(len(VARIANTS)) if VARIANTS[i][1]]
        missed = [(row, v) for row, v in child_rows if row.verdict == "MISS"]
        if args.profile == "always" or (args.profile == "auto" and missed):
            _row, (name, _, logged) = (missed or child_rows)[-1]      # the logged one when both miss
            profile = run_profile(name, logged, args.duration, log_dir, args.profile_top)

    load1 = os.getloadavg()
    total = time.perf_counter() - started
    print(f"done in {total:.0f} s; load average {load1[0]:.2f} at the end "
          f"(above ~1 another job shared the {os.cpu_count()} cpus: trust the best-of-N columns)")
    if args.json:
        out = {"benchmark": "bench_mavlink", "python": platform.python_version(), "cpus": os.cpu_count(),
               "loadavg_start": load0[0], "loadavg_end": load1[0], "duration_s": args.duration,
               "repeat": args.repeat, "target_rtf": TARGET_RTF, "telemetry_hz": TELEMETRY_HZ,
               "scenario": SCENARIO.name, "trajectory": TRAJECTORY,
               "rows": [r.as_dict() for r in rows], "profile": profile, "total_wall_s": total}
        Path(args.json).write_text(json.dumps(out, indent=2, allow_nan=True) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
