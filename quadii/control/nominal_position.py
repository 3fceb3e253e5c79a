"""Nominal position controller of eq. (47): PID with gravity and acceleration feed-forward.

    u_N = (m_N / b_N) (-k_P e_P - k_I e_I - k_D e_D + G + xi_ddot_d)          (47)

The paper's comparison law of case 2: the same gains as the I&I law, nominal
parameters, no adaptation. Same |e_I| limit as the I&I law.
"""

from __future__ import annotations

from quadii.control.base import Clock, PositionCommand, Signal, require_finite
from quadii.control.gains import PositionGains
from quadii.model.params import VehicleParams
from quadii.types import ReferenceSample, Vec3, VehicleState


class NominalPositionController:
    """Eq. (47) with nominal parameters ``nominal`` and gains ``gains`` (only k_P, k_I, k_D used)."""

    name = "nominal"

    def __init__(self, nominal: VehicleParams, gains: PositionGains) -> None:
        self.nominal = nominal
        self.gains = gains
        self._mb = nominal.mass_over_thrust
        self._G = (0.0, 0.0, nominal.gravity_mps2)
        self.reset()

    def reset(self) -> None:
        self._clock = Clock()
        self.e_I = [0.0, 0.0, 0.0]
        self._last: dict[str, Signal] = {}

    def update(self, t: float, measurement: VehicleState, reference: ReferenceSample,
               adapt: bool = True) -> PositionCommand:
        """u_N of eq. (47), world ENU, rad^2/s^2, for the state measured at vehicle time t (s).

        ``adapt`` is accepted for the I&I law's interface; eq. (47) has nothing to adapt.
        """
        require_finite("position measurement", measurement.position, measurement.velocity)
        require_finite("reference", reference.position, reference.velocity, reference.acceleration)
        dt = self._clock.advance(t)
        g = self.gains
        e_P = [measurement.position[i] - reference.position[i] for i in range(3)]
        e_D = [measurement.velocity[i] - reference.velocity[i] for i in range(3)]
        if dt > 0.0:
            lim = g.integral_limit_m_s
            self.e_I = [min(max(self.e_I[i] + dt * e_P[i], -lim[i]), lim[i]) for i in range(3)]
        r = [-g.k_P[i] * e_P[i] - g.k_I[i] * self.e_I[i] - g.k_D[i] * e_D[i] + self._G[i]
             + reference.acceleration[i] for i in range(3)]
        u: Vec3 = (self._mb * r[0], self._mb * r[1], self._mb * r[2])
        self._last = {"e_I": tuple(self.e_I), "e_P": tuple(e_P), "e_D": tuple(e_D),
                      "r": tuple(r), "mb_estimate": self._mb, "u": u}
        return PositionCommand(u=u, mb_estimate=self._mb)

    def internals(self) -> dict[str, Signal]:
        """e_I, e_P, e_D, r, mb_estimate (the nominal m_N/b_N), u (last update)."""
        return dict(self._last)
