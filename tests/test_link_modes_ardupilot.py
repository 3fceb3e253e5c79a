"""The ground's ArduPilot profile (link.modes) and parameter client against the simulated ArduPilot.

In process: the ground's ModeChanger / ParamClient and the vehicle exchange encoded MAVLink 2
through two codecs on one simulated clock. The flow is the one the director uses: read
GUID_OPTIONS, set bit 3, GUIDED_NOGPS, arm, fly with thrust, LAND, disarm; and the pilot
taking the mode away shows in ``is_offboard``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from link.codec import MavlinkCodec
from link.heartbeat import gcs_heartbeat
from link.messages import Heartbeat, Message, SetAttitudeTarget, SetMode
from link.modes import (
    ARDUCOPTER_MODES,
    GUID_OPTIONS,
    ArduPilotProfile,
    ChangeResult,
    ChangeStatus,
    ModeChanger,
    ThrustSemantics,
    detect_profile,
)
from link.params import MAV_PARAM_TYPE_INT32, ParamClient, ParamResult, ParamStatus
from quadii.errors import ProtocolError
from quadii.sim.scenario import load_scenario
from quadii.sim.world import SimulatedWorld
from quadii.simvehicle.autopilot import SimAutopilot, SimVehicleConfig

SCENARIO = Path(__file__).resolve().parents[1] / "configs" / "scenarios" / "paper-case1.yaml"


class Link:
    """Vehicle and ground parts on one clock (the vehicle's time, 1 kHz steps)."""

    def __init__(self) -> None:
        self.ap = SimAutopilot(SimulatedWorld(load_scenario(SCENARIO)), SimVehicleConfig(autopilot="ardupilot"))
        self.ground, self.vehicle = MavlinkCodec(255, 190), MavlinkCodec(1, 1)
        self.profile = ArduPilotProfile()
        self.modes = ModeChanger(self.profile, 1, 1, own_system=255, own_component=190)
        self.params = ParamClient(target_system=1, target_component=1)
        self.thrust: float | None = None
        self.last_hb: Heartbeat | None = None

    @property
    def now(self) -> float:
        return self.ap.t

    def to_vehicle(self, messages: list[Message]) -> None:
        for m in messages:
            for rx in self.vehicle.feed(self.ground.encode(m)):
                self.to_ground(self.ap.handle(rx))

    def to_ground(self, messages: list[Message]) -> None:
        for m in messages:
            for rx in self.ground.feed(self.vehicle.encode(m)):
                self.modes.on_message(rx, self.now)
                self.params.on_message(rx, self.now)
                if isinstance(rx.message, Heartbeat):
                    self.last_hb = rx.message

    def run(self, seconds: float) -> None:
        for _ in range(round(seconds / self.ap.world.dt)):
            k = self.ap.world.steps
            if k % 1000 == 0:
                self.to_vehicle([gcs_heartbeat()])
            if k % 10 == 0:
                self.to_vehicle([*self.modes.poll(self.now), *self.params.poll(self.now)])
            if self.thrust is not None and k % 20 == 0:
                self.to_vehicle([SetAttitudeTarget(t=self.now, target_system=1, target_component=1, type_mask=7,
                                                   attitude=(1.0, 0.0, 0.0, 0.0), body_rates=(0.0, 0.0, 0.0),
                                                   thrust=self.thrust)])
            self.to_ground(self.ap.tick())

    def change(self, start: str) -> ChangeResult:
        if start == "arm":
            self.modes.request_arm(self.now)
        elif start == "disarm":
            self.modes.request_arm(self.now, arm=False)
        else:
            self.modes.request_mode(start, self.now)
        for _ in range(100):
            self.run(0.1)
            results = self.modes.results()
            if results:
                return results[0]
        raise AssertionError(f"{start}: no result")

    def param(self) -> ParamResult:
        for _ in range(100):
            self.run(0.1)
            results = self.params.results()
            if results:
                return results[0]
        raise AssertionError("no parameter result")


def test_the_recommended_director_flow_end_to_end() -> None:
    link = Link()
    link.run(1.1)
    assert link.last_hb is not None
    detected = detect_profile(link.last_hb)
    assert isinstance(detected, ArduPilotProfile) and detected.thrust_semantics is ThrustSemantics.CLIMB_RATE
    # 1. read GUID_OPTIONS before arming
    link.params.read(GUID_OPTIONS, link.now)
    read = link.param()
    assert read.status is ParamStatus.VALUE and not link.profile.note_guid_options(read.value or 0.0)
    # 2. allowed: set bit 3 (keeping the other bits), confirmed by the echo
    link.params.set(GUID_OPTIONS, link.profile.guid_options_with_thrust(read.value or 0.0), link.now,
                    param_type=MAV_PARAM_TYPE_INT32)
    confirmed = link.param()
    assert confirmed.status is ParamStatus.CONFIRMED
    assert link.profile.note_guid_options(confirmed.value or 0.0)
    assert link.profile.thrust_semantics is ThrustSemantics.NORMALIZED_THRUST
    # 3. offboard mode and arming, each confirmed by HEARTBEAT
    assert link.change("GUIDED_NOGPS").status is ChangeStatus.CONFIRMED
    assert link.change("arm").status is ChangeStatus.CONFIRMED
    # 4. thrust is thrust now: 0.55 (above the 0.48 hover) climbs
    link.thrust = 0.55
    link.run(1.0)
    assert link.ap.world.state.position[2] > 0.3 and link.last_hb is not None
    assert link.profile.is_offboard(link.last_hb)
    # 5. the autopilot's LAND, then a confirmed disarm (LAND disarms by itself on touchdown)
    link.thrust = None
    assert link.change(link.profile.land_mode).status is ChangeStatus.CONFIRMED
    link.run(8.0)
    assert not link.ap.armed and link.last_hb is not None and not link.last_hb.armed
    assert link.change("disarm").status is ChangeStatus.CONFIRMED


def test_a_pilots_mode_change_shows_as_not_offboard() -> None:
    link = Link()
    link.run(1.1)
    assert link.change("GUIDED_NOGPS").status is ChangeStatus.CONFIRMED
    assert link.last_hb is not None and link.profile.is_offboard(link.last_hb)
    pilot = MavlinkCodec(254, 1)
    for rx in link.vehicle.feed(pilot.encode(SetMode(1, 1, ARDUCOPTER_MODES["ALT_HOLD"]))):
        link.ap.handle(rx)
    link.run(1.1)
    assert not link.profile.is_offboard(link.last_hb) and link.profile.mode_name(link.last_hb) == "ALT_HOLD"


def test_a_refused_mode_change_ends_rejected() -> None:
    link = Link()
    link.run(0.1)
    result = link.change("LOITER")                   # the micro vehicle has no position controller
    assert result.status is ChangeStatus.REJECTED and "FAILED" in result.detail


def test_guid_options_helpers() -> None:
    assert ArduPilotProfile.guid_options_with_thrust(0.0) == 8
    assert ArduPilotProfile.guid_options_with_thrust(3.0) == 11          # other bits kept
    assert ArduPilotProfile.guid_options_with_thrust(8.0) == 8
    with pytest.raises(ProtocolError, match="non-negative integer"):
        ArduPilotProfile.guid_options_with_thrust(-1.0)
    p = ArduPilotProfile()
    assert p.note_guid_options(9.0) and not p.note_guid_options(1.0) and not p.note_guid_options(float("nan"))
    hb = Heartbeat(type=2, autopilot=3, base_mode=0, custom_mode=20, system_status=3)
    assert not p.is_offboard(hb)                     # without CUSTOM_MODE_ENABLED the number means nothing
    assert p.land_mode == "LAND"
