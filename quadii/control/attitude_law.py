"""What the onboard attitude laws share: their constants and state records, the sliding
surface of eqs. (28)-(29), the nominal torque of eq. (32), the clock, the error report.

With e_Theta = Theta - Theta_d (yaw error wrapped to [-pi, pi)), e_Omega = Omega - Omega_d:

    s        = Lambda e_Theta + e_Omega                                            (29)
    tau_N    = B_N^-1 (-k_s s - Lambda T e_Omega - A1N phi_1 - A2N phi_2 - A3N phi_3
                       + Omega_dot_d)                                              (32)

with phi_1 = (Omega_y Omega_z, Omega_x Omega_z, Omega_x Omega_y), phi_2 = omega_r
(-Omega_y, Omega_x, 0) (the gyroscopic torque J_r omega_r (Omega x e3), with the rotor-speed
sum omega_r that eq. (28) leaves out), phi_3 = -Omega, and A_1N, A_2N, A_3N, B_N from the
nominal parameters (B_N with the X-frame factor sqrt(2)/2 of eq. (7), erratum 2).

The functions marked :func:`quadii.jit.jit` run compiled inside the simulated vehicle's loop
and interpreted everywhere else; they return a status instead of raising (:data:`OK`,
:data:`BAD_INPUT`, :data:`BAD_TIME`, :data:`BACKWARDS`) and :func:`raise_for_status` turns a
status into the :class:`~quadii.errors.ControlError` the flight code handles.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import Any, NamedTuple

from quadii.control.base import AttitudeMeasurement, AttitudeReference, Signal, TorqueCommand
from quadii.control.gains import AttitudeGains
from quadii.control.px4_gains import Px4Constants, Px4Gains
from quadii.errors import ControlError
from quadii.jit import jit
from quadii.model.params import VehicleParams
from quadii.records import Rec, RecordSpec, clear, field, put, vector
from quadii.rotation import wrap_pi_jit
from quadii.types import Vec3

#: a record as the compiled functions see it (``rec[0]``: see quadii.records)
R = Any

#: statuses of the compiled law functions
OK, BAD_INPUT, BAD_TIME, BACKWARDS = 0, 1, 2, 3
#: LawConstants.kind: the DO law (eqs. 29-36), eq. (32), PX4's (quadii.control.px4_attitude)
LAW_DO, LAW_NOMINAL, LAW_PX4 = 0, 1, 2


def _v3(v: tuple[float, ...]) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


class LawConstants(NamedTuple):
    """Gains (:class:`AttitudeGains`) and nominal model terms of eqs. (29)-(36), as floats, and
    the PX4-style law's constants (``px4``; one record type for every law keeps one compiled
    loop).

    ``A1``, ``A2``, ``A3``, ``B``: the diagonals of A_1N = ((J_y - J_z)/J_x, ...),
    A_2N = (J_r/J_x, J_r/J_y, 0), A_3N = K_Theta / J and B_N of eq. (28).
    """

    kind: int
    Lambda: Vec3
    k_s: Vec3
    l_Omega: Vec3
    gamma_eta: Vec3
    sigma_eta: Vec3
    inv_epsilon: float
    eta_max: float
    disturbance_max: float
    A1: Vec3
    A2: Vec3
    A3: Vec3
    B: Vec3
    px4: Px4Constants

    @classmethod
    def of(cls, kind: int, nominal: VehicleParams, g: AttitudeGains,
           px4: Px4Gains | None = None) -> LawConstants:
        jx, jy, jz = _v3(nominal.inertia_kgm2)
        jr = float(nominal.rotor_inertia_kgm2)
        kr, kp, kq = _v3(nominal.rotational_damping)
        return cls(kind, _v3(g.Lambda), _v3(g.k_s), _v3(g.l_Omega), _v3(g.gamma_eta), _v3(g.sigma_eta),
                   1.0 / g.epsilon, float(g.eta_max), float(g.disturbance_max),
                   ((jy - jz) / jx, (jz - jx) / jy, (jx - jy) / jz), (jr / jx, jr / jy, 0.0),
                   (kr / jx, kp / jy, kq / jz), _v3(nominal.input_matrix_B),
                   Px4Constants.of(px4 or Px4Gains(), nominal.motor.omega_max_radps))


#: an attitude law's state. ``t_prev``: time of the last update, s (NaN before the first);
#: ``p``: the observer state of eq. (35), valid when ``p_set`` is 1; ``eta_hat`` (34) and
#: ``D_hat`` (35), rad/s^2; ``s``, ``e_omega``, ``tau_bar``: the last update's sliding
#: variable, rate error and output, valid when ``ran`` is 1. The nominal law uses t_prev and
#: the last-update fields only; ``integral`` .. ``rate_sp`` are the PX4-style law's
#: (quadii.control.px4_attitude).
LAW_STATE = RecordSpec("LawState", {"t_prev": 0, "p": 3, "p_set": 0, "eta_hat": 3, "D_hat": 3, "s": 3,
                                    "e_omega": 3, "tau_bar": 3, "ran": 0, "integral": 3, "rate_prev": 3,
                                    "accel": 3, "sat_pos": 3, "sat_neg": 3, "rate_sp": 3})


def new_law_state() -> Rec:
    rec = LAW_STATE.new()
    clear_law_state(rec)
    return rec


def clear_law_state(rec: Rec) -> None:
    """Back to the initial state, in place."""
    clear(rec)
    put(rec, "t_prev", math.nan)


@jit
def inputs_finite(euler: Vec3, rates: Vec3, omega_r: float, euler_d: Vec3, rates_d: Vec3,
                  accel_d: Vec3) -> bool:
    """One isfinite on the sum of every input (NaN and inf propagate through a sum)."""
    return math.isfinite(euler[0] + euler[1] + euler[2] + rates[0] + rates[1] + rates[2] + omega_r
                         + euler_d[0] + euler_d[1] + euler_d[2] + rates_d[0] + rates_d[1] + rates_d[2]
                         + accel_d[0] + accel_d[1] + accel_d[2])


@jit
def clock_step(st: R, t: float) -> tuple[int, float]:
    """(status, dt since the last update: 0 on the first), with ``st.t_prev`` moved to t."""
    if not math.isfinite(t):
        return BAD_TIME, 0.0
    t_prev = st.t_prev
    dt = 0.0 if t_prev != t_prev else t - t_prev
    if dt < 0.0:
        return BACKWARDS, 0.0
    st.t_prev = t
    return OK, dt


@jit
def sliding_terms(c: LawConstants, euler: Vec3, rates: Vec3, euler_d: Vec3,
                  rates_d: Vec3) -> tuple[Vec3, Vec3, Vec3]:
    """(e_Omega, T(Theta) e_Omega, s) of eqs. (2), (28), (29) (angles rad, rates rad/s)."""
    phi, theta, psi = euler
    L = c.Lambda
    ex, ey, ez = rates[0] - rates_d[0], rates[1] - rates_d[1], rates[2] - rates_d[2]
    sp, cp = math.sin(phi), math.cos(phi)
    tt, sec = math.tan(theta), 1.0 / math.cos(theta)
    T_e = (ex + sp * tt * ey + cp * tt * ez, cp * ey - sp * ez, sp * sec * ey + cp * sec * ez)
    s = (L[0] * (phi - euler_d[0]) + ex, L[1] * (theta - euler_d[1]) + ey,
         L[2] * wrap_pi_jit(psi - euler_d[2]) + ez)
    return (ex, ey, ez), T_e, s


@jit
def nominal_torque(c: LawConstants, s: Vec3, T_e: Vec3, rates: Vec3, omega_r: float,
                   accel_d: Vec3) -> Vec3:
    """tau_bar_N of eq. (32), rad^2/s^2."""
    ox, oy, oz = rates
    ks, L, A1, A2, A3, B = c.k_s, c.Lambda, c.A1, c.A2, c.A3, c.B
    return ((-ks[0] * s[0] - L[0] * T_e[0] - A1[0] * (oy * oz) - A2[0] * (-oy * omega_r)
             - A3[0] * -ox + accel_d[0]) / B[0],
            (-ks[1] * s[1] - L[1] * T_e[1] - A1[1] * (ox * oz) - A2[1] * (ox * omega_r)
             - A3[1] * -oy + accel_d[1]) / B[1],
            (-ks[2] * s[2] - L[2] * T_e[2] - A1[2] * (ox * oy) - A2[2] * 0.0
             - A3[2] * -oz + accel_d[2]) / B[2])


Prologue = tuple[int, float, Vec3, Vec3, Vec3, Vec3]


@jit
def nominal_part(c: LawConstants, st: R, t: float, euler: Vec3, rates: Vec3, omega_r: float,
                 euler_d: Vec3, rates_d: Vec3, accel_d: Vec3) -> Prologue:
    """What both laws compute first: (status, dt, e_Omega, T e_Omega, s, tau_bar_N of eq. 32).

    Checks the inputs and moves the clock of ``st`` (a LAW_STATE record, as ``rec[0]``); on a
    status other than OK nothing changed and the rest is zeros.
    """
    zero = (0.0, 0.0, 0.0)
    if not inputs_finite(euler, rates, omega_r, euler_d, rates_d, accel_d):
        return BAD_INPUT, 0.0, zero, zero, zero, zero
    status, dt = clock_step(st, t)
    if status != OK:
        return status, 0.0, zero, zero, zero, zero
    e, T_e, s = sliding_terms(c, euler, rates, euler_d, rates_d)
    return OK, dt, e, T_e, s, nominal_torque(c, s, T_e, rates, omega_r, accel_d)


@jit
def record_last(st: R, s: Vec3, e_omega: Vec3, tau: Vec3) -> None:
    """Keep the update's s, e_Omega and tau_bar for internals()."""
    for i in range(3):
        st.s[i], st.e_omega[i], st.tau_bar[i] = s[i], e_omega[i], tau[i]
    st.ran = 1.0


def raise_for_status(status: int, t: float, st: Rec, inputs: object = None) -> None:
    """The ControlError of a law status (nothing for OK)."""
    if status == OK:
        return
    if status == BAD_TIME:
        raise ControlError(f"controller time t = {t!r}: expected a finite time in seconds")
    if status == BACKWARDS:
        raise ControlError(f"controller time went backwards: t = {t:.6f} s after {field(st, 't_prev'):.6f} s "
                           "(expected non-decreasing vehicle timestamps)")
    raise ControlError(f"non-finite attitude input {inputs} at t = {t!r} s: expected finite values")


def _f3(v: Vec3) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


def _t3(rec: Rec, name: str) -> Vec3:
    x, y, z = vector(rec, name)
    return (x, y, z)


class AttitudeLaw(ABC):
    """An onboard law over its :class:`LawConstants` and :data:`LAW_STATE` record (no I/O; time
    is an argument). Subclasses name the law and its compiled update function."""

    name = ""
    kind = LAW_DO
    px4_gains = Px4Gains()              # (the PX4-style law's own; the others ignore them)

    def __init__(self, nominal: VehicleParams, gains: AttitudeGains) -> None:
        self.nominal = nominal
        self.state = new_law_state()
        self.gains = gains

    @property
    def gains(self) -> AttitudeGains:
        return self._gains

    @gains.setter
    def gains(self, gains: AttitudeGains) -> None:
        """New gains from the next update on; the states (p, eta_hat, D_hat) are kept."""
        self._gains = gains
        self.constants = LawConstants.of(self.kind, self.nominal, gains, self.px4_gains)

    def reset(self) -> None:
        clear_law_state(self.state)

    @property
    def t_prev(self) -> float | None:
        """Time of the last update, s (None before the first)."""
        t = field(self.state, "t_prev")
        return None if math.isnan(t) else t

    def update(self, t: float, measurement: AttitudeMeasurement,
               reference: AttitudeReference) -> TorqueCommand:
        """tau_bar (rad^2/s^2) for the attitude measured at vehicle time t (s)."""
        return TorqueCommand(self.tau_bar(t, measurement.euler, measurement.body_rates,
                                          measurement.rotor_rate_sum, reference.euler,
                                          reference.body_rates, reference.body_accel))

    def tau_bar(self, t: float, euler: Vec3, body_rates: Vec3, omega_r: float, euler_d: Vec3,
                rates_d: Vec3, accel_d: Vec3) -> Vec3:
        """:meth:`update` on plain values, rad^2/s^2.

        Args:
            t: vehicle time, s.  euler: Theta = (phi, theta, psi), rad.  body_rates: Omega, body
            FLU, rad/s.  omega_r: rotor-speed sum of the gyroscopic term, rad/s.  euler_d,
            rates_d, accel_d: Theta_d (rad), Omega_d (rad/s), Omega_dot_d (rad/s^2).

        Raises:
            ControlError: a non-finite input or time, or time that went backwards.
        """
        args = (_f3(euler), _f3(body_rates), float(omega_r), _f3(euler_d), _f3(rates_d), _f3(accel_d))
        status, tau = self._compiled(self.constants, self.state.data, float(t), *args)
        raise_for_status(status, t, self.state, args)
        return (float(tau[0]), float(tau[1]), float(tau[2]))

    @staticmethod
    @abstractmethod
    def _compiled(c: LawConstants, rec: Any, t: float, euler: Vec3, rates: Vec3, omega_r: float,
                  euler_d: Vec3, rates_d: Vec3, accel_d: Vec3) -> tuple[int, Vec3]:
        """The law's compiled update on its record's ``data`` container."""

    def internals(self) -> dict[str, Signal]:
        """s, e_omega, tau_bar of the last update (empty before the first)."""
        st = self.state
        if field(st, "ran") == 0.0:
            return {}
        return {"s": _t3(st, "s"), "e_omega": _t3(st, "e_omega"), "tau_bar": _t3(st, "tau_bar")}
