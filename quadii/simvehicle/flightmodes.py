"""The simulated vehicle's flight-mode state machine: mode kinds, events, one transition table each.

A personality (:mod:`quadii.simvehicle.personality`) names its modes; what the vehicle *does*
depends only on the mode's :class:`Kind`. The automatic transitions (a failsafe, a disarm) are
data, one table per personality, in the style of h11's legal-transition table: ``(kind, event)
-> kind``. A pair missing from the table means the event does not change the mode. Requests
from the ground are not in the table: they go through the personality's checks (PX4 wants
setpoints streaming before OFFBOARD, ArduPilot refuses to arm in LAND).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from quadii.types import Quat, Vec3


class Kind(enum.Enum):
    """What a mode makes the simulated vehicle do."""

    #: ground attitude targets fly it (PX4 OFFBOARD, ArduPilot GUIDED / GUIDED_NOGPS)
    OFFBOARD = "offboard"
    #: level, descend, disarm after touchdown (PX4 AUTO.LAND, ArduPilot LAND)
    LAND = "land"
    #: level and hold altitude with the onboard altitude loop (ArduPilot ALT_HOLD, the pilot's
    #: sticks centred)
    ALT_HOLD = "alt_hold"
    #: a pilot mode with no pilot (PX4 POSCTL, ArduPilot STABILIZE): on the ground idle; in the
    #: air the micro vehicle has no onboard position loop and descends level
    MANUAL = "manual"


class Event(enum.Enum):
    """Something the vehicle notices by itself."""

    #: no valid attitude target for the offboard timeout (PX4 COM_OF_LOSS_T)
    TARGETS_LOST = "targets_lost"
    #: no ground-station HEARTBEAT for the GCS failsafe timeout (ArduPilot FS_GCS_TIMEOUT)
    GCS_LOST = "gcs_lost"
    #: MAV_CMD_NAV_LAND from the ground
    LAND_COMMAND = "land_command"
    #: the motors were disarmed (a command, touchdown, a timeout)
    DISARMED = "disarmed"


Table = dict[tuple[Kind, Event], Kind]
#: a personality's mode: PX4 (main_mode, sub_mode), ArduPilot (copter_mode, 0)
ModeId = tuple[int, int]


class FailsafeKind(enum.Enum):
    """The failsafes of :mod:`quadii.simvehicle.failsafes`."""

    OFFBOARD_LOSS = "offboard_loss"
    GCS_LOSS = "gcs_loss"

#: PX4: losing offboard setpoints lands (COM_OBL_RC_ACT with no RC: Land); after the disarm the
#: mode falls back to the pilot mode it started in (POSCTL).
PX4_TRANSITIONS: Table = {
    (Kind.OFFBOARD, Event.TARGETS_LOST): Kind.LAND,
    (Kind.OFFBOARD, Event.LAND_COMMAND): Kind.LAND,
    (Kind.MANUAL, Event.LAND_COMMAND): Kind.LAND,
    (Kind.ALT_HOLD, Event.LAND_COMMAND): Kind.LAND,
    (Kind.LAND, Event.DISARMED): Kind.MANUAL,
}

#: ArduPilot Copter: losing attitude targets in GUIDED_NOGPS levels and holds altitude inside
#: the mode (mode_guided.cpp angle_control_run, after GUID_TIMEOUT): no mode change. A GCS
#: failsafe in the air lands (FS_GCS_ENABLE: RTL needs a home and position, the micro vehicle
#: has neither, so set_mode_RTL_or_land_with_pause falls back to LAND). The mode stays after
#: a disarm (ArduPilot keeps LAND, GUIDED_NOGPS ... when disarmed).
ARDUPILOT_TRANSITIONS: Table = {
    (Kind.OFFBOARD, Event.GCS_LOST): Kind.LAND,
    (Kind.ALT_HOLD, Event.GCS_LOST): Kind.LAND,
    (Kind.MANUAL, Event.GCS_LOST): Kind.LAND,
    (Kind.OFFBOARD, Event.LAND_COMMAND): Kind.LAND,
    (Kind.ALT_HOLD, Event.LAND_COMMAND): Kind.LAND,
    (Kind.MANUAL, Event.LAND_COMMAND): Kind.LAND,
}


@dataclass
class FlightState:
    """The vehicle's flight state in one record (what the flags and timers of a firmware hold).

    Attributes:
        armed, mode: motors and the personality's mode.
        tripped: failsafes holding (their trip happened and has not been cleared).
        ground_since: vehicle time the vehicle came to rest on the ground, s (None: flying).
        took_off: it has been off the ground since it armed.
        armed_at: vehicle time of the last arming, s.
        descending: the descent / altitude loop owns the thrust (seeded; see ``_own_vertical``).
        climb_rate: ArduPilot's climb-rate demand from the last target, m/s (None: thrust as thrust).
        target: ArduPilot's last accepted attitude target (quaternion, body rates).
        hold: ArduPilot: level and hold altitude (GUID_TIMEOUT or a rejected target).
        yaw_hold: the heading flown while levelling, rad.
        offboard_since: vehicle time the offboard mode was entered or the vehicle armed, s
            (ArduPilot times GUID_TIMEOUT from it when no target came since).
    """

    armed: bool
    mode: ModeId
    tripped: set[FailsafeKind] = field(default_factory=set)
    ground_since: float | None = None
    took_off: bool = False
    armed_at: float = 0.0
    descending: bool = False
    climb_rate: float | None = 0.0
    target: tuple[Quat, Vec3] | None = None
    hold: bool = False
    yaw_hold: float = 0.0
    offboard_since: float = 0.0


def next_kind(table: Table, kind: Kind, event: Event) -> Kind | None:
    """The kind ``event`` takes a ``kind`` mode to, or None when it does not change the mode."""
    return table.get((kind, event))
