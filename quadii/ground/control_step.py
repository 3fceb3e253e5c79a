"""One control step of the ground's position loop, shared by ``fly``, ``replay`` and ``simulate``.

A step takes one telemetry sample (vehicle time, world ENU) and the reference at the time its
setpoint will act onboard, and returns the position command and the attitude/thrust setpoint
to send::

    step = ControlStep(nominal, controller_config)
    step.reset(round_trip_s)                          # take-off: gains for the measured round trip
    t = step.target_time(state.t, horizon_s)          # when this sample's setpoint acts (vehicle s)
    out = step.update(t, state, plan.sample(t), adapt=offboard, airborne=not landed)
    # StepOutput(command, setpoint, law, fault, predicted, adapted)

Delay (docs/latency.md): ``horizon_s`` is the delay estimator's
(:class:`quadii.ground.latency.DelayEstimator`: sample age + expected uplink);
:meth:`ControlStep.target_time` adds the onboard hold (or uses the configured fixed horizon,
or the sample's own time with the predictor off) and never goes back in time. ``update`` rolls
the sample forward to ``t`` with the state predictor (:mod:`quadii.control.predictor`: the
setpoints this step sent, the law's current m/b) and runs the law there; the setpoint it
returns is recorded as acting from ``t`` minus the hold. ``t`` is all a replay needs (it is
the logged reference's time): same inputs, same outputs.

What the step owns, so that the three users cannot drift apart (replay is bit-identical only if
the flight and the replay make the same decisions in the same order):

* the position law (I&I of eqs. 14-19, or the nominal eq. 47) and the mapper of eq. (13);
* the take-off reset (:meth:`ControlStep.reset`: estimates, e_I, the mapper's filters, the
  predictor's history, and the delay-aware gains of
  :func:`quadii.control.gains.delay_scaled_gains` for the round trip measured then);
* the state predictor and the adaptation freeze: the I&I estimates are frozen unless the
  caller says the vehicle follows the setpoints (``adapt``: in offboard; ``airborne``) and the
  previous setpoint was not cut by the mapper's tilt or thrust limit;
* the law-switch policy: when the I&I law faults (a ``ControlError``, or its m/b estimate
  pressed against its bounds) the step switches to eq. (47) **bumplessly** (the nominal law's
  e_I starts from the I&I's) and computes the same sample again with it. The fault's reason
  comes back in :attr:`StepOutput.fault`; what the flight does about it (go on, or land) is
  the caller's decision and does not change the law. ``switch_on_fault=False`` (``quadii
  simulate``, which studies the law itself) reports the fault and keeps the law.

No I/O, no clock of its own: time is the sample's vehicle time, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from quadii.control.base import PositionCommand
from quadii.control.factory import PositionController, make_position_controller
from quadii.control.gains import ControllerConfig, PositionGains, delay_scaled_gains
from quadii.control.ii_position import IIAdaptivePositionController
from quadii.control.nominal_position import NominalPositionController
from quadii.control.predictor import StatePredictor, target_time_after
from quadii.control.setpoint import ThrustAttitudeMapper
from quadii.errors import ControlError
from quadii.model.params import VehicleParams
from quadii.rotation import body_z_axis
from quadii.types import AttitudeThrustSetpoint, ReferenceSample, Vec3, VehicleState


@dataclass(frozen=True, slots=True)
class StepOutput:
    """What one control step produced.

    Attributes:
        command: the law's u (world ENU, rad^2/s^2) and the m/b it used.
        setpoint: the attitude (world ENU -> body FLU) and normalized thrust to send.
        law: the law that produced ``command`` ("ii" or "nominal").
        fault: why the I&I law was given up in this step ('' when it was not).
        predicted: the state the law was run on (the sample rolled forward to the step's time;
            the sample itself with the predictor off); None when not given.
        adapted: the law's estimates were updated in this step (False: frozen).
    """

    command: PositionCommand
    setpoint: AttitudeThrustSetpoint
    law: str
    fault: str = ""
    predicted: VehicleState | None = None
    adapted: bool = True


class ControlStep:
    """The position law, the mapper and the law-switch policy of one flight (see the module docstring).

    Args:
        nominal: the nominal vehicle parameters the laws are built with.
        config: the controller configuration (law, gains, setpoint limits).
        switch_on_fault: switch to eq. (47) when the I&I law faults (the flight and its replay);
            False keeps the I&I law and only reports the fault.
        freeze_on_saturation: freeze the estimates after a setpoint the mapper limited (False
            only to replay logs of versions without the freeze).
    """

    def __init__(self, nominal: VehicleParams, config: ControllerConfig, *, switch_on_fault: bool = True,
                 freeze_on_saturation: bool = True) -> None:
        self.nominal = nominal
        self.config = config
        self.switch_on_fault = switch_on_fault
        self.freeze_on_saturation = freeze_on_saturation
        #: the position gains in use (section V's, or delay-scaled at take-off)
        self.gains: PositionGains = config.position
        #: the round trip the gains were chosen for at the last take-off, s
        self.round_trip_s = 0.0
        self.controller: PositionController = make_position_controller(config.position_law, nominal,
                                                                       config.position)
        self.mapper = ThrustAttitudeMapper(nominal, config.setpoint)
        self.predictor = StatePredictor(nominal.gravity_mps2, config.predictor)
        self._initial_mb = (config.position.theta_hat_2_initial if config.position_law == "ii"
                            else nominal.mass_over_thrust)
        self._mb = self._initial_mb
        self._t_last = -math.inf

    @property
    def law(self) -> str:
        """The law in use now: "ii" or "nominal"."""
        return self.controller.name

    def reset(self, round_trip_s: float = 0.0) -> None:
        """Take-off: the law's estimates and integrals, the mapper's filters and the predictor's
        history back to their initial state; the gains for the link's round trip now, s
        (:func:`~quadii.control.gains.delay_scaled_gains`; 0: section V's)."""
        gains = delay_scaled_gains(self.config.position, round_trip_s)
        self.round_trip_s = round_trip_s
        if gains != self.gains:
            self.gains = gains
            self.controller = make_position_controller(self.controller.name, self.nominal, gains)
        else:
            self.controller.reset()
        self.mapper.reset()
        self.predictor.reset()
        self._mb = self._initial_mb if self.controller.name == self.config.position_law else \
            self.nominal.mass_over_thrust
        self._t_last = -math.inf

    def target_time(self, t_sample: float, horizon_s: float) -> float:
        """When the setpoint answering a sample taken at ``t_sample`` acts onboard, vehicle s.

        ``horizon_s``: the delay estimator's sample age + expected uplink, s. Adds the configured
        onboard hold; a fixed ``horizon_s`` in the configuration replaces the estimate; the
        sample's own time with the predictor off. Always after the previous step's time (the
        laws integrate forward only, and a log keys a step's setpoint by it: a step that would
        not move forward gets 1 us more) and never before the sample.
        """
        return self.target_time_after(t_sample, horizon_s, self._t_last)

    def target_time_after(self, t_sample: float, horizon_s: float, t_last: float) -> float:
        """:meth:`target_time` as if the previous step had been at ``t_last`` (s)."""
        p = self.config.predictor
        return target_time_after(p.enabled, p.horizon_s is not None,
                                 p.horizon_s if p.horizon_s is not None else 0.0, p.hold_s, p.max_horizon_s,
                                 t_sample, horizon_s, t_last)

    @property
    def mb(self) -> float:
        """The m/b the predictor uses now (the law's latest valid estimate), kg rad^2/(N s^2)."""
        return self._mb

    def switch_to_nominal(self) -> None:
        """Eq. (47) from now on, bumpless: its integral starts from the I&I's e_I (no-op if nominal already)."""
        old = self.controller
        if isinstance(old, NominalPositionController):
            return
        new = NominalPositionController(self.nominal, self.gains)
        if isinstance(old, IIAdaptivePositionController):
            new.e_I = list(old.e_I)
        self.controller = new

    def update(self, t: float, state: VehicleState, ref: ReferenceSample, *, adapt: bool = True,
               airborne: bool = True) -> StepOutput:
        """One sample at the step's vehicle time ``t`` (s; :meth:`target_time`, or ``state.t``).

        The sample is predicted to ``t`` (when ``t > state.t``), then the law, the fault policy
        and eq. (13) run at ``t``. ``adapt``: the vehicle follows the setpoints (offboard);
        ``airborne``: it is off the ground (the predictor does not move a grounded vehicle).

        Raises:
            ControlError: the nominal law itself rejected the input (non-finite, time going back).
        """
        predicted = state
        if t > state.t and self.config.predictor.enabled:
            try:
                predicted = self.predictor.predict(state, t, self._mb, airborne)
            except ValueError as err:
                raise ControlError(f"state predictor: {err}") from err
        m = self.mapper
        adapt = adapt and airborne and not (self.freeze_on_saturation and (m.tilt_limited or m.thrust_limited))
        fault = ""
        try:
            cmd = self.controller.update(t, predicted, ref, adapt=adapt)
            fault = _estimator_fault(self.controller)
        except ControlError as err:
            if isinstance(self.controller, NominalPositionController) or not self.switch_on_fault:
                raise
            fault = str(err)
        if fault and self.switch_on_fault:
            self.switch_to_nominal()
            cmd = self.controller.update(t, predicted, ref, adapt=adapt)
        sp = m.update(t, cmd.u, ref.yaw, ref.yaw_rate)
        p = self.config.predictor
        if p.enabled:
            # the setpoint acts from its arrival: the step's time less the hold added to it
            self.predictor.record(t - p.hold_s if p.horizon_s is None else t, _u_of(sp))
        if cmd.mb_estimate > 0.0 and math.isfinite(cmd.mb_estimate):
            self._mb = cmd.mb_estimate
        self._t_last = t
        return StepOutput(cmd, sp, self.controller.name, fault, predicted, adapt)


def _u_of(sp: AttitudeThrustSetpoint) -> Vec3:
    """The u = f_bar R_d e3 a setpoint asks for, after the mapper's limits (world ENU, rad^2/s^2)."""
    zx, zy, zz = body_z_axis(sp.attitude)
    f = sp.collective
    return (f * zx, f * zy, f * zz)


def _estimator_fault(controller: PositionController) -> str:
    """Non-empty when the I&I law had to project its m/b estimate into its bounds in its last update."""
    if isinstance(controller, IIAdaptivePositionController) and controller.projection_active:
        return controller.projection_active
    return ""
