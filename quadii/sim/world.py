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

import math

import numpy as np

from quadii.control.do_attitude import DOAttitudeController
from quadii.control.nominal_attitude import NominalAttitudeController
from quadii.model.disturbances import DisturbanceModel, SumOfSinusoids
from quadii.model.dynamics import QuadrotorDynamics, RigidBodyState, hover_state
from quadii.model.params import VehicleParams
from quadii.model.sensing import GaussianNoise, TelemetrySensor, noisy_attitude
from quadii.onboard import OnboardAttitudeLoop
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
    """

    def __init__(self, scenario: Scenario, attitude_law: str | None = None) -> None:
        self.scenario = scenario
        c = scenario.controller
        self.dynamics = QuadrotorDynamics(scenario.true)
        self.onboard = OnboardAttitudeLoop(scenario.nominal, c.attitude, attitude_law or c.attitude_law)
        self._rng = np.random.default_rng(scenario.seed)
        history = math.ceil(scenario.sensing.delay_s * scenario.rates.physics_hz) + SENSOR_HISTORY_MARGIN_STEPS
        self.sensor = TelemetrySensor(scenario.sensing, np.random.default_rng(scenario.seed + 1), history)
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
        self._kernel = kn.kernel()
        if self._kernel is not None:
            self._fast = _KernelArrays(self)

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

        Runs the compiled loop of :mod:`quadii.sim.kernel` when numba is there (bit for bit the
        same arithmetic), else :meth:`advance_python`. A step the compiled loop hands back (a
        noise block to refill from the generator, or an input the Python code rejects) runs
        in Python, so errors and random streams are the same on both paths.
        """
        kernel = self._kernel
        if kernel is None:
            self.advance_python(n)
            return
        end = self.steps + n
        fast = self._fast
        while self.steps < end:
            fast.load(self)
            done, status = kernel(self.steps, end - self.steps, self.attitude_every, self.dt,
                                  self.motors_enabled, self._disturbed, fast.st, fast.consts,
                                  self._att_noise.array, self._rate_noise.array, self.sensor.ring,
                                  self.sensor.count)
            fast.store(self, done)
            if status != kn.DONE:
                self.advance_python(1)

    def advance_python(self, n: int) -> None:
        """:meth:`advance` in plain Python (the reference the compiled loop is tested against).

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


class _KernelArrays:
    """The world's state as the flat arrays of :mod:`quadii.sim.kernel`, loaded and stored per call.

    Constants (dynamics, disturbances; the law's gains when they change) are built once; the
    rigid-body state, the rotor command, the onboard loop's setpoint state, the attitude law's
    state and the noise indices are copied into ``st`` before every compiled call (one list,
    one assignment) and back after it, so the Python objects stay the truth that the rest of
    the simulator (the autopilot, telemetry, parameter protocol, tests) reads and writes.
    """

    def __init__(self, world: SimulatedWorld) -> None:
        dist = _disturbance_array(world.scenario.disturbance)
        self.consts = np.zeros(kn.C_DIST + len(dist))
        self.consts[kn.C_DYN:kn.C_DYN + kn.D_SIZE] = _dynamics_constants(world.scenario.true, world.dt)
        self.consts[kn.C_DIST:] = dist
        self.st = np.zeros(kn.S_SIZE)
        self._gains_of: tuple[object, ...] = ()       # what the law's constants in consts are of
        onboard = world.onboard
        self._limits = (onboard._f_full, onboard._w_min, onboard._w_max)

    def load(self, world: SimulatedWorld) -> None:
        """Copy the world's Python-side state into ``st``."""
        s = world.state
        onboard = world.onboard
        sp = onboard.setpoint
        law = onboard.controller
        t_prop, t_prev = onboard._t_prop, law._clock.t_prev
        att, gyro = world._att_noise, world._rate_noise
        vals: list[float] = [*s.position, *s.velocity, *s.attitude, *s.body_rates, *s.rotor_speeds,
                             1.0 if s.on_ground else 0.0, *world.omega_cmd]
        if sp is None:
            vals += (0.0, 0.0, 0.0, 0.0, 0.0)
        else:
            vals += (1.0, sp.thrust, *sp.body_rates)
        vals += (*onboard._theta_d, math.nan if t_prop is None else t_prop, *self._limits,
                 1.0 if onboard.saturated else 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        if isinstance(law, DOAttitudeController):
            p = law.p
            vals += (kn.LAW_DO, 0.0, 0.0, 0.0, 0.0) if p is None else (kn.LAW_DO, 1.0, *p)
            vals += (*law.eta_hat, *law.D_hat)
            gains_of: tuple[object, ...] = (law._k,)
        else:
            vals += (kn.LAW_NOMINAL, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            gains_of = (law.gains, law._model)
        vals += (math.nan if t_prev is None else t_prev, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                 att.index, gyro.index, 1.0 if att.sigma > 0.0 else 0.0, 1.0 if gyro.sigma > 0.0 else 0.0)
        self.st[:kn.S_SCRATCH] = vals
        if gains_of != self._gains_of:
            self.consts[kn.C_GAINS:kn.C_GAINS + 30] = _law_constants(law)
            self._gains_of = gains_of

    def store(self, world: SimulatedWorld, done: int) -> None:
        """Copy ``st`` back into the world's Python-side state after ``done`` steps."""
        if done == 0:
            return
        v = self.st[:kn.S_SCRATCH].tolist()
        b, c, o, a, nz = kn.S_BODY, kn.S_CMD, kn.S_ONB, kn.S_LAW, kn.S_NOISE
        world.state = RigidBodyState._make((
            (v[b], v[b + 1], v[b + 2]), (v[b + 3], v[b + 4], v[b + 5]),
            (v[b + 6], v[b + 7], v[b + 8], v[b + 9]), (v[b + 10], v[b + 11], v[b + 12]),
            (v[b + 13], v[b + 14], v[b + 15], v[b + 16]), v[b + kn.B_ON_GROUND] != 0.0))
        world.steps += done
        world.omega_cmd = (v[c], v[c + 1], v[c + 2], v[c + 3])
        world._att_noise.index = int(v[nz + kn.N_ATT_I])
        world._rate_noise.index = int(v[nz + kn.N_GYRO_I])
        if v[o + kn.O_RAN] != 0.0:
            onboard = world.onboard
            t_prop = v[o + kn.O_T_PROP]
            onboard._theta_d[:] = v[o + kn.O_TH0:o + kn.O_TH0 + 3]
            onboard._t_prop = None if math.isnan(t_prop) else t_prop
            onboard.last_command = (v[o + kn.O_CMD], v[o + kn.O_CMD + 1], v[o + kn.O_CMD + 2],
                                    v[o + kn.O_CMD + 3])
            onboard.saturated = v[o + kn.O_SATURATED] != 0.0
        if v[a + kn.L_RAN] != 0.0:
            law = world.onboard.controller
            law._clock.t_prev = v[a + kn.L_T_PREV]
            last_s = (v[a + kn.L_LAST_S], v[a + kn.L_LAST_S + 1], v[a + kn.L_LAST_S + 2])
            last_e = (v[a + kn.L_LAST_E], v[a + kn.L_LAST_E + 1], v[a + kn.L_LAST_E + 2])
            tau = (v[a + kn.L_LAST_TAU], v[a + kn.L_LAST_TAU + 1], v[a + kn.L_LAST_TAU + 2])
            if isinstance(law, DOAttitudeController):
                law.p = (v[a + kn.L_P], v[a + kn.L_P + 1], v[a + kn.L_P + 2])
                law.eta_hat = (v[a + kn.L_ETA], v[a + kn.L_ETA + 1], v[a + kn.L_ETA + 2])
                law.D_hat = (v[a + kn.L_D], v[a + kn.L_D + 1], v[a + kn.L_D + 2])
                law._last = (last_s, last_e, tau)
            else:
                law._last_s, law._last_e_omega, law._last_tau = last_s, last_e, tau


def _law_constants(law: DOAttitudeController | NominalAttitudeController) -> tuple[float, ...]:
    """The 30 constants of eqs. (29)-(36) in the order of ``DOAttitudeController._k``."""
    if isinstance(law, DOAttitudeController):
        return law._k
    g, m = law.gains, law._model
    return (*g.Lambda, *g.k_s, *g.l_Omega, *g.gamma_eta, *g.sigma_eta, 1.0 / g.epsilon,
            g.eta_max, g.disturbance_max, *m.A1, *m.A2, *m.A3, *m.B)


def _dynamics_constants(true: VehicleParams, dt: float) -> np.ndarray:
    """QuadrotorDynamics' constants in the layout of :mod:`quadii.sim.kernel` (``dyn``)."""
    d = QuadrotorDynamics(true)
    tm = d._tm
    e_half = math.exp(-0.5 * dt / tm) if tm > 0.0 else 1.0      # what QuadrotorDynamics.step caches
    b, inv_m, k, cd, jr, s1, s2, s3, s4, ijx, ijy, ijz = d._rotor_k
    out = np.zeros(kn.D_SIZE)
    out[:] = (tm, d._wmin, d._wmax, e_half, b, inv_m, k, cd, jr, s1, s2, s3, s4, ijx, ijy, ijz, *d._k)
    return out


def _sinusoid_rows(s: SumOfSinusoids) -> tuple[tuple[float, float, float], list[float]]:
    """(bias as evaluate() uses it, the terms' (axis, amplitude, omega, phase) rows)."""
    bias = s.bias if s.terms or any(s.bias) else (0.0, 0.0, 0.0)
    rows = [v for t in s.terms for v in (float(t.axis), t.amplitude, t.omega_radps, t.phase_rad)]
    return (bias[0], bias[1], bias[2]), rows


def _disturbance_array(d: DisturbanceModel) -> np.ndarray:
    """DisturbanceModel in the layout of :func:`quadii.sim.kernel._disturbance` (``dist``)."""
    tq_bias, tq_rows = _sinusoid_rows(d.gust_torque)
    fo_bias, fo_rows = _sinusoid_rows(d.force)
    fans = [v for f in d.fans for v in (f.t_on_s, f.t_off_s, *f.torque_nm, *f.force_n)]
    return np.array([len(d.gust_torque.terms), len(d.force.terms), len(d.fans), *tq_bias, *fo_bias,
                     *tq_rows, *fo_rows, *fans], dtype=float)
