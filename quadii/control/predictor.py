"""State predictor: the delayed telemetry sample rolled forward to when the next setpoint acts.

The ground's position loop answers a sample that is already ``age`` old, and its setpoint
reaches the vehicle ``uplink`` later and is then held until the next one (the onboard hold).
Without compensation the whole round trip sits inside the loop as a pure delay. The predictor
propagates the sample, taken at vehicle time ``t_s``, to the vehicle time ``t_f`` at which the
setpoint about to be computed takes effect, with the translational model of eqs. (10)/(11)
without the (small, estimated) aerodynamic damping::

    xi_ddot = u / (m/b)_hat - g e3          u = f_bar R_d e3, world ENU, rad^2/s^2

where ``u`` is what the vehicle is actually executing at each instant: the setpoints the
ground sent (after the thrust and tilt limits), each in effect from the vehicle time it took
effect (``record``) until the next one, and ``(m/b)_hat`` is the law's CURRENT estimate
(the whole history is converted with it: a better estimate improves the old segments too).
Between the samples the acceleration is piecewise constant, so the propagation is exact
(``p += v dt + a dt^2 / 2``, ``v += a dt``): a constant-acceleration history is predicted
without error (tests/test_predictor.py).

The model's own error (a wrong m/b estimate, the nominal law's fixed m_N/b_N, a steady
wind) is a nearly constant acceleration the model does not know: rolled over the horizon it
becomes a position bias of ``b H^2 / 2`` that the law then "corrects" (e.g. 2.6 cm in height
at H = 0.1 s with m/b 1.5x the nominal). The predictor therefore estimates it: on every
sample, the measured velocity change over the last ``bias_window_s`` minus the modelled one,
divided by the baseline, low-pass filtered (``bias_filter_s``) and bounded; the estimate
is added to the model's acceleration. With a correct model the estimate stays 0.

Optionally (``lag_s > 0``) the executed ``u`` follows the commanded one through a first-order
lag (the attitude loop's and the motors' response lumped into one time constant), integrated
exactly over each segment; each recorded setpoint keeps the lag state at its time, so any
instant's lag state is one exponential away. The predictor keeps no state but the history of
setpoints and samples and the bias estimate (bit-identical replays need only the same inputs
in the same order). Cost: one bisection and the segments inside the horizon per prediction,
the segments since the previous sample for the bias.

Contract: ``predict`` never goes back in time (``t_f < t_s`` returns the sample unchanged),
the horizon ``t_f - t_s`` is limited to ``max_horizon_s`` (a stale sample is not extrapolated
for seconds), and before any setpoint is known the acceleration is taken as zero (a vehicle
at rest on the ground). Frames: world ENU; times: vehicle seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from quadii.control.base import require_finite
from quadii.jit import jit, jitable
from quadii.types import Vec3, VehicleState

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

#: samples kept for the bias baseline (at most; the baseline is bias_window_s long)
HISTORY_LENGTH = 150
#: setpoints kept beyond the window every prediction and baseline needs, before the old ones go
PRUNE_AFTER = 64


@dataclass(frozen=True, slots=True)
class PredictorConfig:
    """The predictor's settings (the ``predictor:`` mapping of a controller file).

    Attributes:
        enabled: predict (True) or hand the law the sample as it is (False).
        horizon_s: None: ``t_f`` comes from the delay estimates (sample age + uplink + hold);
            a number: a fixed horizon from the sample's time, s.
        hold_s: added to the automatic horizon for the onboard hold, s (a setpoint acts from
            its arrival until the next one: half a control period centres the prediction on
            the hold).
        lag_s: time constant of the first-order lag of the executed u (0: none), s.
        max_horizon_s: the largest horizon used, s.
        bias_filter_s: time constant of the model-error (acceleration bias) estimate, s; 0: off.
        bias_window_s: the baseline over which measured and modelled velocity changes are
            compared, s.
        bias_max_mps2: bound on each axis of the bias estimate, m/s^2.
    """

    enabled: bool = True
    horizon_s: float | None = None
    hold_s: float = 0.0
    lag_s: float = 0.03
    max_horizon_s: float = 0.35
    bias_filter_s: float = 0.5
    bias_window_s: float = 0.5
    bias_max_mps2: float = 10.0


class PredictorConstants(NamedTuple):
    """The predictor's numbers as the compiled functions take them (see :class:`PredictorConfig`)."""

    g: float
    lag: float
    max_horizon: float
    bias_filter: float
    bias_window: float
    bias_max: float
    keep: float                 # setpoints older than this (s) before the newest are not needed


class PredictorArrays(NamedTuple):
    """The predictor's state: the setpoint history (times ``ht``, commands ``hu``, lag states
    ``hf``, count ``hn[0]``) and the bias baseline's ring of samples (time ``st``, velocity ``sv``,
    the lagged u's integral since the previous sample ``si`` and that interval ``sd``; head
    and length in ``sh``), and the bias estimate (m/s^2, world ENU)."""

    ht: F64
    hu: F64
    hf: F64
    hn: I64
    st: F64
    sv: F64
    si: F64
    sd: F64
    sh: I64
    bias: F64


def new_arrays(capacity: int) -> PredictorArrays:
    """Empty history for ``capacity`` setpoints."""
    return PredictorArrays(np.zeros(capacity), np.zeros((capacity, 3)), np.zeros((capacity, 3)),
                           np.zeros(1, dtype=np.int64), np.zeros(HISTORY_LENGTH), np.zeros((HISTORY_LENGTH, 3)),
                           np.zeros((HISTORY_LENGTH, 3)), np.zeros(HISTORY_LENGTH), np.zeros(2, dtype=np.int64),
                           np.zeros(3))


def constants_of(gravity_mps2: float, c: PredictorConfig) -> PredictorConstants:
    return PredictorConstants(gravity_mps2, c.lag_s, c.max_horizon_s, c.bias_filter_s, c.bias_window_s,
                              c.bias_max_mps2, c.bias_window_s + c.max_horizon_s + 1.0)


def capacity_for(config: PredictorConfig, setpoints_per_s: float) -> int:
    """History capacity for setpoints at ``setpoints_per_s`` (what is kept, plus the pruning slack)."""
    keep = config.bias_window_s + config.max_horizon_s + 1.0
    return math.ceil(keep * setpoints_per_s) + 2 * PRUNE_AFTER + 8


@jitable
def target_time_after(enabled: bool, fixed: bool, horizon_s: float, hold_s: float, max_horizon_s: float,
                      t_sample: float, horizon_in: float, t_last: float) -> float:
    """When the setpoint answering a sample taken at ``t_sample`` acts onboard, vehicle s.

    ``horizon_in``: sample age + expected uplink, s; the onboard hold ``hold_s`` is added, or
    the fixed ``horizon_s`` replaces both (``fixed``); capped at ``max_horizon_s``; the
    sample's own time when prediction is off (``enabled`` False). Always after ``t_last``, the
    previous step's time (a step that would not move forward gets 1 us more), and never before
    the sample. Shared by :class:`quadii.ground.control_step.ControlStep` and the batched sweep.
    """
    if not enabled:
        return t_sample
    h = horizon_s if fixed else horizon_in + hold_s
    if not h > 0.0:             # NaN or nothing known: no prediction
        h = 0.0
    t = t_sample + min(h, max_horizon_s)
    return t if t > t_last else max(t_last + 1e-6, t_sample)


@jitable
def _segment(p: float, v: float, uf: float, c: float, dt: float, inv_mb: float, g: float,
             lag: float, e: float) -> tuple[float, float, float]:
    """One axis over dt under command c (u units), lag state uf: (p, v, uf) at the end.

    g is this axis's constant acceleration offset (gravity on z, minus the bias estimate);
    e = exp(-dt / lag), the same for the three axes (computed once by the caller).
    """
    if lag <= 0.0:
        a = c * inv_mb - g
        return p + v * dt + 0.5 * a * dt * dt, v + a * dt, c
    d = uf - c                            # u_f(t) = c + d e^{-t/lag}
    a_c = c * inv_mb - g
    one_minus = 1.0 - e
    v_new = v + a_c * dt + d * inv_mb * lag * one_minus
    p_new = p + v * dt + 0.5 * a_c * dt * dt + d * inv_mb * lag * (dt - lag * one_minus)
    return p_new, v_new, c + d * e


@jitable
def _bisect_right(times: F64, n: int, x: float) -> int:
    """The index of the first of times[:n] (ascending) greater than x."""
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) // 2
        if x < times[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@jitable
def _lagged(k: PredictorConstants, a: PredictorArrays, i: int, t: float) -> tuple[float, float, float]:
    """The lag state at t >= setpoint i's time, with setpoint i's command in effect."""
    c = a.hu[i]
    if k.lag <= 0.0:
        return c[0], c[1], c[2]
    e = math.exp(-(t - a.ht[i]) / k.lag)
    uf = a.hf[i]
    return c[0] + (uf[0] - c[0]) * e, c[1] + (uf[1] - c[1]) * e, c[2] + (uf[2] - c[2]) * e


@jitable
def record_setpoint(k: PredictorConstants, a: PredictorArrays, t_effect: float, ux: float, uy: float,
                    uz: float) -> bool:
    """The setpoint u acts from vehicle time t_effect (see :meth:`StatePredictor.record`).
    False: the history is full (nothing recorded; the caller grows it)."""
    n = a.hn[0]
    while n > 0 and a.ht[n - 1] >= t_effect:
        n -= 1
    if n >= a.ht.shape[0]:
        a.hn[0] = n
        return False
    if n == 0:
        fx, fy, fz = ux, uy, uz
    else:
        fx, fy, fz = _lagged(k, a, n - 1, t_effect)
    a.ht[n] = t_effect
    a.hu[n, 0], a.hu[n, 1], a.hu[n, 2] = ux, uy, uz
    a.hf[n, 0], a.hf[n, 1], a.hf[n, 2] = fx, fy, fz
    n += 1
    # older setpoints are not needed: every prediction and baseline starts after this
    cut = _bisect_right(a.ht, n, t_effect - k.keep) - 1
    if cut > PRUNE_AFTER:
        for i in range(n - cut):
            a.ht[i] = a.ht[i + cut]
            for j in range(3):
                a.hu[i, j] = a.hu[i + cut, j]
                a.hf[i, j] = a.hf[i + cut, j]
        n -= cut
    a.hn[0] = n
    return True


@jitable
def _integral(k: PredictorConstants, a: PredictorArrays, t_a: float,
              t_b: float) -> tuple[bool, float, float, float]:
    """(known, the integral of the executed (lagged) u over [t_a, t_b], rad^2/s): not known
    before the first setpoint."""
    n = a.hn[0]
    times = a.ht
    i = _bisect_right(times, n, t_a) - 1
    if i < 0:
        return False, 0.0, 0.0, 0.0
    lag = k.lag
    c = a.hu[i]
    f0, f1, f2 = _lagged(k, a, i, t_a)
    o0 = o1 = o2 = 0.0
    t = t_a
    j = i + 1
    while True:
        t_end = times[j] if j < n and times[j] < t_b else t_b
        dt = t_end - t
        if dt > 0.0:
            if lag > 0.0:
                e = math.exp(-dt / lag)
                w = lag * (1.0 - e)
                o0 += c[0] * dt + (f0 - c[0]) * w
                o1 += c[1] * dt + (f1 - c[1]) * w
                o2 += c[2] * dt + (f2 - c[2]) * w
                f0, f1, f2 = c[0] + (f0 - c[0]) * e, c[1] + (f1 - c[1]) * e, c[2] + (f2 - c[2]) * e
            else:
                o0 += c[0] * dt
                o1 += c[1] * dt
                o2 += c[2] * dt
        if t_end >= t_b:
            return True, o0, o1, o2
        t, c = t_end, a.hu[j]
        j += 1


@jitable
def _push_sample(a: PredictorArrays, t: float, v: tuple[float, float, float],
                 integral: tuple[float, float, float], dt: float) -> None:
    """Append to the baseline ring (the oldest is dropped when it is full)."""
    cap = a.st.shape[0]
    head, length = a.sh[0], a.sh[1]
    if length == cap:
        head = (head + 1) % cap
        length -= 1
    r = (head + length) % cap
    a.st[r] = t
    a.sd[r] = dt
    for i in range(3):
        a.sv[r, i] = v[i]
        a.si[r, i] = integral[i]
    a.sh[0], a.sh[1] = head, length + 1


@jitable
def _learn_bias(k: PredictorConstants, a: PredictorArrays, t_s: float, v_s: tuple[float, float, float],
                inv_mb: float) -> None:
    """Measured minus modelled velocity change over the baseline, filtered into ``bias``."""
    cap = a.st.shape[0]
    head, length = a.sh[0], a.sh[1]
    if length > 0 and t_s <= a.st[(head + length - 1) % cap]:
        return                      # not a newer sample: nothing to learn
    t_prev = a.st[(head + length - 1) % cap] if length > 0 else t_s
    known = False
    i0 = i1 = i2 = 0.0
    if length > 0:
        known, i0, i1, i2 = _integral(k, a, t_prev, t_s)
    if not known or t_s - t_prev > k.bias_window:
        # a gap (or the vehicle's clock stepped), or no setpoint known: a new baseline
        a.sh[0], a.sh[1] = 0, 0
        _push_sample(a, t_s, v_s, (0.0, 0.0, 0.0), 0.0)
        return
    _push_sample(a, t_s, v_s, (i0, i1, i2), t_s - t_prev)
    head, length = a.sh[0], a.sh[1]
    while length > 2 and a.st[(head + 1) % cap] <= t_s - k.bias_window:
        head = (head + 1) % cap
        length -= 1
    a.sh[0], a.sh[1] = head, length
    t_0 = a.st[head]
    span = t_s - t_0
    if span < 0.5 * k.bias_window:
        return                      # too short a baseline
    ix = iy = iz = 0.0
    r = head
    for _ in range(1, length):                      # the samples after the first, oldest first
        r = r + 1 if r + 1 < cap else 0
        ix += a.si[r, 0]
        iy += a.si[r, 1]
        iz += a.si[r, 2]
    dv = (ix * inv_mb, iy * inv_mb, iz * inv_mb - k.g * span)
    dt = t_s - t_prev
    alpha = dt / (k.bias_filter + dt)
    lim = k.bias_max
    for i in range(3):
        raw = (v_s[i] - a.sv[head, i] - dv[i]) / span
        b = a.bias[i] + alpha * (raw - a.bias[i])
        a.bias[i] = lim if b > lim else (-lim if b < -lim else b)


@jitable
def _propagate(k: PredictorConstants, a: PredictorArrays, p0: tuple[float, float, float],
               v0: tuple[float, float, float], t_a: float, t_b: float,
               inv_mb: float) -> tuple[float, float, float, float, float, float]:
    """(p, v) at t_b from (p0, v0) at t_a under the recorded setpoints, model + bias."""
    lag = k.lag
    o0, o1, o2 = -a.bias[0], -a.bias[1], k.g - a.bias[2]     # the constant part of -a per axis
    px, py, pz = p0
    vx, vy, vz = v0
    fx = fy = fz = 0.0              # (scalars, not lists: no allocation in the compiled loop)
    n = a.hn[0]
    times = a.ht
    i = _bisect_right(times, n, t_a) - 1
    ci = i                          # the setpoint in effect (-1: nothing sent yet: a = 0)
    if i >= 0:
        fx, fy, fz = _lagged(k, a, i, t_a)
    t = t_a
    j = i + 1
    while True:
        t1 = times[j] if j < n and times[j] < t_b else t_b
        dt = t1 - t
        if dt > 0.0:
            if ci < 0:              # a vehicle at rest, zero acceleration
                px, py, pz = px + vx * dt, py + vy * dt, pz + vz * dt
            else:
                c = a.hu[ci]
                e = math.exp(-dt / lag) if lag > 0.0 else 0.0
                px, vx, fx = _segment(px, vx, fx, c[0], dt, inv_mb, o0, lag, e)
                py, vy, fy = _segment(py, vy, fy, c[1], dt, inv_mb, o1, lag, e)
                pz, vz, fz = _segment(pz, vz, fz, c[2], dt, inv_mb, o2, lag, e)
            t = t1
        if t1 >= t_b:
            return px, py, pz, vx, vy, vz
        ci = j
        j += 1


@jitable
def predict_state(k: PredictorConstants, a: PredictorArrays, t_s: float, p: tuple[float, float, float],
                  v: tuple[float, float, float], t_f: float, inv_mb: float,
                  airborne: bool) -> tuple[bool, float, float, float, float, float, float, float]:
    """(moved, t, p, v): the sample (t_s, p, v) at t_f (see :meth:`StatePredictor.predict`);
    ``moved`` False: the horizon is not positive and the sample stands as it is."""
    if airborne and k.bias_filter > 0.0:
        _learn_bias(k, a, t_s, v, inv_mb)
    horizon = min(t_f - t_s, k.max_horizon)
    if not horizon > 0.0:
        return False, t_s, p[0], p[1], p[2], v[0], v[1], v[2]
    if not airborne:
        return True, t_s + horizon, p[0], p[1], p[2], v[0], v[1], v[2]
    px, py, pz, vx, vy, vz = _propagate(k, a, p, v, t_s, t_s + horizon, inv_mb)
    return True, t_s + horizon, px, py, pz, vx, vy, vz


@jit
def _record_entry(k: PredictorConstants, a: PredictorArrays, t_effect: float, ux: float, uy: float,
                  uz: float) -> bool:
    return record_setpoint(k, a, t_effect, ux, uy, uz)


@jit
def _predict_entry(k: PredictorConstants, a: PredictorArrays, t_s: float, p: tuple[float, float, float],
                   v: tuple[float, float, float], t_f: float, inv_mb: float,
                   airborne: bool) -> tuple[bool, float, float, float, float, float, float, float]:
    return predict_state(k, a, t_s, p, v, t_f, inv_mb, airborne)


_WARM = False


def _warm_up() -> None:
    """Compile (the first run after an install) or load the predictor's compiled functions now,
    once per process: a flight builds its predictor before it connects, so its first control
    step in the air does not wait seconds for the compiler."""
    global _WARM
    if _WARM:
        return
    _WARM = True
    k = constants_of(9.81, PredictorConfig())
    a = new_arrays(capacity_for(PredictorConfig(), 100.0))
    _record_entry(k, a, 0.0, 0.0, 0.0, 1.0)
    _predict_entry(k, a, 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.01, 1.0, True)


class StatePredictor:
    """Rolls a telemetry sample forward with the setpoints in effect since it was taken.

    Its state is :class:`PredictorArrays` and its work the functions above, compiled (the
    batched sweep calls the same functions inside its own compiled loop).

    Args:
        gravity_mps2: g of the model, m/s^2.
        config: PredictorConfig.
        setpoints_per_s: the expected setpoint rate, Hz (sizes the history; it grows if needed).
    """

    def __init__(self, gravity_mps2: float, config: PredictorConfig, setpoints_per_s: float = 100.0) -> None:
        self.g = gravity_mps2
        self.config = config
        self.constants = constants_of(gravity_mps2, config)
        self.arrays = new_arrays(capacity_for(config, setpoints_per_s))
        _warm_up()

    @property
    def bias(self) -> list[float]:
        """The model-error (acceleration bias) estimate, m/s^2, world ENU."""
        return [float(b) for b in self.arrays.bias]

    def reset(self) -> None:
        """Forget the setpoints, samples and bias (take-off: nothing sent before acts any more)."""
        a = self.arrays
        a.hn[0] = 0
        a.sh[:] = 0
        a.bias[:] = 0.0

    def record(self, t_effect: float, u: Vec3) -> None:
        """The setpoint u (world ENU, rad^2/s^2) acts on the vehicle from vehicle time t_effect, s.

        A setpoint recorded for a time before the newest one replaces the history from that time
        on (the later ones were never executed as predicted).
        """
        require_finite("predictor setpoint", u, (t_effect,))
        while not _record_entry(self.constants, self.arrays, float(t_effect), float(u[0]), float(u[1]),
                                float(u[2])):
            self._grow()

    def _grow(self) -> None:
        a = self.arrays
        n = int(a.hn[0])
        cap = 2 * a.ht.shape[0]
        ht, hu, hf = np.zeros(cap), np.zeros((cap, 3)), np.zeros((cap, 3))
        ht[:n], hu[:n], hf[:n] = a.ht[:n], a.hu[:n], a.hf[:n]
        self.arrays = a._replace(ht=ht, hu=hu, hf=hf)

    def horizon(self, sample_age_s: float, uplink_s: float) -> float:
        """How far ahead of the sample its setpoint acts, s: fixed, or age + uplink + hold."""
        c = self.config
        if c.horizon_s is not None:
            return c.horizon_s
        return sample_age_s + uplink_s + c.hold_s

    def predict(self, state: VehicleState, t_f: float, mb: float, airborne: bool = True) -> VehicleState:
        """The state at vehicle time t_f (s) from ``state`` (taken at state.t) with m/b = mb.

        ``airborne=False`` (the vehicle's landed detector says it is on the ground): the ground
        holds it, whatever the model says the thrust would do: the sample's position and
        velocity are returned at t_f, and nothing is learned. Attitude and body rates are
        passed through (the position law uses neither).
        """
        if not (mb > 0.0 and math.isfinite(mb)):
            raise ValueError(f"predictor m/b = {mb!r}: expected a finite value > 0")
        p, v = state.position, state.velocity
        moved, t, px, py, pz, vx, vy, vz = _predict_entry(
            self.constants, self.arrays, float(state.t), (float(p[0]), float(p[1]), float(p[2])),
            (float(v[0]), float(v[1]), float(v[2])), float(t_f), 1.0 / mb, bool(airborne))
        if not moved:
            return state
        return VehicleState(t=t, position=(px, py, pz), velocity=(vx, vy, vz), attitude=state.attitude,
                            body_rates=state.body_rates)
