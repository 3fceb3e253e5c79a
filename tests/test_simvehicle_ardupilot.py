"""The simulated vehicle as ArduPilot Copter, in process: scripted frames through two codecs, no sockets.

What a ground station sees: HEARTBEAT (autopilot 3, Copter modes), mode changes by DO_SET_MODE
and SET_MODE with their COMMAND_ACKs and texts, arming checks, the climb-rate reading of
SET_ATTITUDE_TARGET's thrust (GUID_OPTIONS bit 3 clear) and the thrust reading (bit set), the
parameter protocol, the GUID_TIMEOUT hold, the GCS failsafe landing, LAND and auto-disarm.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from link.codec import MavlinkCodec
from link.heartbeat import gcs_heartbeat
from link.messages import (
    CommandAck,
    CommandLong,
    Heartbeat,
    MavAutopilot,
    MavModeFlag,
    MavResult,
    MavState,
    Message,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    SetAttitudeTarget,
    SetMode,
    StatusText,
)
from link.modes import ARDUCOPTER_MODES, ArduPilotProfile
from quadii.errors import ConfigError
from quadii.rotation import euler_from_quat, quat_from_euler
from quadii.sim.scenario import load_scenario
from quadii.sim.world import SimulatedWorld
from quadii.simvehicle.autopilot import SimAutopilot, SimVehicleConfig
from quadii.simvehicle.flightmodes import ARDUPILOT_TRANSITIONS, PX4_TRANSITIONS, Event, Kind, next_kind
from quadii.simvehicle.params import MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32

SCENARIO = Path(__file__).resolve().parents[1] / "configs" / "scenarios" / "paper-case1.yaml"
LEVEL = (1.0, 0.0, 0.0, 0.0)
GUIDED_NOGPS = ARDUCOPTER_MODES["GUIDED_NOGPS"]
LAND = ARDUCOPTER_MODES["LAND"]


class Copter:
    """An ArduPilot-personality vehicle and a scripted ground station (sysid 255), one thread."""

    def __init__(self, **config: object) -> None:
        self.ap = SimAutopilot(SimulatedWorld(load_scenario(SCENARIO)),
                               SimVehicleConfig(autopilot="ardupilot", **config))  # type: ignore[arg-type]
        self.ground = MavlinkCodec(255, 190)
        self.vehicle = MavlinkCodec(1, 1)
        self.received: list[Message] = []
        self.heartbeats = True          # the ground sends its HEARTBEAT at 1 Hz

    @property
    def z(self) -> float:
        return self.ap.world.state.position[2]

    @property
    def vz(self) -> float:
        return self.ap.world.state.velocity[2]

    def _take(self, out: list[Message]) -> None:
        for m in out:
            self.received += [rx.message for rx in self.ground.feed(self.vehicle.encode(m))]

    def send(self, m: Message) -> list[Message]:
        """One frame from the ground; returns what the vehicle answered."""
        before = len(self.received)
        for rx in self.vehicle.feed(self.ground.encode(m)):
            self._take(self.ap.handle(rx))
        return self.received[before:]

    def run(self, seconds: float, thrust: float | None = None, q: tuple[float, float, float, float] = LEVEL,
            type_mask: int = 7) -> None:
        """Simulate; with ``thrust``, a target at 50 Hz (and the ground's heartbeat at 1 Hz)."""
        ap = self.ap
        for _ in range(round(seconds / ap.world.dt)):
            k = ap.world.steps
            if self.heartbeats and k % 1000 == 0:
                self.send(gcs_heartbeat())
            if thrust is not None and k % 20 == 0:
                self.send(SetAttitudeTarget(t=ap.t, target_system=1, target_component=1, type_mask=type_mask,
                                            attitude=q, body_rates=(0.0, 0.0, 0.0), thrust=thrust))
            self._take(ap.tick())

    def heartbeat(self) -> Heartbeat:
        hbs = [m for m in self.received if isinstance(m, Heartbeat)]
        assert hbs, "no HEARTBEAT from the vehicle"
        return hbs[-1]

    def texts(self) -> list[str]:
        return [m.text for m in self.received if isinstance(m, StatusText)]

    def command(self, command: int, *params: float) -> CommandAck:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        cmd = CommandLong(1, 1, command, param1=p[0], param2=p[1], param3=p[2], param4=p[3], param5=p[4],
                          param6=p[5], param7=p[6])
        acks = [m for m in self.send(cmd) if isinstance(m, CommandAck)]
        assert len(acks) == 1
        return acks[0]

    def guided_armed(self) -> None:
        self.run(0.1)
        assert self.command(176, 1.0, GUIDED_NOGPS).result == MavResult.ACCEPTED
        assert self.command(400, 1.0).result == MavResult.ACCEPTED

    def climb_to(self, z: float) -> None:
        for _ in range(200):
            if self.z >= z:
                break
            self.run(0.05, 0.75)
        assert self.z >= z
        self.run(2.0, 0.5)


def test_heartbeat_is_ardupilot_copter_with_copter_modes_and_the_armed_bit() -> None:
    c = Copter()
    c.run(1.1)
    hb = c.heartbeat()
    assert (hb.autopilot, hb.type, hb.custom_mode) == (int(MavAutopilot.ARDUPILOTMEGA), 2, 0)   # STABILIZE
    assert hb.base_mode & MavModeFlag.CUSTOM_MODE_ENABLED and not hb.armed
    assert ArduPilotProfile().mode_name(hb) == "STABILIZE"
    c.guided_armed()
    c.run(1.1)
    hb = c.heartbeat()
    assert hb.custom_mode == GUIDED_NOGPS and hb.armed and ArduPilotProfile().is_offboard(hb)
    assert hb.system_status == MavState.ACTIVE
    assert "Arming motors" in c.texts()


def test_set_mode_message_changes_mode_and_is_acked_with_command_11() -> None:
    c = Copter()
    acks = [m for m in c.send(SetMode(1, 1, LAND)) if isinstance(m, CommandAck)]
    assert [(a.command, a.result) for a in acks] == [(11, MavResult.ACCEPTED)]
    assert c.ap.mode_name() == "LAND"
    acks = [m for m in c.send(SetMode(1, 0, GUIDED_NOGPS)) if isinstance(m, CommandAck)]   # no custom flag
    assert [(a.command, a.result) for a in acks] == [(11, MavResult.DENIED)] and c.ap.mode_name() == "LAND"


def test_modes_it_cannot_fly_are_refused_with_ardupilots_text() -> None:
    c = Copter()
    assert c.command(176, 1.0, ARDUCOPTER_MODES["LOITER"]).result == MavResult.FAILED
    assert "Mode change to LOITER failed: requires position" in c.texts()
    assert c.command(176, 1.0, 99.0).result == MavResult.FAILED and "No such mode 99" in c.texts()
    assert c.command(176, 0.0, GUIDED_NOGPS).result == MavResult.DENIED      # CUSTOM_MODE_ENABLED missing
    assert c.ap.mode_name() == "STABILIZE"


def test_arming_checks_and_disarming() -> None:
    c = Copter()
    c.run(0.1)
    assert c.command(176, 1.0, LAND).result == MavResult.ACCEPTED
    assert c.command(400, 1.0).result == MavResult.FAILED and "Arm: Mode not armable" in c.texts()
    assert not c.ap.armed
    c.guided_armed()
    c.climb_to(0.5)
    assert c.command(400, 0.0).result == MavResult.FAILED and c.ap.armed      # not in the air
    assert c.command(400, 0.0, 21196.0).result == MavResult.ACCEPTED and not c.ap.armed
    assert "Disarming motors" in c.texts()


def test_thrust_half_holds_on_the_ground_and_the_motors_idle() -> None:
    c = Copter()
    c.guided_armed()
    c.run(3.0, 0.5)
    assert c.z == 0.0 and c.ap.world.onboard.setpoint is None and c.ap.armed


def test_thrust_is_a_bounded_climb_rate_while_guid_options_bit_3_is_clear() -> None:
    c = Copter()
    c.guided_armed()
    c.run(1.0, 0.75)
    speeds = []
    for _ in range(20):
        c.run(0.1, 0.75)
        speeds.append(c.vz)
    # 0.75 -> (0.75 - 0.5) * 2 * WPNAV_SPEED_UP 250 cm/s = 1.25 m/s (the position loop's catch-up on top)
    assert all(1.0 < v < 1.5 for v in speeds), speeds
    c.run(3.0, 1.0)
    assert 2.2 < c.vz <= 2.5 + 0.15        # full stick: WPNAV_SPEED_UP, not full thrust
    c.run(4.0, 0.0)
    assert -1.5 - 0.15 <= c.vz < -1.2      # zero stick: WPNAV_SPEED_DN


def test_with_guid_options_bit_3_thrust_is_thrust() -> None:
    c = Copter()
    echo = [m for m in c.send(ParamSet(1, 1, "GUID_OPTIONS", 8.0, MAV_PARAM_TYPE_INT32)) if isinstance(m, ParamValue)]
    assert [(e.param_id, e.value, e.param_type) for e in echo] == [("GUID_OPTIONS", 8.0, MAV_PARAM_TYPE_INT32)]
    c.guided_armed()
    c.run(2.0, 0.75)
    # 0.75 of full thrust is 1.58 times the hover thrust: about 5.6 m/s^2 up, no speed limit
    assert c.vz > 8.0
    sp = c.ap.world.onboard.setpoint
    assert sp is not None and sp.thrust == 0.75


def test_thrust_half_in_the_air_holds_altitude() -> None:
    c = Copter()
    c.guided_armed()
    c.climb_to(1.0)
    z0 = c.z
    c.run(3.0, 0.5)
    assert abs(c.z - z0) < 0.05 and abs(c.vz) < 0.05


def test_a_non_unit_quaternion_is_rejected_and_the_vehicle_holds() -> None:
    c = Copter()
    c.guided_armed()
    c.climb_to(1.0)
    z0 = c.z
    c.run(2.0, 0.75, q=(0.9, 0.0, 0.0, 0.0))
    assert c.ap.counters.setpoints_rejected.get("non_unit_quaternion", 0) >= 90
    assert abs(c.z - z0) < 0.1                      # it did not climb: level and hold
    c.run(0.1, 0.5, type_mask=7 | 64)               # thrust ignored: rejected too
    assert c.ap.counters.setpoints_rejected.get("thrust_ignored", 0) >= 5


def test_guid_timeout_levels_and_holds_then_the_next_target_resumes() -> None:
    c = Copter()
    c.guided_armed()
    c.climb_to(1.0)
    tilted = quat_from_euler(0.1, 0.0, 0.3)
    c.run(1.0, 0.5, q=tilted)
    z0 = c.z
    c.run(2.8)                                       # no targets, shorter than GUID_TIMEOUT 3 s
    assert not c.ap.failsafe and c.ap.counters.failsafes == 0
    c.run(0.4)
    assert c.ap.failsafe and c.ap.counters.failsafes == 1 and c.ap.mode_name() == "GUIDED_NOGPS"
    c.run(3.0)
    roll, pitch, yaw = euler_from_quat(c.ap.world.state.attitude)
    assert abs(roll) < 0.02 and abs(pitch) < 0.02            # levelled
    assert yaw == pytest.approx(0.3, abs=0.05)                # keeping the heading
    assert abs(c.z - z0) < 0.3 and abs(c.vz) < 0.05           # and holding altitude
    c.run(1.1)
    assert c.heartbeat().system_status == MavState.ACTIVE        # no failsafe to ArduPilot
    c.run(0.5, 0.6)
    assert not c.ap.failsafe and c.vz > 0.1                   # a target resumes guided flight


def test_lost_ground_station_lands_and_disarms() -> None:
    c = Copter()
    c.guided_armed()
    c.climb_to(0.6)
    c.heartbeats = False
    c.run(4.0, 0.5)
    assert c.ap.mode_name() == "GUIDED_NOGPS"        # FS_GCS_TIMEOUT is 5 s
    c.run(2.0, 0.5)
    assert c.ap.mode_name() == "LAND" and "GCS Failsafe" in c.texts()
    assert c.heartbeat().system_status == MavState.CRITICAL
    c.run(4.0, 0.5)
    assert not c.ap.armed and c.z == pytest.approx(0.0, abs=0.01) and "Disarming motors" in c.texts()


def test_gcs_failsafe_off_keeps_flying() -> None:
    c = Copter()
    c.send(ParamSet(1, 1, "FS_GCS_ENABLE", 0.0, 2))
    c.guided_armed()
    c.climb_to(0.6)
    c.heartbeats = False
    c.run(8.0, 0.5)
    assert c.ap.mode_name() == "GUIDED_NOGPS" and c.ap.armed and c.z > 0.5


def test_land_mode_descends_at_land_speed_and_disarms_on_touchdown() -> None:
    c = Copter()
    c.guided_armed()
    c.climb_to(1.5)
    assert c.command(176, 1.0, LAND).result == MavResult.ACCEPTED
    c.run(1.5)
    assert c.vz == pytest.approx(-0.5, abs=0.05)               # LAND_SPEED 50 cm/s
    c.run(4.5)
    assert not c.ap.armed and c.ap.mode_name() == "LAND"


def test_a_pilots_alt_hold_levels_and_holds_and_stabilize_descends() -> None:
    c = Copter()
    c.guided_armed()
    c.climb_to(1.0)
    other = MavlinkCodec(254, 1)          # the pilot's radio, another sender
    for rx in c.vehicle.feed(other.encode(SetMode(1, 1, ARDUCOPTER_MODES["ALT_HOLD"]))):
        c.ap.handle(rx)
    z0 = c.z
    c.run(2.0, 0.75)                      # the ground's targets are ignored outside GUIDED
    assert c.ap.mode_name() == "ALT_HOLD" and abs(c.z - z0) < 0.1 and c.ap.armed
    assert c.command(176, 1.0, ARDUCOPTER_MODES["STABILIZE"]).result == MavResult.ACCEPTED
    c.run(1.5)
    assert c.vz < -0.3                    # no pilot throttle: it comes down


def test_disarm_delay_on_the_ground() -> None:
    c = Copter()
    c.guided_armed()
    c.run(9.5)                            # no targets on the ground: no GUID_TIMEOUT failsafe either
    assert c.ap.armed and c.ap.counters.failsafes == 0
    c.run(1.0, 0.5)
    assert not c.ap.armed                 # DISARM_DELAY 10 s on the ground with no climb demand


def test_parameter_protocol_lists_reads_and_refuses_out_of_range() -> None:
    c = Copter()
    values = [m for m in c.send(ParamRequestList(1, 1)) if isinstance(m, ParamValue)]
    names = [v.param_id for v in values]
    for name in ("GUID_OPTIONS", "GUID_TIMEOUT", "WPNAV_SPEED_UP", "WPNAV_SPEED_DN", "LAND_SPEED",
                 "FS_GCS_ENABLE", "FS_GCS_TIMEOUT", "DISARM_DELAY", "QII_EPS"):
        assert name in names
    assert all(v.param_count == len(values) for v in values)
    assert [v.param_index for v in values] == list(range(len(values)))
    (timeout,) = [m for m in c.send(ParamRequestRead(1, 1, "GUID_TIMEOUT")) if isinstance(m, ParamValue)]
    assert (timeout.value, timeout.param_type) == (3.0, MAV_PARAM_TYPE_REAL32)
    (by_index,) = [m for m in c.send(ParamRequestRead(1, 1, "", 0)) if isinstance(m, ParamValue)]
    assert by_index.param_id == names[0]
    (echo,) = [m for m in c.send(ParamSet(1, 1, "GUID_TIMEOUT", 50.0, 9)) if isinstance(m, ParamValue)]
    assert echo.value == 3.0 and any("GUID_TIMEOUT" in t for t in c.texts())
    (echo,) = [m for m in c.send(ParamSet(1, 1, "GUID_OPTIONS", 8.4, 6)) if isinstance(m, ParamValue)]
    assert echo.value == 8.0                                  # an integer parameter, rounded
    assert not [m for m in c.send(ParamSet(1, 1, "NO_SUCH_PARAM", 1.0, 9)) if isinstance(m, ParamValue)]


def test_transition_tables() -> None:
    assert next_kind(PX4_TRANSITIONS, Kind.OFFBOARD, Event.TARGETS_LOST) is Kind.LAND
    assert next_kind(ARDUPILOT_TRANSITIONS, Kind.OFFBOARD, Event.TARGETS_LOST) is None     # holds in the mode
    assert next_kind(ARDUPILOT_TRANSITIONS, Kind.OFFBOARD, Event.GCS_LOST) is Kind.LAND
    assert next_kind(PX4_TRANSITIONS, Kind.OFFBOARD, Event.GCS_LOST) is None
    assert next_kind(PX4_TRANSITIONS, Kind.LAND, Event.DISARMED) is Kind.MANUAL
    assert next_kind(ARDUPILOT_TRANSITIONS, Kind.LAND, Event.DISARMED) is None


def test_the_px4_personality_is_the_default_and_ignores_set_mode() -> None:
    ap = SimAutopilot(SimulatedWorld(load_scenario(SCENARIO)))
    ground, vehicle = MavlinkCodec(255, 190), MavlinkCodec(1, 1)
    (rx,) = vehicle.feed(ground.encode(SetMode(1, 1, 393216)))
    assert ap.handle(rx) == [] and ap.mode_name() == "POSCTL" and ap.counters.frames_ignored == 1
    assert not math.isnan(ap.params["COM_OF_LOSS_T"]) and "GUID_OPTIONS" not in ap.params


def test_the_scenario_key_autopilot_is_read_and_checked(tmp_path: Path) -> None:
    base = SCENARIO.read_text()
    good = tmp_path / "ap.yaml"
    good.write_text(base.replace("vehicle: ../vehicles/", f"vehicle: {SCENARIO.parents[1]}/vehicles/")
                    .replace("controller: ../controllers/", f"controller: {SCENARIO.parents[1]}/controllers/")
                    + "autopilot: ardupilot\n")
    assert load_scenario(good).autopilot == "ardupilot"
    assert load_scenario(SCENARIO).autopilot == "px4"
    bad = tmp_path / "bad.yaml"
    bad.write_text(good.read_text().replace("autopilot: ardupilot", "autopilot: betaflight"))
    with pytest.raises(ConfigError, match=r"autopilot.*'betaflight'.*'px4', 'ardupilot'"):
        load_scenario(bad)
    with pytest.raises(ConfigError, match="expected one of px4, ardupilot"):
        SimAutopilot(SimulatedWorld(load_scenario(SCENARIO)), SimVehicleConfig(autopilot="betaflight"))
