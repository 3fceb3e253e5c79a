"""Fly one faulty-link flight as two processes and say what happened (the degradation matrix's engine).

A flight is the ground as users run it, ``python -m quadii.cli fly --connect udpout:127.0.0.1:PORT
--json --log FILE ...``, against the simulated vehicle of ``quadii sim`` in its own process
(:mod:`tests.fault_vehicle`: the same objects, plus a report of its failsafes in simulated time).
Both talk real MAVLink over UDP on 127.0.0.1. The link faults are injected on the vehicle's
socket (``FaultyTransport`` on the simulated clock, as ``quadii sim --fault`` does), on both
directions unless a case says ``up`` (ground -> vehicle) or ``down`` (vehicle -> ground), and from
``fault_after_arm_s`` simulated seconds after the vehicle armed (so a fault can start in the air, after the preflight
checks that would refuse a bad link on the ground).

:func:`fly` returns a :class:`FlightResult`: exit codes and stderr of both processes (a
traceback on either side is recorded), the ground's JSON summary, the vehicle's report, the
tracking RMS computed from the flight log, when each failsafe fired, and whether the ground
finished before the wall-clock limit (``stalled`` if not: both processes are then killed).

Pure helpers, no assertions: the tests and ``benchmarks/bench_faults.py`` decide what is good.
"""

from __future__ import annotations

import bisect
import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
DEFAULT_SCENARIO = CONFIGS / "scenarios" / "paper-case1-realistic.yaml"
#: the short flight of the tests: the paper's case-1 path scaled down (0.3 m sinusoids at 0.5 m)
SHORT_TRAJECTORY = ("kind: two_sine\namplitude_m: 0.3\nomega_x_radps: 0.5\nomega_y_radps: 0.3\n"
                    "height_m: 0.5\n")


#: faults start this long (simulated s) after arming: ~0.2 s into the trajectory phase of the short flight
FAULT_AFTER_ARM_S = 4.0


@dataclass(frozen=True)
class FaultCase:
    """One row of the matrix.

    Attributes:
        fault: the fault's family ("none", "loss", "latency", ...).
        level: the level as printed ("5 %", "50 ms +- 10", "1 s", ...).
        faults: ``KEY=VALUE`` items of :func:`quadii.fault_config.parse_fault_overrides`.
        lockstep: lockstep simulation (else real time, ``speed`` 1).
        direction: "both", "up" (ground -> vehicle only) or "down" (vehicle -> ground only).
        fault_after_arm_s: the faults apply from this many simulated s after the vehicle armed (cut
            times count from there); None: from the start (the preflight checks see them).
        expect: the expected outcome: "completed", "failsafe_landed" or "preflight_failed".
        expect_side: for "failsafe_landed": whose failsafe must fire: "vehicle", "ground" or "both".
        faults_up: more faults on the ground -> vehicle direction only, over ``faults`` (an
            asymmetric link: e.g. ``faults`` the downlink's delay, ``faults_up`` the uplink's).
    """

    fault: str
    level: str
    faults: tuple[str, ...] = ()
    lockstep: bool = False
    direction: str = "both"
    fault_after_arm_s: float | None = FAULT_AFTER_ARM_S
    expect: str = "completed"
    expect_side: str = ""
    faults_up: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        pace = "lockstep" if self.lockstep else "realtime"
        side = "" if self.direction == "both" else f"-{self.direction}"
        level = re.sub(r"[^0-9A-Za-z]+", "_", self.level).strip("_")
        return f"{self.fault}-{level}{side}-{pace}"


@dataclass
class FlightResult:
    """What one flight did (times: ``t_*`` vehicle/simulated s, ``wall_*`` wall s)."""

    case: FaultCase
    ground_code: int | None
    vehicle_code: int | None
    ground_stderr: str
    vehicle_stderr: str
    summary: dict[str, Any]
    vehicle: dict[str, Any]
    wall_s: float
    stalled: bool
    rms_cm: float = math.nan
    rms_axes_cm: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    max_cm: float = math.nan
    scored_samples: int = 0
    trajectory_t0: float | None = None
    #: ground failsafes: (kind, vehicle t when fired, wall s of silence before it (stale only) or nan)
    ground_failsafes: list[tuple[str, float | None, float]] = field(default_factory=list)
    #: vehicle failsafes: (simulated t, text)
    vehicle_failsafes: list[tuple[float, str]] = field(default_factory=list)
    log_clean: bool = False
    log_dropped: int = 0
    #: the ground's phases from the log: (phase, vehicle t when entered)
    phases: list[tuple[str, float | None]] = field(default_factory=list)
    log_path: Path | None = None
    #: flown a second time because the first one's clean-link preflight failed (machine load)
    retried: bool = False
    #: the largest delay-estimator horizon of the trajectory phase, s (nan: none logged)
    max_horizon_s: float = math.nan

    @property
    def ground_traceback(self) -> bool:
        return "Traceback" in self.ground_stderr

    @property
    def vehicle_traceback(self) -> bool:
        return "Traceback" in self.vehicle_stderr

    @property
    def outcome(self) -> str:
        return str(self.summary.get("outcome")) if self.summary else "no summary"

    @property
    def vehicle_disarmed_on_ground(self) -> bool:
        return bool(self.vehicle) and self.vehicle.get("armed") is False and self.vehicle.get("landed") is True


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _stop(proc: subprocess.Popen[str], grace_s: float = 5.0) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def fly(case: FaultCase, workdir: Path, *, duration_s: float = 8.0, score_after_s: float = 3.0,
        trajectory: str | None = None, scenario: Path = DEFAULT_SCENARIO, max_wall_s: float = 120.0,
        extra_ground_args: tuple[str, ...] = (), monitor: Callable[[int, int], None] | None = None,
        monitor_every_s: float = 5.0) -> FlightResult:
    """Fly ``case`` (see the module docstring); files go to ``workdir``.

    Args:
        case: the row.
        workdir: where the trajectory file, the log and the processes' stderr go.
        duration_s: the trajectory phase, vehicle s (``quadii fly --duration``).
        score_after_s: RMS counted from this long into the trajectory phase, vehicle s.
        trajectory: a trajectory name or file (default: :data:`SHORT_TRAJECTORY`).
        scenario: the simulated world.
        max_wall_s: the ground's ``--max-time``; the flight counts as stalled when the ground
            has not exited 60 s after it.
        extra_ground_args: more ``quadii fly`` arguments.
        monitor: called as ``monitor(vehicle_pid, ground_pid)`` every ``monitor_every_s`` wall s
            while the ground runs (the soak benchmark samples memory with it).
    """
    workdir.mkdir(parents=True, exist_ok=True)
    if trajectory is None:
        traj_file = workdir / "trajectory.yaml"
        traj_file.write_text(SHORT_TRAJECTORY)
        trajectory = str(traj_file)
    log = workdir / "flight.mcap"
    log.unlink(missing_ok=True)         # quadii fly refuses to overwrite a log
    port = free_udp_port()
    veh_cmd = [sys.executable, "-m", "tests.fault_vehicle", "--connect", f"udpin:127.0.0.1:{port}",
               "--scenario", str(scenario), "--direction", case.direction]
    veh_cmd += ["--lockstep"] if case.lockstep else ["--speed", "1"]
    if case.fault_after_arm_s is not None:
        veh_cmd += ["--fault-after-arm", f"{case.fault_after_arm_s:g}"]
    for item in case.faults:
        veh_cmd += ["--fault", item]
    for item in case.faults_up:
        veh_cmd += ["--fault-up", item]
    ground_cmd = [sys.executable, "-m", "quadii.cli", "fly", "--connect", f"udpout:127.0.0.1:{port}", "--json",
                  "--quiet", "--log", str(log), "--trajectory", trajectory, "--duration", f"{duration_s:g}",
                  "--max-time", f"{max_wall_s:g}", *extra_ground_args]
    veh_err = (workdir / "vehicle.stderr").open("w+")
    gnd_err = (workdir / "ground.stderr").open("w+")
    t0 = time.monotonic()
    vehicle = subprocess.Popen(veh_cmd, cwd=ROOT, env=_env(), stdout=subprocess.PIPE, stderr=veh_err, text=True)
    ground: subprocess.Popen[str] | None = None
    stalled = False
    try:
        assert vehicle.stdout is not None
        ready = vehicle.stdout.readline()         # "READY": its socket is bound
        if ready.strip() == "READY":
            ground = subprocess.Popen(ground_cmd, cwd=ROOT, env=_env(), stdout=subprocess.PIPE, stderr=gnd_err,
                                      text=True)
            deadline = time.monotonic() + max_wall_s + 60.0
            while monitor is not None and ground.poll() is None and time.monotonic() < deadline:
                monitor(vehicle.pid, ground.pid)     # the ground prints only at its end: no pipe to drain
                time.sleep(monitor_every_s)
            try:
                ground_out, _ = ground.communicate(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                stalled = True
                ground.kill()
                ground_out, _ = ground.communicate()
        else:
            ground_out = ""
        wall = time.monotonic() - t0
        _stop(vehicle)
        vehicle_out = vehicle.stdout.read()
    finally:
        if ground is not None and ground.poll() is None:
            ground.kill()
            ground.wait()
        if vehicle.poll() is None:
            vehicle.kill()
            vehicle.wait()
    veh_err.seek(0)
    gnd_err.seek(0)
    result = FlightResult(case=case, ground_code=ground.returncode if ground is not None else None,
                          vehicle_code=vehicle.returncode, ground_stderr=gnd_err.read(),
                          vehicle_stderr=veh_err.read(), summary=_last_json(ground_out),
                          vehicle=_last_json(vehicle_out), wall_s=wall, stalled=stalled)
    veh_err.close()
    gnd_err.close()
    result.vehicle_failsafes = [(float(t), str(text)) for t, text in result.vehicle.get("events", [])
                                if "Failsafe" in text]
    if log.exists():
        result.log_path = log
        _score_log(result, log, score_after_s)
    return result


def _last_json(text: str) -> dict[str, Any]:
    for line in reversed(text.strip().splitlines()):
        if line.startswith("{"):
            try:
                value = json.loads(line)
            except ValueError:
                return {}
            return value if isinstance(value, dict) else {}
    return {}


def _score_log(result: FlightResult, log: Path, score_after_s: float) -> None:
    """RMS of the 3-D position error in the trajectory phase, failsafe timing, log health."""
    from quadii.flightlog import read_log

    data = read_log(log, topics=["/vehicle/local_position", "/ground/reference", "/ground/phase",
                                 "/ground/failsafe", "/ground/log_stats"])
    result.log_clean = data.clean
    stats = data.payloads("/ground/log_stats")
    result.log_dropped = int(stats[-1]["dropped"]) if stats else 0
    phases = data.payloads("/ground/phase")
    t_traj = next((p["t_s"] for p in phases if p["phase"] == "trajectory"), None)
    t_end = next((p["t_s"] for p in phases if t_traj is not None and p["phase"] != "trajectory"
                  and p["t_s"] is not None and p["t_s"] >= t_traj), math.inf)
    result.trajectory_t0 = t_traj
    result.phases = [(str(p["phase"]), p["t_s"]) for p in phases]
    positions = {p["t_s"]: p["position_m"] for p in data.payloads("/vehicle/local_position")}
    times = sorted(positions)
    errs: list[tuple[float, float, float]] = []
    horizons: list[float] = []
    if t_traj is not None:
        for ref in data.payloads("/ground/reference"):
            t = ref["t_s"]       # the step's time: the sample's, or later with the state predictor
            if t_traj <= t < t_end and isinstance(ref.get("horizon_s"), float):
                horizons.append(ref["horizon_s"])
            if t_traj + score_after_s <= t < t_end:
                p = _position_at(positions, times, t)
                if p is not None:
                    r = ref["position_m"]
                    errs.append((p[0] - r[0], p[1] - r[1], p[2] - r[2]))
    if horizons:
        result.max_horizon_s = max(horizons)
    if errs:
        n = len(errs)
        axes = tuple(100.0 * math.sqrt(sum(e[i] ** 2 for e in errs) / n) for i in range(3))
        result.rms_axes_cm = (axes[0], axes[1], axes[2])
        result.rms_cm = math.sqrt(sum(a * a for a in axes))
        result.max_cm = 100.0 * max(math.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2) for e in errs)
        result.scored_samples = n
    pos_times = data.log_times_ns("/vehicle/local_position")
    for log_ns, fs in data.messages.get("/ground/failsafe", []):
        silence = math.nan
        if fs["kind"] == "telemetry_stale":
            before = [t for t in pos_times if t <= log_ns]
            silence = (log_ns - before[-1]) / 1e9 if before else math.nan
        result.ground_failsafes.append((str(fs["kind"]), fs.get("t_s"), silence))


def _position_at(positions: dict[float, Any], times: list[float], t: float) -> tuple[float, float, float] | None:
    """The logged position at vehicle time t: the sample of that time, else linear between the two
    around it (a reference of the state predictor is for a time between samples); None outside."""
    if t in positions:
        p = positions[t]
        return (p[0], p[1], p[2])
    i = bisect.bisect_left(times, t)
    if i == 0 or i >= len(times):
        return None
    t0, t1 = times[i - 1], times[i]
    if t1 - t0 > 0.1:
        return None                 # a gap in the telemetry: no honest position there
    a, b, w = positions[t0], positions[t1], (t - t0) / (t1 - t0)
    return (a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]), a[2] + w * (b[2] - a[2]))


def _load_preflight_failure(result: FlightResult) -> bool:
    """The clean-link preflight failed: the machine could not keep real time (not the fault under test).

    The faults of a case with ``fault_after_arm_s`` start after arming, so its preflight saw a clean
    link; a failed preflight there means the vehicle process fell behind real time.
    """
    return result.case.fault_after_arm_s is not None and result.outcome == "preflight_failed"


def fly_all(cases: list[FaultCase], root: Path, *, max_parallel: int = 5, stagger_s: float = 0.7,
            **kwargs: Any) -> dict[str, FlightResult]:
    """Fly every case, at most ``max_parallel`` at a time, starts ``stagger_s`` wall s apart.

    A case whose clean-link preflight failed (:func:`_load_preflight_failure`) is flown once more;
    ``FlightResult.retried`` says so. Keyword arguments go to :func:`fly`.
    """
    import threading
    from concurrent.futures import ThreadPoolExecutor

    gate = threading.Lock()
    last_start = [0.0]

    def one(case: FaultCase) -> FlightResult:
        for attempt in range(2):
            with gate:                      # no stampede of imports: starts are spread out
                wait = last_start[0] + stagger_s - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                last_start[0] = time.monotonic()
            result = fly(case, root / f"{case.name}-{attempt}", **kwargs)
            result.retried = attempt > 0
            if not _load_preflight_failure(result):
                break
        return result

    with ThreadPoolExecutor(max_parallel) as pool:
        results = list(pool.map(one, cases))
    return {r.case.name: r for r in results}
