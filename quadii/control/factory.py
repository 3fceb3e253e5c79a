"""Build the ground-side position law by name from a ControllerConfig."""

from __future__ import annotations

from typing import Protocol

from quadii.control.base import PositionCommand, Signal
from quadii.control.gains import PositionGains
from quadii.control.ii_position import IIAdaptivePositionController
from quadii.control.nominal_position import NominalPositionController
from quadii.model.params import VehicleParams
from quadii.types import ReferenceSample, VehicleState


class PositionController(Protocol):
    """A ground-side position law: the Controller interface plus the ``adapt`` switch."""

    name: str

    def reset(self) -> None: ...

    def update(self, t: float, measurement: VehicleState, reference: ReferenceSample,
               adapt: bool = True) -> PositionCommand: ...

    def internals(self) -> dict[str, Signal]: ...


def make_position_controller(law: str, nominal: VehicleParams, gains: PositionGains) -> PositionController:
    """"ii" (eqs. 17-19) or "nominal" (eq. 47), built with the nominal parameters."""
    if law == "ii":
        return IIAdaptivePositionController(nominal, gains)
    if law == "nominal":
        return NominalPositionController(nominal, gains)
    raise ValueError(f"position law {law!r}: expected 'ii' or 'nominal'")
