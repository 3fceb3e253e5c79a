"""Core speed benchmark of quadii's in-process closed loop, with a rotorpy comparison.

Command (from the repository root)::

    python benchmarks/bench_core.py [--duration 60] [--repeat 3] [--json out.json]
        [--calls 20000] [--rotorpy-repeat 1] [--rotorpy-control-hz 100] [--no-rotorpy]

The default run takes about 80 s on the 2-core machine (rotorpy alone about 55 s).
It prints the tables below (nothing is asserted; the exit code is 0 unless the
benchmark itself breaks) and, with ``--json``, writes the same numbers to a file:

[1] Real-time factor of ``quadii simulate`` on paper case 1 (``paper-case1.yaml``
    and ``paper-case1-realistic.yaml``: 1 kHz physics and attitude loop, 100 Hz
    position loop), through the real code path ``load_scenario`` +
    ``ClosedLoopSim(scenario).run()``: the world's loop compiled by numba
    (:mod:`quadii.sim.kernel`, what runs when numba is installed: it is a dependency).
    A second row per scenario runs the same simulation on the interpreted loop (the same
    functions as plain Python: what runs without numba or with ``QUADII_JIT=0``), in a child
    process of this script with ``QUADII_JIT=0``; the RMS columns of the two rows are identical.
    - ``loop``: ``compiled`` or ``python``;
    - ``sim s``: simulated seconds (``--duration``);
    - ``wall best`` / ``wall med``: wall-clock seconds of ``ClosedLoopSim(...).run()``
      (construction, loop and scoring; the scenario is loaded outside the timer),
      best and median of ``--repeat`` runs;
    - ``RTF best`` / ``RTF med``: sim seconds / wall seconds;
    - ``target`` / ``verdict``: PASS when the best-of-N RTF reaches 50x real time
      (best-of-N, because the machine is shared and noise only ever slows a run);
    - ``RMS x/y/z``: ``SimResult.rms_error_m`` in cm (true position minus
      reference, scored after the scenario's ``score_after_s``).

[2] Cost of one call of each piece from Python, measured with ``time.perf_counter_ns``
    around every single call, on inputs recorded from a short simulation of the
    same scenario (``t`` advances every call so the integrators run; the recorded window is
    replayed in a loop with ``t`` shifted forward each lap). The vehicle pieces
    (``QuadrotorDynamics.step``, ``OnboardAttitudeLoop.step``, the attitude laws'
    ``tau_bar``, ``DisturbanceModel.evaluate``) are the Python wrappers around the compiled
    functions: the world's loop calls those functions inside the compiled loop instead, so
    their rows are not part of the loop's budget. The nominal laws get the inputs recorded
    while the paper's I&I + DO laws flew.
    - ``median`` / ``p90``: microseconds per call, the best (lowest) of
      ``--repeat`` rounds, each round ``--calls`` calls; the back-to-back cost of
      two ``perf_counter_ns()`` calls (printed) is subtracted;
    - ``calls/sim-s``: how often the closed loop calls it per simulated second;
    - ``ms/sim-s``: median x calls, the wall milliseconds it costs per simulated
      second; ``% budget`` is that against the 20 ms a simulated second may take
      at 50x real time; the ground rows are added up.

[2b] The pieces of a real ``ClosedLoopSim.run`` on the compiled loop (each call of the
    instance's method wrapped in a ``perf_counter_ns`` timer; the parts are found
    by type, so the table follows refactors of the loop), fastest of ``--repeat``
    runs of min(``--duration``, 30) s: median and mean microseconds per call, next
    to the isolated median of [2]; ``ms/sim-s`` is mean x calls per simulated
    second. ``SimulatedWorld.advance`` runs the 10 physics steps between ground ticks, of
    which the compiled loop itself is the rest of the row minus building the call. The
    disjoint rows add up; the rest is the loops' own bodies and the wrappers. The
    instrumented run is slower than the plain one of [1] by the wrappers' cost.

[3] The same two-sinusoid path (x = 0.7 sin(0.5 t), y = 0.7 sin(0.3 t), z = 1 m,
    yaw 0) flown by rotorpy's ``SE3Control`` on its default Crazyflie
    (``rotorpy.vehicles.crazyflie_params.quad_params``, ``Multirotor``) in a manual
    loop: ``vehicle.step(state, control, 1 ms)`` every physics step, the
    controller every 10 steps (100 Hz, ``--rotorpy-control-hz``), starting in hover
    at the path start, scored from 10 s like quadii; its RTF and RMS errors are
    printed next to quadii's. rotorpy is a benchmark-only dependency
    (``pip install -e '.[bench]'``); when it cannot be imported the table says why.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from a checkout without `pip install -e .`
    sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from quadii import jit  # noqa: E402
from quadii.control.do_attitude import DOAttitudeController  # noqa: E402
from quadii.control.ii_position import IIAdaptivePositionController  # noqa: E402
from quadii.control.nominal_attitude import NominalAttitudeController  # noqa: E402
from quadii.control.nominal_position import NominalPositionController  # noqa: E402
from quadii.control.setpoint import ThrustAttitudeMapper  # noqa: E402
from quadii.model.dynamics import QuadrotorDynamics, RigidBodyState  # noqa: E402
from quadii.model.params import ROTOR_SPIN  # noqa: E402
from quadii.model.sensing import TelemetrySensor  # noqa: E402
from quadii.onboard import OnboardAttitudeLoop  # noqa: E402
from quadii.rotation import euler_from_quat  # noqa: E402
from quadii.sim.closed_loop import ClosedLoopSim, SimResult  # noqa: E402
from quadii.sim.scenario import Scenario, load_scenario  # noqa: E402
from quadii.types import (  # noqa: E402
    AttitudeThrustSetpoint,
    ReferenceSample,
    Vec3,
    VehicleState,
)

SCENARIOS = (
    REPO / "configs" / "scenarios" / "paper-case1.yaml",
    REPO / "configs" / "scenarios" / "paper-case1-realistic.yaml",
)
TARGET_RTF = 50.0
#: wall milliseconds one simulated second may take at the target
BUDGET_MS_PER_SIM_S = 1000.0 / TARGET_RTF
#: the window of the recording replayed by the micro-benchmarks (after the 3 s take-off blend)
RECORD_FROM_S, RECORD_TO_S = 3.0, 8.0
#: the case-1 path (configs/scenarios/paper-case1.yaml), for rotorpy
AMPLITUDE_M, OMEGA_X, OMEGA_Y, HEIGHT_M = 0.7, 0.5, 0.3, 1.0
SCORE_AFTER_S = 10.0
DIVERGED_M = 5.0

Rotor4 = tuple[float, float, float, float]


# --------------------------------------------------------------------------------------
# [1] real-time factor of the closed loop
# --------------------------------------------------------------------------------------
@dataclass
class RtfResult:
    scenario: str
    compiled: bool
    sim_seconds: float
    walls: list[float]
    inner_walls: list[float]
    rms_m: tuple[float, float, float]
    diverged: str
    deterministic: bool

    @property
    def wall_best(self) -> float:
        return min(self.walls)

    @property
    def wall_median(self) -> float:
        return statistics.median(self.walls)

    @property
    def rtf_best(self) -> float:
        return self.sim_seconds / self.wall_best

    @property
    def rtf_median(self) -> float:
        return self.sim_seconds / self.wall_median

    @property
    def loop(self) -> str:
        return "compiled" if self.compiled else "python"

    @property
    def verdict(self) -> str:
        if not self.compiled:
            return "(ref)"
        return "PASS" if self.rtf_best >= TARGET_RTF else "MISS"

    def as_dict(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario, "loop": self.loop, "sim_seconds": self.sim_seconds, "walls_s": self.walls,
            "loop_walls_s": self.inner_walls, "wall_best_s": self.wall_best,
            "wall_median_s": self.wall_median, "rtf_best": self.rtf_best,
            "rtf_median": self.rtf_median, "target_rtf": TARGET_RTF, "verdict": self.verdict,
            "rms_error_m": list(self.rms_m), "diverged": self.diverged,
            "deterministic_across_repeats": self.deterministic,
        }


def make_sim(scenario: Scenario) -> ClosedLoopSim:
    """ClosedLoopSim of the scenario (on the compiled world loop unless QUADII_JIT=0)."""
    return ClosedLoopSim(scenario)


def bench_rtf(path: Path, duration: float, repeat: int) -> RtfResult:
    """[1] in this process: the compiled loop, or the interpreted one under QUADII_JIT=0."""
    compiled = jit.ENABLED
    make_sim(load_scenario(path, duration_s=2.0)).run()  # warm-up (and compile), not timed
    walls: list[float] = []
    inner: list[float] = []
    results: list[SimResult] = []
    name = path.stem
    for _ in range(repeat):
        scenario = load_scenario(path, duration_s=duration)
        name = scenario.name
        t0 = time.perf_counter()
        result = make_sim(scenario).run()
        walls.append(time.perf_counter() - t0)
        inner.append(result.wall_seconds)
        results.append(result)
    last = results[-1]
    same = all(r.rms_error_m == last.rms_error_m for r in results)
    return RtfResult(name, compiled, last.sim_seconds, walls, inner, last.rms_error_m,
                     last.diverged_reason if last.diverged else "", same)


def bench_rtf_interpreted(duration: float, repeat: int) -> list[RtfResult]:
    """[1]'s rows on the interpreted loop: this script in a child process with QUADII_JIT=0
    (the choice is made once per process, at import)."""
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--interpreted-rtf",
                          "--duration", str(duration), "--repeat", str(repeat)],
                         env={**os.environ, "QUADII_JIT": "0"}, capture_output=True, text=True,
                         check=True, cwd=REPO)
    rows = json.loads(out.stdout)
    return [RtfResult(r["scenario"], False, r["sim_seconds"], r["walls_s"], r["loop_walls_s"],
                      (r["rms_error_m"][0], r["rms_error_m"][1], r["rms_error_m"][2]), r["diverged"],
                      r["deterministic_across_repeats"]) for r in rows]


# --------------------------------------------------------------------------------------
# [2] per-call cost on recorded inputs
# --------------------------------------------------------------------------------------
@dataclass
class Recording:
    """Every call the closed loop made in [RECORD_FROM_S, RECORD_TO_S), in order."""

    position: list[tuple[float, VehicleState, ReferenceSample]] = field(default_factory=list)
    #: the arguments of the attitude law's ``tau_bar`` (t, Theta, Omega, omega_r, Theta_d,
    #: Omega_d, Omega_dot_d): what the onboard loop calls at 1 kHz
    attitude: list[tuple[float, Vec3, Vec3, float, Vec3, Vec3, Vec3]] = field(
        default_factory=list)
    physics: list[tuple[RigidBodyState, Rotor4, float, Vec3, Vec3]] = field(default_factory=list)
    #: ("sp", setpoint) or ("step", (t, attitude, rates, rotor_speeds)), in call order
    onboard: list[tuple[str, Any]] = field(default_factory=list)
    mapper: list[tuple[float, Vec3, float, float]] = field(default_factory=list)
    sensor: list[tuple[float, RigidBodyState]] = field(default_factory=list)
    #: the times of every Trajectory.sample call (ground law and scoring)
    traj_t: list[float] = field(default_factory=list)


def find_part(root: object, cls: type, depth: int = 2) -> Any:
    """The first instance of ``cls`` among ``root``'s attributes, searched ``depth`` levels down.

    The closed loop's parts (dynamics, onboard loop, sensor, mapper) are found by
    type, not by attribute name, so the benchmark follows refactors of ClosedLoopSim.
    """
    level: list[object] = [root]
    seen: set[int] = set()
    for _ in range(depth):
        nxt: list[object] = []
        for obj in level:
            for value in getattr(obj, "__dict__", {}).values():
                if isinstance(value, cls):
                    return value
                if id(value) not in seen and hasattr(value, "__dict__"):
                    seen.add(id(value))
                    nxt.append(value)
        level = nxt
    raise LookupError(f"no {cls.__name__} inside {type(root).__name__}")


def patch(owner: object, method: str, fn: Callable[..., Any]) -> None:
    """Shadow ``owner.method`` with ``fn`` on that one instance (the loop calls it through it)."""
    setattr(owner, method, fn)


def record_inputs(scenario: Scenario) -> Recording:
    """Run the real closed loop to RECORD_TO_S with every hot call wrapped to log its inputs.

    The vehicle pieces run compiled inside SimulatedWorld.advance: their inputs are read from
    the world's public state around single steps (the attitude estimate without its noise).
    """
    sim = make_sim(scenario)
    rec = Recording()
    lo, hi = RECORD_FROM_S, RECORD_TO_S

    def keep(t: float) -> bool:
        return lo <= t < hi

    pc = sim.position_controller
    pc_update = pc.update

    def position_update(t: float, m: VehicleState, r: ReferenceSample) -> Any:
        if keep(t):
            rec.position.append((t, m, r))
        return pc_update(t, m, r)

    patch(pc, "update", position_update)

    patch(sim.world, "advance", _recording_advance(sim, rec, keep))

    mapper = find_part(sim, ThrustAttitudeMapper)
    mapper_update = mapper.update

    def mapper_step(t: float, u: Vec3, yaw: float, yaw_rate: float = 0.0) -> Any:
        if keep(t):
            rec.mapper.append((t, u, yaw, yaw_rate))
        return mapper_update(t, u, yaw, yaw_rate)

    patch(mapper, "update", mapper_step)

    # every Trajectory.sample call of the loop (the class is patched for the run: trajectories
    # have __slots__), to replay them and to count how many a ground tick makes
    traj_cls = type(sim.scenario.trajectory)
    traj_sample = traj_cls.sample

    def sample_traj(self: Any, t: float) -> ReferenceSample:
        if keep(t):
            rec.traj_t.append(t)
        return traj_sample(self, t)

    traj_cls.sample = sample_traj  # type: ignore[method-assign]
    try:
        sim.run(duration_s=hi)
    finally:
        traj_cls.sample = traj_sample  # type: ignore[method-assign]
    return rec


def _recording_advance(sim: ClosedLoopSim, rec: Recording,
                       keep: Callable[[float], bool]) -> Callable[[int], None]:
    """SimulatedWorld.advance one step at a time, logging each step's vehicle-side inputs."""
    world = sim.world
    advance = world.advance
    dist = sim.scenario.disturbance
    onboard = world.onboard
    last_sp: list[AttitudeThrustSetpoint | None] = [None]

    def run(n: int) -> None:
        for _ in range(n):
            t = world.t
            s, cmd_before = world.state, world.omega_cmd
            onboard_due = world.steps % world.attitude_every == 0 and world.motors_enabled
            advance(1)
            if not keep(t):
                continue
            sp = onboard.setpoint
            if onboard_due and sp is not None:
                if sp is not last_sp[0]:
                    rec.onboard.append(("sp", sp))
                    last_sp[0] = sp
                rec.onboard.append(("step", (t, s.attitude, s.body_rates, cmd_before)))
                omega_r = sum(k * w for k, w in zip(ROTOR_SPIN, cmd_before, strict=True))
                rec.attitude.append((t, euler_from_quat(s.attitude), s.body_rates, omega_r,
                                     onboard.theta_d, sp.body_rates, (0.0, 0.0, 0.0)))
            tq, fo = dist.evaluate(t)
            rec.physics.append((s, world.omega_cmd, world.dt, tq, fo))
            rec.sensor.append((world.t, world.state))
    return run


def timer_overhead_ns(n: int = 200_000) -> int:
    pc = time.perf_counter_ns
    samples = [0] * n
    for k in range(n):
        t0 = pc()
        samples[k] = pc() - t0
    return int(statistics.median(samples))


def _lap(times: Sequence[float]) -> float:
    """The time shift of one replay lap: the recorded span plus one step."""
    if len(times) < 2:
        return 1.0
    return times[-1] - times[0] + (times[1] - times[0])


#: one benchmark: (name, calls per simulated second, builder of a timed loop of n calls)
Bench = tuple[str, float, Callable[[int], list[int]]]


def make_benches(scenario: Scenario, rec: Recording) -> list[Bench]:
    c = scenario.controller
    nominal = scenario.nominal
    rates = scenario.rates
    pc = time.perf_counter_ns

    def position_bench(cls: type[IIAdaptivePositionController] |
                       type[NominalPositionController]) -> Callable[[int], list[int]]:
        data = rec.position
        lap = _lap([d[0] for d in data])

        def run(n: int) -> list[int]:
            ctrl = cls(nominal, c.position)
            out = [0] * n
            m = len(data)
            for k in range(n):
                t, meas, ref = data[k % m]
                tt = t + (k // m) * lap
                t0 = pc()
                ctrl.update(tt, meas, ref)
                out[k] = pc() - t0
            return out
        return run

    def attitude_bench(cls: type[DOAttitudeController] |
                       type[NominalAttitudeController]) -> Callable[[int], list[int]]:
        data = rec.attitude
        lap = _lap([d[0] for d in data])

        def run(n: int) -> list[int]:
            ctrl = cls(nominal, c.attitude)
            out = [0] * n
            m = len(data)
            for k in range(n):
                t, e, w, wr, ed, wd, ad = data[k % m]
                tt = t + (k // m) * lap
                t0 = pc()
                ctrl.tau_bar(tt, e, w, wr, ed, wd, ad)
                out[k] = pc() - t0
            return out
        return run

    def physics_run(n: int) -> list[int]:
        world = QuadrotorDynamics(scenario.true)
        data = rec.physics
        out = [0] * n
        m = len(data)
        for k in range(n):
            s, w, dt, tq, f = data[k % m]
            t0 = pc()
            world.step(s, w, dt, tq, f)
            out[k] = pc() - t0
        return out

    steps = [e for e in rec.onboard if e[0] == "step"]
    onboard_lap = _lap([e[1][0] for e in steps])

    def onboard_run(n: int) -> list[int]:
        loop = OnboardAttitudeLoop(nominal, c.attitude, c.attitude_law)
        events = rec.onboard
        out: list[int] = []
        lap_k = 0
        while len(out) < n:
            shift = lap_k * onboard_lap
            for kind, payload in events:
                if kind == "sp":
                    loop.set_setpoint(payload)
                    continue
                t, a, w, rs = payload
                t0 = pc()
                loop.step(t + shift, a, w, rs)
                out.append(pc() - t0)
                if len(out) >= n:
                    break
            lap_k += 1
        return out

    def mapper_run(n: int) -> list[int]:
        mapper = ThrustAttitudeMapper(nominal, c.setpoint)
        data = rec.mapper
        lap = _lap([d[0] for d in data])
        out = [0] * n
        m = len(data)
        for k in range(n):
            t, u, yaw, yaw_rate = data[k % m]
            tt = t + (k // m) * lap
            t0 = pc()
            mapper.update(tt, u, yaw, yaw_rate)
            out[k] = pc() - t0
        return out

    def trajectory_run(n: int) -> list[int]:
        traj = scenario.trajectory
        data = rec.traj_t
        out = [0] * n
        m = len(data)
        for k in range(n):
            t = data[k % m]
            t0 = pc()
            traj.sample(t)
            out[k] = pc() - t0
        return out

    def sensor_run(n: int) -> list[int]:
        sensor = TelemetrySensor(scenario.sensing, np.random.default_rng(scenario.seed))
        data = rec.sensor
        lap = _lap([d[0] for d in data])
        out = [0] * n
        m = len(data)
        for k in range(n):
            t, s = data[k % m]
            tt = t + (k // m) * lap
            t0 = pc()
            sensor.record(tt, s)
            out[k] = pc() - t0
        return out

    def sample_run(n: int) -> list[int]:
        out: list[int] = []
        every = rates.position_every
        while len(out) < n:
            sensor = TelemetrySensor(scenario.sensing, np.random.default_rng(scenario.seed))
            for k, (t, s) in enumerate(rec.sensor):
                sensor.record(t, s)
                if k % every == 0:
                    t0 = pc()
                    sensor.sample(t)
                    out.append(pc() - t0)
                    if len(out) >= n:
                        break
        return out

    def disturbance_run(n: int) -> list[int]:
        dist = scenario.disturbance
        data = [e[1][0] for e in steps]
        out = [0] * n
        m = len(data)
        for k in range(n):
            t = data[k % m]
            t0 = pc()
            dist.evaluate(t)
            out[k] = pc() - t0
        return out

    phys_hz = rates.physics_hz
    att_hz = phys_hz / rates.attitude_every
    pos_hz = phys_hz / rates.position_every
    benches: list[Bench] = [
        ("IIAdaptivePositionController.update", pos_hz,
         position_bench(IIAdaptivePositionController)),
        ("NominalPositionController.update", pos_hz, position_bench(NominalPositionController)),
        ("DOAttitudeController.tau_bar", att_hz, attitude_bench(DOAttitudeController)),
        ("NominalAttitudeController.tau_bar", att_hz, attitude_bench(NominalAttitudeController)),
        ("QuadrotorDynamics.step (RK4)", phys_hz, physics_run),
        ("OnboardAttitudeLoop.step (incl. DO law)", att_hz, onboard_run),
        ("ThrustAttitudeMapper.update", pos_hz, mapper_run),
        ("Trajectory.sample", len(rec.traj_t) / (RECORD_TO_S - RECORD_FROM_S), trajectory_run),
        ("TelemetrySensor.record", phys_hz, sensor_run),
        ("TelemetrySensor.sample", pos_hz, sample_run),
        ("DisturbanceModel.evaluate", phys_hz, disturbance_run),
    ]
    return benches


#: the rows that are disjoint pieces of one closed-loop step (added up for the budget)
#: (the vehicle pieces run inside the compiled world loop, not through these Python calls)
LOOP_ROWS = (
    "IIAdaptivePositionController.update", "ThrustAttitudeMapper.update", "Trajectory.sample",
    "TelemetrySensor.sample",
)


@dataclass
class MicroRow:
    name: str
    calls_per_sim_s: float
    median_us: float
    p90_us: float

    @property
    def ms_per_sim_s(self) -> float:
        return self.median_us * self.calls_per_sim_s / 1000.0

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "calls_per_sim_s": self.calls_per_sim_s,
                "median_us": self.median_us, "p90_us": self.p90_us,
                "ms_per_sim_s": self.ms_per_sim_s,
                "budget_fraction": self.ms_per_sim_s / BUDGET_MS_PER_SIM_S}


def _p90(xs: list[int]) -> float:
    s = sorted(xs)
    return float(s[min(len(s) - 1, int(0.9 * len(s)))])


def bench_micro(scenario: Scenario, calls: int, repeat: int, overhead_ns: int) -> list[MicroRow]:
    rec = record_inputs(scenario)
    benches = make_benches(scenario, rec)
    medians: dict[str, list[float]] = {b[0]: [] for b in benches}
    p90s: dict[str, list[float]] = {b[0]: [] for b in benches}
    for _name, _, run in benches:  # warm-up
        run(min(calls, 2000))
    for _ in range(repeat):
        for name, _, run in benches:
            samples = run(calls)
            medians[name].append(statistics.median(samples) - overhead_ns)
            p90s[name].append(_p90(samples) - overhead_ns)
    return [MicroRow(name, hz, min(medians[name]) / 1000.0, min(p90s[name]) / 1000.0)
            for name, hz, _ in benches]


# --------------------------------------------------------------------------------------
# [2b] the same pieces timed inside the real loop
# --------------------------------------------------------------------------------------
@dataclass
class InSituRow:
    name: str
    calls_per_sim_s: float
    median_us: float
    mean_us: float
    nested: bool

    @property
    def ms_per_sim_s(self) -> float:
        """Mean x calls: the wall time the piece really took per simulated second."""
        return self.mean_us * self.calls_per_sim_s / 1000.0

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "calls_per_sim_s": self.calls_per_sim_s,
                "median_us": self.median_us, "mean_us": self.mean_us,
                "ms_per_sim_s": self.ms_per_sim_s, "nested": self.nested}


@dataclass
class InSitu:
    rows: list[InSituRow]
    wall_ms_per_sim_s: float

    def as_dict(self) -> dict[str, Any]:
        return {"rows": [r.as_dict() for r in self.rows],
                "instrumented_wall_ms_per_sim_s": self.wall_ms_per_sim_s}


def _timed(acc: dict[str, list[int]], label: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    slot = acc.setdefault(label, [])
    add = slot.append
    pc = time.perf_counter_ns

    def wrapper(*args: Any) -> Any:
        t0 = pc()
        out = fn(*args)
        add(pc() - t0)
        return out
    return wrapper


#: (label, the part of ClosedLoopSim, method, nested in another row); the rows that are not
#: nested are disjoint, so they add up (the rest is the loops' own bodies)
IN_SITU_PIECES: tuple[tuple[str, Callable[[ClosedLoopSim], Any], str, bool], ...] = (
    ("SimulatedWorld.advance (10 steps)", lambda sim: sim.world, "advance", False),
    ("  of which the vehicle loop itself", lambda sim: sim.world, "_stepper", True),
    ("ClosedLoopSim.ground_step", lambda sim: sim, "ground_step", False),
    ("  of which IIAdaptivePositionController.update",
     lambda sim: sim.position_controller, "update", True),
    ("  of which ThrustAttitudeMapper.update",
     lambda sim: find_part(sim, ThrustAttitudeMapper), "update", True),
    ("TelemetrySensor.sample", lambda sim: find_part(sim, TelemetrySensor), "sample", False),
    ("ClosedLoopSim._record (trace)", lambda sim: sim, "_record", False),
    ("ClosedLoopSim._divergence", lambda sim: sim, "_divergence", False),
)


def bench_in_situ(path: Path, duration: float, repeat: int, overhead_ns: int) -> InSitu:
    """Wrap each piece of a real ClosedLoopSim in a timer; keep the fastest of ``repeat`` runs."""
    best: InSitu | None = None
    pieces = IN_SITU_PIECES
    for _ in range(repeat):
        scenario = load_scenario(path, duration_s=duration)
        sim = make_sim(scenario)
        acc: dict[str, list[int]] = {}
        for label, part_of, method, _nested in pieces:
            owner = part_of(sim)
            patch(owner, method, _timed(acc, label, getattr(owner, method)))
        t0 = time.perf_counter()
        result = sim.run()
        wall = time.perf_counter() - t0
        rows = []
        for label, _, _, nested in pieces:
            samples = acc.get(label, [])
            n = len(samples)
            med = (statistics.median(samples) - overhead_ns) / 1000.0 if n else 0.0
            mean = (sum(samples) / n - overhead_ns) / 1000.0 if n else 0.0
            rows.append(InSituRow(label, n / result.sim_seconds, med, mean, nested))
        run = InSitu(rows, 1000.0 * wall / result.sim_seconds)
        if best is None or run.wall_ms_per_sim_s < best.wall_ms_per_sim_s:
            best = run
    assert best is not None
    return best


# --------------------------------------------------------------------------------------
# [3] rotorpy SE3Control on the same path
# --------------------------------------------------------------------------------------
class TwoSineFlatTrajectory:
    """A rotorpy trajectory (``update(t)`` -> flat outputs) of the case-1 path."""

    def __init__(self, amplitude: float = AMPLITUDE_M, omega_x: float = OMEGA_X,
                 omega_y: float = OMEGA_Y, height: float = HEIGHT_M) -> None:
        self.a, self.wx, self.wy, self.h = amplitude, omega_x, omega_y, height

    def update(self, t: float) -> dict[str, Any]:
        a, wx, wy = self.a, self.wx, self.wy
        sx, cx = math.sin(wx * t), math.cos(wx * t)
        sy, cy = math.sin(wy * t), math.cos(wy * t)
        return {
            "x": np.array([a * sx, a * sy, self.h]),
            "x_dot": np.array([a * wx * cx, a * wy * cy, 0.0]),
            "x_ddot": np.array([-a * wx**2 * sx, -a * wy**2 * sy, 0.0]),
            "x_dddot": np.array([-a * wx**3 * cx, -a * wy**3 * cy, 0.0]),
            "x_ddddot": np.array([a * wx**4 * sx, a * wy**4 * sy, 0.0]),
            "yaw": 0.0, "yaw_dot": 0.0, "yaw_ddot": 0.0,
        }


def check_path_matches(scenario: Scenario) -> float:
    """Largest |quadii reference - rotorpy trajectory| over 10..60 s (after the blend), m."""
    traj = TwoSineFlatTrajectory()
    worst = 0.0
    for t in np.linspace(10.0, 60.0, 51):
        q = scenario.trajectory.sample(float(t))
        r = traj.update(float(t))
        worst = max(worst, float(np.max(np.abs(np.asarray(q.position) - r["x"]))),
                    float(np.max(np.abs(np.asarray(q.velocity) - r["x_dot"]))))
    return worst


@dataclass
class RotorpyResult:
    ok: bool
    why: str = ""
    version: str = ""
    control_hz: float = 0.0
    sim_seconds: float = 0.0
    walls: list[float] = field(default_factory=list)
    rms_m: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    diverged: str = ""
    step_us: float = math.nan
    control_us: float = math.nan

    @property
    def rtf_best(self) -> float:
        return self.sim_seconds / min(self.walls) if self.walls else math.nan

    def as_dict(self) -> dict[str, Any]:
        return {"ok": self.ok, "why": self.why, "version": self.version,
                "control_hz": self.control_hz, "physics_hz": 1000.0,
                "sim_seconds": self.sim_seconds, "walls_s": self.walls,
                "rtf_best": self.rtf_best, "rms_error_m": list(self.rms_m),
                "diverged": self.diverged, "vehicle_step_us_mean": self.step_us,
                "controller_update_us_mean": self.control_us}


def bench_rotorpy(duration: float, repeat: int, control_hz: float) -> RotorpyResult:
    try:
        from importlib.metadata import version

        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.vehicles.crazyflie_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
        rp_version = version("rotorpy")
    except Exception as err:  # ImportError, or a broken dependency of rotorpy
        first = str(err).splitlines()[0] if str(err) else ""
        return RotorpyResult(False, f"cannot import rotorpy ({type(err).__name__}: {first}); "
                                    "install the bench extra: pip install -e '.[bench]'")
    physics_hz = 1000.0
    dt = 1.0 / physics_hz
    every = round(physics_hz / control_hz)
    if every < 1 or abs(physics_hz / control_hz - every) > 1e-9:
        return RotorpyResult(False, f"--rotorpy-control-hz {control_hz:g} does not divide 1000 Hz")
    n_steps = round(duration * physics_hz)
    traj = TwoSineFlatTrajectory()
    params = quad_params
    hover = math.sqrt(params["mass"] * 9.81 / (4.0 * params["k_eta"]))
    walls: list[float] = []
    rms: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    diverged = ""
    step_ns = ctrl_ns = 0
    n_ctrl = 0
    k = 0
    for _ in range(repeat):
        vehicle = Multirotor(params)        # defaults: cmd_motor_speeds, aero on, solve_ivp RK45
        controller = SE3Control(params)
        start = traj.update(0.0)
        state: dict[str, Any] = {
            "x": start["x"].copy(), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
            "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.full(4, hover),
        }
        ts: list[float] = []
        pos: list[np.ndarray] = []
        ref: list[np.ndarray] = []
        control: dict[str, Any] = {}
        diverged = ""
        step_ns = ctrl_ns = 0
        n_ctrl = 0
        pc = time.perf_counter_ns
        t0 = time.perf_counter()
        for k in range(n_steps):
            t = k * dt
            if k % every == 0:
                flat = traj.update(t)
                c0 = pc()
                control = controller.update(t, state, flat)
                ctrl_ns += pc() - c0
                n_ctrl += 1
                ts.append(t)
                pos.append(state["x"].copy())
                ref.append(flat["x"])
                pos_err = float(np.linalg.norm(state["x"] - flat["x"]))
                if not math.isfinite(pos_err) or pos_err > DIVERGED_M:
                    diverged = f"position error {pos_err:.2f} m at t = {t:.2f} s"
                    break
            s0 = pc()
            state = vehicle.step(state, control, dt)
            step_ns += pc() - s0
        walls.append(time.perf_counter() - t0)
        t_arr = np.asarray(ts)
        mask = t_arr >= SCORE_AFTER_S
        if mask.any():
            e = np.asarray(pos)[mask] - np.asarray(ref)[mask]
            r = np.sqrt(np.mean(e**2, axis=0))
            rms = (float(r[0]), float(r[1]), float(r[2]))
    sim_seconds = (k + 1) * dt
    return RotorpyResult(True, "", rp_version, physics_hz / every, sim_seconds, walls, rms,
                         diverged, step_ns / max(1, k + 1) / 1000.0,
                         ctrl_ns / max(1, n_ctrl) / 1000.0)


# --------------------------------------------------------------------------------------
# printing
# --------------------------------------------------------------------------------------
def _cm(v: tuple[float, float, float]) -> str:
    return " ".join(f"{100.0 * x:6.3f}" for x in v)


def print_rtf(rows: list[RtfResult], repeat: int) -> None:
    print(f"[1] real-time factor of quadii simulate (ClosedLoopSim.run), best of {repeat} runs"
          f" (shared machine: best-of-N is the speed, the median shows the noise)")
    head = (f"{'scenario':<24}{'loop':>9}{'sim s':>7}{'wall best':>11}{'wall med':>10}{'RTF best':>10}"
            f"{'RTF med':>9}{'target':>8}  {'verdict':<8}{'RMS(cm)  x      y      z':>24}")
    print(head)
    print("-" * len(head))
    for r in rows:
        target = '>=' + f'{TARGET_RTF:.0f}x' if r.compiled else '-'
        print(f"{r.scenario:<24}{r.loop:>9}{r.sim_seconds:>7.1f}{r.wall_best:>10.3f}s{r.wall_median:>9.3f}s"
              f"{r.rtf_best:>9.1f}x{r.rtf_median:>8.1f}x{target:>8}  "
              f"{r.verdict:<8}{_cm(r.rms_m):>24}")
        if r.diverged:
            print(f"    DIVERGED: {r.diverged}")
        if not r.deterministic:
            print("    note: RMS errors differed between repeats (the loop is meant to be"
                  " deterministic)")
    for r in rows:
        if not r.compiled:
            continue
        need = 1000.0 * r.wall_best / r.sim_seconds - BUDGET_MS_PER_SIM_S
        if r.verdict == "MISS":
            print(f"{r.scenario}: MISS, {r.rtf_best:.1f}x best; reaching {TARGET_RTF:g}x needs"
                  f" {TARGET_RTF / r.rtf_best:.2f}x the speed ({need:.1f} ms less wall per"
                  " simulated second)")
        else:
            print(f"{r.scenario}: PASS, {r.rtf_best:.1f}x best ({-need:.1f} ms per simulated"
                  " second to spare)")
    print("(wall: ClosedLoopSim(scenario).run() incl. construction and scoring; the scenario"
          " file is loaded outside the timer; one untimed 2 s warm-up run first)")
    print()


def print_micro(name: str, rows: list[MicroRow], calls: int, repeat: int, overhead_ns: int,
                wall_per_sim_s_ms: float | None) -> None:
    print(f"[2] one call from Python, inputs recorded from {name} ({RECORD_FROM_S:g}-{RECORD_TO_S:g} s), "
          f"best of {repeat} rounds x {calls} calls, {overhead_ns} ns timer overhead subtracted")
    head = (f"{'component':<42}{'median us':>10}{'p90 us':>9}{'calls/sim-s':>13}"
            f"{'ms/sim-s':>10}{'% budget':>10}")
    print(head)
    print("-" * len(head))
    total = 0.0
    for r in rows:
        in_loop = r.name in LOOP_ROWS
        if in_loop:
            total += r.ms_per_sim_s
        budget = f"{100.0 * r.ms_per_sim_s / BUDGET_MS_PER_SIM_S:>9.1f}%" if in_loop else (
            f"{'(' + f'{100.0 * r.ms_per_sim_s / BUDGET_MS_PER_SIM_S:.1f}%' + ')':>10}")
        print(f"{r.name:<42}{r.median_us:>10.2f}{r.p90_us:>9.2f}{r.calls_per_sim_s:>13.0f}"
              f"{r.ms_per_sim_s:>10.2f}{budget}")
    print(f"{'sum of the ground pieces (rows without parentheses)':<74}{total:>10.2f}"
          f"{100.0 * total / BUDGET_MS_PER_SIM_S:>9.1f}%")
    if wall_per_sim_s_ms is not None:
        print(f"{'ClosedLoopSim.run measured in [1] (best)':<74}{wall_per_sim_s_ms:>10.2f}"
              f"{100.0 * wall_per_sim_s_ms / BUDGET_MS_PER_SIM_S:>9.1f}%")
    print(f"(budget: {BUDGET_MS_PER_SIM_S:g} ms of wall time per simulated second = "
          f"{TARGET_RTF:g}x real time; nominal laws replay the I&I/DO flight's inputs; the"
          " vehicle rows call the compiled functions through their Python wrappers, which the"
          " loop does not use)")
    print()


def print_in_situ(name: str, ins: InSitu, micro: list[MicroRow], repeat: int,
                  plain_ms_per_sim_s: float) -> None:
    iso = {r.name.split(" ")[0]: r.median_us for r in micro}
    print(f"[2b] the same pieces timed inside the real loop ({name}, every call wrapped in a"
          f" timer, fastest of {repeat} runs)")
    head = (f"{'component':<48}{'median us':>10}{'mean us':>9}{'isolated':>10}{'calls/sim-s':>13}"
            f"{'ms/sim-s':>10}{'% budget':>10}")
    print(head)
    print("-" * len(head))
    total = 0.0
    for r in ins.rows:
        if not r.nested:
            total += r.ms_per_sim_s
        key = r.name.strip().removeprefix("of which ").split(" ")[0]
        alone = f"{iso[key]:>10.2f}" if key in iso else f"{'':>10}"
        pct = 100.0 * r.ms_per_sim_s / BUDGET_MS_PER_SIM_S
        budget = f"{'(' + f'{pct:.1f}%' + ')':>10}" if r.nested else f"{pct:>9.1f}%"
        print(f"{r.name:<48}{r.median_us:>10.2f}{r.mean_us:>9.2f}{alone}{r.calls_per_sim_s:>13.0f}"
              f"{r.ms_per_sim_s:>10.2f}{budget}")
    rest = ins.wall_ms_per_sim_s - total
    print(f"{'sum of the pieces (rows without parentheses)':<90}{total:>10.2f}"
          f"{100.0 * total / BUDGET_MS_PER_SIM_S:>9.1f}%")
    print(f"{'rest: the loop bodies (run loop, world step: noise, disturbance), timer wrappers':<90}"
          f"{rest:>10.2f}"
          f"{100.0 * rest / BUDGET_MS_PER_SIM_S:>9.1f}%")
    label = f"instrumented run (uninstrumented best in [1]: {plain_ms_per_sim_s:.2f})"
    wall = ins.wall_ms_per_sim_s
    print(f"{label:<90}{wall:>10.2f}{100.0 * wall / BUDGET_MS_PER_SIM_S:>9.1f}%")
    print("(ms/sim-s here is mean x calls; isolated: the median of table [2], each piece alone in"
          " a tight loop on the recorded inputs)")
    print()


def print_comparison(rtf: list[RtfResult], rp: RotorpyResult, duration: float,
                     repeat: int, rp_repeat: int) -> None:
    print(f"[3] the case-1 two-sinusoid path, {duration:g} s, RMS scored from {SCORE_AFTER_S:g} s")
    head = (f"{'simulator + controller':<44}{'physics':>17}{'control':>24}{'RTF best':>10}"
            f"{'RMS(cm)  x      y      z':>26}")
    print(head)
    print("-" * len(head))
    for r in rtf:
        print(f"{'quadii ' + r.scenario + ', I&I + DO':<44}{'1 kHz RK4':>17}"
              f"{'100 Hz pos, 1 kHz att':>24}{r.rtf_best:>9.1f}x{_cm(r.rms_m):>26}"
              f"   best of {repeat}")
    if not rp.ok:
        print(f"rotorpy: not run: {rp.why}")
        print()
        return
    label = f"rotorpy {rp.version} SE3Control, Crazyflie"
    print(f"{label:<44}{'1 kHz solve_ivp':>17}{f'{rp.control_hz:g} Hz pos+att':>24}"
          f"{rp.rtf_best:>9.1f}x{_cm(rp.rms_m):>26}   best of {rp_repeat}")
    if rp.diverged:
        print(f"    rotorpy DIVERGED: {rp.diverged}")
    print(f"    rotorpy per call (mean): Multirotor.step {rp.step_us:.0f} us "
          f"(scipy solve_ivp RK45 over 1 ms), SE3Control.update {rp.control_us:.0f} us")
    print("    quadii starts on the ground and blends onto the path in 3 s; rotorpy starts in"
          " hover at the path start (0, 0, 1 m); different vehicles (paper Table 1 vs Crazyflie)"
          " and, for rotorpy, an attitude loop at the controller rate.")
    print()


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds (default 60)")
    ap.add_argument("--repeat", type=int, default=3, help="runs/rounds per measurement (best of N)")
    ap.add_argument("--calls", type=int, default=20000, help="calls per micro-benchmark round")
    ap.add_argument("--rotorpy-repeat", type=int, default=1,
                    help="rotorpy runs (default 1: it runs near 1x real time)")
    ap.add_argument("--rotorpy-control-hz", type=float, default=100.0,
                    help="SE3Control rate in the rotorpy loop (a divisor of 1000 Hz)")
    ap.add_argument("--no-rotorpy", action="store_true", help="skip table [3]'s rotorpy run")
    ap.add_argument("--json", metavar="PATH", help="also write the numbers to this JSON file")
    ap.add_argument("--interpreted-rtf", action="store_true", help=argparse.SUPPRESS)  # the child of [1]
    args = ap.parse_args(argv)
    if args.interpreted_rtf:
        print(json.dumps([bench_rtf(p, args.duration, args.repeat).as_dict() for p in SCENARIOS]))
        return 0
    if args.duration <= SCORE_AFTER_S:
        ap.error(f"--duration must exceed the {SCORE_AFTER_S:g} s scoring start")
    if args.repeat < 1 or args.calls < 100 or args.rotorpy_repeat < 1:
        ap.error("--repeat and --rotorpy-repeat must be >= 1, --calls >= 100")

    load0 = os.getloadavg()
    started = time.perf_counter()
    print(f"quadii core benchmark: python {platform.python_version()}, numpy {np.__version__}, "
          f"{os.cpu_count()} cpus, load average {load0[0]:.2f} at start")
    print()

    compiled_rtf = [bench_rtf(p, args.duration, args.repeat) for p in SCENARIOS]
    python_rtf = bench_rtf_interpreted(args.duration, args.repeat)
    rtf = [r for pair in zip(compiled_rtf, python_rtf, strict=True) for r in pair]
    print_rtf(rtf, args.repeat)

    overhead = timer_overhead_ns()
    micro: dict[str, list[MicroRow]] = {}
    in_situ: dict[str, InSitu] = {}
    for path, rc in zip(SCENARIOS, compiled_rtf, strict=True):
        sc = load_scenario(path)
        rows = bench_micro(sc, args.calls, args.repeat, overhead)
        micro[sc.name] = rows
        best = 1000.0 * rc.wall_best / rc.sim_seconds
        print_micro(sc.name, rows, args.calls, args.repeat, overhead, best)
        ins = bench_in_situ(path, min(args.duration, 30.0), args.repeat, overhead)
        in_situ[sc.name] = ins
        print_in_situ(sc.name + ", compiled loop", ins, rows, args.repeat, best)

    path_error = check_path_matches(load_scenario(SCENARIOS[0]))
    if path_error > 1e-9:
        print(f"warning: the rotorpy path differs from quadii's reference by {path_error:.3g}"
              " after the blend")
    if args.no_rotorpy:
        rp = RotorpyResult(False, "skipped (--no-rotorpy)")
    else:
        rp = bench_rotorpy(args.duration, args.rotorpy_repeat, args.rotorpy_control_hz)
    print_comparison(compiled_rtf, rp, args.duration, args.repeat, args.rotorpy_repeat)

    load1 = os.getloadavg()
    total = time.perf_counter() - started
    print(f"done in {total:.0f} s; load average {load1[0]:.2f} at the end "
          f"(above ~1 another job shared the {os.cpu_count()} cpus: trust the best-of-N columns)")

    if args.json:
        out = {
            "benchmark": "bench_core", "python": platform.python_version(),
            "numpy": np.__version__, "machine": platform.machine(), "cpus": os.cpu_count(),
            "loadavg_start": load0[0], "loadavg_end": load1[0], "duration_s": args.duration,
            "repeat": args.repeat, "calls": args.calls, "timer_overhead_ns": overhead,
            "target_rtf": TARGET_RTF,
            "realtime": [r.as_dict() for r in rtf],
            "micro": {k: [row.as_dict() for row in v] for k, v in micro.items()},
            "in_situ": {k: v.as_dict() for k, v in in_situ.items()},
            "rotorpy": rp.as_dict(), "rotorpy_path_max_mismatch": path_error,
            "total_wall_s": total,
        }
        Path(args.json).write_text(json.dumps(out, indent=2, allow_nan=True) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
