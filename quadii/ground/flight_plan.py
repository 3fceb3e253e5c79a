"""The plans the director flies: take-off to the trajectory's start, the trajectory, the landing.

Every plan starts from the vehicle's measured state (a trajectory never starts with a step:
the printed I&I law runs away after a 1 m step with motor lag). Times are vehicle s from the
plan's start; positions world ENU, m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from link.messages import LandedState
from quadii.control.gains import SetpointLimits
from quadii.ground.config import GroundConfig
from quadii.model.params import VehicleParams
from quadii.rotation import euler_from_quat, quat_from_euler
from quadii.trajectory import Concat, GoTo, StartFromState, Trajectory
from quadii.types import AttitudeThrustSetpoint, ReferenceSample, Vec3, VehicleState

#: time_boot_ms is a uint32 of ms: a setpoint cannot be stamped later than this, s
MAX_TIME_BOOT_S = (2**32 - 1) / 1000.0

#: the blend from the measured velocity into a plan, s: 3 s keeps the braking gentle (a 1 s
#: blend from 0.35 m/s asked for ~2 m/s^2, 16 deg of tilt)
BLEND_S = 3.0


@dataclass(frozen=True, slots=True)
class TakeoffPlan:
    """Take-off then the trajectory, as one plan.

    Attributes:
        plan: the path (vehicle s from the take-off's start).
        takeoff_s: how long the climb lasts, s.
        trajectory_s: how long the trajectory phase lasts, s.
        climb_m: the distance climbed, m.
    """

    plan: Trajectory
    takeoff_s: float
    trajectory_s: float
    climb_m: float


def takeoff_plan(state: VehicleState, trajectory: Trajectory, config: GroundConfig,
                 flight_duration_s: float | None) -> TakeoffPlan:
    """A climb from ``state`` to the trajectory's start at ``takeoff_speed_mps``, then the trajectory.

    A finite trajectory is flown to its end and its end point held for the rest of
    ``trajectory_duration_s`` when ``flight_duration_s`` is set (the paper's case 2 holds
    (1, 1, 1)); an endless one is cut at ``trajectory_duration_s`` (``quadii fly --duration``
    sets both).
    """
    start = trajectory.sample(0.0)
    climb = math.dist(state.position, start.position)
    t_climb = max(2.0, climb / config.takeoff_speed_mps)
    yaw0 = euler_from_quat(state.attitude)[2]
    takeoff = GoTo(state.position, start.position, t_climb, yaw=yaw0)
    duration = config.trajectory_duration_s
    if math.isfinite(trajectory.duration) and flight_duration_s is None:
        duration = trajectory.duration
    path = StartFromState(trajectory, start.position, (0.0, 0.0, 0.0), yaw0, blend_s=BLEND_S)
    return TakeoffPlan(Concat([takeoff, path]), t_climb, duration, climb)


def landing_plan(p0: Vec3, v0: Vec3, yaw: float, land_speed_mps: float, *, brake: bool = False) -> Trajectory:
    """A descent from ``p0`` (moving at ``v0``) straight down onto the ground below ``p0``.

    ``brake`` (a landing after a failsafe): first hold the height for 1 s plus 0.5 s per m/s of
    horizontal speed, so the vehicle brakes with its full tilt before it descends: a descent
    lowers the thrust, and with the height kept first the tilt then has little left to brake with.
    A minimum-jerk descent peaks at 1.875x its mean speed: timed so the peak is ``land_speed_mps``.
    """
    height = max(p0[2], 0.0) + 0.1
    t_down = max(3.0, 1.875 * height / land_speed_mps)
    target = (p0[0], p0[1], -0.1)      # below the ground so the vehicle is pressed onto it
    descent: Trajectory = GoTo(p0, target, t_down, yaw=yaw)
    if brake:
        brake_s = 1.0 + 0.5 * math.hypot(v0[0], v0[1])
        descent = Concat([GoTo(p0, p0, brake_s, yaw=yaw), descent])
    return StartFromState(descent, p0, v0, yaw, blend_s=BLEND_S)


def touchdown(state: VehicleState, landed_state: int | None, low_since: float | None,
              config: GroundConfig) -> tuple[bool, float | None]:
    """Has the vehicle landed? (done, since when it has looked landed, vehicle s).

    Landed: the vehicle says ON_GROUND below 0.1 m, or it has stayed below ``touchdown_height_m``
    slower than ``touchdown_speed_mps`` for ``touchdown_hold_s``.
    """
    if landed_state == int(LandedState.ON_GROUND) and state.position[2] < 0.1:
        return True, low_since
    low = state.position[2] < config.touchdown_height_m and abs(state.velocity[2]) < config.touchdown_speed_mps
    if not low:
        return False, None
    since = state.t if low_since is None else low_since
    return state.t - since >= config.touchdown_hold_s, since


def level_descent_setpoint(state: VehicleState, silence_s: float, mb_estimate: float, nominal: VehicleParams,
                           limits: SetpointLimits, thrust_ratio: float) -> AttitudeThrustSetpoint:
    """Level attitude (the last yaw) and ``thrust_ratio`` of the hover thrust: a slow blind descent.

    The hover thrust comes from the law's m/b estimate (the nominal one if it is not a positive
    number), the thrust is kept within the setpoint limits, and the stamp is the last sample's
    time plus the silence since (capped at what time_boot_ms can carry).
    """
    mb = mb_estimate if math.isfinite(mb_estimate) and mb_estimate > 0.0 else nominal.mass_over_thrust
    hover = mb * nominal.gravity_mps2 / nominal.max_collective
    thrust = min(max(thrust_ratio * hover, limits.thrust_min), limits.thrust_max)
    return level_setpoint(state, min(state.t + silence_s, MAX_TIME_BOOT_S), thrust,
                          nominal.normalized_to_collective(thrust))


def level_setpoint(state: VehicleState, t: float, thrust: float, collective: float) -> AttitudeThrustSetpoint:
    """Level attitude at the vehicle's own yaw, no body rates: the idle and the blind setpoints."""
    yaw = euler_from_quat(state.attitude)[2]
    return AttitudeThrustSetpoint(t=t, attitude=quat_from_euler(0.0, 0.0, yaw), body_rates=(0.0, 0.0, 0.0),
                                  thrust=thrust, collective=collective)


def reference_at(ref: ReferenceSample, t: float, hold: tuple[float, float] | None) -> ReferenceSample:
    """The plan's sample stamped with the step's time ``t`` (vehicle s); with a ``hold`` point (a
    fault landing), horizontally that point at rest (no drift outward) and the plan's descent."""
    if hold is None:
        return ReferenceSample(t, ref.position, ref.velocity, ref.acceleration, ref.jerk, ref.yaw, ref.yaw_rate,
                               ref.yaw_accel)
    p, v, a, j = ref.position, ref.velocity, ref.acceleration, ref.jerk
    return ReferenceSample(t, (hold[0], hold[1], p[2]), (0.0, 0.0, v[2]), (0.0, 0.0, a[2]), (0.0, 0.0, j[2]),
                           ref.yaw, 0.0, 0.0)
