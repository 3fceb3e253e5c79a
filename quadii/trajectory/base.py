"""The reference-trajectory interface and its shared time handling.

A trajectory is the paper's desired position ``xi_d(t)`` (world ENU, z up, m)
and desired yaw ``psi_d(t)`` (rad about world z, counter-clockwise from east)
together with their analytic derivatives up to order 3: Assumption 2 asks for
``xi_d, xi_d', xi_d'', xi_d'''`` bounded, and the I&I controller uses all four
(erratum 3 of docs/paper-as-implemented.md). Every kind here computes them in closed form; none
uses finite differences.

Time ``t`` is seconds from the trajectory's start. Outside ``[0, duration)``:

* ``t < 0``: the values of ``sample(0)`` (every field but ``t``) are held;
* ``t >= duration`` (finite durations only): the end point and end yaw are held
  with every derivative zero.

The ``t`` field of a returned :class:`~quadii.types.ReferenceSample` is always
the time that was asked for.

Yaw is reported wrapped to [-pi, pi) (a yaw that turns forever, such as the
tangent of a circle, would otherwise be unbounded, against Assumption 2); users
must compute yaw errors with :func:`quadii.rotation.wrap_pi`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Protocol, runtime_checkable

from quadii.types import ReferenceSample, Vec3

__all__ = ["Trajectory", "TrajectoryBase", "as_vec3", "check_finite", "tangent_yaw"]


@runtime_checkable
class Trajectory(Protocol):
    """A pure, time-parametrized reference ``(xi_d, psi_d)`` with derivatives up to order 3."""

    @property
    def duration(self) -> float:
        """Length in s; ``math.inf`` for endless trajectories (hover, sinusoids)."""
        ...

    def sample(self, t: float) -> ReferenceSample:
        """The reference at ``t`` s from the start (held outside ``[0, duration)``)."""
        ...


class TrajectoryBase(ABC):
    """Convenience base: implements :meth:`sample`'s time clamping around :meth:`_evaluate`.

    Subclasses set the duration through ``super().__init__(duration)`` and implement
    :meth:`_evaluate` for ``0 <= t <= duration``; they may override :meth:`_end` to give
    an exact end point (rather than the formula's rounding of it).
    Instances are immutable after construction and ``sample`` keeps no state.
    """

    __slots__ = ("_duration",)

    def __init__(self, duration: float) -> None:
        duration = float(duration)
        if not duration > 0.0:
            raise ValueError(f"duration = {duration!r}: expected a number > 0 s (or math.inf)")
        self._duration = duration

    @property
    def duration(self) -> float:
        """Length in s; ``math.inf`` for endless trajectories."""
        return self._duration

    @abstractmethod
    def _evaluate(self, t: float) -> ReferenceSample:
        """The reference at ``0 <= t <= duration`` (``t`` finite)."""

    def _end(self) -> ReferenceSample:
        """The reference at ``t = duration`` (only called for finite durations)."""
        return self._evaluate(self._duration)

    def sample(self, t: float) -> ReferenceSample:
        """The reference at ``t`` s; see the module docstring for ``t`` outside [0, duration)."""
        if 0.0 <= t < self._duration:
            return self._evaluate(t)
        if t < 0.0:
            s = self._evaluate(0.0)
            return ReferenceSample(t, s.position, s.velocity, s.acceleration, s.jerk,
                                   s.yaw, s.yaw_rate, s.yaw_accel)
        if t >= self._duration and self._duration != math.inf:
            e = self._end()
            return ReferenceSample(t, e.position, yaw=e.yaw)
        raise ValueError(f"trajectory time t = {t!r}: expected a finite number of seconds")


def check_finite(value: float, name: str, unit: str = "") -> float:
    """``value`` as a float, or ValueError if it is not finite."""
    number = float(value)
    if not math.isfinite(number):
        units = f" ({unit})" if unit else ""
        raise ValueError(f"{name} = {value!r}: expected a finite number{units}")
    return number


def as_vec3(value: Sequence[float], name: str) -> Vec3:
    """A 3-vector of finite floats (m, m/s, ...), or ValueError naming ``name``."""
    if len(value) != 3:
        raise ValueError(f"{name} = {value!r}: expected 3 numbers (x, y, z)")
    x, y, z = (float(v) for v in value)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise ValueError(f"{name} = {value!r}: expected 3 finite numbers")
    return (x, y, z)


def tangent_yaw(vx: float, vy: float, ax: float, ay: float, jx: float, jy: float
                ) -> tuple[float, float, float]:
    """Heading of the horizontal velocity and its first two derivatives.

    ``psi = atan2(vy, vx)``, ``psi' = N / D`` with ``N = vx ay - vy ax``,
    ``D = vx^2 + vy^2``, and ``psi'' = (N' D - N D') / D^2`` with
    ``N' = vx jy - vy jx``, ``D' = 2 (vx ax + vy ay)``. Returns (rad, rad/s, rad/s^2);
    the caller must guarantee the horizontal speed is not zero.
    """
    d = vx * vx + vy * vy
    n = vx * ay - vy * ax
    dn = vx * jy - vy * jx
    dd = 2.0 * (vx * ax + vy * ay)
    return math.atan2(vy, vx), n / d, (dn * d - n * dd) / (d * d)
