"""What the sensors report: noise on the true state and a measurement delay.

The ground receives position/velocity/attitude/rates with additive Gaussian
noise (standard deviations in SI units) and ``delay_s`` late. Noise comes from
an injected, seeded :class:`numpy.random.Generator`; the delay is a FIFO of
timestamped true states, so a sample is what the vehicle measured at
``t - delay_s`` (and carries that timestamp, like real telemetry).
"""

from __future__ import annotations

from collections import deque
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


def noisy_attitude(q: tuple[float, float, float, float], sigma: float,
                   rng: np.random.Generator) -> tuple[float, float, float, float]:
    """q rotated by a small random body rotation with per-axis std ``sigma`` rad."""
    if sigma <= 0.0:
        return q
    ex, ey, ez = rng.normal(0.0, sigma, 3)
    dq = (1.0, 0.5 * float(ex), 0.5 * float(ey), 0.5 * float(ez))
    return quat_normalize(quat_multiply(q, dq))


class TelemetrySensor:
    """Produces delayed, noisy :class:`VehicleState` samples from the true state history."""

    def __init__(self, params: SensingParams, rng: np.random.Generator) -> None:
        self.params = params
        self._rng = rng
        self._history: deque[tuple[float, RigidBodyState]] = deque()

    def record(self, t: float, state: RigidBodyState) -> None:
        """Store the true state at time t (s); call every physics step."""
        self._history.append((t, state))
        horizon = t - self.params.delay_s - 0.05
        while len(self._history) > 2 and self._history[1][0] <= horizon:
            self._history.popleft()

    def sample(self, t: float) -> VehicleState | None:
        """The measurement available at time t: the newest state at or before t - delay_s."""
        target = t - self.params.delay_s + 1e-9
        chosen: tuple[float, RigidBodyState] | None = None
        for entry in reversed(self._history):   # the wanted sample is near the newest end
            if entry[0] <= target:
                chosen = entry
                break
        if chosen is None:
            return None
        ts, s = chosen
        p = self.params
        rng = self._rng
        pos, vel, rates = s.position, s.velocity, s.body_rates
        if p.position_noise_m > 0.0:
            n = rng.normal(0.0, p.position_noise_m, 3)
            pos = (pos[0] + float(n[0]), pos[1] + float(n[1]), pos[2] + float(n[2]))
        if p.velocity_noise_mps > 0.0:
            n = rng.normal(0.0, p.velocity_noise_mps, 3)
            vel = (vel[0] + float(n[0]), vel[1] + float(n[1]), vel[2] + float(n[2]))
        if p.rate_noise_radps > 0.0:
            n = rng.normal(0.0, p.rate_noise_radps, 3)
            rates = (rates[0] + float(n[0]), rates[1] + float(n[1]), rates[2] + float(n[2]))
        att = noisy_attitude(s.attitude, p.attitude_noise_rad, rng)
        return VehicleState(t=ts, position=pos, velocity=vel, attitude=att, body_rates=rates)
