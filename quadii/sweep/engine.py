"""Run many closed-loop scenarios and score each: the interface every sweep backend calls.

:func:`run_batch` takes scenarios (each already carries its laws, seed and duration) and
returns one :class:`RunScore` per scenario, in order, with ``quadii simulate``'s semantics
(:class:`quadii.sim.closed_loop.ClosedLoopSim`). A run's numbers depend only on its
scenario: not on which other runs share the batch, the batch's size or order, the process
or the machine (the sweep's tables are identical whatever the backend and worker count).

How: every scenario is set up as ``quadii simulate`` sets it up (a ClosedLoopSim: the
world, the delay-scaled gains, the reset law), then laid out as records
(:class:`quadii.sim.batch.BatchWorld`) and the whole batch advances in one compiled call
(:func:`quadii.sim.batch.run_worlds`) that uses the laws' own functions. Runs the compiled
loop does not lay out (an uplink delay or jitter on the in-process link, numba absent), and
any run it stops for a reason other than finishing or diverging, run one by one through
ClosedLoopSim itself. A run whose law or physics raises is scored as diverged, the error as
its reason.
"""

from __future__ import annotations

import dataclasses
import math
import pickle
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadii import jit as jit_mod
from quadii.control.ii_position import IIAdaptivePositionController
from quadii.control.nominal_position import NominalPositionController
from quadii.control.predictor import capacity_for, new_arrays
from quadii.errors import ControlError
from quadii.sim import batch as bt
from quadii.sim.closed_loop import (
    _COS_DIVERGED_TILT,
    DIVERGED_POSITION_ERROR_M,
    ClosedLoopSim,
    divergence_message,
)
from quadii.sim.scenario import Scenario

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class RunScore:
    """One run's score. Errors are true position minus reference, world ENU, m, after
    ``score_after_s`` (NaN when the run ended before it).

    Attributes:
        rms_error_m: RMS error per axis (x, y, z), m.
        max_error_m: largest |error| per axis, m.
        mb_estimate: the law's final m/b, kg rad^2/(N s^2) (the nominal m_N/b_N for eq. 47).
        mb_true: the simulated vehicle's m/b.
        sim_seconds: simulated time reached, s (less than the duration when it diverged).
        vehicle_steps: physics steps simulated.
        diverged: the run left the envelope (quadii.sim.closed_loop: 5 m, 80 deg, non-finite),
            or its law or physics raised.
        diverged_reason: why, with the time ('' when it did not).
        wall_seconds: wall time attributed to the run, s (its batch's time shared out).
        started_s, ended_s: the machine's monotonic clock (time.monotonic, s) when the batch
            that ran it started and ended: the sweep's compute span on one machine.

    The last three depend on the machine; everything else only on the scenario.
    """

    rms_error_m: Vec3
    max_error_m: Vec3
    mb_estimate: float
    mb_true: float
    sim_seconds: float
    vehicle_steps: int
    diverged: bool
    diverged_reason: str
    wall_seconds: float
    started_s: float = math.nan
    ended_s: float = math.nan

    @property
    def rms_xy_m(self) -> float:
        """sqrt(rms_x^2 + rms_y^2): the horizontal RMS error, m."""
        return math.hypot(self.rms_error_m[0], self.rms_error_m[1])

    @property
    def mb_error_ratio(self) -> float:
        """m/b estimate over the true m/b, minus 1."""
        return self.mb_estimate / self.mb_true - 1.0


def run_batch(scenarios: Sequence[Scenario]) -> list[RunScore]:
    """Score every scenario's closed loop (``quadii simulate``'s semantics), in order."""
    started = time.monotonic()
    out: list[RunScore | None] = [None] * len(scenarios)
    wall0 = time.perf_counter()
    laid_out = [i for i, sc in enumerate(scenarios) if batchable(sc)]
    done = _run_compiled([scenarios[i] for i in laid_out]) if laid_out else []
    for i, score in zip(laid_out, done, strict=True):
        out[i] = score
    shared = (time.perf_counter() - wall0) / max(1, len(laid_out))
    for i, sc in enumerate(scenarios):
        score = out[i]
        out[i] = run_one(sc) if score is None else dataclasses.replace(score, wall_seconds=shared)
    ended = time.monotonic()
    return [dataclasses.replace(s, started_s=started, ended_s=ended) for s in out if s is not None]


def warm_up() -> None:
    """Load (or compile, the first time on a machine) the compiled loop now: a worker calls this
    before its first batch, so no batch's time includes it."""
    if not jit_mod.ENABLED:
        return
    from quadii.configio import find_config
    from quadii.sim.scenario import load_scenario

    sc = load_scenario(find_config("paper-case1", "scenarios", "scenario"), duration_s=0.02)
    _run_compiled([sc])


def batchable(scenario: Scenario) -> bool:
    """The compiled batch lays this scenario out (else it runs one by one)."""
    return jit_mod.ENABLED and scenario.latency.ideal


def run_one(scenario: Scenario) -> RunScore:
    """One scenario through ClosedLoopSim itself (``quadii simulate``)."""
    wall0 = time.perf_counter()
    sim = ClosedLoopSim(scenario)
    hz = scenario.rates.physics_hz
    try:
        r = sim.run()
    except (ControlError, ValueError) as err:
        t = sim.world.t
        nan3 = (math.nan, math.nan, math.nan)
        return RunScore(nan3, nan3, math.nan, scenario.true.mass_over_thrust, t, sim.world.steps, True,
                        f"error at t = {t:.3f} s: {err}", time.perf_counter() - wall0)
    return RunScore(r.rms_error_m, r.max_error_m, r.mb_estimate, r.mb_true, r.sim_seconds,
                    round(r.sim_seconds * hz), r.diverged, r.diverged_reason, time.perf_counter() - wall0)


# -- laying a ClosedLoopSim out as records --------------------------------------------------

_Cache = dict[tuple[Any, ...], np.ndarray]
#: references sampled in this process, kept across batches (a sweep's runs mostly share one
#: trajectory and few time grids); emptied when it holds more than _CACHE_MAX entries
_REFERENCES: _Cache = {}
_CACHE_MAX = 64


class _Laid:
    """One scenario's ClosedLoopSim and its records for the compiled loop."""

    def __init__(self, scenario: Scenario, cache: _Cache) -> None:
        self.scenario = scenario
        self.sim = sim = ClosedLoopSim(scenario, ready=False)
        world = sim.world
        # the first noise blocks now, in the order the loops would draw them (same streams)
        for noise in world.onboard_noise:
            if noise.sigma > 0.0:
                noise.refill_in_place()
        sensor = world.sensor
        self.sensor_noise = sensor.noise_sources
        blocks = np.zeros((4, self.sensor_noise[0].BLOCK, 3))
        for s, noise in enumerate(self.sensor_noise):
            if noise.sigma > 0.0:
                noise.refill()
                blocks[s] = noise.array
        self.k = _constants(sim)
        ref, ref_now = _references(sim, cache)
        n_ticks = ref.shape[0]
        g = bt.GroundState(
            law=_law_state(sim), flags=_flags(sim),
            predictor=new_arrays(capacity_for(scenario.controller.predictor, scenario.rates.position_hz)),
            ring=sensor.ring, ring_count=sensor.count, noise=blocks, cursor=np.zeros(4, dtype=np.int64),
            ref=ref, ref_now=ref_now, trace_t=np.zeros(n_ticks), trace_err=np.zeros((n_ticks, 3)),
            prog=np.zeros(4, dtype=np.int64), out=np.zeros(10))
        self.g = g
        self.world_record = bt.BatchWorld(world.records(), self.k, g)

    def refill(self) -> None:
        """New noise blocks for what the parked world needs, then mark it running again."""
        g = self.g
        need = int(g.prog[3]) - 100 - bt.RUNNING
        if need == bt.NEED_SENSOR_NOISE:
            for s, noise in enumerate(self.sensor_noise):      # the sensor's draw order
                if noise.sigma > 0.0 and g.cursor[s] >= g.noise.shape[1]:
                    noise.refill()
                    g.noise[s] = noise.array
                    g.cursor[s] = 0
        else:
            world = self.sim.world
            for noise in world.onboard_noise:                      # the order they are drawn in
                if noise.sigma > 0.0 and noise.index >= len(noise.array):
                    noise.refill_in_place()
        g.prog[3] = bt.RUNNING

    def score(self) -> RunScore | None:
        """The run's score, or None when the compiled loop stopped short (run it one by one)."""
        g, sc = self.g, self.scenario
        status = int(g.prog[3])
        if status not in (bt.FINISHED, bt.DIVERGED):
            return None
        n = int(g.prog[0])
        diverged = status == bt.DIVERGED
        t_end = float(g.out[1]) if diverged else int(g.prog[2]) * self.k.dt
        reason = _reason(g.out) if diverged else ""
        t = g.trace_t[:n]
        mask = t >= sc.score_after_s
        mb_true = sc.true.mass_over_thrust
        mb = float(g.flags[4]) if n else math.nan
        steps = round(t_end * sc.rates.physics_hz)
        if n == 0 or not mask.any():
            nan3 = (math.nan, math.nan, math.nan)
            return RunScore(nan3, nan3, mb, mb_true, t_end, steps, diverged, reason, 0.0)
        err = g.trace_err[:n][mask]
        rms = np.sqrt(np.mean(err**2, axis=0))          # as ClosedLoopSim._score
        mx = np.max(np.abs(err), axis=0)
        return RunScore((float(rms[0]), float(rms[1]), float(rms[2])), (float(mx[0]), float(mx[1]), float(mx[2])),
                        mb, mb_true, t_end, steps, diverged, reason, 0.0)


def _reason(o: np.ndarray) -> str:
    """The divergence message ClosedLoopSim gives, from what the compiled loop kept."""
    kind, t = float(o[0]), float(o[1])
    if kind == bt.NON_FINITE:
        return divergence_message("non-finite", t)
    if kind == bt.TOO_FAR:
        return divergence_message("position", t, math.dist(o[2:5].tolist(), o[5:8].tolist()))
    x, y = float(o[8]), float(o[9])
    return divergence_message("tilt", t, math.degrees(math.acos(max(-1.0, 1.0 - 2.0 * (x * x + y * y)))))


def _constants(sim: ClosedLoopSim) -> bt.GroundConstants:
    sc, step, world = sim.scenario, sim.step, sim.world
    law = step.controller
    gains = step.gains
    g_z = sc.nominal.gravity_mps2
    if isinstance(law, IIAdaptivePositionController):
        axes = np.array([[float(x) for x in ax] for ax in law.axes])
        mb_lo, mb_hi = law.mb_bounds
    else:
        G = (0.0, 0.0, g_z)
        axes = np.array([[gains.k_P[i], gains.k_I[i], gains.k_D[i], 0.0, 0.0, 0.0, 0.0, G[i],
                          gains.integral_limit_m_s[i], 0.0] for i in range(3)])
        mb_lo = mb_hi = 0.0
    lo1, hi1 = gains.damping_bounds_per_s
    m = step.mapper
    p = sc.controller.predictor
    s = sc.sensing
    noise_on = np.array([s.position_noise_m > 0.0, s.velocity_noise_mps > 0.0, s.attitude_noise_rad > 0.0,
                         s.rate_noise_radps > 0.0])
    return bt.GroundConstants(
        dt=float(world.dt), every=int(world.attitude_every), pos_every=int(sc.rates.position_every),
        n_steps=round(sc.duration_s * sc.rates.physics_hz), disturbed=bool(sc.disturbance.active),
        delay_s=float(s.delay_s), noise_on=noise_on, law=bt.II if law.name == "ii" else bt.NOMINAL, axes=axes,
        single=gains.mb_estimator == "single",
        bounds=np.array([lo1, hi1, mb_lo, mb_hi, sc.nominal.mass_over_thrust]),
        mapper=np.array(m.constants),
        predict=bool(p.enabled), fixed_horizon=p.horizon_s is not None,
        horizon_s=float(p.horizon_s if p.horizon_s is not None else 0.0), hold_s=float(p.hold_s),
        max_horizon_s=float(p.max_horizon_s), predictor=step.predictor.constants,
        diverge_m=DIVERGED_POSITION_ERROR_M, cos_tilt=_COS_DIVERGED_TILT)


def _law_state(sim: ClosedLoopSim) -> np.ndarray:
    law = sim.step.controller
    L = np.zeros(15)
    if isinstance(law, (IIAdaptivePositionController, NominalPositionController)):
        L[0:3] = law.e_I
    if isinstance(law, IIAdaptivePositionController):
        L[3:6] = law.theta_hat_1
        L[6:9] = law.theta_hat_2
    return L


def _flags(sim: ClosedLoopSim) -> np.ndarray:
    f = np.zeros(13)
    f[1] = math.nan                 # the law's clock: not started
    f[2] = sim.step.mb              # the m/b the predictor uses
    f[3] = -math.inf                # the step's last time
    f[4] = math.nan                 # the score's m/b: none yet
    f[5] = math.nan                 # the mapper's clock
    return f


def _references(sim: ClosedLoopSim, cache: _Cache) -> tuple[np.ndarray, np.ndarray]:
    """Per tick: the reference at the time the control step will ask for, and at the tick's time.

    The times are those of ClosedLoopSim.run on the in-process link: the newest sample at or
    before t - delay (the sensor records every physics step at k dt), and ControlStep's target
    time for it. Trajectories and time grids shared by several runs are sampled once.
    """
    sc, world = sim.scenario, sim.world
    dt, every = world.dt, sc.rates.position_every
    n_steps = round(sc.duration_s * sc.rates.physics_hz)
    n_ticks = (n_steps + every - 1) // every
    traj = pickle.dumps(sc.trajectory)
    p = sc.controller.predictor
    key = (traj, dt, every, n_steps, sc.sensing.delay_s, p.enabled, p.horizon_s, p.hold_s, p.max_horizon_s)
    now_key = (traj, dt, every, n_steps)
    if key not in cache:
        targets = _target_times(sim, n_ticks)
        cache[key] = _sampled(sc, targets, full=True)
    if now_key not in cache:
        cache[now_key] = _sampled(sc, [k * every * dt for k in range(n_ticks)], full=False)
    return cache[key], cache[now_key]


def _target_times(sim: ClosedLoopSim, n_ticks: int) -> list[float]:
    """ControlStep.target_time of each tick's sample (NaN: no sample yet)."""
    sc, step, world = sim.scenario, sim.step, sim.world
    dt, every, delay = world.dt, sc.rates.position_every, sc.sensing.delay_s
    out: list[float] = []
    t_last = -math.inf
    j = 0
    for k in range(n_ticks):
        s = k * every
        t_now = s * dt
        target = t_now - delay + 1e-9
        j = s
        while j >= 0 and j * dt > target:
            j -= 1
        if j < 0:
            out.append(math.nan)
            continue
        t_s = j * dt if j > 0 else 0.0
        t = step.target_time_after(t_s, t_now - t_s, t_last)
        out.append(t)
        t_last = t
    return out


def _sampled(sc: Scenario, times: Sequence[float], *, full: bool) -> np.ndarray:
    """Rows (asked t, p, v, a, j, yaw, yaw rate, sample t) or (t, p) of the trajectory at ``times``."""
    rows = np.full((len(times), 16 if full else 4), math.nan)
    sample: Callable[[float], Any] = sc.trajectory.sample
    for i, t in enumerate(times):
        if t != t:
            continue
        r = sample(t)
        if full:
            rows[i] = (t, *r.position, *r.velocity, *r.acceleration, *r.jerk, r.yaw, r.yaw_rate, r.t)
        else:
            rows[i] = (r.t, *r.position)
    return rows


def _run_compiled(scenarios: Sequence[Scenario]) -> list[RunScore | None]:
    """The scenarios advanced together in the compiled loop; None where it stopped short."""
    if len(_REFERENCES) > _CACHE_MAX:
        _REFERENCES.clear()
    laid = [_Laid(sc, _REFERENCES) for sc in scenarios]
    groups: dict[Any, list[_Laid]] = {}
    for item in laid:
        groups.setdefault(_signature(item.world_record), []).append(item)
    for items in groups.values():
        worlds = bt.new_world_list(items[0].world_record)
        for item in items[1:]:
            bt.append_world(worlds, item.world_record)
        while bt.run_worlds(worlds) > 0:
            for item in items:
                if int(item.g.prog[3]) >= 100:
                    item.refill()
    return [item.score() for item in laid]


def _signature(value: object) -> object:
    """What decides a world's compiled type: the structure, Python scalar types and array kinds
    (a typed List casts a mismatching element, so worlds of other types go in another list)."""
    if isinstance(value, np.ndarray):
        return ("a", value.dtype.str, value.ndim, value.flags.c_contiguous)
    if isinstance(value, tuple):
        return (type(value).__name__, *(_signature(v) for v in value))
    return type(value)
