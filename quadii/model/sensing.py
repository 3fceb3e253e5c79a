"""What the sensors report: noise on the true state and a measurement delay.

The ground receives position/velocity/attitude/rates with additive Gaussian
noise (standard deviations in SI units) and ``delay_s`` late. Noise comes from
an injected, seeded :class:`numpy.random.Generator`; the delay is a FIFO of
timestamped true states, so a sample is what the vehicle measured at
``t - delay_s`` (and carries that timestamp, like real telemetry).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from quadii.configio import ConfigNode
from quadii.jit import jit, jitable
from quadii.model.dynamics import RigidBodyState
from quadii.types import Quat, Vec3, VehicleState

F64 = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class SensingParams:
    """Noise standard deviations and the delay of the telemetry the ground gets.

    Attributes:
        position_noise_m, velocity_noise_mps: per axis, world ENU.
        attitude_noise_rad: small-angle noise on each body axis.
        rate_noise_radps: body-rate noise.
        delay_s: measurement delay (telemetry is this old when the ground uses it).
        onboard_rate_noise_radps: gyro noise seen by the onboard attitude loop.
        onboard_attitude_noise_rad: attitude-estimate noise seen by the onboard loop.
    """

    position_noise_m: float = 0.0
    velocity_noise_mps: float = 0.0
    attitude_noise_rad: float = 0.0
    rate_noise_radps: float = 0.0
    delay_s: float = 0.0
    onboard_rate_noise_radps: float = 0.0
    onboard_attitude_noise_rad: float = 0.0

    @property
    def ideal(self) -> bool:
        return not any((self.position_noise_m, self.velocity_noise_mps, self.attitude_noise_rad,
                        self.rate_noise_radps, self.delay_s))


def sensing_from_config(node: ConfigNode) -> SensingParams:
    params = SensingParams(
        position_noise_m=node.number("position_noise_m", 0.0, minimum=0.0, unit="m"),
        velocity_noise_mps=node.number("velocity_noise_mps", 0.0, minimum=0.0, unit="m/s"),
        attitude_noise_rad=node.number("attitude_noise_rad", 0.0, minimum=0.0, unit="rad"),
        rate_noise_radps=node.number("rate_noise_radps", 0.0, minimum=0.0, unit="rad/s"),
        delay_s=node.number("delay_s", 0.0, minimum=0.0, maximum=1.0, unit="s"),
        onboard_rate_noise_radps=node.number("onboard_rate_noise_radps", 0.0, minimum=0.0,
                                             unit="rad/s"),
        onboard_attitude_noise_rad=node.number("onboard_attitude_noise_rad", 0.0, minimum=0.0,
                                               unit="rad"),
    )
    node.finish()
    return params


class GaussianNoise:
    """Zero-mean Gaussian 3-vectors with standard deviation ``sigma``, drawn in blocks.

    Samples are drawn 1024 at a time from the injected generator: far cheaper per sample
    than one ``rng.normal(size=3)`` call at 1 kHz (docs/benchmarks.md), and just as
    reproducible.
    ``array`` is the current block and ``cursor[0]`` the samples of it used so far: the
    compiled vehicle loop (:mod:`quadii.sim.kernel`) reads both and advances the cursor itself.
    """

    __slots__ = ("_rng", "array", "cursor", "sigma")

    BLOCK = 1024

    def __init__(self, sigma: float, rng: np.random.Generator) -> None:
        self.sigma = sigma
        self._rng = rng
        self.array: F64 = np.zeros((0, 3))
        self.cursor = np.zeros(1, dtype=np.int64)

    @property
    def index(self) -> int:
        """Samples of the current block used so far."""
        return int(self.cursor[0])

    def refill(self) -> None:
        """A new block from the generator (what :meth:`draw` does when the block is used up)."""
        self.array = self._rng.normal(0.0, self.sigma, (self.BLOCK, 3))
        self.cursor[0] = 0

    def refill_in_place(self) -> None:
        """A new block into the current array (the same draws as :meth:`refill`; for a compiled
        caller that holds the array). The first block is allocated here."""
        if self.array.shape[0] != self.BLOCK:
            self.refill()
            return
        self.array[:] = self._rng.normal(0.0, self.sigma, (self.BLOCK, 3))
        self.cursor[0] = 0

    def draw(self) -> tuple[float, float, float]:
        i = int(self.cursor[0])
        if i >= len(self.array):
            self.refill()
            i = 0
        self.cursor[0] = i + 1
        x, y, z = self.array[i].tolist()
        return (x, y, z)


@jit
def perturbed_attitude(q: Quat, e: Vec3) -> Quat:
    """q (x) (1, e/2), normalized: q rotated by the small body rotation e (rad).

    All NaN when that quaternion is zero or not finite (the caller checks).
    """
    qw, qx, qy, qz = q
    ex, ey, ez = 0.5 * e[0], 0.5 * e[1], 0.5 * e[2]
    mw = qw * 1.0 - qx * ex - qy * ey - qz * ez
    mx = qw * ex + qx * 1.0 + qy * ez - qz * ey
    my = qw * ey - qx * ez + qy * 1.0 + qz * ex
    mz = qw * ez + qx * ey - qy * ex + qz * 1.0
    n = math.sqrt(mw * mw + mx * mx + my * my + mz * mz)
    if not (n > 0.0 and math.isfinite(n)):
        return (math.nan, math.nan, math.nan, math.nan)
    return (mw / n, mx / n, my / n, mz / n)


def noisy_attitude(q: Quat, noise: GaussianNoise) -> Quat:
    """q rotated by a small random body rotation (per-axis std ``noise.sigma``, rad)."""
    if noise.sigma <= 0.0:
        return q
    out = perturbed_attitude((float(q[0]), float(q[1]), float(q[2]), float(q[3])), noise.draw())
    if not math.isfinite(out[0]):
        raise ValueError(f"cannot perturb attitude {q}: expected a finite, non-zero quaternion")
    return (float(out[0]), float(out[1]), float(out[2]), float(out[3]))


class TelemetrySensor:
    """Produces delayed, noisy :class:`VehicleState` samples from the true state history.

    The history is a ring of the last ``capacity`` recorded states (rows of :data:`ring`:
    t, position, velocity, attitude, body rates), enough to cover the delay at the physics
    rate the caller records at; the compiled world loop (:mod:`quadii.sim.kernel`) writes it
    directly. ``capacity`` must exceed ``delay_s`` times the recording rate plus one.
    """

    def __init__(self, params: SensingParams, rng: np.random.Generator, capacity: int = 4096) -> None:
        if capacity < 2:
            raise ValueError(f"sensor history capacity {capacity}: expected at least 2 states")
        self.params = params
        self._pos_noise = GaussianNoise(params.position_noise_m, rng)
        self._vel_noise = GaussianNoise(params.velocity_noise_mps, rng)
        self._att_noise = GaussianNoise(params.attitude_noise_rad, rng)
        self._rate_noise = GaussianNoise(params.rate_noise_radps, rng)
        #: the ring: one row per recorded state, (t, position, velocity, attitude, body rates)
        self.ring = np.zeros((capacity, 14))
        #: states recorded so far (one float64, so that the compiled loop can advance it)
        self.count = np.zeros(1)

    @property
    def noise_sources(self) -> tuple[GaussianNoise, GaussianNoise, GaussianNoise, GaussianNoise]:
        """Position, velocity, attitude and rate noise, in the order :meth:`sample` draws them."""
        return self._pos_noise, self._vel_noise, self._att_noise, self._rate_noise

    def record(self, t: float, state: RigidBodyState) -> None:
        """Store the true state at time t (s); call every physics step."""
        count = int(self.count[0])
        self.ring[count % len(self.ring)] = (t, *state.position, *state.velocity, *state.attitude,
                                             *state.body_rates)
        self.count[0] = count + 1

    def sample(self, t: float) -> VehicleState | None:
        """The measurement available at time t: the newest state at or before t - delay_s."""
        target = t - self.params.delay_s + 1e-9
        ring = self.ring
        row = newest_row(ring, int(self.count[0]), target)
        if row < 0:
            return None
        ts, px, py, pz, vx, vy, vz, qw, qx, qy, qz, ox, oy, oz = ring[row].tolist()
        return VehicleState(t=ts, position=_add((px, py, pz), self._pos_noise),
                            velocity=_add((vx, vy, vz), self._vel_noise),
                            attitude=noisy_attitude((qw, qx, qy, qz), self._att_noise),
                            body_rates=_add((ox, oy, oz), self._rate_noise))


@jitable
def newest_row(ring: F64, count: int, target: float) -> int:
    """The ring row of the newest recorded state at or before ``target`` (s), or -1."""
    cap = ring.shape[0]
    n = count if count < cap else cap               # rows held, the newest at (count - 1) % cap
    row = (count - 1) % cap if count > 0 else 0
    for _ in range(n):                              # the wanted one is near the newest
        if ring[row, 0] <= target:
            return int(row)
        row = row - 1 if row > 0 else cap - 1
    return -1


def _add(v: tuple[float, float, float], noise: GaussianNoise) -> tuple[float, float, float]:
    """v plus one noise sample (v itself when the noise is off)."""
    if noise.sigma <= 0.0:
        return v
    n = noise.draw()
    return (v[0] + n[0], v[1] + n[1], v[2] + n[2])
