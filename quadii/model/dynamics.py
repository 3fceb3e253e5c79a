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
        self._deriv = self._make_deriv()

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
        if self._tm > 0.0:
            # exact first-order response to a held command, at the RK4 stage times
            e_half = math.exp(-0.5 * dt / self._tm)
            e_full = e_half * e_half
            w_start: tuple[float, ...] = (r1, r2, r3, r4)
            w_half: tuple[float, ...] = (c1 + (r1 - c1) * e_half, c2 + (r2 - c2) * e_half,
                                         c3 + (r3 - c3) * e_half, c4 + (r4 - c4) * e_half)
            w_end: tuple[float, ...] = (c1 + (r1 - c1) * e_full, c2 + (r2 - c2) * e_full,
                                        c3 + (r3 - c3) * e_full, c4 + (r4 - c4) * e_full)
        else:
            # ideal motors follow the command at once
            w_start = w_half = w_end = (c1, c2, c3, c4)

        px, py, pz = state.position
        vx, vy, vz = state.velocity
        qw, qx, qy, qz = state.attitude
        ox, oy, oz = state.body_rates
        dist = (*torque_disturbance, *force_disturbance)
        deriv = self._deriv

        a = deriv(vx, vy, vz, qw, qx, qy, qz, ox, oy, oz, w_start, dist)
        h = 0.5 * dt
        b = deriv(vx + h * a[3], vy + h * a[4], vz + h * a[5],
                  qw + h * a[6], qx + h * a[7], qy + h * a[8], qz + h * a[9],
                  ox + h * a[10], oy + h * a[11], oz + h * a[12], w_half, dist)
        c = deriv(vx + h * b[3], vy + h * b[4], vz + h * b[5],
                  qw + h * b[6], qx + h * b[7], qy + h * b[8], qz + h * b[9],
                  ox + h * b[10], oy + h * b[11], oz + h * b[12], w_half, dist)
        d = deriv(vx + dt * c[3], vy + dt * c[4], vz + dt * c[5],
                  qw + dt * c[6], qx + dt * c[7], qy + dt * c[8], qz + dt * c[9],
                  ox + dt * c[10], oy + dt * c[11], oz + dt * c[12], w_end, dist)
        s = dt / 6.0
        nqw = qw + s * (a[6] + 2.0 * (b[6] + c[6]) + d[6])
        nqx = qx + s * (a[7] + 2.0 * (b[7] + c[7]) + d[7])
        nqy = qy + s * (a[8] + 2.0 * (b[8] + c[8]) + d[8])
        nqz = qz + s * (a[9] + 2.0 * (b[9] + c[9]) + d[9])
        n = 1.0 / math.sqrt(nqw * nqw + nqx * nqx + nqy * nqy + nqz * nqz)
        new = RigidBodyState(
            position=(px + s * (a[0] + 2.0 * (b[0] + c[0]) + d[0]),
                      py + s * (a[1] + 2.0 * (b[1] + c[1]) + d[1]),
                      pz + s * (a[2] + 2.0 * (b[2] + c[2]) + d[2])),
            velocity=(vx + s * (a[3] + 2.0 * (b[3] + c[3]) + d[3]),
                      vy + s * (a[4] + 2.0 * (b[4] + c[4]) + d[4]),
                      vz + s * (a[5] + 2.0 * (b[5] + c[5]) + d[5])),
            attitude=(nqw * n, nqx * n, nqy * n, nqz * n),
            body_rates=(ox + s * (a[10] + 2.0 * (b[10] + c[10]) + d[10]),
                        oy + s * (a[11] + 2.0 * (b[11] + c[11]) + d[11]),
                        oz + s * (a[12] + 2.0 * (b[12] + c[12]) + d[12])),
            rotor_speeds=(w_end[0], w_end[1], w_end[2], w_end[3]),
            on_ground=False,
        )
        if new.position[2] > 0.0:
            return new
        return self._ground_contact(new)

    def _make_deriv(self) -> _Deriv:
        """The right-hand side with every parameter bound as a local (no attribute lookups)."""
        p = self.params
        inv_m = 1.0 / p.mass_kg
        b, g = p.thrust_coefficient, p.gravity_mps2
        k_rp, cd = p.roll_pitch_torque_factor, p.drag_coefficient
        jx, jy, jz = p.inertia_kgm2
        ijx, ijy, ijz = 1.0 / jx, 1.0 / jy, 1.0 / jz
        jzy, jxz, jyx = jz - jy, jx - jz, jy - jx
        jr = p.rotor_inertia_kgm2
        kx, ky, kz = p.translational_damping
        kr, kp, kq = p.rotational_damping
        s1, s2, s3, s4 = ROTOR_SPIN

        def deriv(vx: float, vy: float, vz: float, qw: float, qx: float, qy: float, qz: float,
                  ox: float, oy: float, oz: float, w: tuple[float, ...],
                  dist: tuple[float, ...]) -> tuple[float, ...]:
            """Time derivative of (position, velocity, quaternion, body rates)."""
            w1, w2, w3, w4 = w[0] * w[0], w[1] * w[1], w[2] * w[2], w[3] * w[3]
            thrust = b * (w1 + w2 + w3 + w4)  # N, along body z (eq. 7)
            # R e3: third column of the rotation matrix of q (eq. 1)
            zx = 2.0 * (qx * qz + qw * qy)
            zy = 2.0 * (qy * qz - qw * qx)
            zz = 1.0 - 2.0 * (qx * qx + qy * qy)
            # torques of eq. (7); gyroscopic tau_g = J_r omega_r (Omega x e3)
            jr_or = jr * (s1 * w[0] + s2 * w[1] + s3 * w[2] + s4 * w[3])
            return (
                vx, vy, vz,
                (thrust * zx - kx * vx + dist[3]) * inv_m,                               # (10)
                (thrust * zy - ky * vy + dist[4]) * inv_m,
                (thrust * zz - kz * vz + dist[5]) * inv_m - g,
                -0.5 * (qx * ox + qy * oy + qz * oz),                                    # q_dot
                0.5 * (qw * ox + qy * oz - qz * oy),
                0.5 * (qw * oy - qx * oz + qz * ox),
                0.5 * (qw * oz + qx * oy - qy * ox),
                (k_rp * (-w1 - w2 + w3 + w4) - jr_or * oy - kr * ox + dist[0] - jzy * oy * oz) * ijx,
                (k_rp * (-w1 + w2 + w3 - w4) + jr_or * ox - kp * oy + dist[1] - jxz * ox * oz) * ijy,
                (cd * (w1 - w2 + w3 - w4) - kq * oz + dist[2] - jyx * ox * oy) * ijz,   # (4)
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
