"""Before arming: make sure the vehicle reads SET_ATTITUDE_TARGET's thrust as thrust.

The position law commands a collective thrust. PX4 reads the field as normalized thrust;
ArduPilot Copter reads it as a **climb rate** (0.5 = hold altitude) unless its parameter
GUID_OPTIONS has bit 3 ("SetAttitudeTarget interprets Thrust As Thrust", value 8). Flying the
law on a climb-rate vehicle would turn every thrust correction into a climb or a descent.

So with an ArduPilot vehicle the check reads GUID_OPTIONS (retried, :class:`link.params.ParamClient`):
bit 3 set -> fly; clear -> set it (keeping the other bits) when the ground config allows it
(``allow_set_guid_options``, on for ``quadii fly --sim``) and see the set confirmed by the
vehicle's PARAM_VALUE echo; not allowed, not answered or not confirmed -> refuse to arm with one
line. Any other profile passes at once. Sans-I/O: ``now`` is the ground's wall clock, s.
"""

from __future__ import annotations

import enum

from link.modes import GUID_OPTIONS, ArduPilotProfile, ThrustSemantics, VehicleProfile
from link.params import MAV_PARAM_TYPE_INT32, ParamClient, ParamResult


class CheckState(enum.Enum):
    PENDING = "pending"
    OK = "ok"
    REFUSED = "refused"


class ThrustModeCheck:
    """The thrust-semantics check of one flight (see the module docstring)."""

    def __init__(self, profile: VehicleProfile, params: ParamClient, *, allow_set: bool) -> None:
        self.profile = profile
        self.params = params
        self.allow_set = allow_set
        self.state = CheckState.PENDING
        #: one line: why it refused, or what it did
        self.detail = ""
        self._setting = False

    def start(self, now: float) -> None:
        """Ask what the vehicle does with thrust (nothing to ask unless it is ArduPilot)."""
        if not isinstance(self.profile, ArduPilotProfile) or \
                self.profile.thrust_semantics is not ThrustSemantics.CLIMB_RATE:
            self.state = CheckState.OK
            return
        self.params.read(GUID_OPTIONS, now)

    def on_results(self, results: list[ParamResult], now: float) -> None:
        """Feed the parameter client's results (those of other parameters are ignored)."""
        for r in results:
            if r.name != GUID_OPTIONS or self.state is not CheckState.PENDING:
                continue
            if not r.ok or r.value is None:
                self._refuse(f"{r.detail}: cannot tell whether it reads thrust as thrust (GUID_OPTIONS)")
            elif self._setting:
                self._after_set(r)
            else:
                self._after_read(r, now)

    def _after_read(self, r: ParamResult, now: float) -> None:
        assert isinstance(self.profile, ArduPilotProfile) and r.value is not None
        if self.profile.note_guid_options(r.value):
            self.state, self.detail = CheckState.OK, f"GUID_OPTIONS = {r.value:g}: thrust is read as thrust"
        elif not self.allow_set:
            self._refuse(f"the vehicle reads thrust as a climb rate (ArduPilot GUID_OPTIONS = {r.value:g}, bit 3 "
                         "clear); the position law needs thrust: set GUID_OPTIONS bit 3 (8) on the vehicle, or "
                         "allow_set_guid_options in the ground config")
        else:
            self._setting = True
            self.params.set(GUID_OPTIONS, self.profile.guid_options_with_thrust(r.value), now,
                            param_type=MAV_PARAM_TYPE_INT32)

    def _after_set(self, r: ParamResult) -> None:
        assert isinstance(self.profile, ArduPilotProfile) and r.value is not None
        if self.profile.note_guid_options(r.value):
            self.state = CheckState.OK
            self.detail = f"GUID_OPTIONS set to {r.value:g} (confirmed): thrust is read as thrust"
        else:
            self._refuse(f"GUID_OPTIONS set but the vehicle holds {r.value:g}: thrust would be read as a climb rate")

    def _refuse(self, why: str) -> None:
        self.state, self.detail = CheckState.REFUSED, why
