"""Is a plan flyable? Gains and trajectories against the vehicle's physical limits, before arming.

A config can be valid number by number and still unflyable: ``k_p: [1e308, ...]`` commands full
thrust for any error, and a go-to with a 0.01 s ramp asks for thousands of m/s^2. Both must be
refused at start-up, with one line naming the file, the key, the value and what was expected,
before anything connects. The checks here are pure (no I/O); every failure is a
:class:`~quadii.errors.ConfigError`.

Frames and units: world ENU (z up), m, s; ``g e3 = (0, 0, g)``.

**Thrust envelope.** The vehicle produces an acceleration ``b f_bar / m`` along its body z axis, with
the collective ``f_bar`` between ``thrust_min`` and ``thrust_max`` of the full-throttle
``4 omega_max^2`` (the setpoint limits of eq. 13, :mod:`quadii.control.setpoint`), and a tilt of at
most ``tilt_max``. To follow ``xi_d`` the thrust must give ``a_req = xi_d'' + g e3`` (eq. 10 without
disturbances). The reference's feed-forward may use only the inner part of that envelope, so the
feedback keeps room to correct errors, disturbances and an m/b above its nominal (the estimate of
eqs. 17-19 absorbs it, but only within the thrust there is):

* ``|a_req|`` at most ``a_hi = a_lo + (1 - THRUST_HEADROOM) (a_full - a_lo)``, and its vertical part at
  least ``a_lo + THRUST_HEADROOM (a_full - a_lo)``, with ``a_lo``, ``a_full`` the accelerations at
  ``thrust_min`` and ``thrust_max`` (nominal m/b): 20 % of the thrust range stays free at each end;
* the angle of ``a_req`` from vertical at most ``TILT_FRACTION`` (80 %) of ``tilt_max``.

**Jerk.** The attitude loop turns the thrust with the time constant ``1 / Lambda`` of its sliding
surface (eq. 29, ``Lambda`` of the controller file; PX4's attitude P gains are of the same order). A
required thrust that moves at ``|j|`` m/s^3 lags it by about ``|j| / Lambda``; that lag must fit in the
headroom: ``|j| <= min(Lambda) * THRUST_HEADROOM (a_full - a_lo)``. A step in the reference velocity
``dv`` (the ``linear`` go-to's ramp ends) counts as the acceleration ``min(Lambda) |dv|`` (caught up
within one response time), a step in position ``dp`` as ``min(Lambda)^2 |dp|``.

**Gains.** A loop sampled at ``f`` Hz can only hold closed-loop dynamics well below its sampling rate;
the usual rule keeps them ten times slower, ``omega_max = 2 pi f / 10`` (62.8 rad/s at the 100 Hz
position loop). The PID of eq. (17) has the characteristic polynomial ``s^3 + k_D s^2 + k_P s + k_I``,
whose frequency scales are ``k_D``, ``sqrt(k_P)`` and ``cbrt(k_I)``: each must be at most
``omega_max``. The adaptation gains of eq. (19) are bounded by what a 1 m/s velocity error may do:
``gamma_2 g (1 m/s)`` (the rate of ``beta_2``) must not exceed the nominal m/b itself, and
``gamma_1 (1 m/s)^2 / 2`` (``beta_1``, a damping K/m in 1/s) not ``omega_max``; the leaks
``gamma sigma`` (1/s) not ``omega_max`` either. The initial m/b estimate must lie within the
projection interval ``mb_bounds_ratio`` (a value in other units is caught there). The onboard gains
``Lambda``, ``k_s``, ``l_Omega`` (1/s) are held to the same ``omega_max`` of the attitude loop's rate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from quadii.control.gains import AttitudeGains, ControllerConfig, PositionGains, SetpointLimits
from quadii.errors import ConfigError
from quadii.model.params import VehicleParams
from quadii.trajectory.base import Trajectory
from quadii.types import ReferenceSample, Vec3

__all__ = [
    "BANDWIDTH_FRACTION",
    "SAMPLE_STEP_S",
    "THRUST_HEADROOM",
    "TILT_FRACTION",
    "ThrustEnvelope",
    "check_attitude_gains",
    "check_controller",
    "check_position_gains",
    "check_trajectory",
    "kind_hint",
    "loop_bandwidth_radps",
]

THRUST_HEADROOM = 0.2
"""Fraction of the thrust range (thrust_min .. thrust_max) kept free for the feedback at each end."""

TILT_FRACTION = 0.8
"""Fraction of the setpoint tilt limit the reference's feed-forward may use."""

BANDWIDTH_FRACTION = 0.1
"""Closed-loop frequency scales at most this fraction of a loop's sampling rate (2 pi f), rad/s."""

SAMPLE_STEP_S = 0.002
"""Trajectory sampling step, s: five samples per 100 Hz position-loop step, and five per the
shortest ramp or blend a config may give (``quadii.trajectory.limits.MIN_TIME_S``)."""

MAX_SAMPLES = 100_000
"""Most trajectory samples taken (about a second of CPU). A finite trajectory is sampled only up to
its end (after it, its end point is held with zero derivatives), so only an endless one, whose
kinds here are smooth sinusoids, is ever sampled more coarsely (past 200 s of flight)."""

V_REF_MPS = 1.0
"""The velocity error by which the adaptation gains are judged, m/s."""


def loop_bandwidth_radps(loop_hz: float) -> float:
    """The fastest closed-loop frequency scale a loop sampled at ``loop_hz`` (Hz) may have, rad/s."""
    return BANDWIDTH_FRACTION * 2.0 * math.pi * loop_hz


@dataclass(frozen=True, slots=True)
class ThrustEnvelope:
    """What the reference may ask of the thrust (see the module docstring), m/s^2, rad, 1/s."""

    a_lo: float          # acceleration at thrust_min, m/s^2 (nominal m/b)
    a_full: float        # acceleration at thrust_max, m/s^2
    tilt_max_rad: float  # the setpoint tilt limit
    response_per_s: float  # min(Lambda): the attitude loop's response rate, 1/s
    g: float

    @classmethod
    def of(cls, nominal: VehicleParams, limits: SetpointLimits, attitude: AttitudeGains) -> ThrustEnvelope:
        per_collective = 1.0 / nominal.mass_over_thrust      # m/s^2 per rad^2/s^2 (b / m)
        full = nominal.max_collective
        return cls(limits.thrust_min * full * per_collective, limits.thrust_max * full * per_collective,
                   limits.tilt_max_rad, min(attitude.Lambda), nominal.gravity_mps2)

    @property
    def headroom(self) -> float:
        return THRUST_HEADROOM * (self.a_full - self.a_lo)

    @property
    def a_max(self) -> float:
        """Largest |a_req| the reference may ask, m/s^2."""
        return self.a_full - self.headroom

    @property
    def a_min_z(self) -> float:
        """Smallest vertical part of a_req, m/s^2 (how fast the reference may ask to sink)."""
        return self.a_lo + self.headroom

    @property
    def tilt_rad(self) -> float:
        return TILT_FRACTION * self.tilt_max_rad

    @property
    def jerk_max(self) -> float:
        """Largest |jerk| of the reference, m/s^3."""
        return self.response_per_s * self.headroom

    def describe(self) -> str:
        return (f"|a + g e3| <= {self.a_max:.3g} m/s^2, its vertical part >= {self.a_min_z:.3g} m/s^2, "
                f"tilt <= {math.degrees(self.tilt_rad):.0f} deg, |jerk| <= {self.jerk_max:.3g} m/s^3")


def _norm(v: Sequence[float]) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def _requirement(env: ThrustEnvelope, a: Vec3, j: Vec3) -> str:
    """What the sample (acceleration ``a``, jerk ``j``) asks beyond the envelope, '' if nothing."""
    ax, ay, az = a[0], a[1], a[2] + env.g
    total = math.sqrt(ax * ax + ay * ay + az * az)
    if not math.isfinite(total) or total > env.a_max:
        return f"a thrust acceleration |a + g e3| of {total:.3g} m/s^2"
    if az < env.a_min_z:
        return f"a vertical thrust acceleration of {az:.3g} m/s^2 (sinking faster than the motors allow)"
    tilt = math.atan2(math.hypot(ax, ay), az)
    if tilt > env.tilt_rad:
        return f"a tilt of {math.degrees(tilt):.0f} deg"
    jerk = _norm(j)
    if not math.isfinite(jerk) or jerk > env.jerk_max:
        return f"a jerk of {jerk:.3g} m/s^3"
    return ""


def check_trajectory(trajectory: Trajectory, duration_s: float, env: ThrustEnvelope, label: str,
                     hint: str = "") -> None:
    """Sample ``trajectory`` on [0, duration_s] (to its end if that comes first) and refuse it if it
    leaves ``env``: every SAMPLE_STEP_S, at most MAX_SAMPLES samples, and the end point itself.

    ``label`` names it in the error (``"plan.yaml: trajectory (kind goto)"``); ``hint`` says which
    keys to change. Raises ConfigError (one line) at the first sample out of the envelope.
    """
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ConfigError(f"{label}: flight duration {duration_s!r}: expected a finite number of seconds > 0")
    horizon = min(duration_s, trajectory.duration)     # past a finite end: a hold, nothing to check
    n = max(1, min(MAX_SAMPLES, math.ceil(horizon / SAMPLE_STEP_S)))
    dt = horizon / n
    prev = trajectory.sample(0.0)
    for k in range(n + 1):
        t = k * dt if k < n else horizon
        s = trajectory.sample(t) if k else prev
        need = _requirement(env, s.acceleration, s.jerk)
        if not need and k:
            need = _step_requirement(env, prev, s)
        if need:
            advice = f" ({hint})" if hint else ""
            raise ConfigError(f"{label} asks for {need} at t = {t:.3g} s: expected a reference the vehicle "
                              f"can fly: {env.describe()}{advice}")
        prev = s


def _step_requirement(env: ThrustEnvelope, a: ReferenceSample, b: ReferenceSample) -> str:
    """A step in position or velocity between two samples ``a``, ``b`` (dt apart), as an acceleration."""
    dt = b.t - a.t
    dv = [b.velocity[i] - a.velocity[i] - 0.5 * (a.acceleration[i] + b.acceleration[i]) * dt for i in range(3)]
    dp = [b.position[i] - a.position[i] - 0.5 * (a.velocity[i] + b.velocity[i]) * dt for i in range(3)]
    lam = env.response_per_s
    # a smooth reference leaves residuals of order jerk dt^2 (velocity) and jerk dt^3 (position):
    # far below 1e-3 m/s and 1e-4 m at dt = 2 ms; a step leaves its whole size
    step_v, step_p = _norm(dv), _norm(dp)
    equivalent = (lam * step_v if step_v > 1e-3 else 0.0) + (lam * lam * step_p if step_p > 1e-4 else 0.0)
    if equivalent > env.a_max - env.g:
        return (f"a step of {step_v:.3g} m/s in velocity and {step_p:.3g} m in position (as an acceleration, "
                f"{equivalent:.3g} m/s^2 within the attitude loop's response time 1/{lam:g} s)")
    return ""


def _gain_error(source: str, key: str, values: Sequence[float], expected: str) -> ConfigError:
    shown = "[" + ", ".join(f"{v:g}" for v in values) + "]"
    return ConfigError(f"{source}: {key} = {shown}: expected {expected}")


def check_position_gains(gains: PositionGains, nominal: VehicleParams, loop_hz: float, source: str,
                         prefix: str = "position") -> None:
    """Refuse position gains outside the bounds of the module docstring (``loop_hz``: position loop, Hz)."""
    w = loop_bandwidth_radps(loop_hz)
    why = f"at most a tenth of the {loop_hz:g} Hz position loop's sampling rate, {w:.3g} rad/s"
    bounds = (("k_p", gains.k_P, w * w, f"each <= {w * w:.4g} 1/s^2 (sqrt(k_p) {why})"),
              ("k_i", gains.k_I, w ** 3, f"each <= {w ** 3:.4g} 1/s^3 (cbrt(k_i) {why})"),
              ("k_d", gains.k_D, w, f"each <= {w:.4g} 1/s ({why})"))
    for key, values, limit, expected in bounds:
        if any(v > limit for v in values):
            raise _gain_error(source, f"{prefix}.{key}", values, expected)
    mb = nominal.mass_over_thrust
    g2_max = mb / (nominal.gravity_mps2 * V_REF_MPS)
    if any(v > g2_max for v in gains.gamma_2):
        raise _gain_error(source, f"{prefix}.gamma_2", gains.gamma_2,
                          f"each <= {g2_max:.4g}: gamma_2 g (1 m/s) must not exceed the nominal m/b {mb:.4g}")
    g1_max = 2.0 * w / V_REF_MPS ** 2
    if any(v > g1_max for v in gains.gamma_1):
        raise _gain_error(source, f"{prefix}.gamma_1", gains.gamma_1,
                          f"each <= {g1_max:.4g} (gamma_1 (1 m/s)^2 / 2 {why})")
    for key, gamma, sigma in (("sigma_1", gains.gamma_1, gains.sigma_1), ("sigma_2", gains.gamma_2, gains.sigma_2)):
        if any(gm * sg > w for gm, sg in zip(gamma, sigma, strict=True)):
            raise _gain_error(source, f"{prefix}.{key}", sigma,
                              f"a leak gamma * sigma <= {w:.3g} 1/s ({why})")
    lo, hi = gains.mb_bounds_ratio
    ratio = gains.theta_hat_2_initial / mb
    if not lo <= ratio <= hi:
        raise ConfigError(f"{source}: {prefix}.theta_hat_2_initial = {gains.theta_hat_2_initial:g}: expected an "
                          f"m/b within mb_bounds_ratio [{lo:g}, {hi:g}] x the nominal {mb:.4g} kg rad^2/(N s^2)")


def check_attitude_gains(gains: AttitudeGains, loop_hz: float, source: str, prefix: str = "attitude") -> None:
    """Refuse onboard gains (1/s) faster than a tenth of the attitude loop's sampling rate (``loop_hz``)."""
    w = loop_bandwidth_radps(loop_hz)
    for key, values in (("lambda", gains.Lambda), ("k_s", gains.k_s), ("l_omega", gains.l_Omega)):
        if any(v > w for v in values):
            raise _gain_error(source, f"{prefix}.{key}", values,
                              f"each <= {w:.4g} 1/s (a tenth of the {loop_hz:g} Hz attitude loop's sampling rate)")


def check_controller(controller: ControllerConfig, nominal: VehicleParams, position_hz: float, source: str,
                     attitude_hz: float | None = None) -> ThrustEnvelope:
    """Check a controller file's gains; returns the thrust envelope its setpoint limits give.

    ``attitude_hz``: the onboard loop's rate when this file's attitude gains are flown (the
    simulator), ``None`` when the vehicle's own firmware runs its attitude loop.
    """
    check_position_gains(controller.position, nominal, position_hz, source)
    if attitude_hz is not None:
        check_attitude_gains(controller.attitude, attitude_hz, source)
    return ThrustEnvelope.of(nominal, controller.setpoint, controller.attitude)


#: which keys to change when a trajectory of a kind (its class) asks too much
HINTS = {
    "GoTo": "a longer ramp_s",
    "TwoSine": "smaller amplitude_m or omega_*_radps",
    "Circle": "a longer period_s or a smaller radius_m",
    "FigureEight": "a longer period_s or smaller amplitude_m",
    "Waypoints": "a lower max_speed_mps, or waypoint times further apart",
    "Concat": "longer ramps or blend_s between the pieces",
    "StartFromState": "a longer blend_s, or a start nearer the initial state",
}


def kind_hint(trajectory: Trajectory) -> str:
    """A hint for the error message: which keys of this kind of trajectory to change."""
    return HINTS.get(type(trajectory).__name__, "")
