"""The simulated world's inner loop compiled: physics, disturbances, onboard attitude loop.

:meth:`quadii.sim.world.SimulatedWorld.advance` runs ``n`` physics steps; at 1 kHz the
plain-Python loop spends ~35 us per step in the interpreter (RK4 of eqs. (1)-(10), the DO law
of eqs. (29)-(36), the mixer), so a 2-core machine managed 20-30x real time. This module holds
the same loop written over flat float64 arrays, compiled with numba (``njit``) when numba is
installed: one call runs the 10 steps between two ground ticks in 7-13 us on a quiet 2-core
machine (paper-case1 / its realistic variant with noise; ``benchmarks/bench_core.py`` [2b] times
it inside the real loop), and copying the world's state in and out around it costs about 17 us.

**It is the same arithmetic, bit for bit.** Every expression here is the one of
:class:`quadii.model.dynamics.QuadrotorDynamics`, :class:`quadii.onboard.OnboardAttitudeLoop`,
:class:`quadii.control.do_attitude.DOAttitudeController` /
:class:`quadii.control.nominal_attitude.NominalAttitudeController`,
:func:`quadii.model.mixer.mix_with_limits`, :func:`quadii.model.sensing.noisy_attitude` and
:meth:`quadii.model.disturbances.DisturbanceModel.evaluate`, in the same order of operations
(IEEE double arithmetic without contraction into FMA: numba's default, ``fastmath`` off); the
Python classes stay the reference and ``tests/test_sim_kernel.py`` checks that both give
identical states, law states and telemetry over flights with noise, delay, gusts, a fan,
saturation, ground contact and both attitude laws.

**Where Python would raise, the kernel hands over.** It never raises: a step whose inputs the
Python code would reject (a non-finite attitude input of the law, a zero quaternion, a noise
block used up) is not committed; the kernel returns the number of steps done and a status,
and the caller runs that step in Python (which raises the same error as before, or refills the
noise block from the seeded generator in the same order as before) and calls the kernel again.

Array layouts (indices below): ``body`` the rigid-body state, ``dyn`` the dynamics constants,
``onb`` the onboard loop's setpoint state, ``law`` the attitude law's state, ``k`` the law's
constants (the tuple ``DOAttitudeController._k``), ``dist`` the disturbance model; the mutable
ones are slices of one array ``st`` and the constant ones of one array ``consts``. Frames and
units as in the Python classes: world ENU, body FLU, SI units, quaternions (w, x, y, z).
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Callable
from typing import cast

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]
log = logging.getLogger(__name__)

# body: the rigid-body state (RigidBodyState flattened)
B_POS, B_VEL, B_Q, B_RATES, B_ROTORS, B_ON_GROUND, B_SIZE = 0, 3, 6, 10, 13, 17, 18
# dyn: QuadrotorDynamics' constants; D_E_HALF = exp(-dt / 2 T_m) for the world's dt
(D_TM, D_WMIN, D_WMAX, D_E_HALF, D_B, D_INV_M, D_K, D_CD, D_JR, D_S1, D_S2, D_S3, D_S4, D_IJX,
 D_IJY, D_IJZ, D_G, D_KXM, D_KYM, D_KZM, D_KRX, D_KPY, D_KQZ, D_JZY, D_JXZ, D_JYX, D_SIZE) = range(27)
# onb: OnboardAttitudeLoop (O_T_PROP is NaN for None)
(O_HAS_SP, O_THRUST, O_WX, O_WY, O_WZ, O_TH0, O_TH1, O_TH2, O_T_PROP, O_F_FULL, O_W_MIN, O_W_MAX,
 O_SATURATED, O_CMD, O_RAN, O_SIZE) = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 17, 18)
# law: the attitude law's state (L_T_PREV is NaN for None); L_LAST_*: s, e_Omega, tau_bar
(L_KIND, L_P_SET, L_P, L_ETA, L_D, L_T_PREV, L_LAST_S, L_LAST_E, L_LAST_TAU, L_RAN,
 L_SIZE) = (0, 1, 2, 5, 8, 11, 12, 15, 18, 21, 22)
LAW_DO, LAW_NOMINAL = 0.0, 1.0
# noise: [attitude index, gyro index, attitude on, gyro on]
N_ATT_I, N_GYRO_I, N_ATT_ON, N_GYRO_ON = 0, 1, 2, 3
# ring: the telemetry sensor's history rows: t, position, velocity, attitude, body rates
R_T, R_POS, R_VEL, R_Q, R_RATES, R_SIZE = 0, 1, 4, 7, 11, 14

# st: the mutable state of advance_steps, one array (fewer arguments: numba checks each one's type)
S_BODY, S_CMD, S_ONB, S_LAW, S_NOISE, S_SCRATCH = 0, 18, 22, 40, 62, 66
S_SIZE = S_SCRATCH + B_SIZE + O_SIZE + L_SIZE + 10
# consts: dyn, then the law's 30 constants (DOAttitudeController._k), then dist
C_DYN, C_GAINS, C_DIST = 0, D_SIZE, D_SIZE + 30

#: statuses of :func:`advance_steps`
DONE, HAND_OVER, NEED_NOISE = 0, 1, 2

_PI = math.pi
_TWO_PI = 2.0 * math.pi


def _rotor_terms(dyn: F64, w1: float, w2: float, w3: float, w4: float, d1: float, d2: float,
                 d3: float) -> tuple[float, float, float, float, float, float]:
    """QuadrotorDynamics._rotor_terms: (a_T, alpha_1..3, g_1, g_2) of rotor speeds w (rad/s)."""
    b, inv_m, k, cd, jr = dyn[D_B], dyn[D_INV_M], dyn[D_K], dyn[D_CD], dyn[D_JR]
    ijx, ijy, ijz = dyn[D_IJX], dyn[D_IJY], dyn[D_IJZ]
    q1, q2, q3, q4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
    jr_or = jr * (dyn[D_S1] * w1 + dyn[D_S2] * w2 + dyn[D_S3] * w3 + dyn[D_S4] * w4)
    return (b * (q1 + q2 + q3 + q4) * inv_m,
            (k * (-q1 - q2 + q3 + q4) + d1) * ijx, (k * (-q1 + q2 + q3 - q4) + d2) * ijy,
            (cd * (q1 - q2 + q3 - q4) + d3) * ijz, jr_or * ijx, jr_or * ijy)


def _rates(dyn: F64, f: tuple[float, float, float, float, float, float], bx: float, by: float, bz: float,
           vx: float, vy: float, vz: float, qw: float, qx: float, qy: float, qz: float,
           ox: float, oy: float, oz: float) -> tuple[float, float, float, float, float, float, float, float,
                                                      float, float]:
    """One RK4 stage's derivatives (QuadrotorDynamics._derivative, eqs. 1-7, same operations in the
    same order): acceleration (world z-up, m/s^2), quaternion rate (w, x, y, z), body angular
    acceleration (rad/s^2). ``f``: the stage's rotor terms (thrust/mass, torques/inertia, gyro);
    ``bx, by, bz``: external force/mass and gravity."""
    a_t, al1, al2, al3, gy1, gy2 = f
    zx = 2.0 * (qx * qz + qw * qy)
    zy = 2.0 * (qy * qz - qw * qx)
    zz = 1.0 - 2.0 * (qx * qx + qy * qy)
    return (a_t * zx - dyn[D_KXM] * vx + bx,
            a_t * zy - dyn[D_KYM] * vy + by,
            a_t * zz - dyn[D_KZM] * vz + bz,
            -0.5 * (qx * ox + qy * oy + qz * oz),
            0.5 * (qw * ox + qy * oz - qz * oy),
            0.5 * (qw * oy - qx * oz + qz * ox),
            0.5 * (qw * oz + qx * oy - qy * ox),
            al1 - gy1 * oy - dyn[D_KRX] * ox - dyn[D_JZY] * oy * oz,
            al2 + gy2 * ox - dyn[D_KPY] * oy - dyn[D_JXZ] * ox * oz,
            al3 - dyn[D_KQZ] * oz - dyn[D_JYX] * ox * oy)


def _physics_step(body: F64, c: F64, dt: float, dyn: F64, tq: F64, fo: F64, out: F64) -> bool:
    """QuadrotorDynamics.step of ``body`` under rotor command ``c`` into ``out``.

    Returns False (``out`` unusable) where Python would raise: a zero quaternion norm.
    """
    lo, hi = dyn[D_WMIN], dyn[D_WMAX]
    c1, c2, c3, c4 = c[0], c[1], c[2], c[3]
    c1 = lo if c1 < lo else (hi if c1 > hi else c1)
    c2 = lo if c2 < lo else (hi if c2 > hi else c2)
    c3 = lo if c3 < lo else (hi if c3 > hi else c3)
    c4 = lo if c4 < lo else (hi if c4 > hi else c4)
    r1, r2, r3, r4 = body[B_ROTORS], body[B_ROTORS + 1], body[B_ROTORS + 2], body[B_ROTORS + 3]
    d1, d2, d3 = tq[0], tq[1], tq[2]
    if dyn[D_TM] > 0.0:
        e_half = dyn[D_E_HALF]
        e_full = e_half * e_half
        we1, we2 = c1 + (r1 - c1) * e_full, c2 + (r2 - c2) * e_full
        we3, we4 = c3 + (r3 - c3) * e_full, c4 + (r4 - c4) * e_full
        f_start = _rotor_terms(dyn, r1, r2, r3, r4, d1, d2, d3)
        f_half = _rotor_terms(dyn, c1 + (r1 - c1) * e_half, c2 + (r2 - c2) * e_half,
                              c3 + (r3 - c3) * e_half, c4 + (r4 - c4) * e_half, d1, d2, d3)
        f_end = _rotor_terms(dyn, we1, we2, we3, we4, d1, d2, d3)
    else:
        we1, we2, we3, we4 = c1, c2, c3, c4
        f_start = _rotor_terms(dyn, c1, c2, c3, c4, d1, d2, d3)
        f_half = f_start
        f_end = f_start

    inv_m = dyn[D_INV_M]
    bx, by, bz = fo[0] * inv_m, fo[1] * inv_m, fo[2] * inv_m - dyn[D_G]
    px, py, pz = body[B_POS], body[B_POS + 1], body[B_POS + 2]
    vx, vy, vz = body[B_VEL], body[B_VEL + 1], body[B_VEL + 2]
    qw, qx, qy, qz = body[B_Q], body[B_Q + 1], body[B_Q + 2], body[B_Q + 3]
    ox, oy, oz = body[B_RATES], body[B_RATES + 1], body[B_RATES + 2]
    h = 0.5 * dt

    ax1, ay1, az1, dw1, dx1, dy1, dz1, ox1, oy1, oz1 = _rates(dyn, f_start, bx, by, bz, vx, vy, vz,
                                                              qw, qx, qy, qz, ox, oy, oz)
    vx2, vy2, vz2 = vx + h * ax1, vy + h * ay1, vz + h * az1
    ax2, ay2, az2, dw2, dx2, dy2, dz2, ox2, oy2, oz2 = _rates(
        dyn, f_half, bx, by, bz, vx2, vy2, vz2, qw + h * dw1, qx + h * dx1, qy + h * dy1, qz + h * dz1,
        ox + h * ox1, oy + h * oy1, oz + h * oz1)
    vx3, vy3, vz3 = vx + h * ax2, vy + h * ay2, vz + h * az2
    ax3, ay3, az3, dw3, dx3, dy3, dz3, ox3, oy3, oz3 = _rates(
        dyn, f_half, bx, by, bz, vx3, vy3, vz3, qw + h * dw2, qx + h * dx2, qy + h * dy2, qz + h * dz2,
        ox + h * ox2, oy + h * oy2, oz + h * oz2)
    vx4, vy4, vz4 = vx + dt * ax3, vy + dt * ay3, vz + dt * az3
    ax4, ay4, az4, dw4, dx4, dy4, dz4, ox4, oy4, oz4 = _rates(
        dyn, f_end, bx, by, bz, vx4, vy4, vz4, qw + dt * dw3, qx + dt * dx3, qy + dt * dy3, qz + dt * dz3,
        ox + dt * ox3, oy + dt * oy3, oz + dt * oz3)

    s = dt / 6.0
    nqw = qw + s * (dw1 + 2.0 * (dw2 + dw3) + dw4)
    nqx = qx + s * (dx1 + 2.0 * (dx2 + dx3) + dx4)
    nqy = qy + s * (dy1 + 2.0 * (dy2 + dy3) + dy4)
    nqz = qz + s * (dz1 + 2.0 * (dz2 + dz3) + dz4)
    norm = math.sqrt(nqw * nqw + nqx * nqx + nqy * nqy + nqz * nqz)
    if norm == 0.0:
        return False                        # Python: ZeroDivisionError
    n = 1.0 / norm
    out[B_POS] = px + s * (vx + 2.0 * (vx2 + vx3) + vx4)
    out[B_POS + 1] = py + s * (vy + 2.0 * (vy2 + vy3) + vy4)
    new_z = pz + s * (vz + 2.0 * (vz2 + vz3) + vz4)
    out[B_POS + 2] = new_z
    out[B_VEL] = vx + s * (ax1 + 2.0 * (ax2 + ax3) + ax4)
    out[B_VEL + 1] = vy + s * (ay1 + 2.0 * (ay2 + ay3) + ay4)
    out[B_VEL + 2] = vz + s * (az1 + 2.0 * (az2 + az3) + az4)
    out[B_Q] = nqw * n
    out[B_Q + 1] = nqx * n
    out[B_Q + 2] = nqy * n
    out[B_Q + 3] = nqz * n
    out[B_RATES] = ox + s * (ox1 + 2.0 * (ox2 + ox3) + ox4)
    out[B_RATES + 1] = oy + s * (oy1 + 2.0 * (oy2 + oy3) + oy4)
    out[B_RATES + 2] = oz + s * (oz1 + 2.0 * (oz2 + oz3) + oz4)
    out[B_ROTORS], out[B_ROTORS + 1], out[B_ROTORS + 2], out[B_ROTORS + 3] = we1, we2, we3, we4
    out[B_ON_GROUND] = 0.0
    if not new_z > 0.0:
        _ground_contact(out)
    return True


def _ground_contact(s: F64) -> None:
    """QuadrotorDynamics._ground_contact in place (called when z <= 0 or NaN)."""
    if s[B_VEL + 2] > 0.0:
        s[B_POS + 2] = 0.0                  # lifting off from below the plane: keep the climb
        return
    w, x, y, z = s[B_Q], s[B_Q + 1], s[B_Q + 2], s[B_Q + 3]
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))   # euler_from_quat
    qw, qx, qy, qz = _quat_from_euler(0.0, 0.0, yaw)
    s[B_POS + 2] = 0.0
    s[B_VEL], s[B_VEL + 1], s[B_VEL + 2] = 0.0, 0.0, 0.0
    s[B_Q], s[B_Q + 1], s[B_Q + 2], s[B_Q + 3] = qw, qx, qy, qz
    s[B_RATES], s[B_RATES + 1], s[B_RATES + 2] = 0.0, 0.0, 0.0
    s[B_ON_GROUND] = 1.0


def _quat_from_euler(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    """quadii.rotation.quat_from_euler."""
    cr, sr = math.cos(0.5 * phi), math.sin(0.5 * phi)
    cp, sp = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cy, sy = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def _euler_from_quat(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """quadii.rotation.euler_from_quat."""
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    theta = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    psi = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return phi, theta, psi


def _disturbance(dist: F64, t: float, tq: F64, fo: F64) -> None:
    """DisturbanceModel.evaluate at time t (s) into tq (body FLU, N m) and fo (world ENU, N).

    ``dist``: [n_torque_terms, n_force_terms, n_fans, torque bias (3), force bias (3), then per
    torque term and per force term (axis, amplitude, omega, phase), then per fan
    (t_on, t_off, torque (3), force (3))].
    """
    n_tq, n_fo, n_fan = int(dist[0]), int(dist[1]), int(dist[2])
    tq[0], tq[1], tq[2] = dist[3], dist[4], dist[5]
    fo[0], fo[1], fo[2] = dist[6], dist[7], dist[8]
    o = 9
    for _ in range(n_tq):
        tq[int(dist[o])] += dist[o + 1] * math.sin(dist[o + 2] * t + dist[o + 3])
        o += 4
    for _ in range(n_fo):
        fo[int(dist[o])] += dist[o + 1] * math.sin(dist[o + 2] * t + dist[o + 3])
        o += 4
    for _ in range(n_fan):
        if dist[o] <= t < dist[o + 1]:
            tq[0], tq[1], tq[2] = tq[0] + dist[o + 2], tq[1] + dist[o + 3], tq[2] + dist[o + 4]
            fo[0], fo[1], fo[2] = fo[0] + dist[o + 5], fo[1] + dist[o + 6], fo[2] + dist[o + 7]
        o += 8


def _mix(f: float, t1: float, t2: float, t3: float) -> tuple[float, float, float, float]:
    """quadii.model.mixer.mix."""
    return (0.25 * (f - t1 - t2 + t3), 0.25 * (f - t1 + t2 - t3),
            0.25 * (f + t1 + t2 + t3), 0.25 * (f + t1 - t2 - t3))


def _fits(w: tuple[float, float, float, float], lo: float, hi: float) -> bool:
    """min(w) >= lo and max(w) <= hi (finite w)."""
    return min(w[0], w[1], w[2], w[3]) >= lo and max(w[0], w[1], w[2], w[3]) <= hi


def _mix_with_limits(f: float, t1: float, t2: float, t3: float, lo: float,
                     hi: float) -> tuple[float, float, float, float]:
    """quadii.model.mixer.mix_with_limits for a demand that does not fit (finite values)."""
    w = _mix(f, t1, t2, t3)
    if _fits(w, lo, hi):
        return w
    a, b = 0.0, 1.0
    for _ in range(20):
        mid = 0.5 * (a + b)
        if _fits(_mix(f, t1, t2, mid * t3), lo, hi):
            a = mid
        else:
            b = mid
    w = _mix(f, t1, t2, a * t3)
    if _fits(w, lo, hi):
        return w
    w_hi = max(w[0], w[1], w[2], w[3])
    w_lo = min(w[0], w[1], w[2], w[3])
    if w_hi - w_lo <= hi - lo:
        shift = hi - w_hi if w_hi > hi else lo - w_lo
        return (w[0] + shift, w[1] + shift, w[2] + shift, w[3] + shift)
    return (min(max(w[0], lo), hi), min(max(w[1], lo), hi), min(max(w[2], lo), hi),
            min(max(w[3], lo), hi))


def _onboard_step(t: float, qw: float, qx: float, qy: float, qz: float, ox: float, oy: float,
                  oz: float, rotors: F64, dyn: F64, onb: F64, law: F64, k: F64, new_onb: F64,
                  new_law: F64) -> bool:
    """OnboardAttitudeLoop.step at onboard time t (s) into ``new_onb``/``new_law``.

    (qw..qz): the onboard attitude estimate; (ox, oy, oz): the gyro, rad/s; ``rotors``: the
    rotor speeds of the gyroscopic term, rad/s (``dyn``: their spin directions). The new
    command is ``new_onb[O_CMD:O_CMD+4]``.
    Returns False (nothing usable) where the Python loop would raise.
    """
    new_onb[:] = onb
    new_law[:] = law
    new_onb[O_RAN] = 1.0
    if onb[O_HAS_SP] == 0.0:
        new_onb[O_CMD], new_onb[O_CMD + 1], new_onb[O_CMD + 2], new_onb[O_CMD + 3] = 0.0, 0.0, 0.0, 0.0
        return True
    # _propagate: Theta_d along T(Theta_d) Omega_d since the last step
    th0, th1, th2 = onb[O_TH0], onb[O_TH1], onb[O_TH2]
    wx, wy, wz = onb[O_WX], onb[O_WY], onb[O_WZ]
    t_prop = onb[O_T_PROP]
    if t_prop == t_prop and t > t_prop and (wx != 0.0 or wy != 0.0 or wz != 0.0):
        if not (math.isfinite(th0) and math.isfinite(th1)):
            return False                    # Python: math.sin(inf) raises
        dt = t - t_prop
        sp, cp = math.sin(th0), math.cos(th0)
        tt, sec = math.tan(th1), 1.0 / math.cos(th1)
        d_phi = wx + (sp * wy + cp * wz) * tt
        d_theta = cp * wy - sp * wz
        d_psi = (sp * wy + cp * wz) * sec
        th0 += dt * d_phi
        th1 += dt * d_theta
        th2 = (th2 + dt * d_psi + _PI) % _TWO_PI - _PI
    new_onb[O_TH0], new_onb[O_TH1], new_onb[O_TH2], new_onb[O_T_PROP] = th0, th1, th2, t
    omega_r = (dyn[D_S1] * rotors[0] + dyn[D_S2] * rotors[1] + dyn[D_S3] * rotors[2]
               + dyn[D_S4] * rotors[3])                 # the rotor spins of ROTOR_SPIN
    phi, theta, psi = _euler_from_quat(qw, qx, qy, qz)
    if law[L_KIND] == LAW_DO:
        ok, tau1, tau2, tau3 = _do_law(t, phi, theta, psi, ox, oy, oz, omega_r, th0, th1, th2,
                                       wx, wy, wz, law, k, new_law)
    else:
        ok, tau1, tau2, tau3 = _nominal_law(t, phi, theta, psi, ox, oy, oz, omega_r, th0, th1, th2,
                                            wx, wy, wz, law, k, new_law)
    if not ok:
        return False
    lo, hi = onb[O_W_MIN], onb[O_W_MAX]
    f = onb[O_THRUST] * onb[O_F_FULL]
    w1, w2, w3, w4 = _mix(f, tau1, tau2, tau3)
    if not (math.isfinite(w1) and math.isfinite(w2) and math.isfinite(w3) and math.isfinite(w4)):
        return False                        # NaN ordering in min/max: leave it to Python
    if lo <= w1 <= hi and lo <= w2 <= hi and lo <= w3 <= hi and lo <= w4 <= hi:
        new_onb[O_SATURATED] = 0.0
    else:
        w1, w2, w3, w4 = _mix_with_limits(f, tau1, tau2, tau3, lo, hi)
        new_onb[O_SATURATED] = 1.0
    if w1 < 0.0 or w2 < 0.0 or w3 < 0.0 or w4 < 0.0:
        return False                        # Python: math.sqrt domain error
    new_onb[O_CMD], new_onb[O_CMD + 1] = math.sqrt(w1), math.sqrt(w2)
    new_onb[O_CMD + 2], new_onb[O_CMD + 3] = math.sqrt(w3), math.sqrt(w4)
    return True


def _do_law(t: float, phi: float, theta: float, psi: float, ox: float, oy: float, oz: float,
            omega_r: float, phi_d: float, theta_d: float, psi_d: float, oxd: float, oyd: float,
            ozd: float, law: F64, k: F64, new: F64) -> tuple[bool, float, float, float]:
    """DOAttitudeController.tau_bar with Omega_dot_d = 0, eqs. (29)-(36); state into ``new``."""
    axd, ayd, azd = 0.0, 0.0, 0.0
    if not math.isfinite(phi + theta + psi + ox + oy + oz + omega_r + phi_d + theta_d + psi_d
                         + oxd + oyd + ozd + axd + ayd + azd):
        return False, 0.0, 0.0, 0.0
    t_prev = law[L_T_PREV]
    if t_prev != t_prev:
        dt = 0.0
    else:
        dt = t - t_prev
        if dt < 0.0:
            return False, 0.0, 0.0, 0.0     # Python: the clock went backwards
    new[L_T_PREV] = t
    L1, L2, L3, ks1, ks2, ks3 = k[0], k[1], k[2], k[3], k[4], k[5]
    l1, l2, l3, ge1, ge2, ge3, se1, se2, se3 = k[6], k[7], k[8], k[9], k[10], k[11], k[12], k[13], k[14]
    inv_eps, eta_max, lim = k[15], k[16], k[17]
    A11, A12, A13, A21, A22, A23, A31, A32, A33 = k[18], k[19], k[20], k[21], k[22], k[23], k[24], k[25], k[26]
    B1, B2, B3 = k[27], k[28], k[29]

    ex, ey, ez = ox - oxd, oy - oyd, oz - ozd
    sp, cp = math.sin(phi), math.cos(phi)
    tt, sec = math.tan(theta), 1.0 / math.cos(theta)
    Te1 = ex + sp * tt * ey + cp * tt * ez
    Te2 = cp * ey - sp * ez
    Te3 = sp * sec * ey + cp * sec * ez
    s1 = L1 * (phi - phi_d) + ex
    s2 = L2 * (theta - theta_d) + ey
    s3 = L3 * ((psi - psi_d + _PI) % _TWO_PI - _PI) + ez
    th1, th2, th3 = math.tanh(s1 * inv_eps), math.tanh(s2 * inv_eps), math.tanh(s3 * inv_eps)

    eta1, eta2, eta3 = law[L_ETA], law[L_ETA + 1], law[L_ETA + 2]
    if law[L_P_SET] == 0.0:
        p1, p2, p3 = -l1 * ex, -l2 * ey, -l3 * ez
    else:
        p1, p2, p3 = law[L_P], law[L_P + 1], law[L_P + 2]
        if dt > 0.0:
            p1 += dt * (-l1 * (-ks1 * s1 - L1 * Te1 - th1 * eta1))                   # (35)
            p2 += dt * (-l2 * (-ks2 * s2 - L2 * Te2 - th2 * eta2))
            p3 += dt * (-l3 * (-ks3 * s3 - L3 * Te3 - th3 * eta3))
            e1 = eta1 + dt * (ge1 * (th1 * s1 - se1 * eta1))                         # (34)
            e2 = eta2 + dt * (ge2 * (th2 * s2 - se2 * eta2))
            e3 = eta3 + dt * (ge3 * (th3 * s3 - se3 * eta3))
            eta1 = 0.0 if e1 < 0.0 else (eta_max if e1 > eta_max else e1)
            eta2 = 0.0 if e2 < 0.0 else (eta_max if e2 > eta_max else e2)
            eta3 = 0.0 if e3 < 0.0 else (eta_max if e3 > eta_max else e3)
            new[L_ETA], new[L_ETA + 1], new[L_ETA + 2] = eta1, eta2, eta3
    d1, d2, d3 = p1 + l1 * ex, p2 + l2 * ey, p3 + l3 * ez
    if d1 > lim or d1 < -lim:
        d1 = lim if d1 > 0 else -lim
        p1 = d1 - l1 * ex
    if d2 > lim or d2 < -lim:
        d2 = lim if d2 > 0 else -lim
        p2 = d2 - l2 * ey
    if d3 > lim or d3 < -lim:
        d3 = lim if d3 > 0 else -lim
        p3 = d3 - l3 * ez
    new[L_P_SET] = 1.0
    new[L_P], new[L_P + 1], new[L_P + 2] = p1, p2, p3
    new[L_D], new[L_D + 1], new[L_D + 2] = d1, d2, d3

    tau1 = ((-ks1 * s1 - L1 * Te1 - A11 * (oy * oz) - A21 * (-oy * omega_r) - A31 * -ox + axd) / B1
            + (-th1 * eta1 - d1) / B1)
    tau2 = ((-ks2 * s2 - L2 * Te2 - A12 * (ox * oz) - A22 * (ox * omega_r) - A32 * -oy + ayd) / B2
            + (-th2 * eta2 - d2) / B2)
    tau3 = ((-ks3 * s3 - L3 * Te3 - A13 * (ox * oy) - A23 * 0.0 - A33 * -oz + azd) / B3
            + (-th3 * eta3 - d3) / B3)
    new[L_LAST_S], new[L_LAST_S + 1], new[L_LAST_S + 2] = s1, s2, s3
    new[L_LAST_E], new[L_LAST_E + 1], new[L_LAST_E + 2] = ex, ey, ez
    new[L_LAST_TAU], new[L_LAST_TAU + 1], new[L_LAST_TAU + 2] = tau1, tau2, tau3
    new[L_RAN] = 1.0
    return True, tau1, tau2, tau3


def _nominal_law(t: float, phi: float, theta: float, psi: float, ox: float, oy: float, oz: float,
                 omega_r: float, phi_d: float, theta_d: float, psi_d: float, oxd: float, oyd: float,
                 ozd: float, law: F64, k: F64, new: F64) -> tuple[bool, float, float, float]:
    """NominalAttitudeController.tau_bar with Omega_dot_d = 0, eq. (32); state into ``new``."""
    axd, ayd, azd = 0.0, 0.0, 0.0
    # the Python law's isfinite(sum(euler) + sum(body_rates) + ...): sum() starts at 0
    total = ((((((0.0 + phi) + theta) + psi) + (((0.0 + ox) + oy) + oz)) + omega_r)
             + (((0.0 + phi_d) + theta_d) + psi_d)) + (((0.0 + oxd) + oyd) + ozd)
    total = total + (((0.0 + axd) + ayd) + azd)
    if not math.isfinite(total):
        return False, 0.0, 0.0, 0.0
    t_prev = law[L_T_PREV]
    if t_prev == t_prev and t - t_prev < 0.0:
        return False, 0.0, 0.0, 0.0
    new[L_T_PREV] = t
    L1, L2, L3, ks1, ks2, ks3 = k[0], k[1], k[2], k[3], k[4], k[5]
    A11, A12, A13, A21, A22, A23, A31, A32, A33 = k[18], k[19], k[20], k[21], k[22], k[23], k[24], k[25], k[26]
    B1, B2, B3 = k[27], k[28], k[29]
    # sliding_terms
    e_th1, e_th2 = phi - phi_d, theta - theta_d
    e_th3 = ((psi - psi_d) + _PI) % _TWO_PI - _PI
    ex, ey, ez = ox - oxd, oy - oyd, oz - ozd
    sp, cp = math.sin(phi), math.cos(phi)
    tt, sec = math.tan(theta), 1.0 / math.cos(theta)
    Te1, Te2, Te3 = ex + sp * tt * ey + cp * tt * ez, cp * ey - sp * ez, sp * sec * ey + cp * sec * ez
    s1, s2, s3 = L1 * e_th1 + ex, L2 * e_th2 + ey, L3 * e_th3 + ez
    # NominalModelTerms.nominal_torque
    tau1 = (-ks1 * s1 - L1 * Te1 - A11 * (oy * oz) - A21 * (-oy * omega_r) - A31 * (-ox) + axd) / B1
    tau2 = (-ks2 * s2 - L2 * Te2 - A12 * (ox * oz) - A22 * (ox * omega_r) - A32 * (-oy) + ayd) / B2
    tau3 = (-ks3 * s3 - L3 * Te3 - A13 * (ox * oy) - A23 * 0.0 - A33 * (-oz) + azd) / B3
    new[L_LAST_S], new[L_LAST_S + 1], new[L_LAST_S + 2] = s1, s2, s3
    new[L_LAST_E], new[L_LAST_E + 1], new[L_LAST_E + 2] = ex, ey, ez
    new[L_LAST_TAU], new[L_LAST_TAU + 1], new[L_LAST_TAU + 2] = tau1, tau2, tau3
    new[L_RAN] = 1.0
    return True, tau1, tau2, tau3


def advance_steps(first: int, n: int, every: int, dt: float, motors: bool, disturbed: bool,
                  st: F64, consts: F64, att_noise: F64, gyro_noise: F64, ring: F64,
                  ring_count: F64) -> tuple[int, int]:
    """Run physics steps ``first .. first + n - 1`` (SimulatedWorld.advance's loop).

    ``st``: the mutable state (layout ``S_*``: body, rotor command, onboard loop, law, noise
    indices, scratch); ``consts``: dyn, the law's constants, dist (layout ``C_*``). Updates
    ``st`` one step at a time (a step is committed whole or not at all), records each new
    state in the sensor ring (``ring_count[0]`` rows recorded so far), and returns (steps done,
    status): DONE, or HAND_OVER / NEED_NOISE at the first step not done (the caller runs it
    in Python, which raises or refills the noise block, and calls again).
    """
    body = st[S_BODY:S_BODY + B_SIZE]
    cmd = st[S_CMD:S_CMD + 4]
    onb = st[S_ONB:S_ONB + O_SIZE]
    law = st[S_LAW:S_LAW + L_SIZE]
    noise = st[S_NOISE:S_NOISE + 4]
    o = S_SCRATCH
    new_body = st[o:o + B_SIZE]
    new_onb = st[o + B_SIZE:o + B_SIZE + O_SIZE]
    new_law = st[o + B_SIZE + O_SIZE:o + B_SIZE + O_SIZE + L_SIZE]
    o += B_SIZE + O_SIZE + L_SIZE
    tq, fo, new_cmd = st[o:o + 3], st[o + 3:o + 6], st[o + 6:o + 10]
    dyn = consts[C_DYN:C_DYN + D_SIZE]
    k = consts[C_GAINS:C_GAINS + 30]
    dist = consts[C_DIST:]
    cap = ring.shape[0]
    n_att, n_gyro = att_noise.shape[0], gyro_noise.shape[0]
    for i in range(n):
        kk = first + i
        onboard_due = kk % every == 0
        ai, gi = int(noise[N_ATT_I]), int(noise[N_GYRO_I])
        new_cmd[:] = cmd
        if onboard_due:
            if motors:
                qw, qx, qy, qz = body[B_Q], body[B_Q + 1], body[B_Q + 2], body[B_Q + 3]
                ox, oy, oz = body[B_RATES], body[B_RATES + 1], body[B_RATES + 2]
                if noise[N_ATT_ON] != 0.0:
                    if ai >= n_att:
                        return i, NEED_NOISE
                    # noisy_attitude: q (x) (1, e/2), normalized
                    ex, ey, ez = 0.5 * att_noise[ai, 0], 0.5 * att_noise[ai, 1], 0.5 * att_noise[ai, 2]
                    ai += 1
                    mw = qw * 1.0 - qx * ex - qy * ey - qz * ez
                    mx = qw * ex + qx * 1.0 + qy * ez - qz * ey
                    my = qw * ey - qx * ez + qy * 1.0 + qz * ex
                    mz = qw * ez + qx * ey - qy * ex + qz * 1.0
                    nrm = math.sqrt(mw * mw + mx * mx + my * my + mz * mz)
                    if not nrm > 0.0 or not math.isfinite(nrm):
                        return i, HAND_OVER         # Python: quat_normalize raises
                    qw, qx, qy, qz = mw / nrm, mx / nrm, my / nrm, mz / nrm
                if noise[N_GYRO_ON] != 0.0:
                    if gi >= n_gyro:
                        return i, NEED_NOISE
                    ox, oy, oz = ox + gyro_noise[gi, 0], oy + gyro_noise[gi, 1], oz + gyro_noise[gi, 2]
                    gi += 1
                if not _onboard_step(kk * dt, qw, qx, qy, qz, ox, oy, oz, cmd, dyn, onb, law, k,
                                     new_onb, new_law):
                    return i, HAND_OVER
                new_cmd[:] = new_onb[O_CMD:O_CMD + 4]
            else:
                new_cmd[:] = 0.0
        if disturbed:
            _disturbance(dist, kk * dt, tq, fo)
        else:
            tq[:] = 0.0
            fo[:] = 0.0
        if not _physics_step(body, new_cmd, dt, dyn, tq, fo, new_body):
            return i, HAND_OVER
        # commit the step
        body[:] = new_body
        cmd[:] = new_cmd
        if onboard_due and motors:
            onb[:] = new_onb
            law[:] = new_law
        noise[N_ATT_I], noise[N_GYRO_I] = ai, gi
        row = int(ring_count[0]) % cap
        ring[row, R_T] = (kk + 1) * dt
        ring[row, R_POS:R_POS + 13] = body[B_POS:B_POS + 13]
        ring_count[0] += 1
    return n, DONE


KernelFn = Callable[[int, int, int, float, bool, bool, F64, F64, F64, F64, F64, F64], tuple[int, int]]


def _compile() -> KernelFn | None:
    """The numba-compiled :func:`advance_steps`, or None (numba missing, or QUADII_JIT=0).

    Compiled once per machine (``cache=True`` keeps the machine code beside this file) with
    numba's defaults: no fastmath, so the arithmetic is IEEE double as in Python;
    ``error_model="numpy"`` so that a division the checks above let through gives inf/NaN as
    the Python code would compute it, never an exception from inside the loop. The helpers
    are compiled too (the module's names are rebound to them: the compiled loop calls them).
    """
    if os.environ.get("QUADII_JIT", "1").strip().lower() in ("0", "false", "no", "off"):
        return None
    try:
        import numba
    except ImportError:
        log.warning("numba is not installed: the simulated world runs its plain-Python loop (about 4x slower)")
        return None
    jit = numba.njit(cache=True, error_model="numpy")
    g = globals()
    for name in ("_rotor_terms", "_rates", "_physics_step", "_ground_contact", "_quat_from_euler",
                 "_euler_from_quat", "_disturbance", "_mix", "_fits", "_mix_with_limits",
                 "_onboard_step", "_do_law", "_nominal_law"):
        g[name] = jit(g[name])
    return cast(KernelFn, jit(advance_steps))


def _warm_up(fn: KernelFn) -> None:
    """Compile (first run on a machine) or load the cached code now: a zero-step call with
    arrays of the types the world passes, so no simulated vehicle stalls at its first step."""
    fn(0, 0, 1, 0.001, False, False, np.zeros(S_SIZE), np.zeros(C_DIST + 9), np.zeros((0, 3)),
       np.zeros((0, 3)), np.zeros((2, R_SIZE)), np.zeros(1))


_KERNEL: KernelFn | None = None
_KERNEL_TRIED = False


def kernel() -> KernelFn | None:
    """The compiled world loop (compiled or loaded on first use), or None when it is not there.

    A compilation that fails (a numba that cannot build it on this platform) is logged as a
    warning and the plain-Python loop is used: slower, the same results.
    """
    global _KERNEL, _KERNEL_TRIED
    if not _KERNEL_TRIED:
        _KERNEL_TRIED = True
        fn = _compile()
        if fn is not None:
            try:
                _warm_up(fn)
            except Exception as err:       # numba's errors have no common base class worth naming
                log.warning("the compiled world loop failed to build (%s: %s): running the "
                            "plain-Python loop (about 4x slower)", type(err).__name__, err)
                fn = None
        _KERNEL = fn
    return _KERNEL
