"""Make any trajectory start exactly at the vehicle's current state.

Why (docs/paper-as-implemented.md, "Decisions where the paper is silent"): with motor
lag or measurement delay, the I&I law diverges when case 1 starts with the vehicle at
rest on the ground (a 1 m step in height at t = 0), so every trajectory starts from the
vehicle's state. The remedy here adds a correction that starts at the state offset and fades out smoothly::

    xi_d(t) = inner(t) + w(t) * g(t),     g(t) = dp + dv t + da t^2 / 2
    w(t)    = 1 - S(t / blend_s) for t < blend_s, else 0
    S(s)    = 35 s^4 - 84 s^5 + 70 s^6 - 20 s^7   (septic smoothstep)

with ``dp = p0 - inner(0).position``, ``dv = v0 - inner(0).velocity`` and
``da = a0 - inner(0).acceleration`` (zero when ``acceleration0`` is not given).
``w(0) = 1`` and the first three derivatives of ``w`` vanish at both ends, so
the result is exactly ``(p0, v0, a0)`` at ``t = 0``, exactly ``inner`` from
``blend_s`` on, and has continuous derivatives up to order 3 everywhere
(Assumption 2). The derivatives follow from the product rule::

    f    = w g
    f'   = w' g + w g'
    f''  = w'' g + 2 w' g' + w g''
    f''' = w''' g + 3 w'' g' + 3 w' g''        (g''' = 0)

Yaw is blended the same way with ``dpsi = wrap_pi(yaw0 - inner(0).yaw)`` (the
short way round), without rate correction.

Choosing ``blend_s``: the correction's peak acceleration is about
``7.5 |dp| / blend_s^2`` (the peak of ``S''`` is 7.51), e.g. 0.83 m/s^2 for a 1 m
offset over 3 s.
"""

from __future__ import annotations

from collections.abc import Sequence

from quadii.rotation import euler_from_quat, wrap_pi
from quadii.trajectory.base import Trajectory, TrajectoryBase, as_vec3, check_finite
from quadii.trajectory.polynomial import septic_step
from quadii.types import ReferenceSample, Vec3, VehicleState

__all__ = ["StartFromState"]


class StartFromState(TrajectoryBase):
    """``inner`` corrected so that it starts at ``(position0, velocity0[, acceleration0], yaw0)``.

    Args:
        inner: the trajectory to follow once the blend is over.
        position0: vehicle position at trajectory time 0, world ENU, m.
        velocity0: vehicle velocity, world ENU, m/s.
        yaw0: vehicle yaw, rad; ``None`` keeps ``inner``'s yaw unchanged.
        blend_s: length of the blend, s (> 0).
        acceleration0: desired acceleration at t = 0, m/s^2; ``None`` keeps ``inner``'s
            (e.g. pass zeros to start from hover with continuous acceleration).

    ``duration = max(inner.duration, blend_s)``.
    """

    __slots__ = ("_blend", "_da", "_dp", "_dv", "_dyaw", "_inner", "_start")

    def __init__(self, inner: Trajectory, position0: Sequence[float],
                 velocity0: Sequence[float] = (0.0, 0.0, 0.0), yaw0: float | None = None,
                 blend_s: float = 3.0, acceleration0: Sequence[float] | None = None) -> None:
        blend = check_finite(blend_s, "blend_s", "s")
        if blend <= 0.0:
            raise ValueError(f"blend_s = {blend_s!r}: expected a number > 0 s")
        super().__init__(max(inner.duration, blend))
        self._inner = inner
        self._blend = blend
        p0 = as_vec3(position0, "position0")
        v0 = as_vec3(velocity0, "velocity0")
        s0 = inner.sample(0.0)
        self._dp = _sub(p0, s0.position)
        self._dv = _sub(v0, s0.velocity)
        if acceleration0 is None:
            a0 = s0.acceleration
            self._da = (0.0, 0.0, 0.0)
        else:
            a0 = as_vec3(acceleration0, "acceleration0")
            self._da = _sub(a0, s0.acceleration)
        if yaw0 is None:
            yaw_start = s0.yaw
            self._dyaw = 0.0
        else:
            yaw_start = wrap_pi(check_finite(yaw0, "yaw0", "rad"))
            self._dyaw = wrap_pi(yaw_start - s0.yaw)
        # the exact start state (f(0) = dp, f'(0) = dv, f''(0) = da, f'''(0) = 0)
        self._start = ReferenceSample(0.0, p0, v0, a0, s0.jerk, yaw_start, s0.yaw_rate,
                                      s0.yaw_accel)

    @classmethod
    def from_state(cls, inner: Trajectory, state: VehicleState, blend_s: float = 3.0,
                   *, use_yaw: bool = True) -> StartFromState:
        """Start ``inner`` from a measured :class:`~quadii.types.VehicleState`.

        The yaw comes from its attitude (Z-Y-X Euler angles) unless ``use_yaw`` is false.
        """
        yaw0 = euler_from_quat(state.attitude)[2] if use_yaw else None
        return cls(inner, state.position, state.velocity, yaw0, blend_s)

    @property
    def inner(self) -> Trajectory:
        return self._inner

    @property
    def blend_s(self) -> float:
        return self._blend

    def _evaluate(self, t: float) -> ReferenceSample:
        if t >= self._blend:
            return self._inner.sample(t)
        if t <= 0.0:
            return self._start
        r = self._inner.sample(t)
        T = self._blend
        S, S1, S2, S3 = septic_step(t / T)
        w = 1.0 - S
        w1 = -S1 / T
        w2 = -S2 / (T * T)
        w3 = -S3 / (T * T * T)
        dp, dv, da = self._dp, self._dv, self._da
        half_tt = 0.5 * t * t
        pos, vel, acc, jerk = [], [], [], []
        for i in range(3):
            g = dp[i] + dv[i] * t + da[i] * half_tt
            g1 = dv[i] + da[i] * t
            g2 = da[i]
            pos.append(r.position[i] + w * g)
            vel.append(r.velocity[i] + w1 * g + w * g1)
            acc.append(r.acceleration[i] + w2 * g + 2.0 * w1 * g1 + w * g2)
            jerk.append(r.jerk[i] + w3 * g + 3.0 * w2 * g1 + 3.0 * w1 * g2)
        dyaw = self._dyaw
        return ReferenceSample(
            t,
            (pos[0], pos[1], pos[2]),
            (vel[0], vel[1], vel[2]),
            (acc[0], acc[1], acc[2]),
            (jerk[0], jerk[1], jerk[2]),
            wrap_pi(r.yaw + w * dyaw),
            r.yaw_rate + w1 * dyaw,
            r.yaw_accel + w2 * dyaw,
        )

    def _end(self) -> ReferenceSample:
        return self._inner.sample(self._duration)

    def __repr__(self) -> str:
        return (f"StartFromState({self._inner!r}, position0={self._start.position!r}, "
                f"velocity0={self._start.velocity!r}, yaw0={self._start.yaw!r}, "
                f"blend_s={self._blend!r})")


def _sub(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])
