"""The vehicle's onboard attitude loop: what the micro quadrotor's firmware runs.

Inputs: the latest offboard setpoint (attitude quaternion, body-rate
feed-forward Omega_d, normalized thrust) and the onboard attitude estimate.
Output: rotor-speed commands at the onboard rate (1 kHz by default).

Between setpoints (they arrive at 100 Hz) Theta_d is propagated with the
feed-forward, ``Theta_d_dot = T(Theta_d) Omega_d`` (erratum 8), so the attitude
reference is continuous. Omega_dot_d is taken as zero: the disturbance observer
of eq. (35) absorbs it with the rest of the lumped disturbance.

The thrust scale is the firmware's own: f_bar = thrust * 4 omega_max^2 of the
parameters the firmware was built with (the nominal vehicle).
"""

from __future__ import annotations

from math import sqrt

from quadii.control.base import AttitudeMeasurement, AttitudeReference, Controller, TorqueCommand
from quadii.control.do_attitude import DOAttitudeController
from quadii.control.gains import AttitudeGains
from quadii.control.nominal_attitude import NominalAttitudeController
from quadii.model.mixer import mix, mix_with_limits
from quadii.model.params import ROTOR_SPIN, VehicleParams
from quadii.rotation import euler_from_quat, euler_rates, wrap_pi
from quadii.types import ZERO3, AttitudeThrustSetpoint, Quat, Vec3

Rotor4 = tuple[float, float, float, float]
AttitudeController = Controller[AttitudeMeasurement, AttitudeReference, TorqueCommand]
OnboardLaw = DOAttitudeController | NominalAttitudeController


def make_attitude_controller(law: str, nominal: VehicleParams, gains: AttitudeGains) -> OnboardLaw:
    """The onboard law by name: "do" (eqs. 29-36) or "nominal" (eq. 32)."""
    if law == "do":
        return DOAttitudeController(nominal, gains)
    if law == "nominal":
        return NominalAttitudeController(nominal, gains)
    raise ValueError(f"attitude law {law!r}: expected 'do' or 'nominal'")


class OnboardAttitudeLoop:
    """Setpoint hold and propagation, attitude law, mixer. Pure: time is an argument."""

    def __init__(self, nominal: VehicleParams, gains: AttitudeGains, law: str = "do") -> None:
        self.nominal = nominal
        self.controller = make_attitude_controller(law, nominal, gains)
        self._w_min = nominal.motor.omega_min_radps ** 2
        self._w_max = nominal.motor.omega_max_radps ** 2
        self._f_full = nominal.max_collective        # normalized thrust 1.0, rad^2/s^2
        self.reset()

    @property
    def gains(self) -> AttitudeGains:
        return self.controller.gains

    def set_gains(self, gains: AttitudeGains) -> None:
        """New gains from the next step on; the law's states (D_hat, eta_hat) are kept."""
        self.controller.gains = gains

    def reset(self) -> None:
        self.controller.reset()
        self.setpoint: AttitudeThrustSetpoint | None = None
        self._theta_d: list[float] = [0.0, 0.0, 0.0]
        self._t_prop: float | None = None
        self.last_command: Rotor4 = (0.0, 0.0, 0.0, 0.0)
        self.saturated = False

    def set_setpoint(self, setpoint: AttitudeThrustSetpoint) -> None:
        """Accept a new offboard setpoint (already validated by whoever decoded it)."""
        self.setpoint = setpoint
        self._theta_d = list(euler_from_quat(setpoint.attitude))
        self._t_prop = None

    def attitude_reference(self, t: float) -> AttitudeReference | None:
        """Theta_d propagated to time t with the feed-forward Omega_d, and Omega_d."""
        sp = self.setpoint
        if sp is None:
            return None
        th = self._propagate(t, sp)
        return AttitudeReference((th[0], th[1], th[2]), sp.body_rates)

    def _propagate(self, t: float, sp: AttitudeThrustSetpoint) -> list[float]:
        """Theta_d (rad) moved to time t (s) along Theta_d_dot = T(Theta_d) Omega_d (eq. 2)."""
        th = self._theta_d
        w = sp.body_rates
        t_prop = self._t_prop
        if t_prop is not None and t > t_prop and (w[0] != 0.0 or w[1] != 0.0 or w[2] != 0.0):
            dt = t - t_prop
            d_phi, d_theta, d_psi = euler_rates(th[0], th[1], w)
            th[0] += dt * d_phi
            th[1] += dt * d_theta
            th[2] = wrap_pi(th[2] + dt * d_psi)
        self._t_prop = t
        return th

    def step(self, t: float, attitude: Quat, body_rates: Vec3, rotor_speeds: Rotor4) -> Rotor4:
        """Rotor-speed commands (rad/s) for onboard time t (s) and the onboard estimate.

        Args:
            attitude: onboard attitude estimate, body FLU -> world ENU.
            body_rates: gyro, body FLU, rad/s.
            rotor_speeds: the rotor speeds for the gyroscopic term (commanded or measured), rad/s.
        """
        sp = self.setpoint
        if sp is None:
            self.last_command = (0.0, 0.0, 0.0, 0.0)
            return self.last_command
        th = self._propagate(t, sp)
        s1, s2, s3, s4 = ROTOR_SPIN
        omega_r = s1 * rotor_speeds[0] + s2 * rotor_speeds[1] + s3 * rotor_speeds[2] + s4 * rotor_speeds[3]
        # the law on plain values (no measurement/reference tuples built at 1 kHz); Omega_dot_d = 0
        tau = self.controller.tau_bar(t, euler_from_quat(attitude), body_rates, omega_r,
                                      (th[0], th[1], th[2]), sp.body_rates, ZERO3)
        lo, hi = self._w_min, self._w_max
        w1, w2, w3, w4 = mix(sp.thrust * self._f_full, tau)
        if lo <= w1 <= hi and lo <= w2 <= hi and lo <= w3 <= hi and lo <= w4 <= hi:
            self.saturated = False      # the common case, without mix_with_limits' result tuple
        else:
            (w1, w2, w3, w4), self.saturated = mix_with_limits(sp.thrust * self._f_full, tau, lo, hi)
        self.last_command = (sqrt(w1), sqrt(w2), sqrt(w3), sqrt(w4))
        return self.last_command
