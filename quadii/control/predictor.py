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

import bisect
import math
from collections import deque
from dataclasses import dataclass

from quadii.control.base import require_finite
from quadii.types import Vec3, VehicleState

#: samples kept for the bias baseline (at most; the baseline is bias_window_s long)
HISTORY_LENGTH = 150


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


def _segment(p: float, v: float, uf: float, c: float, dt: float, inv_mb: float, g: float,
             lag: float) -> tuple[float, float, float]:
    """One axis over dt under command c (u units), lag state uf: (p, v, uf) at the end.

    g is this axis's constant acceleration offset (gravity on z, minus the bias estimate).
    """
    if lag <= 0.0:
        a = c * inv_mb - g
        return p + v * dt + 0.5 * a * dt * dt, v + a * dt, c
    e = math.exp(-dt / lag)
    d = uf - c                            # u_f(t) = c + d e^{-t/lag}
    a_c = c * inv_mb - g
    one_minus = 1.0 - e
    v_new = v + a_c * dt + d * inv_mb * lag * one_minus
    p_new = p + v * dt + 0.5 * a_c * dt * dt + d * inv_mb * lag * (dt - lag * one_minus)
    return p_new, v_new, c + d * e


class StatePredictor:
    """Rolls a telemetry sample forward with the setpoints in effect since it was taken.

    Args:
        gravity_mps2: g of the model, m/s^2.
        config: PredictorConfig.
    """

    def __init__(self, gravity_mps2: float, config: PredictorConfig) -> None:
        self.g = gravity_mps2
        self.config = config
        #: setpoints: (t_k, u_k, the lag state at t_k), and their times (for bisection)
        self._history: list[tuple[float, Vec3, Vec3]] = []
        self._times: list[float] = []
        #: bias baseline: (t_s, v_s, integral of the lagged u since the previous sample, its dt)
        self._samples: deque[tuple[float, Vec3, Vec3, float]] = deque(maxlen=HISTORY_LENGTH)
        self.bias: list[float] = [0.0, 0.0, 0.0]
        self._keep_s = config.bias_window_s + config.max_horizon_s + 1.0

    def reset(self) -> None:
        """Forget the setpoints, samples and bias (take-off: nothing sent before acts any more)."""
        self._history.clear()
        self._times.clear()
        self._samples.clear()
        self.bias = [0.0, 0.0, 0.0]

    def record(self, t_effect: float, u: Vec3) -> None:
        """The setpoint u (world ENU, rad^2/s^2) acts on the vehicle from vehicle time t_effect, s.

        A setpoint recorded for a time before the newest one replaces the history from that time
        on (the later ones were never executed as predicted).
        """
        require_finite("predictor setpoint", u, (t_effect,))
        h, times = self._history, self._times
        while times and times[-1] >= t_effect:
            h.pop()
            times.pop()
        uf = u if not h else self._lagged(h[-1], t_effect)
        h.append((t_effect, u, uf))
        times.append(t_effect)
        # older setpoints are not needed: every prediction and baseline starts after this
        cut = bisect.bisect_right(times, t_effect - self._keep_s) - 1
        if cut > 64:
            del h[:cut]
            del times[:cut]

    def _lagged(self, entry: tuple[float, Vec3, Vec3], t: float) -> Vec3:
        """The lag state at t >= the entry's time, with the entry's command in effect."""
        t_k, c, uf = entry
        lag = self.config.lag_s
        if lag <= 0.0:
            return c
        e = math.exp(-(t - t_k) / lag)
        return (c[0] + (uf[0] - c[0]) * e, c[1] + (uf[1] - c[1]) * e, c[2] + (uf[2] - c[2]) * e)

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
        inv_mb = 1.0 / mb
        t_s = state.t
        if airborne and self.config.bias_filter_s > 0.0:
            self._learn_bias(t_s, state.velocity, inv_mb)
        horizon = min(t_f - t_s, self.config.max_horizon_s)
        if not horizon > 0.0:
            return state
        if not airborne:
            return VehicleState(t=t_s + horizon, position=state.position, velocity=state.velocity,
                                attitude=state.attitude, body_rates=state.body_rates)
        p, v = self._propagate(state.position, state.velocity, t_s, t_s + horizon, inv_mb, self.bias)
        return VehicleState(t=t_s + horizon, position=p, velocity=v, attitude=state.attitude,
                            body_rates=state.body_rates)

    def _learn_bias(self, t_s: float, v_s: Vec3, inv_mb: float) -> None:
        """Measured minus modelled velocity change over the baseline, filtered into ``bias``."""
        c = self.config
        samples = self._samples
        if samples and t_s <= samples[-1][0]:
            return                      # not a newer sample: nothing to learn
        t_prev = samples[-1][0] if samples else t_s
        integral = self._integral(t_prev, t_s) if samples else None
        if integral is None or t_s - t_prev > c.bias_window_s:
            # a gap (or the vehicle's clock stepped), or no setpoint known: a new baseline
            samples.clear()
            samples.append((t_s, v_s, (0.0, 0.0, 0.0), 0.0))
            return
        samples.append((t_s, v_s, integral, t_s - t_prev))
        while len(samples) > 2 and samples[1][0] <= t_s - c.bias_window_s:
            samples.popleft()
        t_0, v_0 = samples[0][0], samples[0][1]
        span = t_s - t_0
        if span < 0.5 * c.bias_window_s:
            return                      # too short a baseline
        ix = iy = iz = 0.0
        for k in range(1, len(samples)):
            i_k = samples[k][2]
            ix += i_k[0]
            iy += i_k[1]
            iz += i_k[2]
        dv = (ix * inv_mb, iy * inv_mb, iz * inv_mb - self.g * span)
        dt = t_s - t_prev
        alpha = dt / (c.bias_filter_s + dt)
        lim = c.bias_max_mps2
        for i in range(3):
            raw = (v_s[i] - v_0[i] - dv[i]) / span
            b = self.bias[i] + alpha * (raw - self.bias[i])
            self.bias[i] = lim if b > lim else (-lim if b < -lim else b)

    def _integral(self, t_a: float, t_b: float) -> Vec3 | None:
        """The integral of the executed (lagged) u over [t_a, t_b], rad^2/s; None where no
        setpoint is known."""
        times, h = self._times, self._history
        i = bisect.bisect_right(times, t_a) - 1
        if i < 0:
            return None
        lag = self.config.lag_s
        c, uf = h[i][1], self._lagged(h[i], t_a)
        out = [0.0, 0.0, 0.0]
        t = t_a
        j = i + 1
        while True:
            t_end = times[j] if j < len(times) and times[j] < t_b else t_b
            dt = t_end - t
            if dt > 0.0:
                if lag > 0.0:
                    e = math.exp(-dt / lag)
                    w = lag * (1.0 - e)
                    for k in range(3):
                        d = uf[k] - c[k]
                        out[k] += c[k] * dt + d * w
                    uf = (c[0] + (uf[0] - c[0]) * e, c[1] + (uf[1] - c[1]) * e, c[2] + (uf[2] - c[2]) * e)
                else:
                    out[0] += c[0] * dt
                    out[1] += c[1] * dt
                    out[2] += c[2] * dt
            if t_end >= t_b:
                return (out[0], out[1], out[2])
            t, c = t_end, h[j][1]
            j += 1

    def _propagate(self, p0: Vec3, v0: Vec3, t_a: float, t_b: float, inv_mb: float,
                   bias: Vec3 | list[float]) -> tuple[Vec3, Vec3]:
        """(p, v) at t_b from (p0, v0) at t_a under the recorded setpoints, model + bias."""
        lag = self.config.lag_s
        offs = (-bias[0], -bias[1], self.g - bias[2])      # the constant part of -a per axis
        p, v = list(p0), list(v0)
        times, h = self._times, self._history
        i = bisect.bisect_right(times, t_a) - 1
        c: Vec3 | None = None       # the command in effect (None: nothing sent yet: a = 0)
        uf: list[float] = [0.0, 0.0, 0.0]
        if i >= 0:
            c = h[i][1]
            uf = list(self._lagged(h[i], t_a))
        t = t_a
        j = i + 1
        while j < len(times) and times[j] < t_b:
            t = self._advance(p, v, uf, c, t, times[j], inv_mb, offs, lag)
            c = h[j][1]
            j += 1
        self._advance(p, v, uf, c, t, t_b, inv_mb, offs, lag)
        return (p[0], p[1], p[2]), (v[0], v[1], v[2])

    @staticmethod
    def _advance(p: list[float], v: list[float], uf: list[float], c: Vec3 | None, t0: float,
                 t1: float, inv_mb: float, offs: Vec3, lag: float) -> float:
        """p, v, uf from t0 to t1 under command c (in place); returns t1."""
        dt = t1 - t0
        if dt <= 0.0:
            return t0
        if c is None:                # nothing sent yet: a vehicle at rest, zero acceleration
            for i in range(3):
                p[i] += v[i] * dt
            return t1
        for i in range(3):
            p[i], v[i], uf[i] = _segment(p[i], v[i], uf[i], c[i], dt, inv_mb, offs[i], lag)
        return t1
