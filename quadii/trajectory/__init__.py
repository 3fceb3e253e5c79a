"""Reference trajectories: the paper's ``xi_d(t)``, ``psi_d(t)``, exact derivatives up to order 3.

Frames and units: world **ENU** (x east, y north, z up), metres, seconds; yaw in
rad about world z, counter-clockwise from east, reported wrapped to [-pi, pi)
(compute yaw errors with :func:`quadii.rotation.wrap_pi`).

Every trajectory satisfies :class:`Trajectory`: ``duration`` (s, ``math.inf`` for
endless ones) and a pure, allocation-light ``sample(t) -> ReferenceSample`` giving
position, velocity, acceleration, jerk, yaw, yaw rate and yaw acceleration, all
analytic (Assumption 2 of the paper; the I&I law uses the jerk, erratum 3).
``t < 0`` holds ``sample(0)``; from ``t >= duration`` the end point is held with
zero derivatives. Fly a trajectory from the vehicle's current state through
:class:`StartFromState` (docs/paper-as-implemented.md, "Decisions where the paper is
silent": every trajectory starts from the vehicle's state): the paper's case 1 starts
moving at 0.35 m/s and 1 m above the ground.

Python API
----------
* ``Hover(position, yaw=0.0)``
* ``GoTo(start, target, ramp_s, yaw=0.0, shape="smooth" | "linear")``
* ``TwoSine(amplitude_x=0.7, amplitude_y=0.7, omega_x=0.5, omega_y=0.3, phase_x=0, phase_y=0,
  center=(0, 0), height=1.0, yaw=0.0)``
* ``Circle(center=(0, 0), radius=0.5, angular_rate=None, period=None, height=1.0, phase=0,
  yaw_mode="fixed" | "tangent", yaw=0.0)``
* ``FigureEight(amplitude_x=0.8, amplitude_y=0.4, angular_rate=None, period=None, center=(0, 0),
  height=1.0, phase=0, yaw_mode="fixed" | "tangent", yaw=0.0)``
* ``Waypoints(points: Sequence[Waypoint], *, max_speed=0.5, max_yaw_rate=1.0,
  stop_at_waypoints=False, yaw=0.0)``, ``Waypoint(position, yaw=None, t=None)``,
  ``load_waypoints(path)``
* ``StartFromState(inner, position0, velocity0=(0, 0, 0), yaw0=None, blend_s=3.0,
  acceleration0=None)``, ``StartFromState.from_state(inner, vehicle_state, blend_s)``
* ``Concat(pieces, blend_s=None)``
* ``trajectory_from_config(node, base_dir)``, ``load_trajectory(path)``,
  ``named_trajectory(name)`` with names ``paper-case1``, ``paper-case2``, ``hover``,
  ``circle``, ``figure8``.

YAML configuration
------------------
A trajectory is a mapping with ``kind:`` and the keys of that kind; unknown keys
are errors. Vectors are lists; ``[x, y]`` centres are horizontal (world ENU).

``kind: hover``
    ``position_m: [x, y, z]`` (required), ``yaw_rad: 0``.

``kind: goto`` (the paper's case 2)
    ``start_m: [x, y, z]``, ``target_m: [x, y, z]``, ``ramp_s`` (> 0) (all required),
    ``yaw_rad: 0``, ``shape: smooth`` (minimum-jerk quintic ``10s^3 - 15s^4 + 6s^5``) or
    ``linear`` (the paper's literal ramp: impulsive acceleration, violates Assumption 2;
    acceleration and jerk reported as 0).

``kind: two_sine`` (the paper's case 1)
    ``x = cx + A_x sin(w_x t + phase_x)``, ``y = cy + A_y sin(w_y t + phase_y)``, ``z = height``.
    ``amplitude_m: 0.7`` (one number, or ``[A_x, A_y]``), ``omega_x_radps: 0.5``,
    ``omega_y_radps: 0.3``, ``phase_x_rad: 0``, ``phase_y_rad: 0``, ``center_m: [0, 0]``,
    ``height_m: 1``, ``yaw_rad: 0``.

``kind: circle``
    ``x = cx + r cos(w t + phase)``, ``y = cy + r sin(w t + phase)``.
    ``radius_m: 0.5``, ``period_s: 10`` (counter-clockwise) or ``angular_rate_radps``
    (signed, positive = counter-clockwise; not both), ``center_m: [0, 0]``, ``height_m: 1``,
    ``phase_rad: 0``, ``yaw_mode: fixed`` or ``tangent`` (face the direction of travel),
    ``yaw_rad: 0`` (the fixed yaw, or the offset from the direction of travel).

``kind: figure_eight``
    ``x = cx + A_x sin(theta)``, ``y = cy + A_y sin(2 theta)``, ``theta = w t + phase``
    (a lemniscate of Gerono stretched to half-extents ``A_x``, ``A_y``).
    ``amplitude_m: [0.8, 0.4]`` (or one number), ``period_s: 12`` or ``angular_rate_radps``
    (not both), ``center_m: [0, 0]``, ``height_m: 1``, ``phase_rad: 0``,
    ``yaw_mode: fixed | tangent``, ``yaw_rad: 0``.

``kind: waypoints``
    ``file: path.csv | path.yaml`` (relative to the config file's directory) or inline
    ``points:`` (exactly one of them), a list of ``[x, y, z]`` or of mappings
    ``{position_m: [x, y, z], yaw_rad: ..., t_s: ...}`` (yaw and time optional; see
    :mod:`quadii.trajectory.waypoints` for the CSV format ``x,y,z[,yaw][,t]``).
    ``stop_at_waypoints: false`` (true: rest at every waypoint), ``yaw_rad: 0`` (yaw until a
    waypoint gives one), ``max_speed_mps: 0.5`` and ``max_yaw_rate_radps: 1.0`` (time the
    path when the waypoints have no times; an error when they do).

``kind: sequence``
    ``pieces:`` a list of trajectory mappings played one after another (all but the last
    finite), ``blend_s`` (optional, > 0: start every piece from the previous one's end with
    a :class:`StartFromState` blend of that length).

Bounds (:mod:`quadii.trajectory.limits`; a value outside is an error naming the key and the
range): coordinates, centres, heights, amplitudes and radii within +-10000 m (radii and
figure-eight half-extents >= 0.001 m); yaws and phases within +-1000 rad; ``ramp_s``,
``blend_s`` 0.01 to 10000 s; ``period_s`` 0.1 to 10000 s; ``|angular_rate_radps|`` 0.001 to
100 rad/s, ``|omega_*_radps|`` <= 100 rad/s; ``max_speed_mps``, ``max_yaw_rate_radps`` 0.01 to
100; waypoint times <= 10000 s and at least 0.01 s apart.

Example::

    kind: two_sine
    amplitude_m: 0.7
    omega_x_radps: 0.5
    omega_y_radps: 0.3
    height_m: 1.0
"""

from quadii.trajectory.base import Trajectory, TrajectoryBase
from quadii.trajectory.blend import StartFromState
from quadii.trajectory.config import (
    KINDS,
    NAMED_TRAJECTORIES,
    load_trajectory,
    named_trajectory,
    trajectory_from_config,
)
from quadii.trajectory.periodic import Circle, FigureEight, TwoSine
from quadii.trajectory.sequence import Concat
from quadii.trajectory.setpoint import GoTo, Hover
from quadii.trajectory.waypoints import Waypoint, WaypointError, Waypoints, load_waypoints

__all__ = [
    "KINDS",
    "NAMED_TRAJECTORIES",
    "Circle",
    "Concat",
    "FigureEight",
    "GoTo",
    "Hover",
    "StartFromState",
    "Trajectory",
    "TrajectoryBase",
    "TwoSine",
    "Waypoint",
    "WaypointError",
    "Waypoints",
    "load_trajectory",
    "load_waypoints",
    "named_trajectory",
    "trajectory_from_config",
]
