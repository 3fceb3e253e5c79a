"""The interface every controller shares, and the values they exchange.

Every controller (position or attitude, adaptive or nominal) is used the same way::

    out = controller.update(t, measurement, reference)   # t: vehicle time, s
    controller.internals()                               # named signals for logs and plots
    controller.reset()                                   # back to the initial state

``update`` integrates its internal states over ``t - t_previous`` (the first call
integrates nothing). Time must not go backwards and inputs must be finite:
both raise :class:`~quadii.errors.ControlError`, which the flight code turns into
a failsafe. Same inputs give the same outputs, bit for bit (replay depends on it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Generic, NamedTuple, Protocol, TypeVar

from quadii.errors import ControlError
from quadii.types import Vec3

Signal = float | tuple[float, ...]

M_contra = TypeVar("M_contra", contravariant=True)
R_contra = TypeVar("R_contra", contravariant=True)
O_co = TypeVar("O_co", covariant=True)


class Controller(Protocol, Generic[M_contra, R_contra, O_co]):
    """What every quadii controller implements."""

    name: str

    def reset(self) -> None: ...

    def update(self, t: float, measurement: M_contra, reference: R_contra) -> O_co: ...

    def internals(self) -> dict[str, Signal]: ...


@dataclass(frozen=True, slots=True)
class PositionCommand:
    """Output of a position controller.

    Attributes:
        u: the paper's u = f_bar R_d e3 (eq. 11), world ENU, rad^2/s^2.
        mb_estimate: the m/b value the law used, kg rad^2/(N s^2) (nominal for eq. 47).
    """

    u: Vec3
    mb_estimate: float


class AttitudeMeasurement(NamedTuple):
    """What the onboard attitude loop measures.

    Attributes:
        euler: (phi, theta, psi), rad (Z-Y-X of eq. 1, from the onboard estimate).
        body_rates: Omega, body FLU, rad/s.
        rotor_rate_sum: omega_r = sum_i s_i omega_i, rad/s, for the gyroscopic term (A_2 phi_2).
    """

    euler: Vec3
    body_rates: Vec3
    rotor_rate_sum: float = 0.0


class AttitudeReference(NamedTuple):
    """Desired attitude Theta_d (rad), rates Omega_d (body FLU, rad/s) and Omega_dot_d (rad/s^2)."""

    euler: Vec3
    body_rates: Vec3 = (0.0, 0.0, 0.0)
    body_accel: Vec3 = (0.0, 0.0, 0.0)


class TorqueCommand(NamedTuple):
    """Output of an attitude controller: the paper's tau_bar (eq. 28), rad^2/s^2.

    tau_bar_1,2 are differences of squared rotor speeds for roll/pitch, tau_bar_3 the
    signed sum for yaw; the mixer (:mod:`quadii.model.mixer`) turns them into rotor speeds.
    """

    tau_bar: Vec3


class Clock:
    """Integration time bookkeeping shared by the controllers."""

    __slots__ = ("t_prev",)

    def __init__(self) -> None:
        self.t_prev: float | None = None

    def advance(self, t: float) -> float:
        """dt since the previous call (0 on the first), s; rejects bad or backwards time."""
        if not math.isfinite(t):
            raise ControlError(f"controller time t = {t!r}: expected a finite time in seconds")
        if self.t_prev is None:
            self.t_prev = t
            return 0.0
        dt = t - self.t_prev
        if dt < 0.0:
            raise ControlError(
                f"controller time went backwards: t = {t:.6f} s after {self.t_prev:.6f} s "
                "(expected non-decreasing vehicle timestamps)")
        self.t_prev = t
        return dt


def require_finite(what: str, *vectors: tuple[float, ...]) -> None:
    """Raise ControlError if any value is NaN or infinite (a bad sample must not reach the law).

    One isfinite on the sum: NaN and inf propagate through a sum, so this is
    exact for them; a sum that overflows from finite values is rejected too
    (values near 1e308 are not a sane measurement either).
    """
    total = 0.0
    for vec in vectors:
        total += sum(vec)
    if not math.isfinite(total):
        raise ControlError(f"non-finite {what}: {vectors}: expected finite values")
