"""Who the simulated vehicle says it is: PX4 or ArduPilot Copter (names, numbers, checks, words).

A personality is data and small decisions, no state: the HEARTBEAT's autopilot id, base mode
and custom mode; the modes it knows and their :class:`~quadii.simvehicle.flightmodes.Kind`;
how DO_SET_MODE / SET_MODE requests decode and which are refused; its arming checks; its
parameter table; its automatic transitions; the STATUSTEXT it sends. The
:class:`~quadii.simvehicle.autopilot.SimAutopilot` holds the state and does the flying.

A mode is a pair of ints: PX4 ``(main_mode, sub_mode)``; ArduPilot ``(copter_mode, 0)``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

from link.messages import MavAutopilot, MavModeFlag, MavResult, MavSeverity
from link.modes import ARDUCOPTER_MODES, PX4_MODES, px4_custom_mode
from quadii.control.gains import AttitudeGains
from quadii.errors import ConfigError
from quadii.simvehicle.flightmodes import ARDUPILOT_TRANSITIONS, PX4_TRANSITIONS, Kind, ModeId, Table
from quadii.simvehicle.params import ParamSpec, ardupilot_parameter_specs, parameter_specs

MAV_TYPE_QUADROTOR = 2
#: names accepted for ``autopilot:`` / ``--autopilot``
AUTOPILOT_NAMES = ("px4", "ardupilot")


@dataclass(frozen=True, slots=True)
class Decision:
    """A personality's answer to a request: the COMMAND_ACK result, and a STATUSTEXT if it sends one.

    ``mode`` is the mode to enter (mode requests only; None: stay)."""

    result: MavResult
    text: str = ""
    severity: MavSeverity = MavSeverity.WARNING
    mode: ModeId | None = None


class Personality(ABC):
    """One autopilot's dialect (see the module docstring)."""

    name: str
    autopilot: int
    transitions: Table
    #: the mode at power-up
    initial_mode: ModeId
    #: the parameter holding the offboard (attitude-target) timeout, s
    timeout_param: str
    #: SET_ATTITUDE_TARGET is read as ArduPilot reads it (climb-rate thrust, clamping)
    ardupilot: bool = False

    @abstractmethod
    def kind(self, mode: ModeId) -> Kind:
        """What ``mode`` makes the vehicle do."""

    @abstractmethod
    def mode_for(self, kind: Kind) -> ModeId:
        """The mode an automatic transition to ``kind`` enters."""

    @abstractmethod
    def mode_name(self, mode: ModeId) -> str:
        """The autopilot's name of ``mode``."""

    @abstractmethod
    def custom_mode(self, mode: ModeId) -> int:
        """HEARTBEAT.custom_mode of ``mode``."""

    @abstractmethod
    def base_mode(self, mode: ModeId, armed: bool) -> int:
        """HEARTBEAT.base_mode in ``mode``."""

    @abstractmethod
    def param_specs(self, gains: AttitudeGains, offboard_timeout_s: float) -> list[ParamSpec]:
        """The parameter table."""

    @abstractmethod
    def mode_request(self, base_mode: float, custom_mode: float, sub_mode: float) -> Decision:
        """Decode DO_SET_MODE(param1, param2, param3) / SET_MODE: the mode, or why not."""

    @abstractmethod
    def arm_check(self, mode: ModeId, landed: bool, force: bool) -> Decision:
        """May the vehicle arm now? (``mode`` unused by PX4)"""

    @abstractmethod
    def disarm_check(self, landed: bool, force: bool) -> Decision:
        """May the vehicle disarm now?"""

    @abstractmethod
    def armed_text(self) -> str:
        """The STATUSTEXT sent on arming."""

    @abstractmethod
    def disarmed_text(self, why: str) -> str:
        """The STATUSTEXT sent on disarming (``why``: PX4's reason sentence)."""


class Px4Personality(Personality):
    """PX4: autopilot 12, custom_mode = main << 16 | sub << 24, starts in POSCTL."""

    name = "px4"
    autopilot = int(MavAutopilot.PX4)
    transitions = PX4_TRANSITIONS
    initial_mode = PX4_MODES["POSCTL"]
    timeout_param = "COM_OF_LOSS_T"

    _KINDS: ClassVar[dict[ModeId, Kind]] = {PX4_MODES["OFFBOARD"]: Kind.OFFBOARD, PX4_MODES["AUTO.LAND"]: Kind.LAND}
    _MODES: ClassVar[dict[Kind, ModeId]] = {
        Kind.OFFBOARD: PX4_MODES["OFFBOARD"], Kind.LAND: PX4_MODES["AUTO.LAND"],
        Kind.MANUAL: PX4_MODES["POSCTL"], Kind.ALT_HOLD: PX4_MODES["ALTCTL"]}

    def kind(self, mode: ModeId) -> Kind:
        return self._KINDS.get(mode, Kind.MANUAL)

    def mode_for(self, kind: Kind) -> ModeId:
        return self._MODES[kind]

    def mode_name(self, mode: ModeId) -> str:
        for name, parts in PX4_MODES.items():
            if parts == mode:
                return name
        return f"{mode[0]}.{mode[1]}"

    def custom_mode(self, mode: ModeId) -> int:
        return px4_custom_mode(*mode)

    def base_mode(self, mode: ModeId, armed: bool) -> int:
        base = int(MavModeFlag.CUSTOM_MODE_ENABLED) | int(MavModeFlag.STABILIZE_ENABLED)
        if armed:
            base |= int(MavModeFlag.SAFETY_ARMED)
        if mode == PX4_MODES["OFFBOARD"]:
            base |= int(MavModeFlag.GUIDED_ENABLED)
        return base

    def param_specs(self, gains: AttitudeGains, offboard_timeout_s: float) -> list[ParamSpec]:
        return parameter_specs(gains, offboard_timeout_s)

    def mode_request(self, base_mode: float, custom_mode: float, sub_mode: float) -> Decision:
        if not math.isfinite(base_mode) or not int(base_mode) & MavModeFlag.CUSTOM_MODE_ENABLED:
            return Decision(MavResult.ACCEPTED)          # PX4: ACK without effect (confirm from HEARTBEAT)
        main = int(custom_mode) if math.isfinite(custom_mode) else -1
        sub = int(sub_mode) if math.isfinite(sub_mode) else 0
        wanted = (main, sub if main == 4 else 0)
        if wanted not in PX4_MODES.values():
            return Decision(MavResult.DENIED)
        return Decision(MavResult.ACCEPTED, mode=wanted)

    def arm_check(self, mode: ModeId, landed: bool, force: bool) -> Decision:
        if not landed and not force:
            return Decision(MavResult.DENIED)
        return Decision(MavResult.ACCEPTED)

    def disarm_check(self, landed: bool, force: bool) -> Decision:
        if not landed and not force:
            return Decision(MavResult.DENIED, "Disarming denied: not landed", MavSeverity.CRITICAL)
        return Decision(MavResult.ACCEPTED)

    def armed_text(self) -> str:
        return "Armed by external command"

    def disarmed_text(self, why: str) -> str:
        return why


class ArduPilotPersonality(Personality):
    """ArduPilot Copter: autopilot 3, custom_mode = the Copter mode number, starts in STABILIZE.

    Modes the simulated vehicle flies: STABILIZE, ALT_HOLD, GUIDED, LAND, GUIDED_NOGPS. The
    others need a position controller or a mission it does not have: refused as ArduPilot
    refuses a mode it cannot enter (MAV_RESULT_FAILED, "Mode change to X failed: ...").
    """

    name = "ardupilot"
    autopilot = int(MavAutopilot.ARDUPILOTMEGA)
    transitions = ARDUPILOT_TRANSITIONS
    initial_mode = (ARDUCOPTER_MODES["STABILIZE"], 0)
    timeout_param = "GUID_TIMEOUT"
    ardupilot = True

    _KINDS: ClassVar[dict[int, Kind]] = {
        ARDUCOPTER_MODES["STABILIZE"]: Kind.MANUAL, ARDUCOPTER_MODES["ALT_HOLD"]: Kind.ALT_HOLD,
        ARDUCOPTER_MODES["GUIDED"]: Kind.OFFBOARD, ARDUCOPTER_MODES["LAND"]: Kind.LAND,
        ARDUCOPTER_MODES["GUIDED_NOGPS"]: Kind.OFFBOARD}
    _MODES: ClassVar[dict[Kind, int]] = {
        Kind.OFFBOARD: ARDUCOPTER_MODES["GUIDED_NOGPS"], Kind.LAND: ARDUCOPTER_MODES["LAND"],
        Kind.MANUAL: ARDUCOPTER_MODES["STABILIZE"], Kind.ALT_HOLD: ARDUCOPTER_MODES["ALT_HOLD"]}
    #: modes ArduPilot sets MAV_MODE_FLAG_GUIDED_ENABLED in (GCS_MAVLink_Copter base_mode)
    _GUIDED_FLAG = frozenset(ARDUCOPTER_MODES[n] for n in (
        "AUTO", "RTL", "LOITER", "AVOID_ADSB", "FOLLOW", "GUIDED", "CIRCLE", "POSHOLD", "BRAKE", "SMART_RTL"))
    #: modes that allow arming from the ground (Mode::allows_arming): not LAND
    _NOT_ARMABLE = frozenset({ARDUCOPTER_MODES["LAND"]})

    def kind(self, mode: ModeId) -> Kind:
        return self._KINDS.get(mode[0], Kind.MANUAL)

    def mode_for(self, kind: Kind) -> ModeId:
        return (self._MODES[kind], 0)

    def mode_name(self, mode: ModeId) -> str:
        for name, number in ARDUCOPTER_MODES.items():
            if number == mode[0]:
                return name
        return str(mode[0])

    def custom_mode(self, mode: ModeId) -> int:
        return mode[0]

    def base_mode(self, mode: ModeId, armed: bool) -> int:
        base = (int(MavModeFlag.CUSTOM_MODE_ENABLED) | int(MavModeFlag.STABILIZE_ENABLED)
                | int(MavModeFlag.MANUAL_INPUT_ENABLED))
        if mode[0] in self._GUIDED_FLAG:
            base |= int(MavModeFlag.GUIDED_ENABLED)
        if armed:
            base |= int(MavModeFlag.SAFETY_ARMED)
        return base

    def param_specs(self, gains: AttitudeGains, offboard_timeout_s: float) -> list[ParamSpec]:
        return ardupilot_parameter_specs(gains)

    def mode_request(self, base_mode: float, custom_mode: float, sub_mode: float) -> Decision:
        # GCS_Common _set_mode_common: only custom modes; a bad one is FAILED, no custom flag DENIED
        if not math.isfinite(base_mode) or not int(base_mode) & MavModeFlag.CUSTOM_MODE_ENABLED:
            return Decision(MavResult.DENIED)
        number = int(custom_mode) if math.isfinite(custom_mode) and 0 <= custom_mode < 256 else -1
        if number not in ARDUCOPTER_MODES.values():
            return Decision(MavResult.FAILED, f"No such mode {max(number, 0)}")
        if number not in self._KINDS:
            name = self.mode_name((number, 0))
            return Decision(MavResult.FAILED, f"Mode change to {name} failed: requires position")
        return Decision(MavResult.ACCEPTED, mode=(number, 0))

    def arm_check(self, mode: ModeId, landed: bool, force: bool) -> Decision:
        if force:
            return Decision(MavResult.ACCEPTED)
        if mode[0] in self._NOT_ARMABLE:
            return Decision(MavResult.FAILED, "Arm: Mode not armable", MavSeverity.CRITICAL)
        if not landed:
            return Decision(MavResult.FAILED, "Arm: not landed", MavSeverity.CRITICAL)
        return Decision(MavResult.ACCEPTED)

    def disarm_check(self, landed: bool, force: bool) -> Decision:
        # AP_Arming_Copter::disarm: a ground station's disarm in the air is refused, silently
        if not landed and not force:
            return Decision(MavResult.FAILED)
        return Decision(MavResult.ACCEPTED)

    def armed_text(self) -> str:
        return "Arming motors"

    def disarmed_text(self, why: str) -> str:
        return "Disarming motors"


def personality_by_name(name: str) -> Personality:
    """``"px4"`` or ``"ardupilot"``; ConfigError naming the choices otherwise."""
    key = name.strip().lower()
    if key == "px4":
        return Px4Personality()
    if key in ("ardupilot", "arducopter"):
        return ArduPilotPersonality()
    raise ConfigError(f"autopilot = {name!r}: expected one of {', '.join(AUTOPILOT_NAMES)}")
