"""How the simulated vehicle flies when the ground's targets do not (and how it reads them).

One class per personality, both driven by the autopilot:

* ``target(m)``: a valid SET_ATTITUDE_TARGET, in an offboard-kind mode, armed;
* ``supervise(now, period)``: every telemetry period while armed: the onboard vertical loops,
  the ground idle and the auto-disarm;
* ``start_descent(why)``: a non-offboard mode (or a failsafe) took over in the air;
* ``hold(why)``: ArduPilot only: level and hold altitude.

They act on the vehicle through :class:`Host` (the autopilot). World frame ENU, thrust
normalized 0..1, times in s.
"""

from __future__ import annotations

import logging
from typing import Protocol

from link.messages import AttitudeTargetMask, SetAttitudeTarget
from quadii.rotation import euler_from_quat, quat_from_euler
from quadii.sim.world import SimulatedWorld
from quadii.simvehicle.flightmodes import FlightState, Kind
from quadii.simvehicle.params import GUID_OPTIONS_THRUST_AS_THRUST
from quadii.simvehicle.vertical import AltitudeController, AltitudeGains, DescentLoop, tilt_cosine
from quadii.types import Quat, Vec3

log = logging.getLogger("quadii.simvehicle.autopilot")

#: ArduPilot's land detector needs this long on the ground before LAND disarms, s
LAND_DETECTOR_S = 1.0


class Host(Protocol):
    """What a flight part needs of the autopilot."""

    world: SimulatedWorld
    state: FlightState
    params: dict[str, float]

    @property
    def landed(self) -> bool: ...

    @property
    def kind(self) -> Kind: ...

    def mode_name(self) -> str: ...

    def fly(self, attitude: Quat, rates: Vec3, thrust: float) -> None:
        """Hand one attitude + thrust setpoint to the onboard loop."""

    def _disarm(self, why: str) -> None: ...


def target_rates(m: SetAttitudeTarget) -> Vec3:
    """The body rates of a target, 0 on the axes its type_mask ignores (FLU, rad/s)."""
    r = tuple(0.0 if m.type_mask & bit else v for bit, v in zip(
        (AttitudeTargetMask.BODY_ROLL_RATE_IGNORE, AttitudeTargetMask.BODY_PITCH_RATE_IGNORE,
         AttitudeTargetMask.BODY_YAW_RATE_IGNORE), m.body_rates, strict=True))
    return (r[0], r[1], r[2])


class Px4Flight:
    """PX4: targets fly as sent; any mode but OFFBOARD descends in the air (MPC_LAND_SPEED); on
    the ground idle, disarm COM_DISARM_LAND after a touchdown or COM_DISARM_PRFLT without take-off."""

    def __init__(self, host: Host) -> None:
        self.host = host
        self._descent = DescentLoop()

    def target(self, m: SetAttitudeTarget) -> None:
        host = self.host
        if host.state.tripped:
            return
        thrust = m.thrust
        if m.type_mask & AttitudeTargetMask.THROTTLE_IGNORE:
            sp = host.world.onboard.setpoint
            thrust = sp.thrust if sp else 0.0
        host.fly(m.attitude, target_rates(m), thrust)

    def supervise(self, now: float, period: float) -> None:
        host = self.host
        s, p = host.state, host.params
        if host.kind is Kind.OFFBOARD:
            return
        if host.landed:
            since = s.ground_since if s.ground_since is not None else now
            if s.took_off and now - since >= p["COM_DISARM_LAND"]:
                host._disarm("Landing detected, disarmed")
            elif not s.took_off and p["COM_DISARM_PRFLT"] > 0.0 and now - s.armed_at >= p["COM_DISARM_PRFLT"]:
                host._disarm("Disarmed: no take-off")
            else:
                host.world.onboard.setpoint = None      # on the ground: motors idle
            s.descending = False
            return
        if not s.descending:
            # e.g. MAVSDK's offboard.stop() switches to HOLD (AUTO.LOITER) in the air
            self.start_descent(f"{host.mode_name()} in the air")
        thrust = self._descent.update(p["MPC_LAND_SPEED"], host.world.state.velocity[2], period)
        host.fly(quat_from_euler(0.0, 0.0, s.yaw_hold), (0.0, 0.0, 0.0), thrust)

    def start_descent(self, why: str) -> None:
        """Seed the descent loop from the current thrust and heading."""
        world, s = self.host.world, self.host.state
        s.descending = True
        sp = world.onboard.setpoint
        nominal = world.scenario.nominal
        self._descent.seed(sp.thrust if sp else nominal.thrust_to_normalized(nominal.hover_collective))
        s.yaw_hold = euler_from_quat(world.state.attitude)[2]
        log.info("sim vehicle: descending (%s)", why)

    def hold(self, why: str) -> None:
        """PX4 has no hold in OFFBOARD (its failsafe changes the mode)."""


class CopterFlight:
    """ArduPilot Copter: GUIDED's targets (climb-rate or thrust), ALT_HOLD, LAND and STABILIZE.

    GUIDED / GUIDED_NOGPS: the thrust is a climb rate, ``(thrust - 0.5) * 2 * WPNAV_SPEED_UP``
    above 0.5 and ``(0.5 - thrust) * 2 * -WPNAV_SPEED_DN`` below (GCS_MAVLink_Copter.cpp), flown by
    the :class:`AltitudeController`; with GUID_OPTIONS bit 3 it is thrust. On the ground with no
    positive demand the motors idle (land_complete and no positive thrust or climb rate), and
    DISARM_DELAY later it disarms. LAND descends at LAND_SPEED and disarms LAND_DETECTOR_S after
    the touchdown; ALT_HOLD holds altitude; STABILIZE in the air (no pilot) descends as LAND does.
    """

    def __init__(self, host: Host) -> None:
        self.host = host
        nominal = host.world.scenario.nominal
        self.altitude = AltitudeController(nominal.thrust_to_normalized(nominal.hover_collective),
                                           nominal.gravity_mps2, self.gains())

    def gains(self) -> AltitudeGains:
        """The altitude loop's gains from the parameters (PSC_*, WPNAV_SPEED_UP/DN in cm/s)."""
        p = self.host.params
        return AltitudeGains(pos_p=p["PSC_POSZ_P"], vel_p=p["PSC_VELZ_P"], vel_i=p["PSC_VELZ_I"],
                             speed_up=p["WPNAV_SPEED_UP"] / 100.0, speed_down=p["WPNAV_SPEED_DN"] / 100.0)

    def params_changed(self) -> None:
        self.altitude.gains = self.gains()

    def target(self, m: SetAttitudeTarget) -> None:
        host = self.host
        s, p = host.state, host.params
        thrust = min(max(m.thrust, 0.0), 1.0)       # constrain_float, as ArduPilot
        s.hold = False
        s.target = (m.attitude, target_rates(m))
        if int(p["GUID_OPTIONS"]) & GUID_OPTIONS_THRUST_AS_THRUST:
            s.climb_rate = None
            s.descending = False                   # the altitude loop re-seeds if it takes over again
            host.fly(m.attitude, s.target[1], thrust)
            return
        if thrust == 0.5:
            s.climb_rate = 0.0
        elif thrust > 0.5:
            s.climb_rate = (thrust - 0.5) * 2.0 * p["WPNAV_SPEED_UP"] / 100.0
        else:
            s.climb_rate = -(0.5 - thrust) * 2.0 * p["WPNAV_SPEED_DN"] / 100.0
        self._guided(update=False)

    def supervise(self, now: float, period: float) -> None:
        host = self.host
        s, p = host.state, host.params
        kind = host.kind
        if host.landed and self._idle_on_ground(kind):
            host.world.onboard.setpoint = None          # spooled down on the ground
            s.descending = False
            since = s.ground_since if s.ground_since is not None else now
            if kind is Kind.LAND and now - since >= LAND_DETECTOR_S:
                host._disarm("Landed")
            elif p["DISARM_DELAY"] > 0.0 and now - max(since, s.armed_at) >= p["DISARM_DELAY"]:
                host._disarm("Auto disarm")
            return
        if kind is Kind.OFFBOARD:
            self._guided(update=True, period=period)
            return
        self._level(0.0 if kind is Kind.ALT_HOLD else -p["LAND_SPEED"] / 100.0, period)

    def start_descent(self, why: str) -> None:
        """The altitude loop takes over from the thrust flown (LAND, ALT_HOLD, STABILIZE, a failsafe)."""
        self.host.state.descending = False
        self._own()
        log.info("sim vehicle: onboard altitude loop (%s)", why)

    def hold(self, why: str) -> None:
        """Level (keeping the heading) and hold altitude (climb rate 0) until the next target."""
        s = self.host.state
        if not s.hold:
            log.info("sim vehicle: level and hold altitude (%s)", why)
            s.yaw_hold = euler_from_quat(self.host.world.state.attitude)[2]
        s.hold = True
        s.target = None

    def _idle_on_ground(self, kind: Kind) -> bool:
        s = self.host.state
        if kind is not Kind.OFFBOARD or s.hold:
            return True
        if s.climb_rate is None:
            sp = self.host.world.onboard.setpoint
            return sp is None or sp.thrust <= 0.0
        return s.climb_rate <= 0.0

    def _guided(self, *, update: bool, period: float = 0.0) -> None:
        """GUIDED with a climb-rate target (or holding): the target's attitude, the loop's thrust."""
        host = self.host
        s = host.state
        if s.hold or s.target is None:
            self._level(0.0, period if update else 0.0)
            return
        if s.climb_rate is None:
            return                                      # thrust as thrust: flown on arrival
        if host.landed and s.climb_rate <= 0.0:
            return
        attitude, rates = s.target
        self._own()
        ws = host.world.state
        alt = self.altitude
        thrust = alt.update(s.climb_rate, ws.position[2], ws.velocity[2], tilt_cosine(attitude),
                            period) if update else alt.thrust
        host.fly(attitude, rates, thrust)

    def _level(self, climb_rate: float, period: float) -> None:
        """Level at the held heading, the altitude loop climbing at ``climb_rate`` m/s."""
        self._own()
        host = self.host
        ws = host.world.state
        thrust = self.altitude.update(climb_rate, ws.position[2], ws.velocity[2], 1.0, period)
        host.fly(quat_from_euler(0.0, 0.0, host.state.yaw_hold), (0.0, 0.0, 0.0), thrust)

    def _own(self) -> None:
        """The altitude loop takes the thrust over, bumpless from the thrust flown (once)."""
        s = self.host.state
        if s.descending:
            return
        s.descending = True
        world = self.host.world
        sp = world.onboard.setpoint
        ws = world.state
        s.yaw_hold = euler_from_quat(ws.attitude)[2]
        self.altitude.reset(ws.position[2], sp.thrust if sp else None, tilt_cosine(ws.attitude))
