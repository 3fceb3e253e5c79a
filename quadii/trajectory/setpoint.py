"""Set-point references: :class:`Hover` and :class:`GoTo` (the paper's case 2).

World ENU, z up, m; yaw rad about z, counter-clockwise from east.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

from quadii.rotation import wrap_pi
from quadii.trajectory.base import TrajectoryBase, as_vec3, check_finite
from quadii.trajectory.polynomial import min_jerk_step
from quadii.types import ReferenceSample, Vec3

__all__ = ["GoTo", "GoToShape", "Hover"]

GoToShape = Literal["smooth", "linear"]


class Hover(TrajectoryBase):
    """Hold ``position`` (world ENU, m) and ``yaw`` (rad) forever; every derivative is zero."""

    __slots__ = ("_position", "_yaw")

    def __init__(self, position: Sequence[float], yaw: float = 0.0) -> None:
        super().__init__(math.inf)
        self._position = as_vec3(position, "position")
        self._yaw = wrap_pi(check_finite(yaw, "yaw", "rad"))

    @property
    def position(self) -> Vec3:
        return self._position

    def _evaluate(self, t: float) -> ReferenceSample:
        return ReferenceSample(t, self._position, yaw=self._yaw)

    def __repr__(self) -> str:
        return f"Hover(position={self._position!r}, yaw={self._yaw!r})"


class GoTo(TrajectoryBase):
    """Move from ``start`` to ``target`` (world ENU, m) in ``ramp_s`` s, then hold ``target``.

    The paper's case 2 regulates to (1, 1, 1) m from zero initial conditions with
    "slope signals" over the first 5 s. Two shapes:

    * ``"smooth"`` (default): the minimum-jerk quintic ``S = 10 s^3 - 15 s^4 + 6 s^5``,
      ``s = t / ramp_s``: velocity and acceleration start and end at zero, jerk is
      bounded (it steps to ``60 |target - start| / ramp_s^3`` at both ends), so
      Assumption 2 holds.
    * ``"linear"``: the paper's literal ramp, constant velocity ``(target - start) / ramp_s``.
      Its acceleration is impulsive at ``t = 0`` and ``t = ramp_s`` (velocity steps), which
      violates Assumption 2; acceleration and jerk are reported as 0. For comparison
      with the paper only.

    ``duration == ramp_s``; yaw is constant.
    """

    __slots__ = ("_delta", "_linear", "_start", "_target", "_yaw")

    def __init__(self, start: Sequence[float], target: Sequence[float], ramp_s: float,
                 yaw: float = 0.0, shape: GoToShape = "smooth") -> None:
        ramp = check_finite(ramp_s, "ramp_s", "s")
        if shape not in ("smooth", "linear"):
            raise ValueError(f"shape = {shape!r}: expected 'smooth' or 'linear'")
        super().__init__(ramp)
        self._start = as_vec3(start, "start")
        self._target = as_vec3(target, "target")
        self._delta = (self._target[0] - self._start[0], self._target[1] - self._start[1],
                       self._target[2] - self._start[2])
        self._yaw = wrap_pi(check_finite(yaw, "yaw", "rad"))
        self._linear = shape == "linear"

    @property
    def start(self) -> Vec3:
        return self._start

    @property
    def target(self) -> Vec3:
        return self._target

    @property
    def shape(self) -> GoToShape:
        return "linear" if self._linear else "smooth"

    def _evaluate(self, t: float) -> ReferenceSample:
        T = self._duration
        s = t / T
        p0, d = self._start, self._delta
        dx, dy, dz = d
        if self._linear:
            k = 1.0 / T
            return ReferenceSample(
                t, (p0[0] + dx * s, p0[1] + dy * s, p0[2] + dz * s),
                (dx * k, dy * k, dz * k), yaw=self._yaw)
        S, S1, S2, S3 = min_jerk_step(s)
        k1 = S1 / T
        k2 = S2 / (T * T)
        k3 = S3 / (T * T * T)
        return ReferenceSample(
            t,
            (p0[0] + dx * S, p0[1] + dy * S, p0[2] + dz * S),
            (dx * k1, dy * k1, dz * k1),
            (dx * k2, dy * k2, dz * k2),
            (dx * k3, dy * k3, dz * k3),
            self._yaw,
        )

    def _end(self) -> ReferenceSample:
        return ReferenceSample(self._duration, self._target, yaw=self._yaw)

    def __repr__(self) -> str:
        return (f"GoTo(start={self._start!r}, target={self._target!r}, ramp_s={self._duration!r}, "
                f"yaw={self._yaw!r}, shape={self.shape!r})")
