"""Many closed loops in one compiled call: the batched sweep's inner loop.

:func:`run_worlds` advances every world of a batch through its ground ticks and physics
steps with no Python in between. A world is one :class:`quadii.sim.closed_loop.ClosedLoopSim`
laid out as records (:class:`BatchWorld`, built by :mod:`quadii.sweep.engine`), and each
tick does what :meth:`ClosedLoopSim.run` does, with the same functions:

1. the telemetry sample (:func:`quadii.model.sensing.newest_row` and the sensor's noise
   blocks, drawn in the sensor's order);
2. the ground's control step (:class:`quadii.ground.control_step.ControlStep`): the target
   time, the state predictor (:func:`quadii.control.predictor.predict_state`,
   :func:`~quadii.control.predictor.record_setpoint`), the position law (the I&I law's
   :func:`~quadii.control.ii_position.integrate_axis` / :func:`~quadii.control.ii_position.output_axis`,
   or eq. (47)'s :func:`~quadii.control.nominal_position.nominal_axis`) and eq. (13)
   (:func:`quadii.control.setpoint.map_u`), and the setpoint into the onboard loop's record;
3. the score's sample (true position minus the reference at the true time) and the
   divergence check;
4. the physics steps to the next tick (:func:`quadii.sim.kernel.advance_steps`).

Only the in-process link without uplink delay or jitter is laid out here (the engine runs
the others one by one). The reference at each tick's target time is sampled beforehand (the
trajectories are Python objects); a tick whose target time differs from the one sampled
stops the world with :data:`REF_MISMATCH` (the engine then runs it one by one: never a
silent difference).

A world stops with a status in ``prog[3]``: :data:`FINISHED`, :data:`DIVERGED`, a need for
new noise blocks (the engine refills them from the world's seeded generators and calls
again: nothing of the tick is committed before), or an error the one-by-one run reports.
Frames and units as everywhere: world ENU, body FLU, SI, quaternions (w, x, y, z).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from quadii.control.ii_position import integrate_axis, output_axis
from quadii.control.nominal_position import nominal_axis
from quadii.control.predictor import (
    PredictorArrays,
    PredictorConstants,
    predict_state,
    record_setpoint,
    target_time_after,
)
from quadii.control.setpoint import map_u
from quadii.jit import jit
from quadii.model.sensing import newest_row
from quadii.rotation import (
    body_rates_from_euler_rates_jit,
    body_z_axis_jit,
    euler_from_quat_jit,
    quat_from_euler_jit,
    wrap_pi_jit,
)
from quadii.sim.kernel import DONE, NEED_NOISE, WorldRecords, advance_steps

try:
    from numba.typed import List
except ImportError:             # without numba the engine runs every scenario one by one
    List = list

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

#: world statuses (``prog[3]``)
RUNNING, FINISHED, DIVERGED = 0, 1, 2
NEED_SENSOR_NOISE, NEED_WORLD_NOISE = 3, 4
REF_MISMATCH, CONTROL_ERROR, PHYSICS_ERROR, HISTORY_FULL = 5, 6, 7, 8
#: divergence kinds (``out[0]``), as quadii.sim.closed_loop checks them, in its order
NON_FINITE, TOO_FAR, TILTED = 1.0, 2.0, 3.0

II, NOMINAL = 0, 1


class GroundConstants(NamedTuple):
    """One world's fixed numbers: its loop, its law's gains, the mapper's limits, the predictor's."""

    dt: float                   # physics step, s
    every: int                  # physics steps per onboard update
    pos_every: int              # physics steps per ground tick
    n_steps: int                # physics steps of the run
    disturbed: bool
    delay_s: float              # the telemetry's delay, s
    noise_on: Any               # (4,) bool: position, velocity, attitude, rate noise on
    law: int                    # II or NOMINAL
    axes: F64                   # (3, 10): k_P, k_I, k_D, gamma_1, gamma_2, sigma_1, sigma_2, G, |e_I| max, adapts m/b
    single: bool                # Remark 4: one m/b for the three axes
    bounds: F64                 # lo1, hi1, mb_lo, mb_hi, m_N/b_N
    mapper: F64                 # uz_min, tan(tilt max), f_min, f_max, filter tau, f_full
    predict: bool
    fixed_horizon: bool
    horizon_s: float
    hold_s: float
    max_horizon_s: float
    predictor: PredictorConstants
    diverge_m: float            # position error that counts as diverged, m
    cos_tilt: float             # cos of the tilt that counts as diverged


class GroundState(NamedTuple):
    """One world's changing state besides the vehicle's records (all arrays, changed in place).

    ``law``: e_I (0:3), theta_hat_1 (3:6), theta_hat_2 (6:9), the held totals (9:12, 12:15);
    ``flags``: held (0), the law's t_prev (1, NaN: none), the step's m/b (2), the step's last
    time (3), the last m/b of the law (4, the score's), the mapper's t_prev (5), has previous
    angles (6), previous phi_d, theta_d (7, 8), filtered rates (9, 10), tilt / thrust limited (11, 12).
    ``noise``: the sensor's blocks (4, 1024, 3) and ``cursor`` (4,).
    ``ref``: per tick (the target time, p, v, a, j, yaw, yaw rate, the sample's own t) at the
    target time; ``ref_now``: (t, p) at the tick's own time. ``trace_t``/``trace_err``: the
    score's samples; ``prog``: tick, phase (0: ground next, 1: physics), physics steps done,
    status; ``out``: divergence kind, t, the true position and reference there, q_x, q_y.
    """

    law: F64
    flags: F64
    predictor: PredictorArrays
    ring: F64
    ring_count: F64
    noise: F64
    cursor: I64
    ref: F64
    ref_now: F64
    trace_t: F64
    trace_err: F64
    prog: I64
    out: F64


class BatchWorld(NamedTuple):
    """What :func:`run_worlds` needs of one world."""

    records: WorldRecords
    k: GroundConstants
    g: GroundState


@jit
def _sample(k: GroundConstants, g: GroundState, t: float) -> tuple[int, float, Any, Any]:
    """The telemetry sample at t: (-1 needs noise | 0 none | 1 found, t_s, p, v), noise drawn in
    the sensor's order (position, velocity, attitude, rates: attitude and rates are drawn for the
    stream's sake only, the ground's law uses neither)."""
    row = newest_row(g.ring, int(g.ring_count[0]), t - k.delay_s + 1e-9)
    zero = (0.0, 0.0, 0.0)
    if row < 0:
        return 0, 0.0, zero, zero
    for s in range(4):
        if k.noise_on[s] and g.cursor[s] >= g.noise.shape[1]:
            return -1, 0.0, zero, zero
    r = g.ring[row]
    p = (r[1], r[2], r[3])
    v = (r[4], r[5], r[6])
    if k.noise_on[0]:
        n = g.noise[0, g.cursor[0]]
        p = (p[0] + n[0], p[1] + n[1], p[2] + n[2])
    if k.noise_on[1]:
        n = g.noise[1, g.cursor[1]]
        v = (v[0] + n[0], v[1] + n[1], v[2] + n[2])
    for s in range(4):
        if k.noise_on[s]:
            g.cursor[s] += 1
    return 1, r[0], p, v


@jit
def _finite3(a: Any) -> bool:
    return math.isfinite(a[0] + a[1] + a[2])


@jit
def _law(k: GroundConstants, g: GroundState, t: float, p: Any, v: Any, ref: F64,
         adapt: bool) -> tuple[bool, float, float, float, float]:
    """The position law at t on the (predicted) state: (ok, u, m/b used). Not ok: a
    non-finite input (the law's ControlError)."""
    if not (_finite3(p) and _finite3(v) and math.isfinite(ref[1] + ref[2] + ref[3] + ref[4] + ref[5] + ref[6]
                                                          + ref[7] + ref[8] + ref[9])):
        return False, 0.0, 0.0, 0.0, 0.0
    f, L, ax = g.flags, g.law, k.axes
    dt = 0.0 if f[1] != f[1] else t - f[1]
    f[1] = t
    if k.law == NOMINAL:
        mb_n = k.bounds[4]
        r0 = _nominal(k, L, 0, dt, p, v, ref)
        r1 = _nominal(k, L, 1, dt, p, v, ref)
        r2 = _nominal(k, L, 2, dt, p, v, ref)
        return True, mb_n * r0, mb_n * r1, mb_n * r2, mb_n
    if not math.isfinite(ref[10] + ref[11] + ref[12]):
        return False, 0.0, 0.0, 0.0, 0.0
    held = (not adapt) and f[0] != 0.0
    for i in range(3):
        eP, eD = p[i] - ref[1 + i], v[i] - ref[4 + i]
        if dt > 0.0:
            L[i], L[3 + i], L[6 + i] = integrate_axis(
                ax[i, 0], ax[i, 1], ax[i, 2], ax[i, 3], ax[i, 4], ax[i, 5], ax[i, 6], ax[i, 7], ax[i, 8],
                ax[i, 9] != 0.0, dt, L[i], eP, eD, ref[4 + i], ref[7 + i], ref[10 + i], L[3 + i], L[6 + i], adapt)
    r0, mb0 = _ii_output(k, L, 0, p, v, ref, held)
    r1, mb1 = _ii_output(k, L, 1, p, v, ref, held)
    r2, mb2 = _ii_output(k, L, 2, p, v, ref, held)
    f[0] = 1.0
    if k.single:
        mb0 = mb1 = mb2
    return True, mb0 * r0, mb1 * r1, mb2 * r2, mb2


@jit
def _nominal(k: GroundConstants, L: F64, i: int, dt: float, p: Any, v: Any, ref: F64) -> float:
    """Eq. (47) on axis i: e_I updated in place; r."""
    ax = k.axes
    L[i], r = nominal_axis(ax[i, 0], ax[i, 1], ax[i, 2], ax[i, 7], ax[i, 8], dt, L[i],
                           p[i] - ref[1 + i], v[i] - ref[4 + i], ref[7 + i])
    return r


@jit
def _ii_output(k: GroundConstants, L: F64, i: int, p: Any, v: Any, ref: F64, held: bool) -> tuple[float, float]:
    """The I&I law's outputs on axis i (eqs. 17, 19): theta_hat and the held totals updated in
    place; (r, the m/b total)."""
    ax = k.axes
    th1, th2, r, _, _, theta_1, mb_i, _ = output_axis(
        ax[i, 0], ax[i, 1], ax[i, 2], ax[i, 3], ax[i, 4], ax[i, 7], ax[i, 9] != 0.0, k.bounds[0], k.bounds[1],
        k.bounds[2], k.bounds[3], L[i], p[i] - ref[1 + i], v[i] - ref[4 + i], ref[4 + i], ref[7 + i],
        L[3 + i], L[6 + i], held, L[9 + i], L[12 + i])
    L[3 + i], L[6 + i] = th1, th2
    L[9 + i], L[12 + i] = theta_1, mb_i
    return r, mb_i


@jit
def _control_step(r: WorldRecords, k: GroundConstants, g: GroundState, t_now: float, t_s: float, p: Any,
                  v: Any, tick: int) -> int:
    """ControlStep.update on one sample and the setpoint into the onboard record; a status."""
    f = g.flags
    t = target_time_after(k.predict, k.fixed_horizon, k.horizon_s, k.hold_s, k.max_horizon_s, t_s, t_now - t_s,
                          f[3])
    ref = g.ref[tick]
    if ref[0] != t:
        return REF_MISMATCH
    airborne = r.body[0].on_ground == 0.0
    pp, pv = p, v
    if t > t_s and k.predict:
        mb_step = f[2]
        if not (mb_step > 0.0 and math.isfinite(mb_step)):
            return CONTROL_ERROR
        _, _, px, py, pz, vx, vy, vz = predict_state(k.predictor, g.predictor, t_s, p, v, t, 1.0 / mb_step,
                                                     airborne)
        pp, pv = (px, py, pz), (vx, vy, vz)
    adapt = airborne and not (f[11] != 0.0 or f[12] != 0.0)
    ok, ux, uy, uz, mb = _law(k, g, t, pp, pv, ref, adapt)
    if not ok or not math.isfinite(ux + uy + uz + ref[13] + ref[14]):
        return CONTROL_ERROR
    m = k.mapper
    dt_m = 0.0 if f[5] != f[5] else t - f[5]
    f[5] = t
    phi_d, theta_d, f_lim, f[9], f[10], tilt_lim, thrust_lim = map_u(
        m[0], m[1], m[2], m[3], m[4], ux, uy, uz, ref[13], dt_m, f[6] != 0.0, f[7], f[8], f[9], f[10])
    f[11], f[12] = (1.0 if tilt_lim else 0.0), (1.0 if thrust_lim else 0.0)
    f[6], f[7], f[8] = 1.0, phi_d, theta_d
    rates = (0.0, 0.0, 0.0)
    if m[4] > 0.0:
        rates = body_rates_from_euler_rates_jit(phi_d, theta_d, (f[9], f[10], ref[14]))
    q = quat_from_euler_jit(phi_d, theta_d, wrap_pi_jit(ref[13]))
    if k.predict:
        zx, zy, zz = body_z_axis_jit(q)
        t_eff = t if k.fixed_horizon else t - k.hold_s
        if not record_setpoint(k.predictor, g.predictor, t_eff, f_lim * zx, f_lim * zy, f_lim * zz):
            return HISTORY_FULL
    if mb > 0.0 and math.isfinite(mb):
        f[2] = mb
    f[3] = t
    f[4] = mb
    onb = r.onboard[0]
    onb.has_setpoint = 1.0
    onb.thrust = f_lim / m[5]
    onb.rates_d[0], onb.rates_d[1], onb.rates_d[2] = rates[0], rates[1], rates[2]
    onb.q_d[0], onb.q_d[1], onb.q_d[2], onb.q_d[3] = q[0], q[1], q[2], q[3]
    onb.theta_d[0], onb.theta_d[1], onb.theta_d[2] = euler_from_quat_jit(q)
    onb.t_prop = math.nan
    return RUNNING


@jit
def _score_sample(r: WorldRecords, k: GroundConstants, g: GroundState, tick: int, t_now: float,
                  ref_p: Any) -> bool:
    """The score's sample at the tick and the divergence check (ClosedLoopSim's); True: diverged."""
    b = r.body[0]
    g.trace_t[tick] = t_now
    for i in range(3):
        g.trace_err[tick, i] = b.position[i] - ref_p[i]
    total = 0.0
    for i in range(3):
        total += b.position[i] + b.velocity[i] + b.body_rates[i]
    for i in range(4):
        total += b.attitude[i] + b.rotor_speeds[i]
    kind = 0.0
    if not math.isfinite(total):
        kind = NON_FINITE
    else:
        dx, dy, dz = b.position[0] - ref_p[0], b.position[1] - ref_p[1], b.position[2] - ref_p[2]
        if math.sqrt(dx * dx + dy * dy + dz * dz) > k.diverge_m:
            kind = TOO_FAR
        elif 1.0 - 2.0 * (b.attitude[1] * b.attitude[1] + b.attitude[2] * b.attitude[2]) < k.cos_tilt:
            kind = TILTED
    if kind == 0.0:
        return False
    o = g.out
    o[0], o[1] = kind, t_now
    o[2], o[3], o[4] = b.position[0], b.position[1], b.position[2]
    o[5], o[6], o[7] = ref_p[0], ref_p[1], ref_p[2]
    o[8] = b.attitude[1]
    o[9] = b.attitude[2]
    return True


@jit
def _run_world(w: BatchWorld) -> int:
    """Advance one world until it finishes, diverges or needs Python; its status."""
    r, k, g = w.records, w.k, w.g
    prog = g.prog
    n_ticks = (k.n_steps + k.pos_every - 1) // k.pos_every
    while prog[0] < n_ticks:
        tick = prog[0]
        if prog[1] == 0:
            t_now = prog[2] * k.dt
            found, t_s, p, v = _sample(k, g, t_now)
            if found < 0:
                return NEED_SENSOR_NOISE
            ref_p = (g.ref_now[tick, 1], g.ref_now[tick, 2], g.ref_now[tick, 3])
            if found > 0:
                status = _control_step(r, k, g, t_now, t_s, p, v, tick)
                if status != RUNNING:
                    return status
                ref = g.ref[tick]
                if ref[15] == t_now:    # undelayed: the same reference scores the tick
                    ref_p = (ref[1], ref[2], ref[3])
            if _score_sample(r, k, g, tick, t_now, ref_p):
                prog[0] += 1
                return DIVERGED
            prog[1] = 1
        end = min((tick + 1) * k.pos_every, k.n_steps)
        done, status = advance_steps(r, prog[2], end - prog[2], k.every, k.dt, True, k.disturbed)
        prog[2] += done
        if status == NEED_NOISE:
            return NEED_WORLD_NOISE
        if status != DONE:
            return PHYSICS_ERROR
        prog[1] = 0
        prog[0] += 1
    return FINISHED


@jit
def new_world_list(w: BatchWorld) -> Any:
    """A typed List holding ``w`` (made in compiled code, so the list's own code is cached too)."""
    worlds = List()
    worlds.append(w)
    return worlds


@jit
def append_world(worlds: Any, w: BatchWorld) -> None:
    """``w`` appended to a list of :func:`new_world_list` (the same record types)."""
    worlds.append(w)


@jit
def run_worlds(worlds: Any) -> int:
    """Advance every RUNNING world of the list (a numba typed List of :class:`BatchWorld`);
    returns how many still need Python (noise to refill). Each world's status is in prog[3]."""
    pending = 0
    for i in range(len(worlds)):
        g = worlds[i].g
        if g.prog[3] == RUNNING:
            status = _run_world(worlds[i])
            if NEED_SENSOR_NOISE <= status <= NEED_WORLD_NOISE:
                pending += 1
                g.prog[3] = RUNNING + 100 + status     # parked: the engine refills and resumes it
            else:
                g.prog[3] = status
    return pending
