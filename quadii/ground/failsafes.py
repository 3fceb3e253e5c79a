"""The ground's failsafes as objects: each one checks the flight and names an action, in priority order.

A failsafe is ``check(context) -> FailsafeAction | None``. The director runs the periodic list
(:data:`PERIODIC`) on every poll while flying and the per-sample list (:data:`PER_SAMPLE`) on
every accepted position sample; the first one that fires wins that round, so the order of the
lists **is** the priority: losing the vehicle beats everything, untrusted or missing telemetry
beats anything that needs a position, latency, geofence and a take-off that never lifted off
come last. The controller fault
(the I&I estimate leaving its bounds) comes from :mod:`quadii.ground.control_step`, the
operator's abort and kill and the link's loss from outside; they use the same kinds and actions.

The checks read a :class:`FlightContext` and change nothing; the director applies the action.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Protocol

from quadii.ground.config import GroundConfig
from quadii.ground.flight_state import FlightState
from quadii.ground.phases import Phase
from quadii.types import Vec3


class FailsafeKind(str, enum.Enum):
    """What went wrong (the ``kind`` of the logged failsafe)."""

    VEHICLE_LOST = "vehicle_lost"
    LINK = "link"
    TELEMETRY_UNTRUSTED = "telemetry_untrusted"
    TELEMETRY_STALE = "telemetry_stale"
    BLIND_DESCENT = "blind_descent"
    LATENCY = "latency"
    MODE = "mode"
    GEOFENCE = "geofence"
    NO_LIFTOFF = "no_liftoff"
    CONTROLLER = "controller"
    ABORT = "abort"
    KILL = "kill"


class Action(str, enum.Enum):
    """What the director does about it."""

    #: nothing can be sent any more: end the flight and say the vehicle may still be armed
    END = "end"
    #: level attitude, slowly descending thrust, no position used; disarm at touchdown or the bound
    BLIND_DESCENT = "level attitude, slow descent"
    #: land from where the vehicle is measured (hold that position, descend)
    LAND_HERE = "land"
    #: the blind descent has lasted as long as it can: take it as landed and disarm
    DISARM = "disarm"
    #: the vehicle flies itself (its failsafe, the pilot): land our plan too, never resume
    LAND_VEHICLE_IN_CHARGE = "land (the vehicle flies itself until it is back in offboard)"


@dataclass(frozen=True, slots=True)
class FailsafeAction:
    """A fired failsafe: its kind, why (one line) and what to do."""

    kind: FailsafeKind
    reason: str
    action: Action


@dataclass(frozen=True, slots=True)
class FlightContext:
    """What the checks read (a snapshot; wall times are the ground's monotonic clock, s).

    Attributes:
        now: wall time of the check.
        phase: the flight's phase.
        state: the flight-state record (read only here).
        config: the ground settings.
        last_frame_wall: the flight controller's latest frame of any kind, or None.
        last_telemetry_wall: the latest accepted position sample, or None.
        position: the latest accepted position, world ENU m, or None.
        height_at_blind: the height when telemetry stopped (m), or None while it flows.
        landed: the vehicle's EXTENDED_SYS_STATE says ON_GROUND (fresh).
        untrusted: the position stream is not trusted (:mod:`quadii.ground.telemetry_gate`).
        rtt_problem: what is wrong with the link's round trip ('' when nothing).
        left_offboard: the vehicle's HEARTBEAT shows a mode other than offboard.
        mode_name: the vehicle's mode (for the message).
        vehicle_t: the latest accepted sample's vehicle time, s, or None.
    """

    now: float
    phase: Phase
    state: FlightState
    config: GroundConfig
    last_frame_wall: float | None
    last_telemetry_wall: float | None
    position: Vec3 | None
    height_at_blind: float | None
    landed: bool
    untrusted: bool
    rtt_problem: str
    left_offboard: bool
    mode_name: str | None
    vehicle_t: float | None = None


class Failsafe(Protocol):
    kind: FailsafeKind

    def check(self, ctx: FlightContext) -> FailsafeAction | None: ...


class VehicleLost:
    """No frame at all from the flight controller for ``vehicle_lost_s``: nothing more can be done."""

    kind = FailsafeKind.VEHICLE_LOST

    def check(self, ctx: FlightContext) -> FailsafeAction | None:
        seen = ctx.last_frame_wall
        if seen is not None and ctx.now - seen > ctx.config.vehicle_lost_s:
            return FailsafeAction(self.kind, f"nothing heard for {ctx.now - seen:.1f} s", Action.END)
        return None


class TelemetryUntrusted:
    """Too many position samples rejected (clock, order, glitches, consistency): stop flying on them."""

    kind = FailsafeKind.TELEMETRY_UNTRUSTED

    def check(self, ctx: FlightContext) -> FailsafeAction | None:
        if ctx.untrusted and not ctx.state.stale:
            return FailsafeAction(self.kind, "the position stream is not trusted", Action.BLIND_DESCENT)
        return None


class TelemetryStale:
    """No accepted position for ``telemetry_stale_s`` (or the link is down): level, slow descent."""

    kind = FailsafeKind.TELEMETRY_STALE

    def check(self, ctx: FlightContext) -> FailsafeAction | None:
        last = ctx.last_telemetry_wall
        if ctx.state.stale or last is None or ctx.now - last <= ctx.config.telemetry_stale_s:
            return None
        return FailsafeAction(self.kind, f"no position for {ctx.now - last:.2f} s", Action.BLIND_DESCENT)


def blind_descent_bound_s(height_m: float, config: GroundConfig, gravity_mps2: float = 9.81) -> float:
    """How long a blind descent from ``height_m`` may last before it is taken as landed, s.

    The level descent's thrust is ``stale_descent_thrust_ratio`` of hover, so the vehicle sinks
    with at least (1 - ratio) g: from h it is down within sqrt(2 h / ((1 - ratio) g)). Twice
    that (drag, a wrong hover estimate) plus 2 s, and never more than ``blind_descent_max_s``.
    """
    sink = max(1.0 - config.stale_descent_thrust_ratio, 0.02) * gravity_mps2
    fall = math.sqrt(2.0 * max(height_m, 0.0) / sink)
    return min(2.0 * fall + 2.0, config.blind_descent_max_s)


class BlindDescentBound:
    """A blind descent ends: the vehicle says it is on the ground, or the time bound is reached."""

    kind = FailsafeKind.BLIND_DESCENT

    def check(self, ctx: FlightContext) -> FailsafeAction | None:
        since = ctx.state.blind_since
        if not ctx.state.stale or since is None:
            return None
        if ctx.landed:
            return FailsafeAction(self.kind, "the vehicle reports it is on the ground (EXTENDED_SYS_STATE)",
                                  Action.DISARM)
        bound = blind_descent_bound_s(ctx.height_at_blind or 0.0, ctx.config)
        if ctx.now - since >= bound:
            return FailsafeAction(self.kind, f"descending blind for {ctx.now - since:.1f} s (bound {bound:.1f} s "
                                  f"from {ctx.height_at_blind or 0.0:.2f} m)", Action.DISARM)
        return None


class Latency:
    """The link's round trip above ``max_rtt_s`` during take-off or the trajectory: land."""

    kind = FailsafeKind.LATENCY

    def check(self, ctx: FlightContext) -> FailsafeAction | None:
        if ctx.rtt_problem and ctx.phase in (Phase.TAKEOFF, Phase.TRAJECTORY):
            return FailsafeAction(self.kind, ctx.rtt_problem, Action.LAND_HERE)
        return None


class LeftOffboard:
    """The vehicle's HEARTBEAT shows it left offboard in flight: its failsafe or the pilot flies it."""

    kind = FailsafeKind.MODE

    def check(self, ctx: FlightContext) -> FailsafeAction | None:
        if ctx.left_offboard and not ctx.state.vehicle_in_charge:
            return FailsafeAction(self.kind, f"the vehicle left offboard (mode {ctx.mode_name})",
                                  Action.LAND_VEHICLE_IN_CHARGE)
        return None


class Geofence:
    """``geofence_samples`` position samples in a row outside the box: land where it is."""

    kind = FailsafeKind.GEOFENCE

    def check(self, ctx: FlightContext) -> FailsafeAction | None:
        if ctx.state.outside_count >= ctx.config.geofence_samples and not ctx.state.failsafe_landing \
                and ctx.position is not None:
            p = ctx.position
            return FailsafeAction(self.kind, f"position ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m outside the box",
                                  Action.LAND_HERE)
        return None


#: the take-off has failed when, this long (vehicle s) after its planned end, the vehicle has not
#: lifted off (climbed flight_state.LIFTED_OFF_FRACTION of its climb)
NO_LIFTOFF_GRACE_S = 1.0


class NoLiftOff:
    """The take-off is over (plus a grace) and the vehicle never climbed half of its climb: it is
    too heavy, or its thrust too weak, for the controller's thrust limit (or it is held down).
    Land from where it is (below half its climb, usually still on the ground) rather than fly the
    trajectory with the motors at the limit and report a completed flight of a vehicle that never
    left the ground."""

    kind = FailsafeKind.NO_LIFTOFF

    def check(self, ctx: FlightContext) -> FailsafeAction | None:
        st = ctx.state
        # a failsafe landing is the LAND phase: not checked there
        if st.lifted_off or ctx.phase not in (Phase.TAKEOFF, Phase.TRAJECTORY) or ctx.vehicle_t is None \
                or ctx.position is None:
            return None
        flown = ctx.vehicle_t - st.plan_t0
        if flown < st.takeoff_s + NO_LIFTOFF_GRACE_S:
            return None
        climbed = ctx.position[2] - st.takeoff_z0
        why = (f"climbed {climbed:.2f} m of {st.climb_m:.2f} m in the {flown:.1f} s since the take-off began: "
               "the vehicle is too heavy or its thrust too weak for the thrust limit")
        return FailsafeAction(self.kind, why, Action.LAND_HERE)


#: checked on every poll while flying, in priority order
PERIODIC: tuple[Failsafe, ...] = (VehicleLost(), TelemetryUntrusted(), TelemetryStale(), BlindDescentBound(),
                                  Latency())
#: checked on every accepted position sample while flying, in priority order
PER_SAMPLE: tuple[Failsafe, ...] = (LeftOffboard(), Geofence(), NoLiftOff())


#: why a LAND_HERE landing began, as the landing phase says it (every other kind: its value)
LANDING_WHY = {FailsafeKind.GEOFENCE: "geofence", FailsafeKind.LATENCY: "link latency",
               FailsafeKind.NO_LIFTOFF: "no lift-off"}


def first_fired(checks: tuple[Failsafe, ...], ctx: FlightContext) -> FailsafeAction | None:
    """The highest-priority failsafe of ``checks`` that fires, or None."""
    for fs in checks:
        act = fs.check(ctx)
        if act is not None:
            return act
    return None
