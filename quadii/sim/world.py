"""The vehicle side of every simulation: true dynamics, disturbances, sensors, onboard loop.

One :class:`SimulatedWorld` is what both the in-process closed loop
(:mod:`quadii.sim.closed_loop`) and the MAVLink loopback vehicle
(:mod:`quadii.simvehicle`) run, so the two see the same physics bit for bit.

Per physics step (1/physics_hz): every ``attitude_every`` steps the onboard loop
turns its setpoint and its (noisy) attitude estimate into rotor commands, then
the rigid body is integrated under the disturbances and the true state is
recorded for the (delayed, noisy) telemetry sensor. Simulated time is
``steps / physics_hz`` (an integer step count, so it never drifts).

The world holds the loop's state as records of named arrays (the body, the rotor command,
the onboard loop's and its law's records, the noise blocks, the sensor ring) and
:func:`quadii.sim.kernel.advance_steps` steps them in place.
"""

from __future__ import annotations

import math

import numpy as np

from quadii.errors import ControlError
from quadii.model.dynamics import (
    DRIVE,
    DynamicsConstants,
    RigidBodyState,
    body_record,
    body_snapshot,
    hover_state,
    write_body,
)
from quadii.model.sensing import GaussianNoise, TelemetrySensor
from quadii.onboard import OnboardAttitudeLoop, raise_for_onboard_status
from quadii.records import put, vector
from quadii.rotation import quat_from_euler
from quadii.sim import kernel as kn
from quadii.sim.scenario import Scenario
from quadii.types import VehicleState

#: telemetry-sensor history kept beyond the delay, physics steps (the ground samples the newest)
SENSOR_HISTORY_MARGIN_STEPS = 256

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
        body: the true state's record (quadii.model.dynamics.BODY; :attr:`state` is its snapshot).
        drive: the rotor command and disturbances of the step (quadii.model.dynamics.DRIVE).
    """

    def __init__(self, scenario: Scenario, attitude_law: str | None = None, *, ready: bool = True) -> None:
        self.scenario = scenario
        c = scenario.controller
        self.dynamics = DynamicsConstants.of(scenario.true)
        self.onboard = OnboardAttitudeLoop(scenario.nominal, c.attitude, attitude_law or c.attitude_law)
        self._rng = np.random.default_rng(scenario.seed)
        history = math.ceil(scenario.sensing.delay_s * scenario.rates.physics_hz) + SENSOR_HISTORY_MARGIN_STEPS
        self.sensor = TelemetrySensor(scenario.sensing, np.random.default_rng(scenario.seed + 1), history)
        self._att_noise = GaussianNoise(scenario.sensing.onboard_attitude_noise_rad, self._rng)
        self._rate_noise = GaussianNoise(scenario.sensing.onboard_rate_noise_radps, self._rng)
        self.dt = 1.0 / scenario.rates.physics_hz
        self.attitude_every = scenario.rates.attitude_every
        start = initial_world_state(scenario)
        self.body = body_record(start)
        self.drive = DRIVE.new()
        put(self.drive, "command", start.rotor_speeds)
        self.steps = 0
        self._disturbed = scenario.disturbance.active
        self._disturbance = scenario.disturbance.table()
        self.motors_enabled = not start.on_ground   # a vehicle that starts in the air is flying
        self.sensor.record(0.0, start)
        # the stepper compiled or loaded now, not at step 1 (``ready=False``: at the first advance,
        # for a world another loop advances: quadii.sim.batch)
        self._stepper_for: object = self.onboard.controller.constants if ready else None
        self._stepper: kn.Stepper = kn.stepper(self.records()) if ready else kn.kernel()

    @property
    def t(self) -> float:
        """Simulated time, s."""
        return self.steps * self.dt

    @property
    def state(self) -> RigidBodyState:
        """The true state now (a snapshot of :attr:`body`)."""
        return body_snapshot(self.body)

    @state.setter
    def state(self, s: RigidBodyState) -> None:
        write_body(self.body, s)

    @property
    def omega_cmd(self) -> Rotor4:
        """The rotor command held, rad/s."""
        a, b, c, d = vector(self.drive, "command")
        return (a, b, c, d)

    @property
    def onboard_noise(self) -> tuple[GaussianNoise, GaussianNoise]:
        """The onboard estimate's attitude and gyro noise, in the order the loop draws them."""
        return self._att_noise, self._rate_noise

    def telemetry(self) -> VehicleState | None:
        """What the vehicle's sensors report now (noisy, delayed, stamped with its measurement time)."""
        return self.sensor.sample(self.t)

    def step(self) -> None:
        """Advance one physics step."""
        self.advance(1)

    def records(self) -> kn.WorldRecords:
        """The world's records as :func:`quadii.sim.kernel.advance_steps` takes them (no copies)."""
        law = self.onboard.controller
        att, gyro = self._att_noise, self._rate_noise
        return kn.WorldRecords(
            self.body.data, self.drive.data, self.dynamics, self.onboard.constants, self.onboard.record.data,
            law.constants, law.state.data, self._disturbance,
            kn.Noise(att.array, att.cursor, bool(att.sigma > 0.0)),
            kn.Noise(gyro.array, gyro.cursor, bool(gyro.sigma > 0.0)),
            self.sensor.ring, self.sensor.count)

    def advance(self, n: int) -> None:
        """Advance ``n`` physics steps: the same as ``n`` calls of :meth:`step`.

        Raises:
            ControlError: the onboard law rejected its inputs (a non-finite estimate or
                setpoint, time going backwards); the steps before are kept.
            ValueError: the physics integrated to a non-finite attitude.
        """
        end = self.steps + int(n)
        every, dt, motors, disturbed = int(self.attitude_every), float(self.dt), bool(self.motors_enabled), \
            bool(self._disturbed)
        while self.steps < end:
            r = self.records()
            if r.law_constants is not self._stepper_for:
                self._stepper, self._stepper_for = kn.stepper(r), r.law_constants
            done, status = self._stepper(r, self.steps, end - self.steps, every, dt, motors, disturbed)
            self.steps += done
            if status == kn.NEED_NOISE:
                for noise in (self._att_noise, self._rate_noise):      # the order they are drawn in
                    if noise.sigma > 0.0 and noise.index >= len(noise.array):
                        noise.refill()
            elif status != kn.DONE:
                self._raise(status)

    def _raise(self, status: int) -> None:
        t = self.t
        if status == kn.BAD_ESTIMATE:
            raise ControlError(f"non-finite onboard attitude estimate at t = {t!r} s: expected a finite state")
        if status == kn.BAD_PHYSICS:
            raise ValueError(f"physics step at t = {t!r} s: the attitude integrated to a zero quaternion "
                             "(expected a finite state)")
        raise_for_onboard_status(status, t, self.onboard.controller.state)
