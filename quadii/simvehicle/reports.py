"""The content of the simulated vehicle's telemetry: one function per message, from the world.

Pure functions of the world's public state (and the battery figure passed in); no schedule,
no I/O. Positions ENU / FLU inside; the codec converts to NED / FRD on the wire.
"""

from __future__ import annotations

from link.messages import (
    AdaptiveBoundEstimate,
    Attitude,
    AttitudeQuaternion,
    AttitudeTarget,
    AutopilotVersion,
    DisturbanceEstimate,
    HomePosition,
    LocalPosition,
    Message,
    SysStatus,
)
from quadii import __version__
from quadii.rotation import euler_from_quat, quat_from_euler
from quadii.sim.world import SimulatedWorld
from quadii.simvehicle.gnss import SENSOR_GPS
from quadii.simvehicle.telemetry import MSG_ATTITUDE_QUATERNION, MSG_LOCAL_POSITION_NED
from quadii.types import VehicleState

MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT = 2
MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET = 128
MAV_PROTOCOL_CAPABILITY_MAVLINK2 = 8192
#: Sensors reported in SYS_STATUS: 3D gyro, accel, mag, absolute pressure, optical flow (and GPS
#: with GNSS: :data:`quadii.simvehicle.gnss.SENSOR_GPS`), and
#: MAV_SYS_STATUS_PREARM_CHECK (pre-arm checks pass, as PX4 reports it: MAVSDK's
#: ``health.is_armable`` and QGC's "Ready To Fly" read it).
SENSOR_BITS = 1 | 2 | 4 | 8 | 64 | 0x10000000
#: The home of PX4 SITL (Zurich), for tools that want a global position.
HOME_LAT_LON_ALT = (47.397742, 8.545594, 488.0)


def sensor_message(msg_id: int, meas: VehicleState) -> Message:
    """LOCAL_POSITION_NED, ATTITUDE_QUATERNION or ATTITUDE (any other id) of one sensor sample."""
    if msg_id == MSG_LOCAL_POSITION_NED:
        return LocalPosition(t=meas.t, position=meas.position, velocity=meas.velocity)
    if msg_id == MSG_ATTITUDE_QUATERNION:
        return AttitudeQuaternion(t=meas.t, attitude=meas.attitude, body_rates=meas.body_rates)
    phi, theta, psi = euler_from_quat(meas.attitude)
    return Attitude(t=meas.t, roll=phi, pitch=theta, yaw=psi, body_rates=meas.body_rates)


def autopilot_version() -> AutopilotVersion:
    """AUTOPILOT_VERSION: MAVLink 2, SET_ATTITUDE_TARGET, float params; quadii's version."""
    major, minor, patch = (int(x) for x in __version__.split(".")[:3])
    return AutopilotVersion(
        capabilities=MAV_PROTOCOL_CAPABILITY_MAVLINK2 | MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT,
        flight_sw_version=(major << 24) | (minor << 16) | (patch << 8) | 255,
        flight_custom_version=b"quadii\x00\x00", uid=0x5155414449490001)


def home_position(world: SimulatedWorld) -> HomePosition:
    lat, lon, alt = HOME_LAT_LON_ALT
    return HomePosition(latitude=lat, longitude=lon, altitude=alt,
                        position=world.scenario.initial.position, t=world.t)


def battery_amps(world: SimulatedWorld, armed: bool) -> float:
    """About 4 A at full throttle (a 1S micro quad), 0.1 A idle."""
    sp = world.onboard.setpoint
    return 0.1 + (4.0 * sp.thrust if (sp and armed) else 0.0)


def sys_status(world: SimulatedWorld, armed: bool, used_mah: float, capacity_mah: float) -> SysStatus:
    """SYS_STATUS: the sensors (with the GPS bit when the scenario has GNSS) and the battery."""
    remaining = max(0.0, 1.0 - used_mah / capacity_mah)
    bits = SENSOR_BITS | (SENSOR_GPS if world.scenario.gnss else 0)
    return SysStatus(sensors_present=bits, sensors_enabled=bits,
                     sensors_health=bits, load=0.2, battery_voltage=3.5 + 0.7 * remaining,
                     battery_current=battery_amps(world, armed), battery_remaining=round(100 * remaining))


def attitude_target(world: SimulatedWorld) -> AttitudeTarget | None:
    """The onboard loop's reference (the filtered one when the law has it), None without a setpoint."""
    ref = world.onboard.setpoint
    if ref is None:
        return None
    now = world.t
    theta_d = world.onboard.attitude_reference(now)
    q = quat_from_euler(*theta_d.euler) if theta_d else ref.attitude
    return AttitudeTarget(t=now, attitude=q, body_rates=ref.body_rates, thrust=ref.thrust, type_mask=0)


def disturbance_estimate(world: SimulatedWorld) -> DisturbanceEstimate | None:
    """DEBUG_VECT "DOBS": the DO law's D_hat (None for a law without one)."""
    d_hat = world.onboard.controller.internals().get("D_hat")
    if isinstance(d_hat, tuple):
        return DisturbanceEstimate(t=world.t, d_hat=(d_hat[0], d_hat[1], d_hat[2]))
    return None


def bound_estimate(world: SimulatedWorld) -> AdaptiveBoundEstimate | None:
    """DEBUG_VECT "ETA": the DO law's eta_hat (None for a law without one)."""
    eta = world.onboard.controller.internals().get("eta_hat")
    if isinstance(eta, tuple):
        return AdaptiveBoundEstimate(t=world.t, eta_hat=(eta[0], eta[1], eta[2]))
    return None
