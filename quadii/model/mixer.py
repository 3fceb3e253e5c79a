"""X-configuration mixer: collective f_bar and torque inputs tau_bar <-> squared rotor speeds.

With ``w_i = omega_i^2`` (rad^2/s^2), eqs. (7), (10) and (28) define

    f_bar   =  w1 + w2 + w3 + w4
    tau_b1  = -w1 - w2 + w3 + w4        (roll,  torque = sqrt(2)/2 b l tau_b1)
    tau_b2  = -w1 + w2 + w3 - w4        (pitch, torque = sqrt(2)/2 b l tau_b2)
    tau_b3  =  w1 - w2 + w3 - w4        (yaw,   torque = c_d tau_b3)

The rows of that matrix M are orthogonal with norm^2 = 4, so M^-1 = M^T / 4.
:func:`mix` and :func:`fit_to_limits` are compiled into the vehicle loop (:mod:`quadii.jit`).
"""

from __future__ import annotations

from typing import NamedTuple

from quadii.jit import jit
from quadii.types import Vec3

Rotor4 = tuple[float, float, float, float]


@jit
def mix(collective: float, tau_bar: Vec3) -> Rotor4:
    """Squared rotor speeds (rad^2/s^2) for f_bar and tau_bar, no limits: M^-1 [f, tau]."""
    t1, t2, t3 = tau_bar
    f = collective
    return (
        0.25 * (f - t1 - t2 + t3),
        0.25 * (f - t1 + t2 - t3),
        0.25 * (f + t1 + t2 + t3),
        0.25 * (f + t1 - t2 - t3),
    )


@jit
def unmix(w: Rotor4) -> tuple[float, Vec3]:
    """(f_bar, tau_bar) of squared rotor speeds: M w."""
    w1, w2, w3, w4 = w
    return (w1 + w2 + w3 + w4, (-w1 - w2 + w3 + w4, -w1 + w2 + w3 - w4, w1 - w2 + w3 - w4))


class MixerResult(NamedTuple):
    """Squared rotor speeds within limits, and whether any limit changed the demand."""

    omega_squared: Rotor4
    saturated: bool


@jit
def _fits(w: Rotor4, lo: float, hi: float) -> bool:
    return min(w[0], w[1], w[2], w[3]) >= lo and max(w[0], w[1], w[2], w[3]) <= hi


@jit
def fit_to_limits(collective: float, tau_bar: Vec3, w_min: float, w_max: float) -> tuple[Rotor4, bool]:
    """Mix, then fit the squared speeds into [w_min, w_max] with roll/pitch priority.

    Returns (w, saturated). Order of concessions when the demand does not fit (as most
    autopilot mixers do):
    1. scale the yaw demand down (yaw authority is smallest and least urgent);
    2. shift the collective so the roll/pitch differential fits;
    3. clip what still does not fit.
    """
    w = mix(collective, tau_bar)
    if _fits(w, w_min, w_max):
        return w, False
    t1, t2, t3 = tau_bar
    # 1. the yaw demand that fits, by bisection on its scale (monotone in the violation)
    lo, hi = 0.0, 1.0
    for _ in range(20):
        mid = 0.5 * (lo + hi)
        if _fits(mix(collective, (t1, t2, mid * t3)), w_min, w_max):
            lo = mid
        else:
            hi = mid
    w = mix(collective, (t1, t2, lo * t3))
    if _fits(w, w_min, w_max):
        return w, True
    # 2. shift the collective to centre the differential inside the range, if it fits
    w_top, w_bottom = max(w[0], w[1], w[2], w[3]), min(w[0], w[1], w[2], w[3])
    if w_top - w_bottom <= w_max - w_min:
        shift = w_max - w_top if w_top > w_max else w_min - w_bottom
        return (w[0] + shift, w[1] + shift, w[2] + shift, w[3] + shift), True
    # 3. clip
    return (min(max(w[0], w_min), w_max), min(max(w[1], w_min), w_max), min(max(w[2], w_min), w_max),
            min(max(w[3], w_min), w_max)), True


def mix_with_limits(collective: float, tau_bar: Vec3, w_min: float, w_max: float) -> MixerResult:
    """:func:`fit_to_limits` as a :class:`MixerResult`."""
    w, saturated = fit_to_limits(float(collective), (float(tau_bar[0]), float(tau_bar[1]), float(tau_bar[2])),
                                 float(w_min), float(w_max))
    return MixerResult((float(w[0]), float(w[1]), float(w[2]), float(w[3])), bool(saturated))
