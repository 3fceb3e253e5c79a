"""Rigid-body dynamics of the quadrotor, eqs. (1)-(10), with motors and ground contact.

Frames: world ENU (z up), body FLU; attitude as a unit quaternion (w, x, y, z)
body -> world, so the model has no Euler singularity (the controllers use the
Euler angles of eq. (2), the model does not need them).

Equations integrated (erratum 1: eq. (4) has ``J Omega_dot``):

    xi_ddot     = (b f_bar / m) R e3 - (K_xi / m) xi_dot - g e3 + F_ext / m        (10)
    J Omega_dot = tau - tau_g - K_Theta Omega + d(t) - Omega x J Omega             (4), (6)
    q_dot       = 1/2 q (x) (0, Omega)                                             (2)
    omega_i_dot = (omega_cmd_i - omega_i) / T_m                                    motors

with tau from eq. (7) and the gyroscopic torque ``tau_g = Omega x (J_r omega_r e3)``,
``omega_r = sum_i s_i omega_i`` with the spin directions s_i of
:data:`quadii.model.params.ROTOR_SPIN`. (The paper's sign (-1)^(i+1) in tau_g
belongs to the opposite spin convention from its own yaw-drag sign in eq. (7);
we keep eq. (7) and use the physically consistent gyroscopic sign. J_r is
1e-7 kg m^2, so the term is tiny either way.)

Integration: classical RK4 with a fixed step; the motors follow their exact
first-order solution inside the step (the command is held over the step),
evaluated at the RK4 stage times. Written on plain floats for speed: the
simulator runs this at 1 kHz and must stay far faster than real time.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from quadii.model.params import ROTOR_SPIN, VehicleParams
from quadii.rotation import euler_from_quat, quat_from_euler
from quadii.types import IDENTITY_QUAT, ZERO3, Quat, Vec3

Rotor4 = tuple[float, float, float, float]


class RigidBodyState(NamedTuple):
    """The simulated vehicle's true state (a NamedTuple: immutable and cheap to build at 1 kHz).

    Attributes:
        position: world ENU, m.  velocity: world ENU, m/s.
        attitude: body FLU -> world ENU quaternion (w, x, y, z).
        body_rates: Omega, body FLU, rad/s.
        rotor_speeds: omega_1..4, rad/s (always >= 0).
        on_ground: resting on the ground plane z = 0.
    """

    position: Vec3 = ZERO3
    velocity: Vec3 = ZERO3
    attitude: Quat = IDENTITY_QUAT
    body_rates: Vec3 = ZERO3
    rotor_speeds: Rotor4 = (0.0, 0.0, 0.0, 0.0)
    on_ground: bool = False

    def is_finite(self) -> bool:
        return math.isfinite(sum(self.position) + sum(self.velocity) + sum(self.attitude)
                             + sum(self.body_rates) + sum(self.rotor_speeds))


#: RigidBodyState built from its field tuple without the generated Python-level __new__ (what
#: NamedTuple._make does too): half the cost of RigidBodyState(...), once per physics step
_new_state = tuple.__new__


def hover_state(params: VehicleParams, position: Vec3 = (0.0, 0.0, 1.0), yaw: float = 0.0) -> RigidBodyState:
    """A state at rest in the air with every rotor at the hover speed of ``params``."""
    omega = math.sqrt(params.hover_collective / 4.0)
    return RigidBodyState(position=position, attitude=quat_from_euler(0.0, 0.0, yaw),
                          rotor_speeds=(omega, omega, omega, omega), on_ground=position[2] <= 0.0)


class QuadrotorDynamics:
    """The true world's quadrotor: ``step(state, omega_cmd, ...) -> state``. Pure, no I/O."""

    def __init__(self, params: VehicleParams) -> None:
        self.params = params
        self._tm = params.motor.time_constant_s
        self._wmin = params.motor.omega_min_radps
        self._wmax = params.motor.omega_max_radps
        inv_m = 1.0 / params.mass_kg
        jx, jy, jz = params.inertia_kgm2
        ijx, ijy, ijz = 1.0 / jx, 1.0 / jy, 1.0 / jz
        kx, ky, kz = params.translational_damping
        kr, kp, kq = params.rotational_damping
        self._inv_m = inv_m
        #: what _rotor_terms needs, one tuple (unpacked at once, three times per step)
        self._rotor_k = (params.thrust_coefficient, inv_m, params.roll_pitch_torque_factor,
                         params.drag_coefficient, params.rotor_inertia_kgm2, *ROTOR_SPIN,
                         ijx, ijy, ijz)
        # eqs. (10) and (4) divided through by m and J once: K_xi / m, K_Theta / J and the
        # inertia differences of Omega x J Omega over J, so a stage needs no division
        self._k = (params.gravity_mps2, kx * inv_m, ky * inv_m, kz * inv_m, kr * ijx, kp * ijy, kq * ijz,
                   (jz - jy) * ijx, (jx - jz) * ijy, (jy - jx) * ijz)
        self._decay_dt, self._e_half = 0.0, 1.0       # cached exp(-dt / 2 T_m) for the last dt

    def step(
        self,
        state: RigidBodyState,
        omega_cmd: Rotor4,
        dt: float,
        torque_disturbance: Vec3 = ZERO3,
        force_disturbance: Vec3 = ZERO3,
    ) -> RigidBodyState:
        """Advance ``dt`` seconds with the rotor command held.

        Args:
            omega_cmd: commanded rotor speeds, rad/s (clamped to the motor limits).
            torque_disturbance: d(t) of eq. (6), body FLU, N m.
            force_disturbance: external force, world ENU, N (Remark 3's horizontal wind).
        """
        lo, hi = self._wmin, self._wmax              # the command within [omega_min, omega_max]
        c1, c2, c3, c4 = omega_cmd
        c1 = lo if c1 < lo else (hi if c1 > hi else c1)
        c2 = lo if c2 < lo else (hi if c2 > hi else c2)
        c3 = lo if c3 < lo else (hi if c3 > hi else c3)
        c4 = lo if c4 < lo else (hi if c4 > hi else c4)
        r1, r2, r3, r4 = state.rotor_speeds
        rotor = self._rotor_terms
        if self._tm > 0.0:
            # exact first-order response to a held command, at the RK4 stage times
            if dt != self._decay_dt:
                self._decay_dt, self._e_half = dt, math.exp(-0.5 * dt / self._tm)
            e_half = self._e_half
            e_full = e_half * e_half
            w_end: Rotor4 = (c1 + (r1 - c1) * e_full, c2 + (r2 - c2) * e_full,
                             c3 + (r3 - c3) * e_full, c4 + (r4 - c4) * e_full)
            f_start = rotor(r1, r2, r3, r4, torque_disturbance)
            f_half = rotor(c1 + (r1 - c1) * e_half, c2 + (r2 - c2) * e_half,
                           c3 + (r3 - c3) * e_half, c4 + (r4 - c4) * e_half, torque_disturbance)
            f_end = rotor(w_end[0], w_end[1], w_end[2], w_end[3], torque_disturbance)
        else:
            # ideal motors follow the command at once
            w_end = (c1, c2, c3, c4)
            f_start = f_half = f_end = rotor(c1, c2, c3, c4, torque_disturbance)

        # The four RK4 stages are written out on local floats: at 1 kHz the call and tuple
        # layers of a generic right-hand-side function cost as much as its arithmetic.
        # Stage k evaluates, at its (v, q, Omega) and rotor terms (a_T, alpha, gyro):
        #   a       = a_T R(q) e3 - (K_xi/m) v + F_ext/m - g e3                        (10)
        #   q_dot   = 1/2 q (x) (0, Omega)                                              (2)
        #   Omega_dot = alpha - gyro - (K_Theta/J) Omega - (Omega x J Omega)/J       (4), (6)
        g, kxm, kym, kzm, krx, kpy, kqz, jzy, jxz, jyx = self._k
        inv_m = self._inv_m
        fx, fy, fz = force_disturbance
        bx, by, bz = fx * inv_m, fy * inv_m, fz * inv_m - g     # acceleration independent of the state
        px, py, pz = state.position
        vx, vy, vz = state.velocity
        qw, qx, qy, qz = state.attitude
        ox, oy, oz = state.body_rates
        h = 0.5 * dt

        # stage 1: at t, the state itself
        a_t, al1, al2, al3, gy1, gy2 = f_start
        zx = 2.0 * (qx * qz + qw * qy)                 # R e3: third column of R(q), eq. (1)
        zy = 2.0 * (qy * qz - qw * qx)
        zz = 1.0 - 2.0 * (qx * qx + qy * qy)
        ax1 = a_t * zx - kxm * vx + bx
        ay1 = a_t * zy - kym * vy + by
        az1 = a_t * zz - kzm * vz + bz
        dw1 = -0.5 * (qx * ox + qy * oy + qz * oz)
        dx1 = 0.5 * (qw * ox + qy * oz - qz * oy)
        dy1 = 0.5 * (qw * oy - qx * oz + qz * ox)
        dz1 = 0.5 * (qw * oz + qx * oy - qy * ox)
        ox1 = al1 - gy1 * oy - krx * ox - jzy * oy * oz
        oy1 = al2 + gy2 * ox - kpy * oy - jxz * ox * oz
        oz1 = al3 - kqz * oz - jyx * ox * oy

        # stage 2: at t + dt/2 along stage 1
        vx2, vy2, vz2 = vx + h * ax1, vy + h * ay1, vz + h * az1
        sw, sx, sy, sz = qw + h * dw1, qx + h * dx1, qy + h * dy1, qz + h * dz1
        sox, soy, soz = ox + h * ox1, oy + h * oy1, oz + h * oz1
        a_t, al1, al2, al3, gy1, gy2 = f_half
        zx = 2.0 * (sx * sz + sw * sy)
        zy = 2.0 * (sy * sz - sw * sx)
        zz = 1.0 - 2.0 * (sx * sx + sy * sy)
        ax2 = a_t * zx - kxm * vx2 + bx
        ay2 = a_t * zy - kym * vy2 + by
        az2 = a_t * zz - kzm * vz2 + bz
        dw2 = -0.5 * (sx * sox + sy * soy + sz * soz)
        dx2 = 0.5 * (sw * sox + sy * soz - sz * soy)
        dy2 = 0.5 * (sw * soy - sx * soz + sz * sox)
        dz2 = 0.5 * (sw * soz + sx * soy - sy * sox)
        ox2 = al1 - gy1 * soy - krx * sox - jzy * soy * soz
        oy2 = al2 + gy2 * sox - kpy * soy - jxz * sox * soz
        oz2 = al3 - kqz * soz - jyx * sox * soy

        # stage 3: at t + dt/2 along stage 2 (same rotor terms)
        vx3, vy3, vz3 = vx + h * ax2, vy + h * ay2, vz + h * az2
        sw, sx, sy, sz = qw + h * dw2, qx + h * dx2, qy + h * dy2, qz + h * dz2
        sox, soy, soz = ox + h * ox2, oy + h * oy2, oz + h * oz2
        zx = 2.0 * (sx * sz + sw * sy)
        zy = 2.0 * (sy * sz - sw * sx)
        zz = 1.0 - 2.0 * (sx * sx + sy * sy)
        ax3 = a_t * zx - kxm * vx3 + bx
        ay3 = a_t * zy - kym * vy3 + by
        az3 = a_t * zz - kzm * vz3 + bz
        dw3 = -0.5 * (sx * sox + sy * soy + sz * soz)
        dx3 = 0.5 * (sw * sox + sy * soz - sz * soy)
        dy3 = 0.5 * (sw * soy - sx * soz + sz * sox)
        dz3 = 0.5 * (sw * soz + sx * soy - sy * sox)
        ox3 = al1 - gy1 * soy - krx * sox - jzy * soy * soz
        oy3 = al2 + gy2 * sox - kpy * soy - jxz * sox * soz
        oz3 = al3 - kqz * soz - jyx * sox * soy

        # stage 4: at t + dt along stage 3
        vx4, vy4, vz4 = vx + dt * ax3, vy + dt * ay3, vz + dt * az3
        sw, sx, sy, sz = qw + dt * dw3, qx + dt * dx3, qy + dt * dy3, qz + dt * dz3
        sox, soy, soz = ox + dt * ox3, oy + dt * oy3, oz + dt * oz3
        a_t, al1, al2, al3, gy1, gy2 = f_end
        zx = 2.0 * (sx * sz + sw * sy)
        zy = 2.0 * (sy * sz - sw * sx)
        zz = 1.0 - 2.0 * (sx * sx + sy * sy)
        ax4 = a_t * zx - kxm * vx4 + bx
        ay4 = a_t * zy - kym * vy4 + by
        az4 = a_t * zz - kzm * vz4 + bz
        dw4 = -0.5 * (sx * sox + sy * soy + sz * soz)
        dx4 = 0.5 * (sw * sox + sy * soz - sz * soy)
        dy4 = 0.5 * (sw * soy - sx * soz + sz * sox)
        dz4 = 0.5 * (sw * soz + sx * soy - sy * sox)
        ox4 = al1 - gy1 * soy - krx * sox - jzy * soy * soz
        oy4 = al2 + gy2 * sox - kpy * soy - jxz * sox * soz
        oz4 = al3 - kqz * soz - jyx * sox * soy

        s = dt / 6.0
        nqw = qw + s * (dw1 + 2.0 * (dw2 + dw3) + dw4)
        nqx = qx + s * (dx1 + 2.0 * (dx2 + dx3) + dx4)
        nqy = qy + s * (dy1 + 2.0 * (dy2 + dy3) + dy4)
        nqz = qz + s * (dz1 + 2.0 * (dz2 + dz3) + dz4)
        n = 1.0 / math.sqrt(nqw * nqw + nqx * nqx + nqy * nqy + nqz * nqz)
        new_z = pz + s * (vz + 2.0 * (vz2 + vz3) + vz4)
        new = _new_state(RigidBodyState, (
            (px + s * (vx + 2.0 * (vx2 + vx3) + vx4), py + s * (vy + 2.0 * (vy2 + vy3) + vy4), new_z),
            (vx + s * (ax1 + 2.0 * (ax2 + ax3) + ax4), vy + s * (ay1 + 2.0 * (ay2 + ay3) + ay4),
             vz + s * (az1 + 2.0 * (az2 + az3) + az4)),
            (nqw * n, nqx * n, nqy * n, nqz * n),
            (ox + s * (ox1 + 2.0 * (ox2 + ox3) + ox4), oy + s * (oy1 + 2.0 * (oy2 + oy3) + oy4),
             oz + s * (oz1 + 2.0 * (oz2 + oz3) + oz4)),
            w_end,
            False,
        ))
        if new_z > 0.0:
            return new
        return self._ground_contact(new)

    def _rotor_terms(self, w1: float, w2: float, w3: float, w4: float,
                     torque_disturbance: Vec3) -> tuple[float, float, float, float, float, float]:
        """What the rotors at speeds w (rad/s) and d(t) (N m) give one RK4 stage.

        Returns (a_T, alpha_1..3, g_1, g_2): the thrust acceleration b f_bar / m (m/s^2), the
        angular accelerations (tau_i of eq. 7 + d_i) / J_i (rad/s^2), and the gyroscopic
        coefficients J_r omega_r / J_x, J_r omega_r / J_y (1/s) of tau_g = Omega x (J_r omega_r e3).
        """
        b, inv_m, k, cd, jr, s1, s2, s3, s4, ijx, ijy, ijz = self._rotor_k
        q1, q2, q3, q4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
        d1, d2, d3 = torque_disturbance
        jr_or = jr * (s1 * w1 + s2 * w2 + s3 * w3 + s4 * w4)
        return (b * (q1 + q2 + q3 + q4) * inv_m,
                (k * (-q1 - q2 + q3 + q4) + d1) * ijx, (k * (-q1 + q2 + q3 - q4) + d2) * ijy,
                (cd * (q1 - q2 + q3 - q4) + d3) * ijz, jr_or * ijx, jr_or * ijy)

    def _ground_contact(self, s: RigidBodyState) -> RigidBodyState:
        """The ground plane z = 0: no falling through; at rest on it, level and still.

        A vehicle that touches down keeps its heading and loses its roll, pitch,
        rates and velocity (a stiff, high-friction floor: enough for take-off and
        landing, not a crash model).
        """
        if s.position[2] > 0.0:
            return s
        if s.velocity[2] > 0.0:
            # lifting off from below the plane: put it on the plane, keep the climb
            return s._replace(position=(s.position[0], s.position[1], 0.0))
        yaw = euler_from_quat(s.attitude)[2]
        return s._replace(position=(s.position[0], s.position[1], 0.0), velocity=ZERO3,
                       attitude=quat_from_euler(0.0, 0.0, yaw), body_rates=ZERO3, on_ground=True)
