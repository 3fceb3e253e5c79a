"""Which position samples the ground may fly on: clock, time order, glitches, consistency.

Everything on the link is untrusted. A LOCAL_POSITION_NED sample becomes the ground's latest
state only if it passes, in order:

1. **finite** values;
2. **the vehicle's clock**: once TIMESYNC has measured a real-time clock, the sample's vehicle
   time must lie within a tolerance of the vehicle clock predicted from TIMESYNC
   (:class:`VehicleClock`); at any time (lockstep simulation too), its time may not run ahead of
   the last accepted sample's by more than the wall time since then allows (times the clock
   rate's bound). One sample stamped far in the future can
   therefore never become the reference and blind the ground to every real sample after it;
3. **time order**: later than the last accepted sample;
4. **glitch**: near where the last sample's velocity predicts (an estimator jump is rejected;
   after ``glitch_accept_after`` rejections in a row the new position is taken as real);
5. **consistency of position and velocity**: over the last ~0.5 s the change of position must
   match the integral of the reported velocity (a stream that drifts while reporting
   another velocity, e.g. a spoofer, is rejected).

The gate also keeps the **integrity** of the stream: when more than ``max_rejected_fraction``
of the last samples were rejected (for any of 2-5), or the accepted samples come much closer
together in vehicle time than the vehicle's own rhythm (a second stream interleaved with the
vehicle's), the stream is untrusted and the director stops flying on it (see
:class:`GateVerdict`). No I/O; ``now`` is the ground's wall clock, s.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass

from link.timesync import TimesyncSample
from quadii.ground.config import GroundConfig
from quadii.types import Vec3

#: a sample may run ahead of the last accepted one by the wall time since then times the clock
#: rate, plus this much (s): covers the jitter of the two sides' scheduling
_WALL_RATE_SLACK_S = 0.5
#: until TIMESYNC has measured it, the vehicle clock may run this many times faster than the
#: ground's (a lockstep simulation runs many times real time); afterwards twice the measured rate
_RATE_BEFORE_SYNC = 50.0
#: measured clock rates (vehicle s per ground s) taken as a real-time clock ...
_REAL_TIME_RATES = (0.5, 2.0)
#: ... over at least this much of the ground's time, s
_REAL_TIME_SPAN_S = 1.75
#: how fast a real-time clock's prediction may drift off between TIMESYNC exchanges, s/s
_DRIFT = 0.05
#: samples kept for the position/velocity consistency check, vehicle s
_CONSISTENCY_WINDOW_S = 0.5
#: the vehicle's sample spacing is the median of its first this many accepted samples; the
#: stream is crowded when the mean of the latest ones (at least _SPACING_RECENT) falls below
#: _CROWDED_RATIO of it (lost samples only widen the spacing; duplicates are not accepted)
_SPACING_BASE = 50
_SPACING_RECENT = 20
_CROWDED_RATIO = 0.6
#: verdicts kept for the integrity check, and how many before it judges
_INTEGRITY_WINDOW = 100
_INTEGRITY_MIN = 50


class Rejection(str, enum.Enum):
    NONFINITE = "non-finite"
    CLOCK = "vehicle clock"
    OLD = "old or duplicated"
    GLITCH = "glitch"
    INCONSISTENT = "position and velocity disagree"


@dataclass(frozen=True, slots=True)
class GateVerdict:
    """The gate's answer for one sample.

    Attributes:
        rejected: why the sample was rejected (None: accepted).
        message: a warning for the operator ('' when there is nothing new to say).
        untrusted: the stream as a whole is no longer trusted (too many rejections).
    """

    rejected: Rejection | None
    message: str = ""
    untrusted: bool = False


class VehicleClock:
    """The vehicle's clock as seen through TIMESYNC: its time now and its rate against ours.

    Fed every completed TIMESYNC exchange. ``now`` is the ground's wall clock (s); vehicle
    times are s. The rate is ~1 on a real vehicle and larger in lockstep simulation.
    """

    def __init__(self, window: int = 8) -> None:
        self._samples: deque[tuple[float, float, float]] = deque(maxlen=window)   # (now, vehicle t, rtt s)
        self._real_time = False
        #: the clock was seen running far from real time (lockstep simulation): latched
        self.free_running = False

    def add(self, sample: TimesyncSample) -> None:
        self._samples.append((sample.t, sample.t + sample.offset_ns * 1e-9, sample.rtt_ns * 1e-9))
        full = self._samples.maxlen is not None and len(self._samples) == self._samples.maxlen
        rate = self.rate()
        if full and rate is not None and self._samples[-1][0] - self._samples[0][0] >= _REAL_TIME_SPAN_S:
            if _REAL_TIME_RATES[0] <= rate <= _REAL_TIME_RATES[1]:
                self._real_time = True
            else:
                self.free_running = True

    @property
    def ready(self) -> bool:
        return bool(self._samples)

    def rate(self) -> float | None:
        """Vehicle seconds per ground second over the window (None until it spans 0.5 s)."""
        if len(self._samples) < 2:
            return None
        (t0, v0, _), (t1, v1, _) = self._samples[0], self._samples[-1]
        if t1 - t0 < 0.5:
            return None
        return min(max((v1 - v0) / (t1 - t0), 0.1), 1000.0)

    def rate_bound(self) -> float:
        """The fastest the vehicle's clock may plausibly run against ours: twice the measured rate
        (lockstep simulation's rate follows the CPU), or :data:`_RATE_BEFORE_SYNC` until it is measured."""
        rate = self.rate()
        return _RATE_BEFORE_SYNC if rate is None else 2.0 * rate

    @property
    def real_time(self) -> bool:
        """The vehicle's clock runs with ours (a real vehicle, or a simulator paced in real time).

        Established once a full window of TIMESYNC exchanges (over ~2 s) shows a rate near 1.
        A lockstep simulation's clock runs in bursts as fast as the two sides exchange frames
        (seen as a rate far from 1, and remembered): its time cannot be predicted from TIMESYNC,
        only bounded (see :meth:`rate_bound`).
        """
        return self._real_time and not self.free_running

    def predict(self, now: float) -> float | None:
        """The vehicle's time at our ``now``, s (None before TIMESYNC answered)."""
        if not self._samples:
            return None
        t, v, _ = self._samples[-1]
        return v + (self.rate() or 1.0) * (now - t)

    def tolerance(self, now: float, base_s: float) -> float:
        """How far (vehicle s) a sample's time may be from :meth:`predict`: the base, the round trip,
        and a 5 % drift of the clock since the last exchange (0 before TIMESYNC)."""
        if not self._samples:
            return 0.0
        t, _, rtt = self._samples[-1]
        return base_s + rtt * (self.rate() or 1.0) + _DRIFT * max(now - t, 0.0)


@dataclass(frozen=True, slots=True)
class GateLimits:
    """The gate's settings (from the ground config).

    Attributes:
        clock_tolerance_s: a sample this far (vehicle s) from the TIMESYNC-predicted clock is rejected.
        max_position_jump_m: glitch threshold against the velocity prediction, m.
        glitch_accept_after: rejections in a row after which a jump is taken as real.
        max_inconsistency_m: position change minus integrated velocity over ~0.5 s, m.
        max_rejected_fraction: of the latest samples, above which the stream is untrusted.
    """

    clock_tolerance_s: float = 0.5
    max_position_jump_m: float = 0.5
    glitch_accept_after: int = 5
    max_inconsistency_m: float = 0.15
    max_rejected_fraction: float = 0.3

    @classmethod
    def of(cls, config: GroundConfig) -> GateLimits:
        """The limits a ground config sets."""
        return cls(clock_tolerance_s=config.vehicle_clock_tolerance_s, max_position_jump_m=config.max_position_jump_m,
                   glitch_accept_after=config.glitch_accept_after,
                   max_inconsistency_m=config.max_velocity_inconsistency_m,
                   max_rejected_fraction=config.max_rejected_fraction)


@dataclass(frozen=True, slots=True)
class _Accepted:
    t: float
    position: Vec3
    velocity: Vec3
    wall: float


class PositionGate:
    """Judges each LOCAL_POSITION_NED sample (see the module docstring). Counters are public."""

    def __init__(self, limits: GateLimits, clock: VehicleClock) -> None:
        self.limits = limits
        self.clock = clock
        self._last: _Accepted | None = None
        self._history: deque[_Accepted] = deque()
        self._verdicts: deque[bool] = deque(maxlen=_INTEGRITY_WINDOW)
        self._glitches_in_a_row = 0
        self._clock_in_a_row = 0
        self.untrusted = False
        self.counts: dict[Rejection, int] = dict.fromkeys(Rejection, 0)
        #: jumps accepted as real after ``glitch_accept_after`` rejections (estimator resets)
        self.resets = 0
        #: vehicle-time spacing of accepted samples: the latest ones, and the first ones' median
        self._first_spacings: list[float] = []
        self._recent_spacings: deque[float] = deque(maxlen=_SPACING_RECENT)
        self._spacing_base: float | None = None

    @property
    def last_time(self) -> float | None:
        return self._last.t if self._last is not None else None

    def judge(self, t: float, position: Vec3, velocity: Vec3, now: float, *, predicting: bool) -> GateVerdict:
        """One sample (vehicle time ``t`` s, world ENU m and m/s) arriving at wall ``now``.

        ``predicting``: the ground is flying on the stream (the glitch check needs a sample to
        predict from and a setpoint to keep sending meanwhile).
        """
        why, message = self._reason(t, position, velocity, now, predicting)
        if why is Rejection.CLOCK:
            # one warning per run of them (a spoofer's stream would flood the operator's screen)
            if self._clock_in_a_row:
                message = ""
            self._clock_in_a_row += 1
        else:
            self._clock_in_a_row = 0
        self._verdicts.append(why is None)
        if why is not None:
            self.counts[why] += 1
        elif self._last is None or t > self._last.t:
            self._accept(_Accepted(t, position, velocity, now))
        crowded = self._crowded()
        if crowded and not self.untrusted:
            self.untrusted = True
            return GateVerdict(why, crowded, True)
        bad = self._verdicts.count(False)
        if not self.untrusted and len(self._verdicts) >= _INTEGRITY_MIN and \
                bad > self.limits.max_rejected_fraction * len(self._verdicts):
            self.untrusted = True
            message = (f"{bad} of the latest {len(self._verdicts)} position samples rejected "
                       f"({self._summary()}): the position stream is not trusted")
        return GateVerdict(why, message, self.untrusted)

    def _reason(self, t: float, p: Vec3, v: Vec3, now: float, predicting: bool) -> tuple[Rejection | None, str]:
        if not all(math.isfinite(x) for x in (*p, *v, t)):
            return Rejection.NONFINITE, ""
        clock = self._clock_problem(t, now)
        if clock:
            return Rejection.CLOCK, clock
        last = self._last
        if last is not None and t <= last.t:
            return Rejection.OLD, ""
        if last is None or t - last.t > 0.5 or not predicting:
            self._glitches_in_a_row = 0
            return None, ""
        glitch = self._glitch(last, t, p)
        if glitch is not None:
            return glitch
        if self._inconsistent(t, p, v):
            return Rejection.INCONSISTENT, ""
        return None, ""

    def _clock_problem(self, t: float, now: float) -> str:
        lim = self.limits
        pred = self.clock.predict(now) if self.clock.real_time else None
        if pred is not None:
            tol = self.clock.tolerance(now, lim.clock_tolerance_s)
            if abs(t - pred) > tol:
                return (f"position sample stamped {t:.3f} s, the vehicle's clock (TIMESYNC) says {pred:.3f} s "
                        f"(+- {tol:.2f} s): rejected")
        last = self._last
        if last is not None:
            allowed = self.clock.rate_bound() * max(now - last.wall, 0.0) + _WALL_RATE_SLACK_S
            if t - last.t > allowed:
                return (f"position sample stamped {t - last.t:.3f} s after the last one, {now - last.wall:.3f} s "
                        "of wall time later: rejected")
        return ""

    def _glitch(self, last: _Accepted, t: float, p: Vec3) -> tuple[Rejection, str] | None:
        lim = self.limits
        dt = t - last.t
        jump = math.dist(p, tuple(last.position[i] + last.velocity[i] * dt for i in range(3)))
        if jump <= lim.max_position_jump_m:
            self._glitches_in_a_row = 0
            return None
        self._glitches_in_a_row += 1
        if self._glitches_in_a_row > lim.glitch_accept_after:
            self._glitches_in_a_row = 0
            self._history.clear()       # an estimator reset: the consistency baseline starts anew
            self.resets += 1
            return None
        message = ""
        if self._glitches_in_a_row == 1:
            message = (f"position sample ({', '.join(f'{x:.2f}' for x in p)}) m is {jump:.2f} m from the "
                       "prediction: rejected as a glitch")
        return Rejection.GLITCH, message

    def _inconsistent(self, t: float, p: Vec3, v: Vec3) -> bool:
        """Position change against the trapezoidal integral of velocity over the window."""
        hist = self._history
        if len(hist) < 2 or t - hist[0].t < 0.5 * _CONSISTENCY_WINDOW_S:
            return False
        integral = [0.0, 0.0, 0.0]
        prev = hist[0]
        for s in [*list(hist)[1:], _Accepted(t, p, v, 0.0)]:
            dt = s.t - prev.t
            for i in range(3):
                integral[i] += 0.5 * (prev.velocity[i] + s.velocity[i]) * dt
            prev = s
        d = math.dist(p, tuple(hist[0].position[i] + integral[i] for i in range(3)))
        return d > self.limits.max_inconsistency_m

    def _crowded(self) -> str:
        """Why the accepted samples come far closer together in vehicle time than the vehicle
        sends them (a second stream interleaved with its own: a spoofer's), '' when they do not."""
        base, recent = self._spacing_base, self._recent_spacings
        if base is None or len(recent) < _SPACING_RECENT:
            return ""
        now = sum(recent) / len(recent)      # the mean: two interleaved streams halve it, gaps raise it
        if now >= _CROWDED_RATIO * base:
            return ""
        return (f"position samples every {1000 * now:.1f} ms of vehicle time, the vehicle sends one every "
                f"{1000 * base:.1f} ms: a second position stream is on the link; the position stream is not trusted")

    def _accept(self, s: _Accepted) -> None:
        if self._last is not None:
            dt = s.t - self._last.t
            self._recent_spacings.append(dt)
            if self._spacing_base is None:
                self._first_spacings.append(dt)
                if len(self._first_spacings) == _SPACING_BASE:
                    # the vehicle's own rhythm, from its first samples (before anything flies)
                    self._spacing_base = sorted(self._first_spacings)[_SPACING_BASE // 2]
        self._last = s
        hist = self._history
        hist.append(s)
        while hist and s.t - hist[0].t > _CONSISTENCY_WINDOW_S:
            hist.popleft()

    def _summary(self) -> str:
        return ", ".join(f"{k.value}: {n}" for k, n in self.counts.items() if n)
