"""The flight's phases, how a flight can end, and the one table of legal phase changes.

Phases (each step has a timeout and a message when it fails)::

    CONNECT    wait for the vehicle's HEARTBEAT, pick the profile, ask for telemetry rates
    PREFLIGHT  telemetry rates, valid position, battery, link budget, round trip, the plan
    STREAM     idle setpoints (level, zero thrust) for > 1 s: PX4 needs them before OFFBOARD
    ARM        arm, confirmed from HEARTBEAT
    OFFBOARD   switch mode, confirmed from HEARTBEAT (not from the ACK)
    TAKEOFF    smooth climb from where the vehicle is to the trajectory's start
    TRAJECTORY the trajectory, started from the vehicle's state
    LAND       descend at land_speed_mps until touchdown (EXTENDED_SYS_STATE or height/speed)
    DISARM     disarm, confirmed from HEARTBEAT
    DONE / FAILED

Every phase change of :class:`~quadii.ground.flight.FlightDirector` goes through
:func:`next_phase` with a :class:`Trigger`; a change the table does not list is a bug in the
director and raises :class:`~quadii.errors.ProtocolError` (h11 style: the legal transitions
in one place, tested directly).

The rule the table encodes: once the vehicle may be armed (``ARM`` and after), every way out
goes through ``DISARM`` unless the link is gone (then nothing can be sent, and the operator is
told in one line that the vehicle may still be armed).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from quadii.errors import ProtocolError


class Phase(str, enum.Enum):
    CONNECT = "connect"
    PREFLIGHT = "preflight"
    STREAM = "stream"
    ARM = "arm"
    OFFBOARD = "offboard"
    TAKEOFF = "takeoff"
    TRAJECTORY = "trajectory"
    LAND = "land"
    DISARM = "disarm"
    DONE = "done"
    FAILED = "failed"


#: the phases in which the ground flies the vehicle (position loop running)
FLYING = (Phase.TAKEOFF, Phase.TRAJECTORY, Phase.LAND)
#: the phases in which the vehicle may be armed
ARMED_PHASES = (Phase.ARM, Phase.OFFBOARD, *FLYING, Phase.DISARM)


class Outcome(enum.IntEnum):
    """How a flight ended; the value is ``quadii fly``'s exit code (see docs/cli.md)."""

    COMPLETED = 0
    FAILED = 1
    LINK_LOST = 3
    NO_VEHICLE = 4
    PREFLIGHT_FAILED = 5
    REFUSED = 6
    FAILSAFE_LANDED = 7
    ABORTED_LANDED = 8
    KILLED = 9
    #: quadii stopped while the vehicle was still armed (its disarm was never confirmed)
    LEFT_ARMED = 10
    #: the operator stopped the flight before anything was armed (Ctrl-C / SIGTERM)
    INTERRUPTED = 130


class Trigger(str, enum.Enum):
    """What makes the flight change phase."""

    VEHICLE_FOUND = "vehicle found"
    CHECKS_PASSED = "preflight checks passed"
    STREAMED = "setpoints streamed"
    ARMED = "armed"
    OFFBOARD = "offboard confirmed"
    CLIMBED = "take-off complete"
    LAND = "land"                       # trajectory complete, a failsafe, the operator
    TOUCHDOWN = "touchdown"             # or the land timeout, or the blind-descent bound
    DISARM = "disarm"                   # a refusal after arming, an abort on the ground, the kill switch
    DISARMED = "disarmed"
    ENDED = "ended"                     # before arming: aborted, nothing to do
    FAIL = "fail"                       # the flight cannot go on (refusal, timeout, link gone)


_PRE_ARM = (Phase.CONNECT, Phase.PREFLIGHT, Phase.STREAM)

#: (phase, trigger) -> the next phase. FAIL and ENDED are legal from every unfinished phase
#: in their rows below; everything else only where listed.
TRANSITIONS: dict[tuple[Phase, Trigger], Phase] = {
    (Phase.CONNECT, Trigger.VEHICLE_FOUND): Phase.PREFLIGHT,
    (Phase.PREFLIGHT, Trigger.CHECKS_PASSED): Phase.STREAM,
    (Phase.STREAM, Trigger.STREAMED): Phase.ARM,
    (Phase.ARM, Trigger.ARMED): Phase.OFFBOARD,
    (Phase.OFFBOARD, Trigger.OFFBOARD): Phase.TAKEOFF,
    (Phase.TAKEOFF, Trigger.CLIMBED): Phase.TRAJECTORY,
    (Phase.TAKEOFF, Trigger.LAND): Phase.LAND,
    (Phase.TRAJECTORY, Trigger.LAND): Phase.LAND,
    (Phase.LAND, Trigger.LAND): Phase.LAND,            # a failsafe during a landing lands anew
    (Phase.LAND, Trigger.TOUCHDOWN): Phase.DISARM,
    **{(p, Trigger.DISARM): Phase.DISARM for p in (Phase.ARM, Phase.OFFBOARD, *FLYING, Phase.DISARM)},
    (Phase.DISARM, Trigger.DISARMED): Phase.DONE,
    **{(p, Trigger.ENDED): Phase.DONE for p in _PRE_ARM},
    **{(p, Trigger.FAIL): Phase.FAILED for p in (*_PRE_ARM, *ARMED_PHASES)},
}


def next_phase(phase: Phase, trigger: Trigger) -> Phase:
    """The phase after ``trigger`` in ``phase``.

    Raises:
        ProtocolError: the table has no such change (a director bug: never caught silently).
    """
    try:
        return TRANSITIONS[(phase, trigger)]
    except KeyError:
        raise ProtocolError(f"no phase change from {phase.value!r} on {trigger.value!r}") from None


@dataclass(frozen=True, slots=True)
class FlightEvent:
    """Something the operator must see and the log must keep.

    Attributes:
        t_wall: ground monotonic time, s. t_vehicle: vehicle time, s (None before telemetry).
        kind: "phase", "failsafe", "info", "warning", "error", "statustext" or "operator" (what the
            operator's own action did: shown with --quiet too).
        text: one line for the screen.
    """

    t_wall: float
    t_vehicle: float | None
    kind: str
    text: str
