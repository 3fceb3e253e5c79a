"""Vehicle profiles (PX4, ArduPilot, our simulator) and a heartbeat-confirmed mode changer.

A profile knows an autopilot's dialect of "arm", "switch to offboard" and "what mode
am I in":

=============  ======================================  =================================
profile        offboard request                        HEARTBEAT.custom_mode
=============  ======================================  =================================
``px4``        DO_SET_MODE(176, 1, main 6, sub 0)      ``main << 16 | sub << 24``;
                                                       OFFBOARD = 6 << 16 = 393216
``quadii``     as PX4 (the simulator behaves like PX4)  as PX4
``ardupilot``  DO_SET_MODE(176, 1, 20) GUIDED_NOGPS    the Copter mode number (20)
=============  ======================================  =================================

Arming is MAV_CMD_COMPONENT_ARM_DISARM (400) everywhere, param2 = 21196 to force. Each
profile names its landing mode (PX4 AUTO.LAND, ArduPilot LAND).

ArduPilot reads SET_ATTITUDE_TARGET's thrust as a climb rate (0.5 = hold altitude) unless
GUID_OPTIONS bit 3 (:data:`GUID_OPTIONS_THRUST_AS_THRUST`, value 8) is set; the position law
sends thrust, so the ground must read GUID_OPTIONS (:class:`link.params.ParamClient`) and set
the bit (keeping the others: :meth:`ArduPilotProfile.guid_options_with_thrust`) before it
arms, or refuse to fly (:attr:`ArduPilotProfile.thrust_is_thrust` records what it found).

:class:`ModeChanger` counts a change as done only when a HEARTBEAT shows it. The
COMMAND_ACK is not enough: PX4 ACKs a wrongly encoded DO_SET_MODE as ACCEPTED and stays
where it is. A DENIED/FAILED ACK ends the attempt at once; an ACCEPTED (or missing) ACK
is followed by waiting for the heartbeat until the timeout.
"""

from __future__ import annotations

import enum
import logging
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from link.commands import CommandResult, CommandSender, CommandStatus, arm_disarm
from link.errors import ConfigError, ProtocolError
from link.messages import (
    MAV_COMP_ID_AUTOPILOT1,
    CommandLong,
    Heartbeat,
    MavAutopilot,
    MavCmd,
    MavModeFlag,
    Received,
)

__all__ = [
    "ARDUCOPTER_MODES",
    "GUID_OPTIONS",
    "GUID_OPTIONS_THRUST_AS_THRUST",
    "PX4_MODES",
    "ArduPilotProfile",
    "ChangeResult",
    "ChangeStatus",
    "ModeChanger",
    "Px4Profile",
    "QuadiiProfile",
    "ThrustSemantics",
    "VehicleProfile",
    "detect_profile",
    "profile_by_name",
    "px4_custom_mode",
    "px4_mode_parts",
]

logger = logging.getLogger(__name__)


#: ArduPilot's parameter holding the SET_ATTITUDE_TARGET thrust option, and the bit
GUID_OPTIONS = "GUID_OPTIONS"
GUID_OPTIONS_THRUST_AS_THRUST = 8


class ThrustSemantics(enum.Enum):
    """What SET_ATTITUDE_TARGET.thrust means to the vehicle."""

    NORMALIZED_THRUST = "normalized_thrust"  # 0..1 collective thrust (PX4, quadii)
    CLIMB_RATE = "climb_rate"  # ArduPilot default: 0.5 = hold altitude


#: PX4 modes by name: (main_mode, sub_mode), from PX4's px4_custom_mode.h.
PX4_MODES: dict[str, tuple[int, int]] = {
    "MANUAL": (1, 0),
    "ALTCTL": (2, 0),
    "POSCTL": (3, 0),
    "AUTO.READY": (4, 1),
    "AUTO.TAKEOFF": (4, 2),
    "AUTO.LOITER": (4, 3),
    "AUTO.MISSION": (4, 4),
    "AUTO.RTL": (4, 5),
    "AUTO.LAND": (4, 6),
    "AUTO.FOLLOW_TARGET": (4, 8),
    "AUTO.PRECLAND": (4, 9),
    "ACRO": (5, 0),
    "OFFBOARD": (6, 0),
    "STABILIZED": (7, 0),
}
_PX4_AUTO = 4

#: ArduCopter flight modes by name: HEARTBEAT.custom_mode number.
ARDUCOPTER_MODES: dict[str, int] = {
    "STABILIZE": 0,
    "ACRO": 1,
    "ALT_HOLD": 2,
    "AUTO": 3,
    "GUIDED": 4,
    "LOITER": 5,
    "RTL": 6,
    "CIRCLE": 7,
    "LAND": 9,
    "DRIFT": 11,
    "SPORT": 13,
    "FLIP": 14,
    "AUTOTUNE": 15,
    "POSHOLD": 16,
    "BRAKE": 17,
    "THROW": 18,
    "AVOID_ADSB": 19,
    "GUIDED_NOGPS": 20,
    "SMART_RTL": 21,
    "FLOWHOLD": 22,
    "FOLLOW": 23,
    "ZIGZAG": 24,
    "SYSTEMID": 25,
    "AUTOROTATE": 26,
    "AUTO_RTL": 27,
    "TURTLE": 28,
}


def px4_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """HEARTBEAT.custom_mode of a PX4 mode: ``main << 16 | sub << 24``."""
    return (main_mode & 0xFF) << 16 | (sub_mode & 0xFF) << 24


def px4_mode_parts(custom_mode: int) -> tuple[int, int]:
    """(main_mode, sub_mode) of a PX4 HEARTBEAT.custom_mode."""
    return ((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)


class VehicleProfile(ABC):
    """How to talk to one kind of autopilot."""

    #: Profile name used in configs ("px4", "ardupilot", "quadii").
    name: str
    #: HEARTBEAT.autopilot of this kind of vehicle.
    autopilot: int
    #: The mode used for ground-computed attitude setpoints.
    offboard_mode: str
    #: The autopilot's own landing mode.
    land_mode: str

    @property
    @abstractmethod
    def thrust_semantics(self) -> ThrustSemantics:
        """Meaning of SET_ATTITUDE_TARGET.thrust on this vehicle."""

    @abstractmethod
    def mode_command(
        self, mode: str, target_system: int, target_component: int = MAV_COMP_ID_AUTOPILOT1
    ) -> CommandLong:
        """The COMMAND_LONG that requests ``mode``; ConfigError if the mode is unknown."""

    @abstractmethod
    def mode_name(self, heartbeat: Heartbeat) -> str:
        """Name of the mode a HEARTBEAT shows (``"UNKNOWN(<custom_mode>)"`` if none)."""

    @abstractmethod
    def is_mode(self, heartbeat: Heartbeat, mode: str) -> bool:
        """True when the HEARTBEAT shows ``mode``."""

    def arm_command(
        self,
        target_system: int,
        target_component: int = MAV_COMP_ID_AUTOPILOT1,
        *,
        arm: bool = True,
        force: bool = False,
    ) -> CommandLong:
        """MAV_CMD_COMPONENT_ARM_DISARM(400), param2 21196 to force."""
        return arm_disarm(target_system, target_component, arm=arm, force=force)

    def offboard_command(
        self, target_system: int, target_component: int = MAV_COMP_ID_AUTOPILOT1
    ) -> CommandLong:
        """The request for :attr:`offboard_mode`."""
        return self.mode_command(self.offboard_mode, target_system, target_component)

    def is_offboard(self, heartbeat: Heartbeat) -> bool:
        return self.is_mode(heartbeat, self.offboard_mode)

    def is_armed(self, heartbeat: Heartbeat) -> bool:
        """True when base_mode has MAV_MODE_FLAG_SAFETY_ARMED."""
        return heartbeat.armed


class Px4Profile(VehicleProfile):
    """PX4: custom_mode = main << 16 | sub << 24, DO_SET_MODE(1, main, sub)."""

    name = "px4"
    autopilot = int(MavAutopilot.PX4)
    offboard_mode = "OFFBOARD"
    land_mode = "AUTO.LAND"

    @property
    def thrust_semantics(self) -> ThrustSemantics:
        return ThrustSemantics.NORMALIZED_THRUST

    def _parts(self, mode: str) -> tuple[int, int]:
        try:
            return PX4_MODES[mode.upper()]
        except KeyError:
            raise ConfigError(
                f"{self.name} mode {mode!r}: expected one of {', '.join(PX4_MODES)}"
            ) from None

    def mode_command(
        self, mode: str, target_system: int, target_component: int = MAV_COMP_ID_AUTOPILOT1
    ) -> CommandLong:
        main, sub = self._parts(mode)
        return CommandLong(
            target_system=target_system,
            target_component=target_component,
            command=int(MavCmd.DO_SET_MODE),
            param1=float(MavModeFlag.CUSTOM_MODE_ENABLED),
            param2=float(main),
            param3=float(sub),
        )

    def mode_name(self, heartbeat: Heartbeat) -> str:
        main, sub = px4_mode_parts(heartbeat.custom_mode)
        for name, (m, s) in PX4_MODES.items():
            if m == main and (main != _PX4_AUTO or s == sub):
                return name
        return f"UNKNOWN({heartbeat.custom_mode})"

    def is_mode(self, heartbeat: Heartbeat, mode: str) -> bool:
        if not heartbeat.base_mode & MavModeFlag.CUSTOM_MODE_ENABLED:
            return False
        main, sub = self._parts(mode)
        hb_main, hb_sub = px4_mode_parts(heartbeat.custom_mode)
        # Only AUTO has meaningful sub modes; PX4 sends sub 0 otherwise.
        return hb_main == main and (main != _PX4_AUTO or hb_sub == sub)


class QuadiiProfile(Px4Profile):
    """Our loopback simulator: PX4-compatible modes, arming and thrust semantics."""

    name = "quadii"


class ArduPilotProfile(VehicleProfile):
    """ArduCopter: custom_mode is the mode number; offboard is GUIDED_NOGPS (20), landing LAND (9).

    Args:
        thrust_is_thrust: True when the vehicle has GUID_OPTIONS bit 3 ("SetAttitudeTarget
            interprets thrust as thrust") set; otherwise thrust is a climb rate
            (0.5 = hold altitude) and the ground's normalized collective must not be sent.
            Update it with :meth:`note_guid_options` once GUID_OPTIONS has been read.
    """

    name = "ardupilot"
    autopilot = int(MavAutopilot.ARDUPILOTMEGA)
    offboard_mode = "GUIDED_NOGPS"
    land_mode = "LAND"

    def __init__(self, thrust_is_thrust: bool = False) -> None:
        self.thrust_is_thrust = thrust_is_thrust

    @property
    def thrust_semantics(self) -> ThrustSemantics:
        return (
            ThrustSemantics.NORMALIZED_THRUST
            if self.thrust_is_thrust
            else ThrustSemantics.CLIMB_RATE
        )

    def _number(self, mode: str) -> int:
        try:
            return ARDUCOPTER_MODES[mode.upper()]
        except KeyError:
            raise ConfigError(
                f"{self.name} mode {mode!r}: expected one of {', '.join(ARDUCOPTER_MODES)}"
            ) from None

    def mode_command(
        self, mode: str, target_system: int, target_component: int = MAV_COMP_ID_AUTOPILOT1
    ) -> CommandLong:
        return CommandLong(
            target_system=target_system,
            target_component=target_component,
            command=int(MavCmd.DO_SET_MODE),
            param1=float(MavModeFlag.CUSTOM_MODE_ENABLED),
            param2=float(self._number(mode)),
        )

    def mode_name(self, heartbeat: Heartbeat) -> str:
        for name, number in ARDUCOPTER_MODES.items():
            if number == heartbeat.custom_mode:
                return name
        return f"UNKNOWN({heartbeat.custom_mode})"

    def is_mode(self, heartbeat: Heartbeat, mode: str) -> bool:
        if not heartbeat.base_mode & MavModeFlag.CUSTOM_MODE_ENABLED:
            return False
        return heartbeat.custom_mode == self._number(mode)

    @staticmethod
    def guid_options_with_thrust(current: float) -> int:
        """GUID_OPTIONS with bit 3 set and the other bits as they were (``current`` as read)."""
        if not current == current or current < 0 or current != int(current):
            raise ProtocolError(f"{GUID_OPTIONS} = {current!r} from the vehicle: expected a non-negative integer")
        return int(current) | GUID_OPTIONS_THRUST_AS_THRUST

    def note_guid_options(self, value: float) -> bool:
        """Record GUID_OPTIONS as read or confirmed; returns :attr:`thrust_is_thrust`."""
        self.thrust_is_thrust = value == value and value >= 0 and bool(int(value) & GUID_OPTIONS_THRUST_AS_THRUST)
        return self.thrust_is_thrust


def profile_by_name(name: str, *, thrust_is_thrust: bool = False) -> VehicleProfile:
    """A profile from its config name: "px4", "ardupilot" or "quadii"."""
    key = name.strip().lower()
    if key == "px4":
        return Px4Profile()
    if key == "quadii":
        return QuadiiProfile()
    if key in ("ardupilot", "arducopter"):
        return ArduPilotProfile(thrust_is_thrust=thrust_is_thrust)
    raise ConfigError(f"vehicle profile = {name!r}: expected 'px4', 'ardupilot' or 'quadii'")


def detect_profile(heartbeat: Heartbeat) -> VehicleProfile | None:
    """The profile a HEARTBEAT's autopilot field implies (12 PX4, 3 ArduPilot), or None.

    The simulator reports autopilot 12 as PX4 (``quadii sim``, the default) and so is detected
    as PX4, and 3 as ArduPilot (``--autopilot ardupilot``); it behaves like either. Choose
    "quadii" by name when the difference matters.
    """
    if heartbeat.autopilot == MavAutopilot.PX4:
        return Px4Profile()
    if heartbeat.autopilot == MavAutopilot.ARDUPILOTMEGA:
        return ArduPilotProfile()
    return None


# ----------------------------------------------------------------- ModeChanger


class ChangeStatus(enum.Enum):
    CONFIRMED = "confirmed"  # a HEARTBEAT shows the requested state
    REJECTED = "rejected"  # the vehicle answered with a final non-ACCEPTED MAV_RESULT
    TIMED_OUT = "timed_out"  # the HEARTBEAT never showed it (ACK accepted, or no ACK)


@dataclass(frozen=True, slots=True)
class ChangeResult:
    """The outcome of a mode or arming change.

    Attributes:
        what: e.g. ``"mode OFFBOARD"``, ``"arm"``, ``"disarm"``.
        status: CONFIRMED, REJECTED or TIMED_OUT.
        ack: the final command result (None if no final ACK came before the end).
        t: ``now`` when decided, s.
        detail: a human sentence for logs and the user.
    """

    what: str
    status: ChangeStatus
    ack: CommandResult | None
    t: float
    detail: str

    @property
    def confirmed(self) -> bool:
        return self.status is ChangeStatus.CONFIRMED


@dataclass(slots=True)
class _Change:
    what: str
    confirmed_by: Callable[[Heartbeat], bool]
    deadline: float
    handle: int
    ack: CommandResult | None = None


class ModeChanger:
    """Mode / arming changes confirmed by HEARTBEAT, not by COMMAND_ACK.

    Args:
        profile: the vehicle's profile.
        target_system, target_component: the vehicle (heartbeats are taken from it).
        own_system, own_component: our ids (for ACK filtering).
        timeout: seconds from the request until the HEARTBEAT must show the change
            (default 5: three 1 s command tries plus a 1 Hz heartbeat).
        ack_timeout, tries: per-transmission ACK timeout and transmissions of the command.

    One change at a time; :meth:`poll` returns the COMMAND_LONGs to send. Feed every
    received frame to :meth:`on_message`.
    """

    def __init__(
        self,
        profile: VehicleProfile,
        target_system: int,
        target_component: int = MAV_COMP_ID_AUTOPILOT1,
        *,
        own_system: int,
        own_component: int,
        timeout: float = 5.0,
        ack_timeout: float = 1.0,
        tries: int = 3,
    ) -> None:
        if not timeout > 0.0:
            raise ConfigError(f"mode change timeout = {timeout}: expected a number > 0 (s)")
        self.profile = profile
        self.target_system = target_system
        self.target_component = target_component
        self.timeout = timeout
        self._sender = CommandSender(
            own_system=own_system,
            own_component=own_component,
            timeout=ack_timeout,
            tries=tries,
        )
        self._change: _Change | None = None
        self._results: deque[ChangeResult] = deque()
        self._last_heartbeat: Heartbeat | None = None

    @property
    def busy(self) -> bool:
        return self._change is not None

    @property
    def last_heartbeat(self) -> Heartbeat | None:
        """Latest HEARTBEAT of the target."""
        return self._last_heartbeat

    def current_mode(self) -> str | None:
        """Mode name from the latest HEARTBEAT, None before the first."""
        hb = self._last_heartbeat
        return None if hb is None else self.profile.mode_name(hb)

    # --------------------------------------------------------------- requests

    def request_mode(self, mode: str, now: float) -> None:
        """Ask for ``mode`` (profile name, e.g. "OFFBOARD", "AUTO.LAND", "GUIDED_NOGPS")."""
        cmd = self.profile.mode_command(mode, self.target_system, self.target_component)
        profile = self.profile
        self._start(f"mode {mode.upper()}", cmd, lambda hb: profile.is_mode(hb, mode), now)

    def request_offboard(self, now: float) -> None:
        """Ask for the profile's offboard mode (PX4 OFFBOARD, ArduPilot GUIDED_NOGPS).

        PX4 refuses OFFBOARD unless setpoints already stream (>= 2 Hz for > 1 s): start the
        :class:`link.setpoints.SetpointStreamer` first.
        """
        self.request_mode(self.profile.offboard_mode, now)

    def request_arm(self, now: float, *, arm: bool = True, force: bool = False) -> None:
        """Arm (or disarm), confirmed by the HEARTBEAT's SAFETY_ARMED flag."""
        cmd = self.profile.arm_command(
            self.target_system, self.target_component, arm=arm, force=force
        )
        profile = self.profile
        self._start("arm" if arm else "disarm", cmd, lambda hb: profile.is_armed(hb) == arm, now)

    def _start(
        self, what: str, cmd: CommandLong, confirmed_by: Callable[[Heartbeat], bool], now: float
    ) -> None:
        if self._change is not None:
            raise ProtocolError(
                f"cannot start {what}: {self._change.what} is still waiting for the vehicle"
            )
        handle = self._sender.submit(cmd)
        self._change = _Change(what, confirmed_by, now + self.timeout, handle)
        logger.info("requesting %s from %d/%d", what, self.target_system, self.target_component)

    # ----------------------------------------------------------------- driving

    def poll(self, now: float) -> list[CommandLong]:
        """Commands to send at ``now``; decides timeouts."""
        out = self._sender.poll(now)
        self._take_acks(now)
        ch = self._change
        if ch is not None and now >= ch.deadline:
            if ch.ack is not None and ch.ack.accepted:
                detail = (
                    f"{ch.what}: vehicle ACKed ACCEPTED but its HEARTBEAT never showed it "
                    f"within {self.timeout:g} s"
                )
            elif ch.ack is None or ch.ack.status is CommandStatus.TIMED_OUT:
                detail = f"{ch.what}: no ACK and no HEARTBEAT showing it within {self.timeout:g} s"
            else:
                detail = f"{ch.what}: not confirmed within {self.timeout:g} s"
            self._end(ChangeStatus.TIMED_OUT, now, detail)
        return out

    def on_message(self, rx: Received, now: float) -> None:
        """Feed every received frame (ACKs and the target's HEARTBEATs matter)."""
        self._sender.on_message(rx, now)
        self._take_acks(now)
        m = rx.message
        if not isinstance(m, Heartbeat):
            return
        if rx.sysid != self.target_system:
            return
        if self.target_component not in (0, rx.compid):
            return
        self._last_heartbeat = m
        ch = self._change
        if ch is not None and ch.confirmed_by(m):
            self._end(ChangeStatus.CONFIRMED, now, f"{ch.what}: confirmed by HEARTBEAT")

    def results(self) -> list[ChangeResult]:
        """Finished changes since the last call."""
        out = list(self._results)
        self._results.clear()
        return out

    # --------------------------------------------------------------- internal

    def _take_acks(self, now: float) -> None:
        for r in self._sender.results():
            ch = self._change
            if ch is None or r.handle != ch.handle or not r.final:
                continue
            ch.ack = r
            if r.status is CommandStatus.REJECTED:
                self._end(
                    ChangeStatus.REJECTED, now, f"{ch.what}: vehicle answered {r.result_name}"
                )

    def _end(self, status: ChangeStatus, now: float, detail: str) -> None:
        ch = self._change
        assert ch is not None
        self._change = None
        # Confirmed by HEARTBEAT before the ACK came (or timed out while retrying): stop
        # retransmitting; a late ACK is then simply unmatched.
        self._sender.cancel(ch.handle)
        level = logging.INFO if status is ChangeStatus.CONFIRMED else logging.WARNING
        logger.log(level, "%s", detail)
        self._results.append(ChangeResult(ch.what, status, ch.ack, now, detail))
