"""The plans the director flies: take-off to the trajectory's start, the trajectory, the landing.

Every plan starts from the vehicle's measured state (a trajectory never starts with a step:
the printed I&I law runs away after a 1 m step with motor lag). Times are vehicle s from the
plan's start; positions world ENU, m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from quadii.ground.config import GroundConfig
from quadii.rotation import euler_from_quat
from quadii.trajectory import Concat, GoTo, StartFromState, Trajectory
from quadii.types import Vec3, VehicleState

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


def landing_plan(p0: Vec3, v0: Vec3, yaw: float, land_speed_mps: float) -> Trajectory:
    """A descent from ``p0`` (moving at ``v0``) straight down onto the ground below ``p0``.

    The horizontal target is ``p0`` itself: after a failsafe the vehicle brakes back to where
    it was measured and holds it while it descends (it never follows its own drift outward).
    A minimum-jerk descent peaks at 1.875x its mean speed: timed so the peak is ``land_speed_mps``.
    """
    height = max(p0[2], 0.0) + 0.1
    t_down = max(3.0, 1.875 * height / land_speed_mps)
    target = (p0[0], p0[1], -0.1)      # below the ground so the vehicle is pressed onto it
    descent = GoTo(p0, target, t_down, yaw=yaw)
    return StartFromState(descent, p0, v0, yaw, blend_s=BLEND_S)
