"""Physical bounds on the numbers of a trajectory config (and of waypoint files).

A micro quadrotor (about 34 g, minutes of battery) flies within tens of metres at a
few m/s. The config loaders reject numbers far outside that, with an error naming the
key and the accepted range, rather than building a trajectory from them: an amplitude
of 1e15 m or a ramp of 1e-200 s is a typo, and computing with it overflows (``1e155 ** 3``),
underflows (``T * T == 0``) or silently gives a path nobody can fly. The bounds are
generous (a 10 km path, a 100 rad/s sinusoid) so that anything a user means still loads,
and tight enough that every polynomial and tangent-yaw formula of
:mod:`quadii.trajectory` stays finite inside them.

Units: m, s, rad, m/s, rad/s.
"""

from __future__ import annotations

__all__ = [
    "MAX_ANGLE_RAD",
    "MAX_ANGULAR_RATE_RADPS",
    "MAX_DISTANCE_M",
    "MAX_SPEED_MPS",
    "MAX_TIME_S",
    "MIN_ANGULAR_RATE_RADPS",
    "MIN_PERIOD_S",
    "MIN_SIZE_M",
    "MIN_SPEED_MPS",
    "MIN_TIME_S",
]

MAX_DISTANCE_M = 1.0e4
"""Largest |coordinate|, height, amplitude or radius, m (10 km: far beyond a micro quadrotor's radio)."""

MIN_SIZE_M = 1.0e-3
"""Smallest circle radius or figure-eight half-extent, m (below it the tangent yaw's
``1 / speed^2`` underflows to a division by zero for slow laps)."""

MAX_ANGLE_RAD = 1.0e3
"""Largest |yaw| or |phase|, rad (about 160 turns: past it a float cannot hold the angle's fraction of a turn well)."""

MAX_TIME_S = 1.0e4
"""Longest ramp, blend, period or waypoint time, s (2.8 h: longer than any micro quadrotor's battery)."""

MIN_TIME_S = 0.01
"""Shortest ramp, blend or gap between timed waypoints, s (one 100 Hz position-loop step;
below ~1e-60 s the polynomials' ``1 / T^5`` overflows or ``T * T`` underflows)."""

MIN_PERIOD_S = 0.1
"""Shortest lap of a circle or figure eight, s."""

MAX_ANGULAR_RATE_RADPS = 100.0
"""Largest |angular rate| of a circle / figure eight, or |omega| of a two-sine axis, rad/s."""

MIN_ANGULAR_RATE_RADPS = 1.0e-3
"""Smallest |angular_rate_radps| of a circle / figure eight, rad/s (a lap of 1.7 h)."""

MIN_SPEED_MPS = 0.01
"""Smallest ``max_speed_mps`` / ``max_yaw_rate_radps`` (m/s, rad/s) that times a waypoint path."""

MAX_SPEED_MPS = 100.0
"""Largest ``max_speed_mps`` / ``max_yaw_rate_radps`` (m/s, rad/s)."""
