"""The whole closed loop in one process, without MAVLink: world, onboard loop, ground loop.

Per physics step (1/physics_hz):

1. every ``position_every`` steps, the ground loop takes the newest telemetry
   sample that has arrived (noisy, ``sensing.delay_s`` old plus the jitter of
   ``latency.jitter_s``, stamped with its vehicle time), rolls it forward with the
   state predictor to when its setpoint will act (:mod:`quadii.control.predictor`;
   the sample's age is known exactly here and the uplink estimate is the scenario's
   ``latency.uplink_s``), samples the trajectory at that time, runs the position law
   and eq. (13), and sends the setpoint to the onboard loop, where it arrives
   ``latency.uplink_s`` (plus jitter) later, in arrival order;
2. every ``attitude_every`` steps, the onboard loop turns the setpoint and its
   attitude estimate into rotor-speed commands;
3. the world integrates the rigid body (RK4) under the disturbances.

The loop is deterministic for a given scenario and seed. It is the reference
the MAVLink closed loop is compared with.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from quadii.control.factory import PositionController
from quadii.ground.control_step import ControlStep
from quadii.model.dynamics import RigidBodyState
from quadii.sim.scenario import Scenario
from quadii.sim.world import SimulatedWorld
from quadii.types import ZERO3, AttitudeThrustSetpoint, ReferenceSample, VehicleState

#: A flight counts as diverged past these (position error m, tilt rad).
DIVERGED_POSITION_ERROR_M = 5.0
DIVERGED_TILT_RAD = math.radians(80.0)
_COS_DIVERGED_TILT = math.cos(DIVERGED_TILT_RAD)


@dataclass
class Trace:
    """Time series at the ground-loop rate (arrays from :meth:`arrays`).

    Attitudes are kept as quaternions and turned into Euler angles (Z-Y-X, rad) once, vectorized,
    in :meth:`arrays`: ``euler`` (true) and ``euler_d`` (the setpoint's).
    """

    t: list[float] = field(default_factory=list)
    position: list[tuple[float, float, float]] = field(default_factory=list)
    reference: list[tuple[float, float, float]] = field(default_factory=list)
    attitude: list[tuple[float, float, float, float]] = field(default_factory=list)
    attitude_d: list[tuple[float, float, float, float]] = field(default_factory=list)
    mb_estimate: list[float] = field(default_factory=list)
    thrust: list[float] = field(default_factory=list)
    D_hat: list[tuple[float, ...]] = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        out = {k: np.asarray(v, dtype=float) for k, v in self.__dict__.items()}
        out["euler"] = _euler(out.pop("attitude"))
        out["euler_d"] = _euler(out.pop("attitude_d"))
        return out


def _euler(q: np.ndarray) -> np.ndarray:
    """Z-Y-X Euler angles (phi, theta, psi), rad, of an (N, 4) array of (w, x, y, z) quaternions."""
    if q.size == 0:
        return np.zeros((0, 3))
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.column_stack((np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
                            np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0)),
                            np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))))


@dataclass(frozen=True)
class SimResult:
    """Scores of one run. Errors are true position minus reference, world ENU, m."""

    rms_error_m: tuple[float, float, float]
    max_error_m: tuple[float, float, float]
    mb_estimate: float
    mb_true: float
    sim_seconds: float
    wall_seconds: float
    diverged: bool
    diverged_reason: str
    trace: dict[str, np.ndarray]

    @property
    def realtime_factor(self) -> float:
        return self.sim_seconds / self.wall_seconds if self.wall_seconds > 0 else math.inf

    def summary(self) -> dict[str, object]:
        """The ``--json`` keys of ``quadii simulate``."""
        return {
            "rms_error_m": list(self.rms_error_m),
            "max_error_m": list(self.max_error_m),
            "mb_estimate": self.mb_estimate,
            "mb_true": self.mb_true,
            "mb_error_ratio": self.mb_estimate / self.mb_true - 1.0,
            "sim_seconds": self.sim_seconds,
            "wall_seconds": self.wall_seconds,
            "realtime_factor": self.realtime_factor,
            "diverged": self.diverged,
            "diverged_reason": self.diverged_reason,
        }


class ClosedLoopSim:
    """One scenario's closed loop. ``run()`` returns a :class:`SimResult`.

    ``ready=False``: the world's compiled stepper is resolved at its first advance, not now
    (for worlds the batched sweep advances itself: :mod:`quadii.sweep.engine`).
    """

    def __init__(self, scenario: Scenario, *, ready: bool = True) -> None:
        self.scenario = scenario
        c = scenario.controller
        self.world = SimulatedWorld(scenario, ready=ready)
        self.world.motors_enabled = True    # in-process: the vehicle is armed from t = 0
        self.onboard = self.world.onboard
        # the law itself is studied here: a fault is not switched away (the score shows it)
        self.step = ControlStep(scenario.nominal, c, switch_on_fault=False)
        # take-off: the round trip the ground would measure then sets the delay-aware gains
        self.round_trip_s = scenario.sensing.delay_s + scenario.latency.uplink_s
        self.step.reset(self.round_trip_s)
        self._last_mb = math.nan
        lat = scenario.latency
        self._uplink_steps = round(lat.uplink_s * scenario.rates.physics_hz)
        self._jitter = lat.jitter_s
        self._link_rng = np.random.default_rng(scenario.seed + 2) if lat.jitter_s > 0.0 else None
        #: setpoints on their way up: (arrival physics step, send order, setpoint)
        self._uplink: list[tuple[int, int, AttitudeThrustSetpoint]] = []
        self._sent = 0
        #: downlink with jitter: per measurement step, its delivery step (drawn once, in order)
        self._arrivals: dict[int, int] = {}
        self._next_draw = 0
        self._last_delivered = -1

    @property
    def position_controller(self) -> PositionController:
        """The position law in use (it changes if the I&I law faults: see ControlStep)."""
        return self.step.controller

    def ground_step(self, meas: VehicleState) -> ReferenceSample:
        """The ground's position loop on one telemetry sample; sends the setpoint onboard.

        The sample's age is known exactly here; the uplink estimate is the scenario's
        ``latency.uplink_s``; the vehicle's landed detector is the true ground contact.
        """
        t = self.step.target_time(meas.t, self.world.t - meas.t + self.scenario.latency.uplink_s)
        ref = self.scenario.trajectory.sample(t)
        out = self.step.update(t, meas, ref, airborne=not self.world.state.on_ground)
        self._last_mb = out.command.mb_estimate
        self._send(out.setpoint)
        return ref

    def _send(self, sp: AttitudeThrustSetpoint) -> None:
        """The setpoint to the onboard loop, now or after the uplink delay (plus jitter)."""
        delay = self._uplink_steps
        if self._link_rng is not None:
            jitter = self._link_rng.uniform(-self._jitter, self._jitter)
            delay = max(0, round(delay + jitter * self.scenario.rates.physics_hz))
        if delay == 0 and not self._uplink:
            self.onboard.set_setpoint(sp)
            return
        self._uplink.append((self.world.steps + delay, self._sent, sp))
        self._sent += 1
        self._uplink.sort()

    def _advance(self, n: int) -> None:
        """n physics steps, delivering the setpoints that arrive in between at their step."""
        world = self.world
        end = world.steps + n
        while self._uplink and self._uplink[0][0] <= end:
            due, _, sp = self._uplink[0]
            if due > world.steps:
                world.advance(due - world.steps)
            self._uplink.pop(0)
            self.onboard.set_setpoint(sp)
        if end > world.steps:
            world.advance(end - world.steps)

    def _telemetry(self) -> VehicleState | None:
        """The newest telemetry sample that has reached the ground now (None: nothing new).

        Without jitter: the sensor's sample, ``sensing.delay_s`` old. With jitter: samples are
        taken every ground period and each is delivered ``delay_s`` plus a uniform draw in
        [-jitter_s, +jitter_s] later (at least 0); the newest delivered one is used, once.
        """
        world = self.world
        if self._link_rng is None:
            return world.telemetry()
        every = self.scenario.rates.position_every
        hz = self.scenario.rates.physics_hz
        delay = self.scenario.sensing.delay_s
        now = world.steps
        while self._next_draw <= now:       # draw each measurement's delivery step, in order
            j = self._link_rng.uniform(-self._jitter, self._jitter)
            self._arrivals[self._next_draw] = self._next_draw + max(0, round((delay + j) * hz))
            self._next_draw += every
        newest = -1
        for m, due in self._arrivals.items():
            if due <= now and m > newest:
                newest = m
        for m in [m for m in self._arrivals if m <= newest]:
            del self._arrivals[m]
        if newest <= self._last_delivered:
            return None
        self._last_delivered = newest
        return world.sensor.sample(newest / hz + delay)

    def run(self, duration_s: float | None = None) -> SimResult:
        sc = self.scenario
        world = self.world
        duration = sc.duration_s if duration_s is None else duration_s
        n_steps = round(duration * sc.rates.physics_hz)
        pos_every = sc.rates.position_every
        trace = Trace()
        diverged, reason = False, ""
        wall0 = time.perf_counter()
        for k in range(0, n_steps, pos_every):
            # a ground tick, then the physics steps up to the next one
            meas = self._telemetry()
            t_now = world.t
            ref_now: ReferenceSample | None = None
            if meas is not None:
                ref = self.ground_step(meas)
                if ref.t == t_now:      # undelayed (or exactly predicted) time: the same reference
                    ref_now = ref
            if ref_now is None:         # the reference at the true time, for the score
                ref_now = sc.trajectory.sample(t_now)
            self._record(trace, world.state, ref_now)
            reason = self._divergence(world.state, ref_now)
            if reason:
                diverged = True
                break
            if self._uplink or self._link_rng is not None:
                self._advance(min(pos_every, n_steps - k))
            else:
                world.advance(min(pos_every, n_steps - k))
        wall = time.perf_counter() - wall0
        return self._score(trace, world.t, wall, diverged, reason)

    def _record(self, trace: Trace, state: RigidBodyState, ref_now: ReferenceSample) -> None:
        """Store the TRUE state at time t against the reference at t (scores are honest about delay)."""
        t = ref_now.t
        sp = self.onboard.setpoint
        trace.t.append(t)
        trace.position.append(state.position)
        trace.reference.append(ref_now.position)
        trace.attitude.append(state.attitude)
        trace.attitude_d.append(sp.attitude if sp else (1.0, 0.0, 0.0, 0.0))
        trace.mb_estimate.append(self._last_mb)
        trace.thrust.append(sp.thrust if sp else 0.0)
        trace.D_hat.append(getattr(self.onboard.controller, "D_hat", ZERO3))   # none for eq. (32)

    def _divergence(self, state: RigidBodyState, ref_now: ReferenceSample) -> str:
        t = ref_now.t
        if not state.is_finite():
            return divergence_message("non-finite", t)
        err = math.dist(state.position, ref_now.position)
        if err > DIVERGED_POSITION_ERROR_M:
            return divergence_message("position", t, err)
        _, x, y, _ = state.attitude
        cos_tilt = 1.0 - 2.0 * (x * x + y * y)          # R33: the body z axis against vertical
        if cos_tilt < _COS_DIVERGED_TILT:
            return divergence_message("tilt", t, math.degrees(math.acos(max(-1.0, cos_tilt))))
        return ""

    def _score(self, trace: Trace, sim_seconds: float, wall: float, diverged: bool,
               reason: str) -> SimResult:
        arrays = trace.arrays()
        t = arrays["t"]
        mb_true = self.scenario.true.mass_over_thrust
        mb_series = arrays["mb_estimate"]
        mb_final = float(mb_series[-1]) if mb_series.size else math.nan
        mask = t >= self.scenario.score_after_s
        if t.size == 0 or not mask.any():
            nan3 = (math.nan, math.nan, math.nan)
            return SimResult(nan3, nan3, mb_final, mb_true, sim_seconds, wall, diverged, reason, arrays)
        err = arrays["position"][mask] - arrays["reference"][mask]
        rms = np.sqrt(np.mean(err**2, axis=0))
        mx = np.max(np.abs(err), axis=0)
        return SimResult(
            rms_error_m=(float(rms[0]), float(rms[1]), float(rms[2])),
            max_error_m=(float(mx[0]), float(mx[1]), float(mx[2])),
            mb_estimate=mb_final, mb_true=mb_true, sim_seconds=sim_seconds,
            wall_seconds=wall, diverged=diverged, diverged_reason=reason, trace=arrays,
        )


def divergence_message(kind: str, t: float, value: float = math.nan) -> str:
    """Why a run counts as diverged at time t (s): "non-finite", "position" (the error, m) or
    "tilt" (deg)."""
    if kind == "non-finite":
        return f"non-finite state at t = {t:.3f} s"
    if kind == "position":
        return f"position error {value:.2f} m > {DIVERGED_POSITION_ERROR_M} m at t = {t:.3f} s"
    return f"tilt {value:.0f} deg > 80 deg at t = {t:.3f} s"


def simulate(scenario: Scenario) -> SimResult:
    """Run a scenario's closed loop to its duration."""
    return ClosedLoopSim(scenario).run()
