"""One control step of the ground's position loop, shared by ``fly``, ``replay`` and ``simulate``.

A step takes one telemetry sample (vehicle time, world ENU) and the reference at that time and
returns the position command and the attitude/thrust setpoint to send::

    step = ControlStep(nominal, controller_config)
    out = step.update(t, state, ref)        # StepOutput(command, setpoint, law, fault)

What the step owns, so that the three users cannot drift apart (replay is bit-identical only if
the flight and the replay make the same decisions in the same order):

* the position law (I&I of eqs. 14-19, or the nominal eq. 47) and the mapper of eq. (13);
* the take-off reset (:meth:`ControlStep.reset`: estimates, e_I and the mapper's filters);
* the law-switch policy: when the I&I law faults (a ``ControlError``, or its m/b estimate
  pressed against its bounds) the step switches to eq. (47) **bumplessly** (the nominal law's
  e_I starts from the I&I's) and computes the same sample again with it. The fault's reason
  comes back in :attr:`StepOutput.fault`; what the flight does about it (go on, or land) is
  the caller's decision and does not change the law. ``switch_on_fault=False`` (``quadii
  simulate``, which studies the law itself) reports the fault and keeps the law.

No I/O, no clock of its own: time is the sample's vehicle time, s.
"""

from __future__ import annotations

from dataclasses import dataclass

from quadii.control.base import PositionCommand
from quadii.control.factory import PositionController, make_position_controller
from quadii.control.gains import ControllerConfig
from quadii.control.ii_position import IIAdaptivePositionController
from quadii.control.nominal_position import NominalPositionController
from quadii.control.setpoint import ThrustAttitudeMapper
from quadii.errors import ControlError
from quadii.model.params import VehicleParams
from quadii.types import AttitudeThrustSetpoint, ReferenceSample, VehicleState


@dataclass(frozen=True, slots=True)
class StepOutput:
    """What one control step produced.

    Attributes:
        command: the law's u (world ENU, rad^2/s^2) and the m/b it used.
        setpoint: the attitude (world ENU -> body FLU) and normalized thrust to send.
        law: the law that produced ``command`` ("ii" or "nominal").
        fault: why the I&I law was given up in this step ('' when it was not).
    """

    command: PositionCommand
    setpoint: AttitudeThrustSetpoint
    law: str
    fault: str = ""


class ControlStep:
    """The position law, the mapper and the law-switch policy of one flight (see the module docstring).

    Args:
        nominal: the nominal vehicle parameters the laws are built with.
        config: the controller configuration (law, gains, setpoint limits).
        switch_on_fault: switch to eq. (47) when the I&I law faults (the flight and its replay);
            False keeps the I&I law and only reports the fault.
    """

    def __init__(self, nominal: VehicleParams, config: ControllerConfig, *, switch_on_fault: bool = True) -> None:
        self.nominal = nominal
        self.config = config
        self.switch_on_fault = switch_on_fault
        self.controller: PositionController = make_position_controller(config.position_law, nominal,
                                                                       config.position)
        self.mapper = ThrustAttitudeMapper(nominal, config.setpoint)

    @property
    def law(self) -> str:
        """The law in use now: "ii" or "nominal"."""
        return self.controller.name

    def reset(self) -> None:
        """Take-off: the law's estimates and integrals and the mapper's filters back to their initial state."""
        self.controller.reset()
        self.mapper.reset()

    def switch_to_nominal(self) -> None:
        """Eq. (47) from now on, bumpless: its integral starts from the I&I's e_I (no-op if nominal already)."""
        old = self.controller
        if isinstance(old, NominalPositionController):
            return
        new = NominalPositionController(self.nominal, self.config.position)
        if isinstance(old, IIAdaptivePositionController):
            new.e_I = list(old.e_I)
        self.controller = new

    def update(self, t: float, state: VehicleState, ref: ReferenceSample) -> StepOutput:
        """One sample at vehicle time ``t`` (s): the law, the fault policy, then eq. (13).

        Raises:
            ControlError: the nominal law itself rejected the input (non-finite, time going back).
        """
        fault = ""
        try:
            cmd = self.controller.update(t, state, ref)
            fault = _estimator_fault(self.controller)
        except ControlError as err:
            if isinstance(self.controller, NominalPositionController) or not self.switch_on_fault:
                raise
            fault = str(err)
        if fault and self.switch_on_fault:
            self.switch_to_nominal()
            cmd = self.controller.update(t, state, ref)
        sp = self.mapper.update(t, cmd.u, ref.yaw, ref.yaw_rate)
        return StepOutput(cmd, sp, self.controller.name, fault)


def _estimator_fault(controller: PositionController) -> str:
    """Non-empty when the I&I law had to project its m/b estimate into its bounds in its last update."""
    if isinstance(controller, IIAdaptivePositionController) and controller.projection_active:
        return controller.projection_active
    return ""
