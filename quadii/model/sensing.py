"""What the sensors report: noise on the true state and a measurement delay.

The ground receives position/velocity/attitude/rates with additive Gaussian
noise (standard deviations in SI units) and ``delay_s`` late. Noise comes from
an injected, seeded :class:`numpy.random.Generator`; the delay is a FIFO of
timestamped true states, so a sample is what the vehicle measured at
``t - delay_s`` (and carries that timestamp, like real telemetry).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadii.configio import ConfigNode
from quadii.model.dynamics import RigidBodyState
from quadii.rotation import quat_multiply, quat_normalize
from quadii.types import VehicleState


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

    Drawing 1024 samples at once from the injected generator is ~50x cheaper per
    sample than one ``rng.normal(size=3)`` call at 1 kHz, and just as reproducible.
    The block is kept twice, as a list (what :meth:`draw` reads) and as an array (what the
    compiled world loop of :mod:`quadii.sim.kernel` reads, advancing ``index`` itself).
    """

    __slots__ = ("_block", "_rng", "array", "index", "sigma")

    BLOCK = 1024

    def __init__(self, sigma: float, rng: np.random.Generator) -> None:
        self.sigma = sigma
        self._rng = rng
        self._block: list[list[float]] = []
        self.array = np.zeros((0, 3))
        #: samples of the current block used so far
        self.index = 0

    def refill(self) -> None:
        """A new block from the generator (what :meth:`draw` does when the block is used up)."""
        self.array = self._rng.normal(0.0, self.sigma, (self.BLOCK, 3))
        self._block = self.array.tolist()
        self.index = 0

    def draw(self) -> tuple[float, float, float]:
        if self.index >= len(self._block):
            self.refill()
        v = self._block[self.index]
        self.index += 1
        return (v[0], v[1], v[2])


def noisy_attitude(q: tuple[float, float, float, float],
                   noise: GaussianNoise) -> tuple[float, float, float, float]:
    """q rotated by a small random body rotation (per-axis std ``noise.sigma``, rad)."""
    if noise.sigma <= 0.0:
        return q
    ex, ey, ez = noise.draw()
    return quat_normalize(quat_multiply(q, (1.0, 0.5 * ex, 0.5 * ey, 0.5 * ez)))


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
        cap = len(ring)
        count = int(self.count[0])
        row = -1
        for j in range(count - 1, max(count - cap, 0) - 1, -1):   # the wanted one is near the newest
            if ring.item(j % cap, 0) <= target:
                row = j % cap
                break
        if row < 0:
            return None
        ts, px, py, pz, vx, vy, vz, qw, qx, qy, qz, ox, oy, oz = ring[row].tolist()
        return VehicleState(t=ts, position=_add((px, py, pz), self._pos_noise),
                            velocity=_add((vx, vy, vz), self._vel_noise),
                            attitude=noisy_attitude((qw, qx, qy, qz), self._att_noise),
                            body_rates=_add((ox, oy, oz), self._rate_noise))


def _add(v: tuple[float, float, float], noise: GaussianNoise) -> tuple[float, float, float]:
    """v plus one noise sample (v itself when the noise is off)."""
    if noise.sigma <= 0.0:
        return v
    n = noise.draw()
    return (v[0] + n[0], v[1] + n[1], v[2] + n[2])
