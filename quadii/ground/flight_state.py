"""What a flight knows about itself: the running state record, counters, score and history.

:class:`FlightState` replaces the scattered flags and nullable timers of the director: every
field says what it is and in which clock (wall: the ground's monotonic clock, s; vehicle: the
telemetry's time, s). The director is the only writer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from quadii.types import Vec3

#: the vehicle has lifted off once it climbed this fraction of its take-off climb
LIFTED_OFF_FRACTION = 0.5


@dataclass
class FlightState:
    """The flight's mutable state between frames (one record instead of loose attributes).

    Wall times are the ground's monotonic clock (s), vehicle times the telemetry's (s).
    """

    #: wall time the current phase began
    phase_since: float = 0.0
    #: an abort is pending: stop at the next opportunity (operator, link loss on the ground)
    aborting: bool = False
    #: ... and it was the operator's (exit code 8)
    operator_abort: bool = False
    #: a failsafe started the landing (a second geofence/controller/latency failsafe does not re-land)
    failsafe_landing: bool = False
    #: no position telemetry (timed out, or the link is down): level, slowly descending setpoints
    stale: bool = False
    stale_why: str = "after stale telemetry"
    stale_next_send: float = 0.0
    #: wall time the current blind (stale) stretch began; None while telemetry flows
    blind_since: float | None = None
    #: the kill switch was used (forced disarm), and the height it was used at (world ENU z, m)
    killed: bool = False
    killed_at_height_m: float | None = None
    #: the vehicle left offboard in flight (its failsafe, the pilot): it flies itself
    vehicle_in_charge: bool = False
    #: the outcome to end with once the disarm is confirmed (a refusal after arming), else None
    pending_outcome: int | None = None
    pending_text: str = ""
    #: vehicle time the first setpoint was streamed (PX4 counts streaming in its own time)
    streamed_since: float | None = None
    #: the landing: its start (vehicle s) and since when the vehicle looked landed (vehicle s)
    land_started_t: float | None = None
    touchdown_since: float | None = None
    #: the horizontal point a landing from the measured state holds (world ENU, m); None: follow the plan
    land_hold: tuple[float, float] | None = None
    #: the position gate's estimator resets when the hold point was taken (a new one moves it)
    land_hold_resets: int = 0
    #: consecutive position samples outside the geofence
    outside_count: int = 0
    def go_blind(self, now: float, why: str) -> bool:
        """Start (or go on with) a blind descent at wall ``now``; True when a new blind stretch begins."""
        self.stale, self.stale_why, self.stale_next_send = True, why, now
        if self.blind_since is not None:
            return False
        self.blind_since = now
        return True

    def begin_climb(self, z0_m: float, start_z_m: float) -> None:
        """The take-off begins at height ``z0_m`` towards a trajectory starting at ``start_z_m``
        (world ENU z, m): the climb that lifting off is judged on is the height gain alone."""
        self.takeoff_z0, self.climb_m, self.lifted_off = z0_m, start_z_m - z0_m, False

    def note_height(self, z_m: float) -> None:
        """An accepted sample's height (world ENU z, m): ``lifted_off`` latches once the vehicle
        has climbed LIFTED_OFF_FRACTION of the take-off's climb (failsafes.NoLiftOff reads it)."""
        self.lifted_off = self.lifted_off or z_m - self.takeoff_z0 >= LIFTED_OFF_FRACTION * self.climb_m

    def hold_point(self, position: Vec3, resets: int) -> tuple[tuple[float, float] | None, bool]:
        """The point a fault landing holds (world ENU, m) and whether it just moved.

        After an estimator reset (``resets``: the position gate's count of jumps accepted as real)
        the point moves to ``position``: it may have been taken on the bogus side of the jump.
        """
        if self.land_hold is None:
            return None, False
        if resets == self.land_hold_resets:
            return self.land_hold, False
        self.land_hold, self.land_hold_resets = (position[0], position[1]), resets
        return self.land_hold, True

    #: the plan's start (vehicle s), the take-off's length and the trajectory's (s)
    plan_t0: float = 0.0
    takeoff_s: float = 0.0
    #: the take-off: its start height (world ENU z, m), its height gain to the trajectory's start
    #: (m; the climb's vertical part), and whether the vehicle has
    #: climbed LIFTED_OFF_FRACTION of it (latched: :meth:`note_height`)
    takeoff_z0: float = 0.0
    climb_m: float = 0.0
    lifted_off: bool = False
    trajectory_s: float = 0.0


@dataclass
class FlightStats:
    telemetry_samples: int = 0
    telemetry_rejected: int = 0
    setpoints_sent: int = 0
    stale_descent_setpoints: int = 0
    telemetry_glitches: int = 0
    foreign_frames: int = 0
    disarm_refusals: int = 0
    link_losses: int = 0


@dataclass
class TrackingScore:
    """Running RMS and max of the position error per axis (world ENU, m), in constant memory.

    A flight of any length keeps four numbers per axis here instead of every sample, so a
    30-minute flight's memory stays flat (the samples themselves are in the MCAP log).
    """

    count: int = 0
    sum_sq: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    max_abs: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def add(self, e: Vec3) -> None:
        """One error sample e_P = xi - xi_d, m."""
        self.count += 1
        for i in range(3):
            v = e[i]
            self.sum_sq[i] += v * v
            if abs(v) > self.max_abs[i]:
                self.max_abs[i] = abs(v)

    def rms(self) -> list[float]:
        """RMS per axis, m (NaN before the first sample)."""
        return [math.sqrt(q / self.count) if self.count else math.nan for q in self.sum_sq]

    def max(self) -> list[float]:
        """Largest |error| per axis, m (NaN before the first sample)."""
        return list(self.max_abs) if self.count else [math.nan] * 3


@dataclass
class FlightRecord:
    """What the director did, for the summary and the log (times in s).

    ``keep_samples``: also keep every trajectory-phase (t, xi_d) and (t, e_P) in ``references``
    and ``errors`` (tests and benchmarks that compare against the truth; memory grows with the
    flight, ~0.5 kB per control step). Off in ``quadii fly``: the log has them.
    """

    phases: list[tuple[str, float, float | None]] = field(default_factory=list)   # (phase, wall, vehicle)
    failsafes: list[tuple[str, str, float | None]] = field(default_factory=list)   # (kind, reason, vehicle t)
    #: vehicle time the trajectory phase began (scores count from here + score_after_s)
    trajectory_t0: float | None = None
    #: the score of the trajectory phase from trajectory_t0 + the director's score_after_s
    score: TrackingScore = field(default_factory=TrackingScore)
    #: control steps of the trajectory phase (scored or not)
    trajectory_steps: int = 0
    keep_samples: bool = False
    errors: list[tuple[float, Vec3]] = field(default_factory=list)               # (vehicle t, e_P)
    references: list[tuple[float, Vec3]] = field(default_factory=list)           # (vehicle t, xi_d)

    def add_sample(self, t: float, position: Vec3, reference: Vec3, score_after_s: float) -> None:
        """One trajectory-phase sample (vehicle s, world ENU m): scored once ``score_after_s`` has passed."""
        self.trajectory_steps += 1
        e = (position[0] - reference[0], position[1] - reference[1], position[2] - reference[2])
        if self.trajectory_t0 is not None and t - self.trajectory_t0 >= score_after_s:
            self.score.add(e)
        if self.keep_samples:
            self.references.append((t, reference))
            self.errors.append((t, e))
