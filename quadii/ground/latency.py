"""How old each telemetry sample is, and how long a setpoint takes to reach the vehicle.

Sans-I/O: times are arguments (``now``: the ground's clock, s; ``t_vehicle``: the sample's
vehicle timestamp, s). Fed with every TIMESYNC exchange (:meth:`DelayEstimator.on_timesync`)
and every telemetry sample (:meth:`DelayEstimator.on_sample`).

What is observable. TIMESYNC gives the round trip ``RTT = up + down`` and an offset that is
exact only for a symmetric link: ``offset_est = offset + (up - down) / 2``. A sample's age at
arrival from its own timestamp, ``age = now + offset_est - t_vehicle``, holds everything
between the measurement and its arrival (the vehicle's sensing and processing, which TIMESYNC
never sees, and the downlink) but, on an asymmetric link, with ``(up - down) / 2`` too much;
the uplink estimate ``RTT / 2`` lacks exactly that. Their sum, which is what the predictor
needs (when the next setpoint acts, counted from the sample), is right either way::

    horizon = age_k + median(RTT) / 2  =  sensing + down + up

(80 ms up / 10 ms down: age 45 ms + uplink 45 ms = 90 ms.) Each sample's own age is used, so
the downlink's jitter is compensated sample by sample; the uplink's cannot be known in advance
and is left to the median.

Robustness:

- RTT: median of the latest ``rtt_window`` exchanges (a late answer, e.g. a scheduling pause
  on either side, does not count until it is the majority).
- Offset: of the exchange with the smallest RTT among the latest ``rtt_window`` (queueing only
  adds delay, so the fastest is the least asymmetric), as link/timesync.py does. An exchange's
  offset can be off by half its queueing over the fastest one; two offsets in a row further
  than that (plus ``offset_tolerance_s``) from the estimate are a clock jump (or a slip: a
  simulated vehicle that fell behind real time): the offset window restarts from them, and so
  does the age window. An exchange faster than
  the best one so far is simply a better estimate, not a jump: the ages kept move with it.
- Ages: a window of the latest ``window`` inlier ages (within ``jump_threshold_s`` of their
  median and not below the window's low quantile by more). A sample older than that is late
  (a pause of the ground or the link): its own age is used, at most ``max_extra_s`` over the
  median. A sample younger than the fastest path is impossible (the vehicle's clock jumped
  and TIMESYNC has not shown it yet): the median age is used. ``jump_samples`` late samples in
  a row at one level (the link became slower; the burst after a pause of the ground drains,
  its ages fall sample by sample) restart the window from them; ``jump_samples_early`` early
  ones in a row (the link became faster, and no clock jump came) too. No single outlier does.
- A vehicle clock that does not run at the ground's rate (a lockstep simulation, where the
  vehicle's time waits for the ground): the steps between consecutive samples over ten windows
  (leaving out a step that differs by more than ``jump_threshold_s``: a clock jump or a pause
  is not a rate) must agree within ``rate_tolerance``; else the delays measured on the
  ground's clock say nothing about the vehicle's: horizon 0 (no prediction), ``realtime``
  False.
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
            sample's time, without the onboard hold: ``sample_age_s + uplink_s``; 0 before any
            TIMESYNC exchange and while the vehicle clock is not real time (no prediction).
        sample_age_s: the sample's age at arrival as used (vehicle clock via the TIMESYNC
            offset, robust: see the module docstring); None when not known.
        uplink_s: expected uplink delay, median RTT / 2; None when not known.
        rtt_s: the median round trip; None before any exchange.
    """

    horizon_s: float
    sample_age_s: float | None
    uplink_s: float | None
    rtt_s: float | None


NOTHING_KNOWN = LatencyEstimate(0.0, None, None, None)


def _median_sorted(s: list[float]) -> float:
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


class DelayEstimator:
    """Sample age and uplink delay from TIMESYNC and the telemetry's own timestamps.

    Args:
        window: inlier ages the statistics look at (0.5 s at 100 Hz by default).
        rtt_window: TIMESYNC exchanges the RTT median and the offset look at.
        low_quantile: the fastest-path quantile of the ages (below it by more than
            ``jump_threshold_s``: impossible).
        max_extra_s: a late sample's age is used up to this much over the median, s.
        jump_threshold_s: an age (or offset) this far from the estimate is an outlier, s.
        jump_samples: late samples in a row that restart the age window.
        jump_samples_early: early samples in a row that restart it (longer: a clock jump shows
            in TIMESYNC within two exchanges).
        rate_tolerance: the vehicle clock's rate may differ from the ground's by this fraction.
        offset_tolerance_s: an offset may differ from the estimate by this much more than half
            its exchange's extra round trip before it counts toward a clock jump, s.
    """

    def __init__(self, *, window: int = 50, rtt_window: int = 9, low_quantile: float = 0.1,
                 max_extra_s: float = 0.15, jump_threshold_s: float = 0.05, jump_samples: int = 5,
                 jump_samples_early: int = 100, rate_tolerance: float = 0.25,
                 offset_tolerance_s: float = 0.01) -> None:
        if window < 3 or rtt_window < 1 or jump_samples < 2 or jump_samples_early < 2:
            raise ConfigError(f"delay estimator window {window}, rtt_window {rtt_window}, jump_samples "
                              f"{jump_samples}/{jump_samples_early}: expected >= 3, >= 1 and >= 2")
        if not 0.0 <= low_quantile < 0.5:
            raise ConfigError(f"delay estimator low_quantile {low_quantile}: expected 0 <= q < 0.5")
        if not (max_extra_s >= 0.0 and jump_threshold_s > 0.0 and rate_tolerance > 0.0):
            raise ConfigError(f"delay estimator max_extra_s {max_extra_s}, jump_threshold_s "
                              f"{jump_threshold_s}, rate_tolerance {rate_tolerance}: expected >= 0, > 0, > 0")
        self.low_quantile = low_quantile
        self.max_extra_s = max_extra_s
        self.jump_threshold_s = jump_threshold_s
        self.jump_samples = jump_samples
        self.jump_samples_early = jump_samples_early
        self.rate_tolerance = rate_tolerance
        self.offset_tolerance_s = offset_tolerance_s
        self._ages: deque[float] = deque(maxlen=window)            # inlier ages, s
        self._rtt: deque[tuple[float, float]] = deque(maxlen=rtt_window)   # (rtt, offset), s
        self._late: list[float] = []
        self._early: list[float] = []
        self._offset_suspect: list[tuple[float, float]] = []
        #: vehicle clock - ground clock, s (minimum-RTT exchange); None before any
        self.offset_s: float | None = None
        #: clock jumps seen in TIMESYNC, and age-window restarts (the link's delay changed)
        self.clock_jumps = 0
        self.delay_shifts = 0
        #: the vehicle clock runs at the ground's rate (False: lockstep; no prediction)
        self.realtime = True
        self._steps: deque[tuple[float, float]] = deque()        # (vehicle, ground) sample steps
        self._steps_max = 10 * window
        self._sum_v = self._sum_n = 0.0
        self._prev: tuple[float, float] | None = None
        self.last: LatencyEstimate = NOTHING_KNOWN

    def vehicle_clock_waits(self) -> None:
        """The vehicle's clock is known to wait for the ground (``quadii fly --sim --lockstep``):
        delays measured on the ground's clock say nothing about it, so no prediction from the
        start (``realtime`` False, latched), instead of relying on the rate check, which a
        lockstep simulation slowed to near real time by a busy machine can pass."""
        self.realtime = False

    # ------------------------------------------------------------------ TIMESYNC
    def on_timesync(self, rtt_s: float, offset_s: float) -> None:
        """One completed exchange: its round trip (s, >= 0) and offset (vehicle - ground, s)."""
        if not (math.isfinite(rtt_s) and math.isfinite(offset_s)) or rtt_s < 0.0:
            return                          # untrusted input: a corrupt answer is ignored
        best = min(self._rtt)[0] if self._rtt else math.inf
        # an exchange's offset is off by at most half its queueing over the fastest path: more
        # than that (plus offset_tolerance_s), twice in a row, and the vehicle's clock has moved
        allowed = 0.5 * (rtt_s - best) + self.offset_tolerance_s
        if self.offset_s is not None and rtt_s >= best and abs(offset_s - self.offset_s) > allowed:
            self._offset_suspect.append((rtt_s, offset_s))
            if len(self._offset_suspect) < 2:
                return
            self._rtt.clear()               # the vehicle's clock moved: start over from these
            self._rtt.extend(self._offset_suspect)
            self._offset_suspect = []
            self._ages.clear()              # ages on the old offset mean nothing now
            self._late, self._early = [], []
            self.clock_jumps += 1
        else:
            self._offset_suspect = []
            self._rtt.append((rtt_s, offset_s))
        new = min(self._rtt)[1]
        if self.offset_s is not None and new != self.offset_s and self._ages:
            # a better estimate of the same clock: the ages taken with the old one move with it
            shift = new - self.offset_s
            self._ages = deque((a + shift for a in self._ages), maxlen=self._ages.maxlen)
            self._late = [a + shift for a in self._late]
            self._early = [a + shift for a in self._early]
        self.offset_s = new

    @property
    def rtt_s(self) -> float | None:
        """Median round trip of the latest exchanges, s; None before any."""
        return _median_sorted(sorted(r for r, _ in self._rtt)) if self._rtt else None

    # ------------------------------------------------------------------ telemetry
    def on_sample(self, t_vehicle: float, now: float) -> LatencyEstimate:
        """The delays of a sample stamped t_vehicle (vehicle s) that arrived at now (ground s)."""
        if not (math.isfinite(t_vehicle) and math.isfinite(now)):
            return self.last
        self._rate_check(t_vehicle, now)
        rtt, offset = self.rtt_s, self.offset_s
        if rtt is None or offset is None or not self.realtime:
            est = NOTHING_KNOWN
        else:
            age = self._robust_age(now + offset - t_vehicle)
            uplink = 0.5 * rtt
            est = LatencyEstimate(age + uplink, age, uplink, rtt)
        self.last = est
        return est

    def _robust_age(self, age: float) -> float:
        """The age to use for this sample (see the module docstring), s, >= 0."""
        ages = self._ages
        if len(ages) < 3:
            ages.append(age)
            return max(age, 0.0)
        ordered = sorted(ages)
        med = _median_sorted(ordered)
        low = ordered[int(self.low_quantile * (len(ordered) - 1))]
        tol = self.jump_threshold_s
        if age > med + tol:                              # late
            self._early = []
            run = self._late
            if run and abs(age - run[0]) > tol:
                run.clear()         # not one level: a burst after a pause drains, it does not stay
            run.append(age)
            if len(run) >= self.jump_samples:
                self._restart(run)
            return min(age, med + self.max_extra_s)
        if age < low - tol:                              # faster than the fastest path
            self._late = []
            self._early.append(age)
            if len(self._early) >= self.jump_samples_early:
                self._restart(self._early)
                return max(age, 0.0)
            return max(med, 0.0)
        self._late, self._early = [], []
        ages.append(age)
        return max(age, 0.0)

    def _restart(self, run: list[float]) -> None:
        """The link's delay changed for good: the age window starts over from this run."""
        self._ages.clear()
        self._ages.extend(run)
        self._late, self._early = [], []
        self.delay_shifts += 1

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
        if self._sum_n > 0.5 and self.realtime:
            # latched off: a lockstep simulation's clock can come near the ground's rate for a while
            # (an exchange slowed by a flood on the link), and its ages would then turn the
            # prediction on with nonsense horizons; a real vehicle's clock never leaves the rate
            self.realtime = abs(self._sum_v / self._sum_n - 1.0) <= self.rate_tolerance
