"""How old each telemetry sample is, and how long a setpoint takes to reach the vehicle.

Sans-I/O: times are arguments (``now``: the ground's clock, s; ``t_vehicle``: the sample's
vehicle timestamp, s). Fed with every TIMESYNC exchange (:meth:`DelayEstimator.on_timesync`)
and every telemetry sample (:meth:`DelayEstimator.on_sample`).

What is observable. TIMESYNC gives the round trip ``RTT = up + down`` and an offset that
is exact only for a symmetric link: ``offset_est = offset + (up - down) / 2``. A sample's
age from its timestamp, ``now + offset_est - t_vehicle``, is then ``(up + down) / 2`` on an
asymmetric link, and the uplink estimate ``RTT - age`` is too; their SUM, which is what
the predictor needs (when the next setpoint acts, counted from the sample), is right either
way. So the horizon is formed without the offset at all::

    horizon = median(RTT) + (d_k - median(d))        d_k = now - t_vehicle (any clock offset)

the typical round trip plus how much later than usual this sample came (its own
downlink jitter, which is measured exactly; the uplink's jitter is not knowable in
advance and is left to the median). The offset only serves the logged split
``sample_age_s`` / ``uplink_s``.

Robustness:

- RTT: median of the latest ``rtt_window`` exchanges (a late answer, e.g. a scheduling
  pause on either side, does not count until it is the majority).
- Offset: of the exchange with the smallest RTT among the latest ``rtt_window`` (queueing
  only adds delay, so the fastest is the least asymmetric), as link/timesync.py does.
- Per-sample jitter: ``d_k - median(d)`` over the latest ``window`` samples, limited to
  ``[low quantile - median, max_extra_s]`` (a sample cannot come faster than the fastest
  path; a timestamp far in the past is not extrapolated indefinitely).
- A vehicle clock that does not run at the ground's rate (a lockstep simulation, where the
  vehicle's time waits for the ground): over the sample window, the vehicle time must advance
  within ``rate_tolerance`` of the ground's (the steps between consecutive samples over ten
  windows, leaving out a step that differs by more than ``jump_threshold_s``: a clock jump or
  a scheduling pause of the ground is not a rate); else the delays measured on the ground's clock
  say nothing about the vehicle's and the horizon is 0 (no prediction), ``realtime`` False.
- Clock jumps (the vehicle's clock reset or stepped): ``jump_samples`` telemetry samples in
  a row, all more than ``jump_threshold_s`` from the median on the same side, restart the
  sample window from them; two TIMESYNC offsets in a row that far from the estimate restart
  the offset window (an exchange faster than the best one so far is simply a better
  estimate). No single outlier can do either.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from quadii.errors import ConfigError


@dataclass(frozen=True, slots=True)
class LatencyEstimate:
    """The delays of one telemetry sample (all in seconds).

    Attributes:
        horizon_s: when the setpoint answering this sample acts onboard, counted from the
            sample's time, without the onboard hold: median RTT + this sample's extra delay;
            0 before any TIMESYNC exchange (nothing is known: no prediction).
        sample_age_s: the sample's age at arrival (vehicle clock via the TIMESYNC offset);
            None before any exchange.
        uplink_s: expected uplink delay, ``horizon_s - sample_age_s`` bounded to [0, RTT];
            None before any exchange.
        rtt_s: the median round trip; None before any exchange.
    """

    horizon_s: float
    sample_age_s: float | None
    uplink_s: float | None
    rtt_s: float | None


def _median(values: list[float]) -> float:
    return _median_sorted(sorted(values))


def _median_sorted(s: list[float]) -> float:
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


class DelayEstimator:
    """Sample age and uplink delay from TIMESYNC and the telemetry's own timestamps.

    Args:
        window: telemetry samples the jitter statistics look at (0.5 s at 100 Hz by default).
        rtt_window: TIMESYNC exchanges the RTT median and the offset look at.
        low_quantile: the fastest-path quantile of the sample delays (limits negative jitter).
        max_extra_s: largest extra delay of one sample over the median that is used, s.
        jump_threshold_s: a delay (or offset) this far from the estimate counts toward a jump, s.
        jump_samples: telemetry samples in a row beyond the threshold that restart the window.
        rate_tolerance: the vehicle clock's rate may differ from the ground's by this fraction.
    """

    def __init__(self, *, window: int = 50, rtt_window: int = 9, low_quantile: float = 0.1,
                 max_extra_s: float = 0.2, jump_threshold_s: float = 0.05,
                 jump_samples: int = 5, rate_tolerance: float = 0.25) -> None:
        if window < 3 or rtt_window < 1 or jump_samples < 2:
            raise ConfigError(f"delay estimator window {window}, rtt_window {rtt_window}, jump_samples "
                              f"{jump_samples}: expected >= 3, >= 1 and >= 2")
        if not 0.0 <= low_quantile < 0.5:
            raise ConfigError(f"delay estimator low_quantile {low_quantile}: expected 0 <= q < 0.5")
        if not (max_extra_s >= 0.0 and jump_threshold_s > 0.0):
            raise ConfigError(f"delay estimator max_extra_s {max_extra_s}, jump_threshold_s "
                              f"{jump_threshold_s}: expected >= 0 and > 0 (s)")
        self.low_quantile = low_quantile
        self.max_extra_s = max_extra_s
        self.jump_threshold_s = jump_threshold_s
        self.jump_samples = jump_samples
        self.rate_tolerance = rate_tolerance
        #: (vehicle, ground) time steps between consecutive samples, for the clock rate
        self._steps: deque[tuple[float, float]] = deque()
        self._steps_max = 10 * window
        self._sum_v = self._sum_n = 0.0
        self._prev: tuple[float, float] | None = None
        #: the vehicle clock runs at the ground's rate (False: lockstep; no prediction)
        self.realtime = True
        self._d: deque[float] = deque(maxlen=window)            # now - t_vehicle, s
        self._rtt: deque[tuple[float, float]] = deque(maxlen=rtt_window)   # (rtt, offset), s
        self._suspect: list[float] = []                         # delays beyond the threshold
        self._offset_suspect: list[tuple[float, float]] = []
        self.offset_s: float | None = None                      # vehicle clock - ground clock
        self.clock_jumps = 0
        self.last: LatencyEstimate = LatencyEstimate(0.0, None, None, None)

    # ------------------------------------------------------------------ TIMESYNC
    def on_timesync(self, rtt_s: float, offset_s: float) -> None:
        """One completed exchange: its round trip (s, >= 0) and offset (vehicle - ground, s)."""
        if not (math.isfinite(rtt_s) and math.isfinite(offset_s)) or rtt_s < 0.0:
            return                          # untrusted input: a corrupt answer is ignored
        best = min(self._rtt)[0] if self._rtt else math.inf
        if (self.offset_s is not None and rtt_s >= best
                and abs(offset_s - self.offset_s) > max(self.jump_threshold_s, rtt_s)):
            self._offset_suspect.append((rtt_s, offset_s))
            if len(self._offset_suspect) < 2:
                return
            self._rtt.clear()               # the vehicle's clock moved: start over from these
            self._rtt.extend(self._offset_suspect)
            self._offset_suspect = []
            self.clock_jumps += 1
        else:
            self._offset_suspect = []
            self._rtt.append((rtt_s, offset_s))
        self.offset_s = min(self._rtt)[1]

    @property
    def rtt_s(self) -> float | None:
        """Median round trip of the latest exchanges, s; None before any."""
        return _median([r for r, _ in self._rtt]) if self._rtt else None

    # ------------------------------------------------------------------ telemetry
    def on_sample(self, t_vehicle: float, now: float) -> LatencyEstimate:
        """The delays of a sample stamped t_vehicle (vehicle s) that arrived at now (ground s)."""
        d = now - t_vehicle
        if not math.isfinite(d):
            return self.last
        extra = self._extra(d)
        rtt = self.rtt_s
        self._rate_check(t_vehicle, now)
        if rtt is None or not self.realtime:
            est = LatencyEstimate(0.0, None, None, None)
        else:
            horizon = max(0.0, rtt + extra)
            age = None if self.offset_s is None else max(0.0, now + self.offset_s - t_vehicle)
            uplink = None if age is None else min(max(horizon - age, 0.0), rtt)
            est = LatencyEstimate(horizon, age, uplink, rtt)
        self.last = est
        return est

    def _rate_check(self, t_vehicle: float, now: float) -> None:
        """Update ``realtime`` from the vehicle-to-ground rate of the sample steps."""
        prev = self._prev
        self._prev = (t_vehicle, now)
        if prev is None:
            return
        dv, dn = t_vehicle - prev[0], now - prev[1]
        if abs(dv - dn) <= self.jump_threshold_s:
            steps = self._steps
            steps.append((dv, dn))
            self._sum_v += dv
            self._sum_n += dn
            if len(steps) > self._steps_max:
                ov, on = steps.popleft()
                self._sum_v -= ov
                self._sum_n -= on
        if self._sum_n > 0.5:
            self.realtime = abs(self._sum_v / self._sum_n - 1.0) <= self.rate_tolerance

    def _extra(self, d: float) -> float:
        """This sample's delay over the window's median (limited), after the jump check, s."""
        window = self._d
        if len(window) < 3:
            window.append(d)
            return 0.0
        ordered = sorted(window)
        med = _median_sorted(ordered)
        if abs(d - med) > self.jump_threshold_s:
            s = self._suspect
            if s and (s[-1] > med) != (d > med):
                s.clear()                   # the other side: not one jump
            s.append(d)
            if len(s) >= self.jump_samples:
                window.clear()              # the clock (or the path) changed: start from these
                window.extend(s)
                s.clear()
                self.clock_jumps += 1
                return 0.0
            return min(d - med, self.max_extra_s) if d > med else 0.0
        self._suspect.clear()
        window.append(d)
        low = ordered[int(self.low_quantile * (len(ordered) - 1))]
        return min(max(d - med, low - med), self.max_extra_s)
