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
from collections.abc import Callable
from typing import NamedTuple

from quadii.model.params import ROTOR_SPIN, VehicleParams
from quadii.rotation import euler_from_quat, quat_from_euler
from quadii.types import IDENTITY_QUAT, ZERO3, Quat, Vec3

Rotor4 = tuple[float, float, float, float]
_Deriv = Callable[[float, float, float, float, float, float, float, float, float, float,
                   tuple[float, ...], tuple[float, ...]], tuple[float, ...]]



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
        self._b = params.thrust_coefficient
        self._k_rp = params.roll_pitch_torque_factor
        self._cd = params.drag_coefficient
        self._jr = params.rotor_inertia_kgm2
        self._s1, self._s2, self._s3, self._s4 = ROTOR_SPIN
        self._deriv = self._make_deriv()
        self._decay_dt, self._e_half = 0.0, 1.0       # cached exp(-dt / 2 T_m) for the last dt

    def clamp_command(self, omega_cmd: Rotor4) -> Rotor4:
        """Rotor-speed commands within [omega_min, omega_max], rad/s."""
        lo, hi = self._wmin, self._wmax
        a, b, c, d = omega_cmd
        return (lo if a < lo else (hi if a > hi else a), lo if b < lo else (hi if b > hi else b),
                lo if c < lo else (hi if c > hi else c), lo if d < lo else (hi if d > hi else d))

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
        c1, c2, c3, c4 = self.clamp_command(omega_cmd)
        r1, r2, r3, r4 = state.rotor_speeds
        forces = self._rotor_forces
        if self._tm > 0.0:
            # exact first-order response to a held command, at the RK4 stage times
            if dt != self._decay_dt:
                self._decay_dt, self._e_half = dt, math.exp(-0.5 * dt / self._tm)
            e_half = self._e_half
            e_full = e_half * e_half
            f_start = forces(r1, r2, r3, r4)
            f_half = forces(c1 + (r1 - c1) * e_half, c2 + (r2 - c2) * e_half,
                            c3 + (r3 - c3) * e_half, c4 + (r4 - c4) * e_half)
            w_end: Rotor4 = (c1 + (r1 - c1) * e_full, c2 + (r2 - c2) * e_full,
                             c3 + (r3 - c3) * e_full, c4 + (r4 - c4) * e_full)
            f_end = forces(*w_end)
        else:
            # ideal motors follow the command at once
            w_end = (c1, c2, c3, c4)
            f_start = f_half = f_end = forces(c1, c2, c3, c4)

        px, py, pz = state.position
        vx, vy, vz = state.velocity
        qw, qx, qy, qz = state.attitude
        ox, oy, oz = state.body_rates
        dist = (*torque_disturbance, *force_disturbance)
        deriv = self._deriv
        h = 0.5 * dt
        # classical RK4; stage k: (acceleration, quaternion rate, angular acceleration)
        ax1, ay1, az1, dw1, dx1, dy1, dz1, ox1, oy1, oz1 = deriv(
            vx, vy, vz, qw, qx, qy, qz, ox, oy, oz, f_start, dist)
        vx2, vy2, vz2 = vx + h * ax1, vy + h * ay1, vz + h * az1
        ax2, ay2, az2, dw2, dx2, dy2, dz2, ox2, oy2, oz2 = deriv(
            vx2, vy2, vz2, qw + h * dw1, qx + h * dx1, qy + h * dy1, qz + h * dz1,
            ox + h * ox1, oy + h * oy1, oz + h * oz1, f_half, dist)
        vx3, vy3, vz3 = vx + h * ax2, vy + h * ay2, vz + h * az2
        ax3, ay3, az3, dw3, dx3, dy3, dz3, ox3, oy3, oz3 = deriv(
            vx3, vy3, vz3, qw + h * dw2, qx + h * dx2, qy + h * dy2, qz + h * dz2,
            ox + h * ox2, oy + h * oy2, oz + h * oz2, f_half, dist)
        vx4, vy4, vz4 = vx + dt * ax3, vy + dt * ay3, vz + dt * az3
        ax4, ay4, az4, dw4, dx4, dy4, dz4, ox4, oy4, oz4 = deriv(
            vx4, vy4, vz4, qw + dt * dw3, qx + dt * dx3, qy + dt * dy3, qz + dt * dz3,
            ox + dt * ox3, oy + dt * oy3, oz + dt * oz3, f_end, dist)
        s = dt / 6.0
        nqw = qw + s * (dw1 + 2.0 * (dw2 + dw3) + dw4)
        nqx = qx + s * (dx1 + 2.0 * (dx2 + dx3) + dx4)
        nqy = qy + s * (dy1 + 2.0 * (dy2 + dy3) + dy4)
        nqz = qz + s * (dz1 + 2.0 * (dz2 + dz3) + dz4)
        n = 1.0 / math.sqrt(nqw * nqw + nqx * nqx + nqy * nqy + nqz * nqz)
        new = RigidBodyState(
            position=(px + s * (vx + 2.0 * (vx2 + vx3) + vx4),
                      py + s * (vy + 2.0 * (vy2 + vy3) + vy4),
                      pz + s * (vz + 2.0 * (vz2 + vz3) + vz4)),
            velocity=(vx + s * (ax1 + 2.0 * (ax2 + ax3) + ax4),
                      vy + s * (ay1 + 2.0 * (ay2 + ay3) + ay4),
                      vz + s * (az1 + 2.0 * (az2 + az3) + az4)),
            attitude=(nqw * n, nqx * n, nqy * n, nqz * n),
            body_rates=(ox + s * (ox1 + 2.0 * (ox2 + ox3) + ox4),
                        oy + s * (oy1 + 2.0 * (oy2 + oy3) + oy4),
                        oz + s * (oz1 + 2.0 * (oz2 + oz3) + oz4)),
            rotor_speeds=w_end,
            on_ground=False,
        )
        if new.position[2] > 0.0:
            return new
        return self._ground_contact(new)

    def _rotor_forces(self, w1: float, w2: float, w3: float, w4: float) -> tuple[float, ...]:
        """(thrust N, tau_1..3 N m of eq. 7, J_r omega_r) for rotor speeds w (rad/s)."""
        q1, q2, q3, q4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
        k = self._k_rp
        return (self._b * (q1 + q2 + q3 + q4), k * (-q1 - q2 + q3 + q4), k * (-q1 + q2 + q3 - q4),
                self._cd * (q1 - q2 + q3 - q4),
                self._jr * (self._s1 * w1 + self._s2 * w2 + self._s3 * w3 + self._s4 * w4))

    def _make_deriv(self) -> _Deriv:
        """The right-hand side with every parameter bound as a local (no attribute lookups)."""
        p = self.params
        inv_m = 1.0 / p.mass_kg
        g = p.gravity_mps2
        jx, jy, jz = p.inertia_kgm2
        ijx, ijy, ijz = 1.0 / jx, 1.0 / jy, 1.0 / jz
        jzy, jxz, jyx = jz - jy, jx - jz, jy - jx
        kx, ky, kz = p.translational_damping
        kr, kp, kq = p.rotational_damping

        def deriv(vx: float, vy: float, vz: float, qw: float, qx: float, qy: float, qz: float,
                  ox: float, oy: float, oz: float, f: tuple[float, ...],
                  dist: tuple[float, ...]) -> tuple[float, ...]:
            """(xi_ddot, q_dot, Omega_dot) for the state and the rotor forces f."""
            thrust, tau1, tau2, tau3, jr_or = f
            # R e3: third column of the rotation matrix of q (eq. 1)
            zx = 2.0 * (qx * qz + qw * qy)
            zy = 2.0 * (qy * qz - qw * qx)
            zz = 1.0 - 2.0 * (qx * qx + qy * qy)
            return (
                (thrust * zx - kx * vx + dist[3]) * inv_m,                                 # (10)
                (thrust * zy - ky * vy + dist[4]) * inv_m,
                (thrust * zz - kz * vz + dist[5]) * inv_m - g,
                -0.5 * (qx * ox + qy * oy + qz * oz),                                      # q_dot
                0.5 * (qw * ox + qy * oz - qz * oy),
                0.5 * (qw * oy - qx * oz + qz * ox),
                0.5 * (qw * oz + qx * oy - qy * ox),
                (tau1 - jr_or * oy - kr * ox + dist[0] - jzy * oy * oz) * ijx,             # (4), (6)
                (tau2 + jr_or * ox - kp * oy + dist[1] - jxz * ox * oz) * ijy,
                (tau3 - kq * oz + dist[2] - jyx * ox * oy) * ijz,
            )

        return deriv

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
