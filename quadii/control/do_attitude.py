"""DO-based robust adaptive attitude controller, eqs. (29)-(36) (the onboard firmware's law).

On top of the sliding surface (29) and the nominal torque (32) of
:mod:`quadii.control.attitude_law`:

    eta_hat' = gamma_eta tanh(s/eps) s - gamma_eta sigma_eta eta_hat                (34)
    D_hat    = p + l_Omega e_Omega,
    p'       = -l_Omega (-k_s s - Lambda T e_Omega - tanh(s/eps) eta_hat)          (35)
    tau_RA   = B_N^-1 (-tanh(s/eps) eta_hat - D_hat)                               (36)
    tau_bar  = tau_N + tau_RA                                                      (31)

integrated with forward Euler over the time between updates. p starts at -l_Omega
e_Omega(0) so that D_hat(0) = 0 (the paper starts every state at 0; with the vehicle at
rest both are the same). eta_hat and D_hat are bounded (``eta_max``, ``disturbance_max``)
so a sensor glitch cannot wind them up.
"""

from __future__ import annotations

import math

from quadii.control.attitude_law import (
    LAW_DO,
    LAW_NOMINAL,
    OK,
    AttitudeLaw,
    LawConstants,
    R,
    nominal_part,
    record_last,
)
from quadii.control.base import Signal
from quadii.jit import jit
from quadii.records import Rec, field, vector
from quadii.types import Vec3


@jit
def _clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if v > hi else v)


@jit
def _do_axis(c: LawConstants, st: R, i: int, dt: float, first: bool, e: float, T_e: float,
             s: float, tau_n: float) -> float:
    """Eqs. (34)-(36) on axis i: eta_hat, p and D_hat updated in ``st``; returns tau_bar_i."""
    th = math.tanh(s * c.inv_epsilon)
    eta: float = st.eta_hat[i]
    l_o = c.l_Omega[i]
    if first:
        p = -l_o * e                                                          # D_hat(0) = 0
    else:
        p = st.p[i]
        if dt > 0.0:
            # eq. (35)'s p_dot uses eta_hat before this step's eq. (34) update
            p += dt * (-l_o * (-c.k_s[i] * s - c.Lambda[i] * T_e - th * eta))              # (35)
            eta = _clip(eta + dt * (c.gamma_eta[i] * (th * s - c.sigma_eta[i] * eta)), 0.0, c.eta_max)  # (34)
            st.eta_hat[i] = eta
    d = p + l_o * e                          # D_hat = p + l_Omega e_Omega (35), bounded by moving p
    lim = c.disturbance_max
    if d > lim or d < -lim:
        d = lim if d > 0 else -lim
        p = d - l_o * e
    st.p[i], st.D_hat[i] = p, d
    return tau_n + (-th * eta - d) / c.B[i]                             # (31): tau_N + tau_RA (36)


@jit
def law_update(c: LawConstants, st: R, t: float, euler: Vec3, rates: Vec3, omega_r: float,
               euler_d: Vec3, rates_d: Vec3, accel_d: Vec3) -> tuple[int, Vec3]:
    """(status, tau_bar in rad^2/s^2) of the onboard law ``c.kind`` at time t (s): eq. (32)
    alone for LAW_NOMINAL, with the observer and bound of eqs. (34)-(36) for LAW_DO.

    ``st``: the LAW_STATE record (as ``rec[0]``), updated in place; arguments as
    :meth:`AttitudeLaw.tau_bar`. A status other than OK changes nothing.
    """
    status, dt, e, T_e, s, tau_n = nominal_part(c, st, t, euler, rates, omega_r, euler_d, rates_d, accel_d)
    if status != OK:
        return status, tau_n
    if c.kind == LAW_NOMINAL:
        record_last(st, s, e, tau_n)
        return OK, tau_n
    first = st.p_set == 0.0
    tau = (_do_axis(c, st, 0, dt, first, e[0], T_e[0], s[0], tau_n[0]),
           _do_axis(c, st, 1, dt, first, e[1], T_e[1], s[1], tau_n[1]),
           _do_axis(c, st, 2, dt, first, e[2], T_e[2], s[2], tau_n[2]))
    st.p_set = 1.0
    record_last(st, s, e, tau)
    return OK, tau


@jit
def law_tau_bar(c: LawConstants, rec: R, t: float, euler: Vec3, rates: Vec3, omega_r: float,
                euler_d: Vec3, rates_d: Vec3, accel_d: Vec3) -> tuple[int, Vec3]:
    """:func:`law_update` on a record's ``data`` container (what Python callers pass)."""
    return law_update(c, rec[0], t, euler, rates, omega_r, euler_d, rates_d, accel_d)


def _t3(rec: Rec, name: str) -> Vec3:
    x, y, z = vector(rec, name)
    return (x, y, z)


class DOAttitudeController(AttitudeLaw):
    """The onboard DO-based robust adaptive attitude law of section III-B.

    Attributes (read-only views of :attr:`state`):
        eta_hat: the adaptive bounds eta_hat of eq. (34), per axis, rad/s^2.
        D_hat: the lumped-disturbance estimate of eq. (35), per axis, rad/s^2.
        p: the observer state of eq. (35) (None before the first update).
    """

    name = "do"
    kind = LAW_DO
    _compiled = staticmethod(law_tau_bar)

    @property
    def eta_hat(self) -> Vec3:
        return _t3(self.state, "eta_hat")

    @property
    def D_hat(self) -> Vec3:
        return _t3(self.state, "D_hat")

    @property
    def p(self) -> Vec3 | None:
        return _t3(self.state, "p") if field(self.state, "p_set") != 0.0 else None

    def internals(self) -> dict[str, Signal]:
        """s, e_omega, D_hat (rad/s^2), eta_hat (rad/s^2), tau_bar (last update; empty before)."""
        out = super().internals()
        if not out:
            return out
        return {"s": out["s"], "e_omega": out["e_omega"], "D_hat": self.D_hat, "eta_hat": self.eta_hat,
                "tau_bar": out["tau_bar"]}
