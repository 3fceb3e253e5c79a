"""Endless periodic references: :class:`TwoSine` (case 1), :class:`Circle`, :class:`FigureEight`.

World ENU, z up, m; time s; angles rad; yaw about z, counter-clockwise from east,
reported wrapped to [-pi, pi). All derivatives are closed-form. Each has
``duration == math.inf``.

None of them starts at rest (case 1 starts at the centre with velocity
``(A_x w_x, A_y w_y, 0)``): wrap them in
:class:`~quadii.trajectory.blend.StartFromState` before flying them from the
vehicle's state (docs/paper-as-implemented.md, "Decisions where the paper is silent").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

from quadii.rotation import wrap_pi
from quadii.trajectory.base import TrajectoryBase, check_finite, tangent_yaw
from quadii.types import ReferenceSample

__all__ = ["Circle", "FigureEight", "TwoSine", "YawMode"]

YawMode = Literal["fixed", "tangent"]

_HALF_PI = 0.5 * math.pi


def _center2(center: Sequence[float]) -> tuple[float, float]:
    if len(center) != 2:
        raise ValueError(f"center = {center!r}: expected 2 numbers (x, y) in m")
    return check_finite(center[0], "center x", "m"), check_finite(center[1], "center y", "m")


def _rate(angular_rate: float | None, period: float | None) -> float:
    """The angular rate (rad/s) from exactly one of ``angular_rate`` (signed) or ``period`` (s)."""
    if (angular_rate is None) == (period is None):
        raise ValueError("give exactly one of angular_rate (rad/s) or period (s)")
    if period is not None:
        T = check_finite(period, "period", "s")
        if T <= 0.0:
            raise ValueError(f"period = {period!r}: expected a number > 0 s")
        return 2.0 * math.pi / T
    assert angular_rate is not None
    w = check_finite(angular_rate, "angular_rate", "rad/s")
    if w == 0.0:
        raise ValueError("angular_rate = 0.0: expected a nonzero number (rad/s)")
    return w


def _yaw_mode(yaw_mode: str) -> bool:
    if yaw_mode not in ("fixed", "tangent"):
        raise ValueError(f"yaw_mode = {yaw_mode!r}: expected 'fixed' or 'tangent'")
    return yaw_mode == "tangent"


class TwoSine(TrajectoryBase):
    """The paper's case 1: two sinusoids of distinct frequencies in x and y at a fixed height.

    ``x = cx + A_x sin(w_x t + phi_x)``, ``y = cy + A_y sin(w_y t + phi_y)``, ``z = height``,
    ``psi = yaw``. Defaults: ``A = 0.7 m`` on both axes, ``w_x = 0.5 rad/s``, ``w_y = 0.3 rad/s``,
    zero phases, centre (0, 0), height 1 m, yaw 0 (the paper gives the amplitude, height and
    yaw, not the frequencies; these are quadii's choice for case 1).
    """

    __slots__ = ("_ax", "_ay", "_center", "_height", "_k", "_phx", "_phy", "_wx", "_wy", "_yaw")

    def __init__(self, amplitude_x: float = 0.7, amplitude_y: float = 0.7, omega_x: float = 0.5,
                 omega_y: float = 0.3, phase_x: float = 0.0, phase_y: float = 0.0,
                 center: Sequence[float] = (0.0, 0.0), height: float = 1.0,
                 yaw: float = 0.0) -> None:
        super().__init__(math.inf)
        self._ax = check_finite(amplitude_x, "amplitude_x", "m")
        self._ay = check_finite(amplitude_y, "amplitude_y", "m")
        self._wx = check_finite(omega_x, "omega_x", "rad/s")
        self._wy = check_finite(omega_y, "omega_y", "rad/s")
        self._phx = check_finite(phase_x, "phase_x", "rad")
        self._phy = check_finite(phase_y, "phase_y", "rad")
        self._center = _center2(center)
        self._height = check_finite(height, "height", "m")
        self._yaw = wrap_pi(check_finite(yaw, "yaw", "rad"))
        ax, ay, wx, wy = self._ax, self._ay, self._wx, self._wy
        self._k = (ax * wx, ay * wy, ax * wx * wx, ay * wy * wy, ax * wx ** 3, ay * wy ** 3)

    def _evaluate(self, t: float) -> ReferenceSample:
        thx = self._wx * t + self._phx
        thy = self._wy * t + self._phy
        sx, cx = math.sin(thx), math.cos(thx)
        sy, cy = math.sin(thy), math.cos(thy)
        vx, vy, ax, ay, jx, jy = self._k
        c = self._center
        return ReferenceSample(
            t,
            (c[0] + self._ax * sx, c[1] + self._ay * sy, self._height),
            (vx * cx, vy * cy, 0.0),
            (-ax * sx, -ay * sy, 0.0),
            (-jx * cx, -jy * cy, 0.0),
            self._yaw,
        )

    def __repr__(self) -> str:
        return (f"TwoSine(amplitude_x={self._ax!r}, amplitude_y={self._ay!r}, "
                f"omega_x={self._wx!r}, omega_y={self._wy!r}, "
                f"phase_x={self._phx!r}, phase_y={self._phy!r}, "
                f"center={self._center!r}, height={self._height!r}, yaw={self._yaw!r})")


class Circle(TrajectoryBase):
    """A horizontal circle at constant speed.

    ``theta = w t + phase``; ``x = cx + r cos(theta)``, ``y = cy + r sin(theta)``,
    ``z = height``. ``w`` (rad/s) is ``angular_rate`` (positive = counter-clockwise seen
    from above) or ``2 pi / period``; give exactly one. Speed ``r |w|``, centripetal
    acceleration ``r w^2``.

    Yaw: ``yaw_mode="fixed"`` holds ``yaw``; ``"tangent"`` points along the direction of
    travel plus the offset ``yaw`` (e.g. ``pi/2`` faces the centre when counter-clockwise),
    so ``psi' = w``, ``psi'' = 0``.
    """

    __slots__ = ("_center", "_height", "_phase", "_r", "_tangent", "_w", "_yaw")

    def __init__(self, center: Sequence[float] = (0.0, 0.0), radius: float = 0.5,
                 angular_rate: float | None = None, period: float | None = None,
                 height: float = 1.0, phase: float = 0.0, yaw_mode: YawMode = "fixed",
                 yaw: float = 0.0) -> None:
        super().__init__(math.inf)
        self._center = _center2(center)
        self._r = check_finite(radius, "radius", "m")
        if self._r <= 0.0:
            raise ValueError(f"radius = {radius!r}: expected a number > 0 m")
        self._w = _rate(angular_rate, period)
        self._height = check_finite(height, "height", "m")
        self._phase = check_finite(phase, "phase", "rad")
        self._tangent = _yaw_mode(yaw_mode)
        self._yaw = check_finite(yaw, "yaw", "rad")

    @property
    def angular_rate(self) -> float:
        """Signed angular rate, rad/s."""
        return self._w

    def _evaluate(self, t: float) -> ReferenceSample:
        w, r = self._w, self._r
        th = w * t + self._phase
        s, c = math.sin(th), math.cos(th)
        rw = r * w
        rw2 = rw * w
        rw3 = rw2 * w
        if self._tangent:
            yaw = wrap_pi(th + math.copysign(_HALF_PI, w) + self._yaw)
            rate = w
        else:
            yaw = wrap_pi(self._yaw)
            rate = 0.0
        cx, cy = self._center
        return ReferenceSample(
            t,
            (cx + r * c, cy + r * s, self._height),
            (-rw * s, rw * c, 0.0),
            (-rw2 * c, -rw2 * s, 0.0),
            (rw3 * s, -rw3 * c, 0.0),
            yaw,
            rate,
            0.0,
        )

    def __repr__(self) -> str:
        return (f"Circle(center={self._center!r}, radius={self._r!r}, angular_rate={self._w!r}, "
                f"height={self._height!r}, phase={self._phase!r}, "
                f"yaw_mode={'tangent' if self._tangent else 'fixed'!r}, yaw={self._yaw!r})")


class FigureEight(TrajectoryBase):
    """A horizontal figure eight (a stretched lemniscate of Gerono) at constant height.

    ``theta = w t + phase``; ``x = cx + A_x sin(theta)``, ``y = cy + A_y sin(2 theta)``,
    ``z = height``. ``A_x`` and ``A_y`` are the half-extents in x and y (m); with
    ``A_y = A_x / 2`` it is exactly Gerono's lemniscate. One lap takes ``2 pi / |w|``;
    ``w`` is ``angular_rate`` (rad/s) or ``2 pi / period``. At ``theta = 0`` it crosses
    the centre heading ``atan2(2 A_y, A_x)``. Peak speeds ``A_x |w|`` and ``2 A_y |w|``,
    peak accelerations ``A_x w^2`` and ``4 A_y w^2``.

    The horizontal speed never vanishes (``cos(theta)`` and ``cos(2 theta)`` are never
    both zero), so ``yaw_mode="tangent"`` (direction of travel plus offset ``yaw``) is
    smooth; ``"fixed"`` holds ``yaw``.
    """

    __slots__ = ("_ax", "_ay", "_center", "_height", "_phase", "_tangent", "_w", "_yaw")

    def __init__(self, amplitude_x: float = 0.8, amplitude_y: float = 0.4,
                 angular_rate: float | None = None, period: float | None = None,
                 center: Sequence[float] = (0.0, 0.0), height: float = 1.0, phase: float = 0.0,
                 yaw_mode: YawMode = "fixed", yaw: float = 0.0) -> None:
        super().__init__(math.inf)
        self._ax = check_finite(amplitude_x, "amplitude_x", "m")
        self._ay = check_finite(amplitude_y, "amplitude_y", "m")
        if self._ax <= 0.0 or self._ay <= 0.0:
            raise ValueError(f"amplitudes ({amplitude_x!r}, {amplitude_y!r}): "
                             "expected numbers > 0 m")
        self._w = _rate(angular_rate, period)
        self._center = _center2(center)
        self._height = check_finite(height, "height", "m")
        self._phase = check_finite(phase, "phase", "rad")
        self._tangent = _yaw_mode(yaw_mode)
        self._yaw = check_finite(yaw, "yaw", "rad")

    def _evaluate(self, t: float) -> ReferenceSample:
        w = self._w
        th = w * t + self._phase
        s1, c1 = math.sin(th), math.cos(th)
        s2, c2 = math.sin(2.0 * th), math.cos(2.0 * th)
        ax, ay = self._ax, self._ay
        w2 = w * w
        w3 = w2 * w
        vx, vy = ax * w * c1, 2.0 * ay * w * c2
        accx, accy = -ax * w2 * s1, -4.0 * ay * w2 * s2
        jx, jy = -ax * w3 * c1, -8.0 * ay * w3 * c2
        if self._tangent:
            heading, rate, accel = tangent_yaw(vx, vy, accx, accy, jx, jy)
            yaw = wrap_pi(heading + self._yaw)
        else:
            yaw, rate, accel = wrap_pi(self._yaw), 0.0, 0.0
        cx, cy = self._center
        return ReferenceSample(
            t,
            (cx + ax * s1, cy + ay * s2, self._height),
            (vx, vy, 0.0),
            (accx, accy, 0.0),
            (jx, jy, 0.0),
            yaw,
            rate,
            accel,
        )

    def __repr__(self) -> str:
        return (f"FigureEight(amplitude_x={self._ax!r}, amplitude_y={self._ay!r}, "
                f"angular_rate={self._w!r}, center={self._center!r}, height={self._height!r}, "
                f"phase={self._phase!r}, yaw_mode={'tangent' if self._tangent else 'fixed'!r}, "
                f"yaw={self._yaw!r})")
