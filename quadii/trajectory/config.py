"""Trajectories from YAML config mappings and by built-in name.

The keys of every kind are documented in :mod:`quadii.trajectory`. Every
failure is a :class:`~quadii.errors.ConfigError` naming the file, the key, the
value and what was expected; unknown keys are errors.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

from quadii.configio import ConfigNode
from quadii.errors import ConfigError
from quadii.trajectory.base import Trajectory
from quadii.trajectory.limits import (
    MAX_ANGLE_RAD,
    MAX_ANGULAR_RATE_RADPS,
    MAX_DISTANCE_M,
    MAX_TIME_S,
    MIN_ANGULAR_RATE_RADPS,
    MIN_PERIOD_S,
    MIN_SIZE_M,
    MIN_TIME_S,
)
from quadii.trajectory.periodic import Circle, FigureEight, TwoSine
from quadii.trajectory.sequence import Concat
from quadii.trajectory.setpoint import GoTo, Hover
from quadii.trajectory.waypoints import waypoints_from_node

__all__ = ["KINDS", "NAMED_TRAJECTORIES", "load_trajectory", "named_trajectory",
           "trajectory_from_config"]


# Every number is bounded (quadii.trajectory.limits): a value far outside what a micro
# quadrotor can fly is a typo, and computing with it overflows or underflows.

def _vec3(node: ConfigNode, key: str) -> tuple[float, float, float]:
    x, y, z = node.vector(key, 3, minimum=-MAX_DISTANCE_M, maximum=MAX_DISTANCE_M, unit="m")
    return (x, y, z)


def _vec2(node: ConfigNode, key: str, default: tuple[float, float]) -> tuple[float, float]:
    x, y = node.vector(key, 2, default, minimum=-MAX_DISTANCE_M, maximum=MAX_DISTANCE_M, unit="m")
    return (x, y)


def _height(node: ConfigNode) -> float:
    return node.number("height_m", 1.0, minimum=-MAX_DISTANCE_M, maximum=MAX_DISTANCE_M, unit="m")


def _angle(node: ConfigNode, key: str) -> float:
    """An angle (yaw, phase) that defaults to 0, rad."""
    return node.number(key, 0.0, minimum=-MAX_ANGLE_RAD, maximum=MAX_ANGLE_RAD, unit="rad")


def _duration(node: ConfigNode, key: str) -> float:
    """A required ramp or blend length, s (MIN_TIME_S to MAX_TIME_S)."""
    return node.number(key, minimum=MIN_TIME_S, maximum=MAX_TIME_S, unit="s", required=True)


def _rate(node: ConfigNode, default_period_s: float) -> tuple[float | None, float | None]:
    """(angular_rate, period) from ``angular_rate_radps`` or ``period_s`` (not both)."""
    if node.has("angular_rate_radps") and node.has("period_s"):
        raise node.error("period_s", node.raw("period_s"),
                         "no period_s when angular_rate_radps is given (give one of them)")
    if node.has("angular_rate_radps"):
        expected = (f"a number with {MIN_ANGULAR_RATE_RADPS:g} <= |rate| <= {MAX_ANGULAR_RATE_RADPS:g} "
                    "(rad/s, positive = counter-clockwise)")
        rate = node.number("angular_rate_radps", unit="rad/s, positive = counter-clockwise")
        if not MIN_ANGULAR_RATE_RADPS <= abs(rate) <= MAX_ANGULAR_RATE_RADPS:
            raise node.error("angular_rate_radps", node.raw("angular_rate_radps"), expected)
        return rate, None
    return None, node.number("period_s", default_period_s, minimum=MIN_PERIOD_S, maximum=MAX_TIME_S,
                             unit="s")


def _yaw_mode(node: ConfigNode) -> str:
    return node.string("yaw_mode", "fixed", choices=("fixed", "tangent"))


def _hover(node: ConfigNode, base_dir: Path) -> Trajectory:
    return Hover(_vec3(node, "position_m"), _angle(node, "yaw_rad"))


def _goto(node: ConfigNode, base_dir: Path) -> Trajectory:
    shape = node.string("shape", "smooth", choices=("smooth", "linear"))
    return GoTo(
        _vec3(node, "start_m"),
        _vec3(node, "target_m"),
        _duration(node, "ramp_s"),
        _angle(node, "yaw_rad"),
        "linear" if shape == "linear" else "smooth",
    )


def _two_sine(node: ConfigNode, base_dir: Path) -> Trajectory:
    ax, ay = node.vector("amplitude_m", 2, (0.7, 0.7), minimum=-MAX_DISTANCE_M, maximum=MAX_DISTANCE_M,
                         unit="m", allow_scalar=True)
    w = MAX_ANGULAR_RATE_RADPS
    return TwoSine(
        amplitude_x=ax,
        amplitude_y=ay,
        omega_x=node.number("omega_x_radps", 0.5, minimum=-w, maximum=w, unit="rad/s"),
        omega_y=node.number("omega_y_radps", 0.3, minimum=-w, maximum=w, unit="rad/s"),
        phase_x=_angle(node, "phase_x_rad"),
        phase_y=_angle(node, "phase_y_rad"),
        center=_vec2(node, "center_m", (0.0, 0.0)),
        height=_height(node),
        yaw=_angle(node, "yaw_rad"),
    )


def _circle(node: ConfigNode, base_dir: Path) -> Trajectory:
    rate, period = _rate(node, 10.0)
    return Circle(
        center=_vec2(node, "center_m", (0.0, 0.0)),
        radius=node.number("radius_m", 0.5, minimum=MIN_SIZE_M, maximum=MAX_DISTANCE_M, unit="m"),
        angular_rate=rate,
        period=period,
        height=_height(node),
        phase=_angle(node, "phase_rad"),
        yaw_mode="tangent" if _yaw_mode(node) == "tangent" else "fixed",
        yaw=_angle(node, "yaw_rad"),
    )


def _figure_eight(node: ConfigNode, base_dir: Path) -> Trajectory:
    rate, period = _rate(node, 12.0)
    ax, ay = node.vector("amplitude_m", 2, (0.8, 0.4), minimum=MIN_SIZE_M, maximum=MAX_DISTANCE_M,
                         unit="m", allow_scalar=True)
    return FigureEight(
        amplitude_x=ax,
        amplitude_y=ay,
        angular_rate=rate,
        period=period,
        center=_vec2(node, "center_m", (0.0, 0.0)),
        height=_height(node),
        phase=_angle(node, "phase_rad"),
        yaw_mode="tangent" if _yaw_mode(node) == "tangent" else "fixed",
        yaw=_angle(node, "yaw_rad"),
    )


def _waypoints(node: ConfigNode, base_dir: Path) -> Trajectory:
    return waypoints_from_node(node, base_dir)


def _sequence(node: ConfigNode, base_dir: Path) -> Trajectory:
    blend = _duration(node, "blend_s") if node.has("blend_s") else None
    children = node.children("pieces")
    if not children:
        raise node.missing("pieces", "a non-empty list of trajectory mappings (each with kind:)")
    pieces = [trajectory_from_config(child, base_dir) for child in children]
    for i, piece in enumerate(pieces[:-1]):
        if not math.isfinite(piece.duration):
            raise ConfigError(f"{node.source}: {node.key_path(f'pieces[{i}]')}: an endless "
                              "trajectory: expected a finite one (only the last piece may be "
                              "endless)")
    return Concat(pieces, blend)


_BUILDERS: dict[str, Callable[[ConfigNode, Path], Trajectory]] = {
    "hover": _hover,
    "goto": _goto,
    "two_sine": _two_sine,
    "circle": _circle,
    "figure_eight": _figure_eight,
    "waypoints": _waypoints,
    "sequence": _sequence,
}

KINDS: tuple[str, ...] = tuple(_BUILDERS)
"""The values accepted for ``kind:``."""


def trajectory_from_config(node: ConfigNode, base_dir: Path) -> Trajectory:
    """Build the trajectory described by the mapping ``node`` (files resolved against ``base_dir``).

    Raises:
        ConfigError: unknown ``kind``, missing / mistyped / out-of-range / unknown keys,
            or a bad waypoint file.
    """
    kind = node.string("kind", choices=KINDS)
    try:
        trajectory = _BUILDERS[kind](node, Path(base_dir))
    except (OverflowError, ZeroDivisionError) as err:
        # finite values the key checks let through can still overflow the polynomials (1e155 m)
        raise ConfigError(f"{node.source}: {node.prefix or 'trajectory'} (kind {kind}): a value is too large "
                          f"to build the trajectory ({err}): expected physically sensible sizes") from err
    node.finish()
    return trajectory


def load_trajectory(path: str | Path) -> Trajectory:
    """Read a YAML file whose top level is one trajectory mapping (see ``configs/trajectories``)."""
    node = ConfigNode.load(path)
    return trajectory_from_config(node, Path(path).parent)


_NAMED: dict[str, Callable[[], Trajectory]] = {
    "paper-case1": TwoSine,
    "paper-case2": lambda: GoTo((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), 5.0),
    "hover": lambda: Hover((0.0, 0.0, 1.0)),
    "circle": lambda: Circle(radius=0.5, period=10.0, height=1.0),
    "figure8": lambda: FigureEight(amplitude_x=0.8, amplitude_y=0.4, period=12.0, height=1.0),
}

NAMED_TRAJECTORIES: tuple[str, ...] = tuple(_NAMED)
"""The names accepted by :func:`named_trajectory`."""


def named_trajectory(name: str) -> Trajectory:
    """A built-in trajectory by name (for the command line).

    * ``paper-case1``: :class:`TwoSine` with the defaults (0.7 m, 0.5 and 0.3 rad/s, 1 m high).
    * ``paper-case2``: :class:`GoTo` (0, 0, 0) -> (1, 1, 1) m over 5 s, minimum-jerk.
    * ``hover``: :class:`Hover` at (0, 0, 1) m.
    * ``circle``: :class:`Circle` of radius 0.5 m about (0, 0), 1 m high, 10 s per lap.
    * ``figure8``: :class:`FigureEight` 0.8 m x 0.4 m half-extents, 1 m high, 12 s per lap.

    Raises:
        ConfigError: an unknown name (the message lists the known ones).
    """
    try:
        factory = _NAMED[name]
    except KeyError:
        raise ConfigError(f"trajectory name {name!r}: expected one of "
                          f"{', '.join(NAMED_TRAJECTORIES)}") from None
    return factory()
