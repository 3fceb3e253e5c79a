"""The simulated vehicle's own vertical loops: what flies it when the ground's thrust does not.

World frame ENU (z up, m; vertical speed m/s, up positive); thrust is normalized 0..1 (the
wire's SET_ATTITUDE_TARGET thrust, erratum 7: collective / (4 omega_max^2)). No I/O; each
update takes the loop period ``dt`` in s.

* :class:`DescentLoop`: PX4's failsafe / land descent: a PI loop on the vertical speed
  towards ``-MPC_LAND_SPEED``, seeded from the thrust flown when it took over.
* :class:`AltitudeController`: ArduPilot's z axis (AC_PosControl, simplified): a climb-rate
  demand moves an altitude target; P on the altitude error gives a vertical-speed demand, PI
  on the speed error an acceleration, and the acceleration becomes thrust through the hover
  thrust and the tilt. It reads GUIDED's climb-rate thrust (0.5 = hold) and flies ALT_HOLD,
  LAND and the GUID_TIMEOUT hold.
"""

from __future__ import annotations

from dataclasses import dataclass

#: thrust limits of the onboard vertical loops (motors never off, never saturated), normalized
THRUST_MIN = 0.05
THRUST_MAX = 0.95


class DescentLoop:
    """PI on the vertical speed (PX4's descent at MPC_LAND_SPEED), thrust within THRUST_MIN..MAX."""

    #: proportional and integral gains, normalized thrust per m/s and per m
    KP = 0.25
    KI = 0.3

    def __init__(self) -> None:
        self.base = 0.0
        self.integral = 0.0

    def seed(self, thrust: float) -> None:
        """Start from ``thrust`` (the thrust being flown), integrator empty."""
        self.base = thrust
        self.integral = 0.0

    def update(self, speed_mps: float, vz: float, dt: float) -> float:
        """The thrust that descends at ``speed_mps`` (> 0) given the vertical speed ``vz``."""
        err = -speed_mps - vz
        self.integral += self.KI * err * dt
        return min(max(self.base + self.KP * err + self.integral, THRUST_MIN), THRUST_MAX)


@dataclass(frozen=True, slots=True)
class AltitudeGains:
    """Gains and limits of :class:`AltitudeController` (ArduPilot PSC_* names in the docs).

    Attributes:
        pos_p: altitude error to speed demand, 1/s (PSC_POSZ_P).
        vel_p: speed error to acceleration, 1/s (PSC_VELZ_P).
        vel_i: integral of the speed error to acceleration, 1/s^2 (PSC_VELZ_I).
        speed_up, speed_down: the speed demand's bounds, m/s (> 0).
        accel_max: bound of the proportional acceleration demand, m/s^2.
        integral_max: bound of the integral's acceleration (anti-windup), m/s^2: it carries the
            hover-thrust error (a vehicle heavier or weaker than nominal), so it may reach g.
        leash_m: the altitude target moves with the demand only while it leads by less than this, m.
    """

    pos_p: float = 1.0
    vel_p: float = 5.0
    vel_i: float = 3.0
    speed_up: float = 2.5
    speed_down: float = 1.5
    accel_max: float = 5.0
    integral_max: float = 9.81
    leash_m: float = 0.1


class AltitudeController:
    """Climb-rate demand in, thrust out (see the module docstring).

    Args:
        hover_thrust: the normalized thrust that hovers the nominal vehicle level.
        gravity: m/s^2.
        gains: gains and limits.
    """

    def __init__(self, hover_thrust: float, gravity: float, gains: AltitudeGains | None = None) -> None:
        if not 0.0 < hover_thrust < 1.0:
            raise ValueError(f"hover_thrust = {hover_thrust!r}: expected a normalized thrust in (0, 1)")
        self.gains = gains or AltitudeGains()
        self.hover_thrust = hover_thrust
        self.gravity = gravity
        self.target_z = 0.0
        self.integral = 0.0
        self.thrust = hover_thrust

    def reset(self, z: float, thrust: float | None = None, tilt_cos: float = 1.0) -> None:
        """Hold ``z`` from now; with ``thrust`` (the thrust flown), start from it (bumpless)."""
        self.target_z = z
        self.integral = 0.0
        self.thrust = self.hover_thrust
        if thrust is not None:
            self.thrust = thrust
            # the integral that makes the output ``thrust`` at zero errors
            self.integral = self._clamp(thrust * tilt_cos / self.hover_thrust * self.gravity - self.gravity,
                                        self.gains.integral_max)

    def update(self, climb_rate: float, z: float, vz: float, tilt_cos: float, dt: float) -> float:
        """Thrust for one loop period ``dt`` s, climbing at ``climb_rate`` m/s (bounded by the gains)."""
        g = self.gains
        climb = min(max(climb_rate, -g.speed_down), g.speed_up)
        # the target moves with the demand while it leads the vehicle by less than the leash (no
        # wind-up while the vehicle cannot follow, e.g. on the ground); it is never dragged along
        target = self.target_z + climb * dt
        if climb > 0.0:
            target = min(target, max(self.target_z, z + g.leash_m))
        elif climb < 0.0:
            target = max(target, min(self.target_z, z - g.leash_m))
        self.target_z = target
        speed = min(max(climb + g.pos_p * (self.target_z - z), -g.speed_down), g.speed_up)
        err = speed - vz
        self.integral = self._clamp(self.integral + g.vel_i * err * dt, g.integral_max)
        accel = self._clamp(g.vel_p * err, g.accel_max) + self.integral
        # the collective that gives accel upwards at this tilt, as thrust: hover * (g + a) / g / cos
        tilt = max(tilt_cos, 0.5)
        thrust = self.hover_thrust * (self.gravity + accel) / self.gravity / tilt
        self.thrust = min(max(thrust, THRUST_MIN), THRUST_MAX)
        return self.thrust

    @staticmethod
    def _clamp(x: float, bound: float) -> float:
        return min(max(x, -bound), bound)


def tilt_cosine(q: tuple[float, float, float, float]) -> float:
    """cos of the angle between body z and world z for a unit quaternion w, x, y, z."""
    _, x, y, _ = q
    return 1.0 - 2.0 * (x * x + y * y)

