"""Polynomial building blocks: smooth steps, quintic segments and the minimum-jerk spline.

Everything evaluated at sampling time is plain ``math`` on floats; numpy is used
only once, when a :class:`~quadii.trajectory.waypoints.Waypoints` trajectory is
built (:func:`min_jerk_knot_derivatives`, :func:`peak_speed`).

Quintic segments are stored as coefficients ``(c0, ..., c5)`` of
``p(tau) = sum c_k tau^k`` in local time ``tau`` (s from the segment's start).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.polynomial.polynomial as npp

Quintic = tuple[float, float, float, float, float, float]
Derivs = tuple[float, float, float, float]

__all__ = [
    "Quintic",
    "eval_quintic",
    "min_jerk_knot_derivatives",
    "min_jerk_step",
    "peak_abs_rate",
    "peak_speed",
    "quintic_coefficients",
    "septic_step",
]


def min_jerk_step(s: float) -> Derivs:
    """Minimum-jerk step ``S(s) = 10 s^3 - 15 s^4 + 6 s^5`` and ``dS/ds, d2S/ds2, d3S/ds3``.

    ``S(0) = 0, S(1) = 1`` with first and second derivatives zero at both ends
    (the third is 60 there: jerk is bounded, not continuous).
    """
    s2 = s * s
    return (
        s2 * s * (10.0 + s * (-15.0 + 6.0 * s)),
        s2 * (30.0 + s * (-60.0 + 30.0 * s)),
        s * (60.0 + s * (-180.0 + 120.0 * s)),
        60.0 + s * (-360.0 + 360.0 * s),
    )


def septic_step(s: float) -> Derivs:
    """Septic smoothstep ``S(s) = 35 s^4 - 84 s^5 + 70 s^6 - 20 s^7`` and its derivatives 1 to 3.

    ``S(0) = 0, S(1) = 1``; derivatives 1 to 3 vanish at both ends, so a blend
    ``1 - S`` joins a trajectory with continuous jerk. Valid for ``0 <= s <= 1``.
    """
    s2 = s * s
    s3 = s2 * s
    return (
        s3 * s * (35.0 + s * (-84.0 + s * (70.0 - 20.0 * s))),
        s3 * (140.0 + s * (-420.0 + s * (420.0 - 140.0 * s))),
        s2 * (420.0 + s * (-1680.0 + s * (2100.0 - 840.0 * s))),
        s * (840.0 + s * (-5040.0 + s * (8400.0 - 4200.0 * s))),
    )


def quintic_coefficients(p0: float, v0: float, a0: float, p1: float, v1: float, a1: float,
                         h: float) -> Quintic:
    """The quintic through ``(p0, v0, a0)`` at ``tau = 0`` and ``(p1, v1, a1)`` at ``tau = h``."""
    d = p1 - p0
    h2 = h * h
    h3 = h2 * h
    c3 = (20.0 * d - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h2) / (2.0 * h3)
    c4 = (-30.0 * d + (14.0 * v1 + 16.0 * v0) * h + (3.0 * a0 - 2.0 * a1) * h2) / (2.0 * h3 * h)
    c5 = (12.0 * d - 6.0 * (v1 + v0) * h + (a1 - a0) * h2) / (2.0 * h3 * h2)
    return (p0, v0, 0.5 * a0, c3, c4, c5)


def eval_quintic(c: Quintic, tau: float) -> Derivs:
    """Value and first three derivatives of the quintic ``c`` at local time ``tau`` (Horner)."""
    c0, c1, c2, c3, c4, c5 = c
    return (
        c0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5)))),
        c1 + tau * (2.0 * c2 + tau * (3.0 * c3 + tau * (4.0 * c4 + tau * 5.0 * c5))),
        2.0 * c2 + tau * (6.0 * c3 + tau * (12.0 * c4 + tau * 20.0 * c5)),
        6.0 * c3 + tau * (24.0 * c4 + tau * 60.0 * c5),
    )


def _jerk_cost_hessian(h: float) -> np.ndarray:
    """6x6 ``Q`` with ``integral_0^h jerk^2 = y^T Q y``, ``y = (p0, v0, a0, p1, v1, a1)``."""
    h2 = h * h
    # rows: c3, c4, c5 as linear maps of y (see quintic_coefficients)
    c = np.array([
        [-20.0, -12.0 * h, -3.0 * h2, 20.0, -8.0 * h, h2],
        [30.0, 16.0 * h, 3.0 * h2, -30.0, 14.0 * h, -2.0 * h2],
        [-12.0, -6.0 * h, -h2, 12.0, -6.0 * h, h2],
    ]) / np.array([[2.0 * h ** 3], [2.0 * h ** 4], [2.0 * h ** 5]])
    jerk = np.array([[6.0], [24.0], [60.0]]) * c  # jerk(tau) = q0 + q1 tau + q2 tau^2
    idx = np.arange(3)
    powers = idx[:, None] + idx[None, :] + 1
    gram = h ** powers / powers
    return np.asarray(jerk.T @ gram @ jerk)


def min_jerk_knot_derivatives(times: Sequence[float], values: Sequence[Sequence[float]]
                              ) -> list[list[tuple[float, float]]]:
    """Velocity and acceleration at every knot of the minimum-jerk spline through ``values``.

    Args:
        times: knot times, s, strictly increasing (N + 1 knots, N >= 1 segments).
        values: one sequence of N + 1 knot values per channel (e.g. x, y, z, yaw).

    Returns:
        For each channel, ``(v_k, a_k)`` at each knot, with ``v = a = 0`` at the first
        and last knot (rest to rest).

    The spline is piecewise quintic; minimizing ``sum integral jerk^2`` over the
    interior knots' velocities and accelerations gives a symmetric positive definite
    block-tridiagonal system (2x2 blocks), solved by block Gaussian elimination in
    O(N). Its optimum is the spline with continuous derivatives up to order 4.
    Time is normalized by the mean segment length for conditioning.
    """
    t = np.asarray(times, dtype=float)
    p = np.asarray(values, dtype=float)  # (channels, N+1)
    n_seg = len(t) - 1
    channels = p.shape[0]
    zero = [(0.0, 0.0)] * (n_seg + 1)
    if n_seg < 2:
        return [list(zero) for _ in range(channels)]
    h_all = np.diff(t)
    scale = float(np.mean(h_all))
    q = [_jerk_cost_hessian(float(h) / scale) for h in h_all]
    x0, x1 = slice(1, 3), slice(4, 6)
    n = n_seg - 1  # interior knots 1..N-1
    diag: list[np.ndarray] = []
    upper: list[np.ndarray] = []
    rhs: list[np.ndarray] = []
    for k in range(1, n_seg):
        left, right = q[k - 1], q[k]
        diag.append(left[x1, x1] + right[x0, x0])
        upper.append(right[x0, x1])
        rhs.append(-(np.outer(left[x1, 0], p[:, k - 1]) + np.outer(left[x1, 3], p[:, k])
                     + np.outer(right[x0, 0], p[:, k]) + np.outer(right[x0, 3], p[:, k + 1])))
    # block Thomas (block Cholesky-equivalent for this SPD system)
    for j in range(1, n):
        # lower[j] = upper[j-1].T by symmetry; m = lower[j] diag[j-1]^-1
        m = np.linalg.solve(diag[j - 1].T, upper[j - 1]).T
        diag[j] = diag[j] - m @ upper[j - 1]
        rhs[j] = rhs[j] - m @ rhs[j - 1]
    sol: list[np.ndarray] = [np.zeros((2, channels))] * n
    sol[n - 1] = np.linalg.solve(diag[n - 1], rhs[n - 1])
    for j in range(n - 2, -1, -1):
        sol[j] = np.linalg.solve(diag[j], rhs[j] - upper[j] @ sol[j + 1])
    out: list[list[tuple[float, float]]] = []
    for c in range(channels):
        knots = [(0.0, 0.0)]
        knots += [(float(s[0, c]) / scale, float(s[1, c]) / scale ** 2) for s in sol]
        knots.append((0.0, 0.0))
        out.append(knots)
    return out


def _real_roots_in(poly: np.ndarray, h: float) -> list[float]:
    """Real roots of ``poly`` (low-to-high coefficients) in [0, h], plus both ends."""
    found = [0.0, h]
    trimmed = npp.polytrim(poly, tol=0.0)
    if len(trimmed) > 1 and np.any(trimmed != 0.0):
        for r in npp.polyroots(trimmed):
            if abs(r.imag) <= 1e-9 * max(1.0, abs(r.real)) and 0.0 <= r.real <= h:
                found.append(float(r.real))
    return found


def peak_speed(segments: Sequence[Sequence[Quintic]], durations: Sequence[float]) -> float:
    """Largest norm of the velocity over all segments (each a tuple of per-axis quintics), m/s."""
    best = 0.0
    for axes, h in zip(segments, durations, strict=True):
        speed2: np.ndarray = np.zeros(1)
        for c in axes:
            vel = npp.polyder(np.asarray(c, dtype=float))
            speed2 = npp.polyadd(speed2, npp.polymul(vel, vel))
        for tau in _real_roots_in(npp.polyder(speed2), h):
            best = max(best, float(npp.polyval(tau, speed2)))
    return float(np.sqrt(best))


def peak_abs_rate(segments: Sequence[Quintic], durations: Sequence[float]) -> float:
    """Largest ``|dp/dt|`` of one channel over all its quintic segments."""
    best = 0.0
    for c, h in zip(segments, durations, strict=True):
        rate = npp.polyder(np.asarray(c, dtype=float))
        for tau in _real_roots_in(npp.polyder(rate), h):
            best = max(best, abs(float(npp.polyval(tau, rate))))
    return best
