"""Nominal attitude controller, eq. (32): sliding-surface law with nominal parameters only.

The comparison law of case 2 (section V): tau_bar = tau_bar_N, no disturbance
observer, no adaptive bound.
"""

from __future__ import annotations

import math

from quadii.control.base import (
    AttitudeMeasurement,
    AttitudeReference,
    Clock,
    Signal,
    TorqueCommand,
)
from quadii.control.do_attitude import NominalModelTerms, reject_attitude_inputs, sliding_terms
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
        return TorqueCommand(self.tau_bar(t, measurement.euler, measurement.body_rates,
                                          measurement.rotor_rate_sum, reference.euler,
                                          reference.body_rates, reference.body_accel))

    def tau_bar(self, t: float, euler: Vec3, body_rates: Vec3, omega_r: float, euler_d: Vec3,
                rates_d: Vec3, accel_d: Vec3) -> Vec3:
        """:meth:`update` on plain values (what the onboard loop calls), rad^2/s^2.

        Args as :meth:`quadii.control.do_attitude.DOAttitudeController.tau_bar`.
        """
        if not math.isfinite(sum(euler) + sum(body_rates) + omega_r + sum(euler_d) + sum(rates_d)
                             + sum(accel_d)):
            reject_attitude_inputs(euler, body_rates, omega_r, euler_d, rates_d, accel_d)
        self._clock.advance(t)
        g = self.gains
        e_omega, T_e, s = sliding_terms(g.Lambda, euler, body_rates, euler_d, rates_d)
        tau = self._model.nominal_torque(g.k_s, g.Lambda, s, T_e, body_rates, omega_r, accel_d)
        self._last_s, self._last_e_omega, self._last_tau = s, e_omega, tau
        return tau

    def internals(self) -> dict[str, Signal]:
        """s, e_omega, tau_bar (last update; empty before the first)."""
        if self._last_tau is None:
            return {}
        return {"s": self._last_s, "e_omega": self._last_e_omega, "tau_bar": self._last_tau}
