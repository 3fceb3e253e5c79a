"""Nominal attitude controller, eq. (32): sliding-surface law with nominal parameters only.

The comparison law of case 2 (section V): tau_bar = tau_bar_N, no disturbance
observer, no adaptive bound.
"""

from __future__ import annotations

from quadii.control.base import (
    AttitudeMeasurement,
    AttitudeReference,
    Clock,
    Signal,
    TorqueCommand,
)
from quadii.control.do_attitude import NominalModelTerms, check_attitude_inputs, sliding_terms
from quadii.control.gains import AttitudeGains
from quadii.model.params import VehicleParams
from quadii.types import Vec3


class NominalAttitudeController:
    """tau_bar_N of eq. (32) with the nominal parameters and the gains Lambda, k_s."""

    name = "nominal"

    def __init__(self, nominal: VehicleParams, gains: AttitudeGains) -> None:
        self.nominal = nominal
        self.gains = gains
        self._model = NominalModelTerms(nominal)
        self.reset()

    def reset(self) -> None:
        self._clock = Clock()
        self._last_s: Vec3 = (0.0, 0.0, 0.0)
        self._last_e_omega: Vec3 = (0.0, 0.0, 0.0)
        self._last_tau: Vec3 | None = None

    def update(
        self, t: float, measurement: AttitudeMeasurement, reference: AttitudeReference
    ) -> TorqueCommand:
        """tau_bar (rad^2/s^2) for the attitude measured at vehicle time t (s)."""
        check_attitude_inputs(measurement, reference)
        self._clock.advance(t)
        g = self.gains
        e_omega, T_e, s = sliding_terms(g.Lambda, measurement, reference)
        tau = self._model.nominal_torque(g.k_s, g.Lambda, s, T_e, measurement.body_rates,
                                         measurement.rotor_rate_sum, reference.body_accel)
        self._last_s, self._last_e_omega, self._last_tau = s, e_omega, tau
        return TorqueCommand(tau)

    def internals(self) -> dict[str, Signal]:
        """s, e_omega, tau_bar (last update; empty before the first)."""
        if self._last_tau is None:
            return {}
        return {"s": self._last_s, "e_omega": self._last_e_omega, "tau_bar": self._last_tau}
