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

:func:`onboard_update` is the loop's step over its :data:`ONBOARD` record and the law's
:data:`~quadii.control.attitude_law.LAW_STATE` record (:mod:`quadii.records`), compiled into the simulated world's loop
(:mod:`quadii.jit`); :class:`OnboardAttitudeLoop` holds those records and steps them.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from quadii.control.attitude_law import LAW_PX4, OK, LawConstants, R, raise_for_status
from quadii.control.base import AttitudeReference
from quadii.control.do_attitude import DOAttitudeController, law_update
from quadii.control.gains import AttitudeGains
from quadii.control.nominal_attitude import NominalAttitudeController
from quadii.control.px4_attitude import Px4AttitudeController, px4_update, saturation_flags
from quadii.errors import ControlError
from quadii.jit import jit
from quadii.model.mixer import fit_to_limits, mix
from quadii.model.params import ROTOR_SPIN, VehicleParams
from quadii.records import Rec, RecordSpec, field, put, vector
from quadii.rotation import euler_from_quat, euler_from_quat_jit, euler_rates_jit, wrap_pi_jit
from quadii.types import AttitudeThrustSetpoint, Quat, Vec3

Rotor4 = tuple[float, float, float, float]
OnboardLaw = DOAttitudeController | NominalAttitudeController | Px4AttitudeController

#: statuses of :func:`onboard_step` beyond the law's (quadii.control.attitude_law)
BAD_REFERENCE, BAD_OUTPUT = 4, 5

ATTITUDE_LAWS: dict[str, type[OnboardLaw]] = {
    "do": DOAttitudeController, "nominal": NominalAttitudeController, "px4": Px4AttitudeController}


def make_attitude_controller(law: str, nominal: VehicleParams, gains: AttitudeGains) -> OnboardLaw:
    """The onboard law by name: "do" (eqs. 29-36), "nominal" (eq. 32) or "px4" (PX4's structure)."""
    cls = ATTITUDE_LAWS.get(law)
    if cls is None:
        raise ValueError(f"attitude law {law!r}: expected one of {', '.join(map(repr, ATTITUDE_LAWS))}")
    return cls(nominal, gains)


class OnboardConstants(NamedTuple):
    """The firmware's mixer scale and limits (nominal parameters), rad^2/s^2, and ROTOR_SPIN."""

    f_full: float           # normalized thrust 1.0: 4 omega_max^2
    w_min: float            # omega_min^2
    w_max: float            # omega_max^2
    spin: tuple[float, float, float, float]

    @classmethod
    def of(cls, nominal: VehicleParams) -> OnboardConstants:
        s1, s2, s3, s4 = (float(v) for v in ROTOR_SPIN)
        return cls(float(nominal.max_collective), float(nominal.motor.omega_min_radps) ** 2,
                   float(nominal.motor.omega_max_radps) ** 2, (s1, s2, s3, s4))


#: the loop's state. ``has_setpoint``: 1 once a setpoint is held; ``thrust`` (0..1) and
#: ``rates_d`` (Omega_d, body FLU, rad/s) are its values; ``theta_d``: Theta_d (rad) as last
#: propagated, at ``t_prop`` (s; NaN: not yet since the setpoint; the PX4-style law uses the
#: setpoint's quaternion ``q_d`` instead and feeds Omega_d forward); ``command``: the last
#: rotor-speed command, rad/s; ``saturated``: 1 when the mixer's limits changed the last demand.
ONBOARD = RecordSpec("Onboard", {"has_setpoint": 0, "thrust": 0, "rates_d": 3, "q_d": 4, "theta_d": 3,
                                 "t_prop": 0, "command": 4, "saturated": 0})


@jit
def propagate(rec: R, t: float) -> bool:
    """Theta_d of the ONBOARD record moved to time t (s) along Theta_d_dot = T(Theta_d) Omega_d
    (eq. 2), in place. False (nothing changed) when Theta_d is not finite where it has to move.
    """
    t_prop = rec.t_prop
    w = (rec.rates_d[0], rec.rates_d[1], rec.rates_d[2])
    if t_prop == t_prop and t > t_prop and (w[0] != 0.0 or w[1] != 0.0 or w[2] != 0.0):
        phi, theta, psi = rec.theta_d[0], rec.theta_d[1], rec.theta_d[2]
        if not (math.isfinite(phi) and math.isfinite(theta)):
            return False
        dt = t - t_prop
        d_phi, d_theta, d_psi = euler_rates_jit(phi, theta, w)
        rec.theta_d[0] = phi + dt * d_phi
        rec.theta_d[1] = theta + dt * d_theta
        rec.theta_d[2] = wrap_pi_jit(psi + dt * d_psi)
    rec.t_prop = t
    return True


@jit
def propagate_to(rec: R, t: float) -> bool:
    """:func:`propagate` on a record's ``data`` container (what Python callers pass)."""
    return propagate(rec[0], t)


@jit
def onboard_update(oc: OnboardConstants, lc: LawConstants, rec: R, law: R, t: float,
                   attitude: Quat, rates: Vec3, rotors: Rotor4) -> int:
    """One onboard step at time t (s) on the ONBOARD record ``rec`` and the law's LAW_STATE
    record ``law`` (both as ``rec[0]``): the rotor command (rad/s) into ``rec.command``.

    ``attitude``: the onboard estimate (body FLU -> world ENU); ``rates``: the gyro, rad/s;
    ``rotors``: the rotor speeds of the gyroscopic term (commanded or measured), rad/s.
    Returns OK, or the status of what was wrong (the records then hold the last good step;
    Theta_d may have been propagated).
    """
    if rec.has_setpoint == 0.0:
        for i in range(4):
            rec.command[i] = 0.0
        return OK
    if not propagate(rec, t):
        return BAD_REFERENCE
    rates_d = (rec.rates_d[0], rec.rates_d[1], rec.rates_d[2])
    if lc.kind == LAW_PX4:
        status, tau = px4_update(lc.px4, law, t, attitude, rates, (rec.q_d[0], rec.q_d[1], rec.q_d[2], rec.q_d[3]),
                                 rates_d, rec.thrust)
    else:
        s = oc.spin
        omega_r = s[0] * rotors[0] + s[1] * rotors[1] + s[2] * rotors[2] + s[3] * rotors[3]
        status, tau = law_update(lc, law, t, euler_from_quat_jit(attitude), rates, omega_r,
                                 (rec.theta_d[0], rec.theta_d[1], rec.theta_d[2]), rates_d, (0.0, 0.0, 0.0))
    if status != OK:
        return status
    f = rec.thrust * oc.f_full
    w = mix(f, tau)
    if not (math.isfinite(w[0]) and math.isfinite(w[1]) and math.isfinite(w[2]) and math.isfinite(w[3])):
        return BAD_OUTPUT
    lo, hi = oc.w_min, oc.w_max
    if lo <= w[0] <= hi and lo <= w[1] <= hi and lo <= w[2] <= hi and lo <= w[3] <= hi:
        rec.saturated = 0.0
    else:
        w, _ = fit_to_limits(f, tau, lo, hi)
        rec.saturated = 1.0
    if lc.kind == LAW_PX4:
        saturation_flags(law, tau, w)
    rec.command[0], rec.command[1] = math.sqrt(w[0]), math.sqrt(w[1])
    rec.command[2], rec.command[3] = math.sqrt(w[2]), math.sqrt(w[3])
    return OK


@jit
def onboard_step(oc: OnboardConstants, lc: LawConstants, rec: R, law: R, t: float,
                 attitude: Quat, rates: Vec3, rotors: Rotor4) -> int:
    """:func:`onboard_update` on the records' ``data`` containers (what Python callers pass)."""
    return onboard_update(oc, lc, rec[0], law[0], t, attitude, rates, rotors)


def raise_for_onboard_status(status: int, t: float, law: Rec) -> None:
    """The ControlError of an :func:`onboard_step` status (nothing for OK)."""
    if status == BAD_REFERENCE:
        raise ControlError(f"non-finite attitude reference Theta_d at t = {t!r} s: expected finite values")
    if status == BAD_OUTPUT:
        raise ControlError(f"non-finite rotor command at t = {t!r} s: expected finite torque inputs")
    raise_for_status(status, t, law, "(onboard estimate, gyro or setpoint)")


class OnboardAttitudeLoop:
    """Setpoint hold and propagation, attitude law, mixer. Pure: time is an argument.

    ``record`` and ``controller.state`` are the loop's whole state: the simulated world
    steps them in place.
    """

    def __init__(self, nominal: VehicleParams, gains: AttitudeGains, law: str = "do") -> None:
        self.nominal = nominal
        self.controller = make_attitude_controller(law, nominal, gains)
        self.constants = OnboardConstants.of(nominal)
        self.record = ONBOARD.new()
        self._setpoint: AttitudeThrustSetpoint | None = None
        self.reset()

    @property
    def gains(self) -> AttitudeGains:
        return self.controller.gains

    def set_gains(self, gains: AttitudeGains) -> None:
        """New gains from the next step on; the law's states (D_hat, eta_hat) are kept."""
        self.controller.gains = gains

    def reset(self) -> None:
        self.controller.reset()
        self.setpoint = None
        rec = self.record
        put(rec, "theta_d", (0.0, 0.0, 0.0))
        put(rec, "t_prop", math.nan)
        put(rec, "command", (0.0, 0.0, 0.0, 0.0))
        put(rec, "saturated", 0.0)

    @property
    def setpoint(self) -> AttitudeThrustSetpoint | None:
        """The setpoint held (None: none, the motors get no command)."""
        return self._setpoint

    @setpoint.setter
    def setpoint(self, sp: AttitudeThrustSetpoint | None) -> None:
        """Hold ``sp`` without restarting Theta_d's propagation (see :meth:`set_setpoint`)."""
        self._setpoint = sp
        rec = self.record
        put(rec, "has_setpoint", 0.0 if sp is None else 1.0)
        if sp is not None:
            put(rec, "thrust", sp.thrust)
            put(rec, "rates_d", sp.body_rates)
            put(rec, "q_d", sp.attitude)

    def set_setpoint(self, setpoint: AttitudeThrustSetpoint) -> None:
        """Accept a new offboard setpoint (already validated by whoever decoded it)."""
        self.setpoint = setpoint
        put(self.record, "theta_d", euler_from_quat(setpoint.attitude))
        put(self.record, "t_prop", math.nan)

    @property
    def theta_d(self) -> Vec3:
        """Theta_d as last propagated, rad."""
        x, y, z = vector(self.record, "theta_d")
        return (x, y, z)

    @property
    def last_command(self) -> Rotor4:
        """The last rotor-speed command, rad/s."""
        a, b, c, d = vector(self.record, "command")
        return (a, b, c, d)

    @property
    def saturated(self) -> bool:
        """The mixer's limits changed the last demand."""
        return field(self.record, "saturated") != 0.0

    def attitude_reference(self, t: float) -> AttitudeReference | None:
        """Theta_d propagated to time t with the feed-forward Omega_d, and Omega_d."""
        sp = self.setpoint
        if sp is None:
            return None
        if not propagate_to(self.record.data, float(t)):
            raise_for_onboard_status(BAD_REFERENCE, t, self.controller.state)
        return AttitudeReference(self.theta_d, sp.body_rates)

    def step(self, t: float, attitude: Quat, body_rates: Vec3, rotor_speeds: Rotor4) -> Rotor4:
        """Rotor-speed commands (rad/s) for onboard time t (s) and the onboard estimate.

        Args:
            attitude: onboard attitude estimate, body FLU -> world ENU.
            body_rates: gyro, body FLU, rad/s.
            rotor_speeds: the rotor speeds for the gyroscopic term (commanded or measured), rad/s.

        Raises:
            ControlError: a non-finite input, reference or output, or time that went backwards.
        """
        law = self.controller
        q = (float(attitude[0]), float(attitude[1]), float(attitude[2]), float(attitude[3]))
        w = (float(body_rates[0]), float(body_rates[1]), float(body_rates[2]))
        r = (float(rotor_speeds[0]), float(rotor_speeds[1]), float(rotor_speeds[2]), float(rotor_speeds[3]))
        status = onboard_step(self.constants, law.constants, self.record.data, law.state.data, float(t), q, w, r)
        raise_for_onboard_status(status, t, law.state)
        return self.last_command
