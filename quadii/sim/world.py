"""The vehicle side of every simulation: true dynamics, disturbances, sensors, onboard loop.

One :class:`SimulatedWorld` is what both the in-process closed loop
(:mod:`quadii.sim.closed_loop`) and the MAVLink loopback vehicle
(:mod:`quadii.simvehicle`) run, so the two see the same physics bit for bit.

Per physics step (1/physics_hz): every ``attitude_every`` steps the onboard loop
turns its setpoint and its (noisy) attitude estimate into rotor commands, then
the rigid body is integrated under the disturbances and the true state is
recorded for the (delayed, noisy) telemetry sensor. Simulated time is
``steps / physics_hz`` (an integer step count, so it never drifts).
"""

from __future__ import annotations

import numpy as np

from quadii.model.dynamics import QuadrotorDynamics, RigidBodyState, hover_state
from quadii.model.sensing import GaussianNoise, TelemetrySensor, noisy_attitude
from quadii.onboard import OnboardAttitudeLoop
from quadii.rotation import quat_from_euler
from quadii.sim.scenario import Scenario
from quadii.types import VehicleState

Rotor4 = tuple[float, float, float, float]


def initial_world_state(scenario: Scenario) -> RigidBodyState:
    """At rest on the ground (rotors stopped), or hovering at the initial position."""
    init = scenario.initial
    if init.on_ground:
        return RigidBodyState(position=init.position, attitude=quat_from_euler(0.0, 0.0, init.yaw),
                              on_ground=True)
    return hover_state(scenario.true, init.position, init.yaw)


class SimulatedWorld:
    """The simulated vehicle's physics and firmware attitude loop (no protocol, no I/O).

    Attributes:
        motors_enabled: False while disarmed: the rotors get no command (stop).
        onboard: the firmware attitude loop (its setpoint is set by whoever flies it).
    """

    def __init__(self, scenario: Scenario, attitude_law: str | None = None) -> None:
        self.scenario = scenario
        c = scenario.controller
        self.dynamics = QuadrotorDynamics(scenario.true)
        self.onboard = OnboardAttitudeLoop(scenario.nominal, c.attitude, attitude_law or c.attitude_law)
        self._rng = np.random.default_rng(scenario.seed)
        self.sensor = TelemetrySensor(scenario.sensing, np.random.default_rng(scenario.seed + 1))
        self._att_noise = GaussianNoise(scenario.sensing.onboard_attitude_noise_rad, self._rng)
        self._rate_noise = GaussianNoise(scenario.sensing.onboard_rate_noise_radps, self._rng)
        self.dt = 1.0 / scenario.rates.physics_hz
        self.attitude_every = scenario.rates.attitude_every
        self.state = initial_world_state(scenario)
        self.steps = 0
        d = scenario.disturbance
        self._disturbed = bool(d.fans or d.gust_torque.terms or any(d.gust_torque.bias) or d.force.terms
                               or any(d.force.bias))
        self.motors_enabled = not self.state.on_ground   # a vehicle that starts in the air is flying
        self.omega_cmd: Rotor4 = self.state.rotor_speeds
        self.sensor.record(0.0, self.state)

    @property
    def t(self) -> float:
        """Simulated time, s."""
        return self.steps * self.dt

    def telemetry(self) -> VehicleState | None:
        """What the vehicle's sensors report now (noisy, delayed, stamped with its measurement time)."""
        return self.sensor.sample(self.t)

    def step(self) -> None:
        """Advance one physics step."""
        self.advance(1)

    def advance(self, n: int) -> None:
        """Advance ``n`` physics steps: the same as ``n`` calls of :meth:`step`.

        The loop's attribute lookups are done once per call rather than once per step (the
        in-process closed loop runs the 10 steps between ground ticks in one call). Nothing
        outside the world may change it in between, so the locals stay valid; on an exception
        (a ControlError of the attitude law) the completed steps are kept.
        """
        dt = self.dt
        every = self.attitude_every
        onboard_step = self.onboard.step
        physics_step = self.dynamics.step
        record = self.sensor.record
        evaluate = self.scenario.disturbance.evaluate if self._disturbed else None
        motors = self.motors_enabled
        # the onboard estimate's noise sources (None when off); drawn attitude first, then gyro
        att_noise = self._att_noise if self._att_noise.sigma > 0.0 else None
        gyro_noise = self._rate_noise.draw if self._rate_noise.sigma > 0.0 else None
        state, steps, cmd = self.state, self.steps, self.omega_cmd
        try:
            for k in range(steps, steps + n):
                if k % every == 0:
                    if motors:
                        att, rates = state.attitude, state.body_rates
                        if att_noise is not None:
                            att = noisy_attitude(att, att_noise)
                        if gyro_noise is not None:
                            g = gyro_noise()
                            rates = (rates[0] + g[0], rates[1] + g[1], rates[2] + g[2])
                        cmd = onboard_step(k * dt, att, rates, cmd)
                    else:
                        cmd = (0.0, 0.0, 0.0, 0.0)
                if evaluate is not None:
                    torque, force = evaluate(k * dt)
                    state = physics_step(state, cmd, dt, torque, force)
                else:
                    state = physics_step(state, cmd, dt)
                steps = k + 1
                record(steps * dt, state)
        finally:
            self.state, self.steps, self.omega_cmd = state, steps, cmd
