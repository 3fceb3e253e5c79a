"""Nominal position controller of eq. (47): PID with gravity and acceleration feed-forward.

    u_N = (m_N / b_N) (-k_P e_P - k_I e_I - k_D e_D + G + xi_ddot_d)          (47)

The paper's comparison law of case 2: the same gains as the I&I law, nominal
parameters, no adaptation. Same |e_I| limit as the I&I law.
"""

from __future__ import annotations

from quadii.control.base import Clock, PositionCommand, Signal, require_finite
from quadii.control.gains import PositionGains
from quadii.jit import jitable
from quadii.model.params import VehicleParams
from quadii.types import ReferenceSample, Vec3, VehicleState


@jitable
def nominal_axis(k_P: float, k_I: float, k_D: float, G: float, e_I_max: float, dt: float, eI: float,
                 eP: float, eD: float, ai: float) -> tuple[float, float]:
    """One axis of eq. (47): (e_I after ``dt`` s, limited to +-e_I_max; r = -k_P e_P - k_I e_I
    - k_D e_D + G + xi_ddot_d). Shared by the class and the batched sweep (:mod:`quadii.sim.batch`)."""
    if dt > 0.0:
        eI = min(max(eI + dt * eP, -e_I_max), e_I_max)
    return eI, -k_P * eP - k_I * eI - k_D * eD + G + ai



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
        r = [0.0, 0.0, 0.0]
        for i in range(3):
            self.e_I[i], r[i] = nominal_axis(g.k_P[i], g.k_I[i], g.k_D[i], self._G[i], g.integral_limit_m_s[i], dt,
                                             self.e_I[i], e_P[i], e_D[i], reference.acceleration[i])
        u: Vec3 = (self._mb * r[0], self._mb * r[1], self._mb * r[2])
        self._last = {"e_I": tuple(self.e_I), "e_P": tuple(e_P), "e_D": tuple(e_D),
                      "r": tuple(r), "mb_estimate": self._mb, "u": u}
        return PositionCommand(u=u, mb_estimate=self._mb)

    def internals(self) -> dict[str, Signal]:
        """e_I, e_P, e_D, r, mb_estimate (the nominal m_N/b_N), u (last update)."""
        return dict(self._last)
