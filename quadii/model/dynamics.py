"""Rigid-body dynamics of the quadrotor, eqs. (1)-(10), with motors and ground contact.

Frames: world ENU (z up), body FLU; attitude as a unit quaternion (w, x, y, z)
body -> world, so the model has no Euler singularity (the controllers use the
Euler angles of eq. (2), the model does not need them).

Equations integrated (erratum 1: eq. (4) is ``J Omega_dot + Omega x J Omega = ...``):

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
evaluated at the RK4 stage times.

The state lives in a :data:`BODY` record (:mod:`quadii.records`, changed in place) and the
step is :func:`rk4_step`, a :func:`quadii.jit.jit` function: compiled into the simulated
world's loop, or plain Python without numba. :class:`QuadrotorDynamics` is the same step on
immutable :class:`RigidBodyState` snapshots.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from quadii.jit import jit
from quadii.model.params import ROTOR_SPIN, VehicleParams
from quadii.records import Rec, RecordSpec, field, put, vector
from quadii.rotation import euler_from_quat_jit, quat_from_euler, quat_from_euler_jit
from quadii.types import IDENTITY_QUAT, ZERO3, Quat, Vec3

Rotor4 = tuple[float, float, float, float]


class RigidBodyState(NamedTuple):
    """A snapshot of the simulated vehicle's true state (immutable).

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


#: the true state (same fields and units as RigidBodyState; on_ground 1.0 or 0.0)
BODY = RecordSpec("Body", {"position": 3, "velocity": 3, "attitude": 4, "body_rates": 3,
                           "rotor_speeds": 4, "on_ground": 0})
#: what drives one physics step: the rotor command (rad/s), d(t) of eq. (6) (body FLU, N m)
#: and the external force (world ENU, N)
DRIVE = RecordSpec("Drive", {"command": 4, "torque": 3, "force": 3})


def body_record(s: RigidBodyState) -> Rec:
    """A new :data:`BODY` record holding ``s``."""
    rec = BODY.new()
    write_body(rec, s)
    return rec


def write_body(rec: Rec, s: RigidBodyState) -> None:
    """Overwrite a :data:`BODY` record with ``s``."""
    for name in ("position", "velocity", "attitude", "body_rates", "rotor_speeds"):
        put(rec, name, getattr(s, name))
    put(rec, "on_ground", 1.0 if s.on_ground else 0.0)


def body_snapshot(rec: Rec) -> RigidBodyState:
    """A :data:`BODY` record as an immutable state (Python floats)."""
    p, v, q = vector(rec, "position"), vector(rec, "velocity"), vector(rec, "attitude")
    w, r = vector(rec, "body_rates"), vector(rec, "rotor_speeds")
    return RigidBodyState((p[0], p[1], p[2]), (v[0], v[1], v[2]), (q[0], q[1], q[2], q[3]),
                          (w[0], w[1], w[2]), (r[0], r[1], r[2], r[3]), field(rec, "on_ground") != 0.0)


class DynamicsConstants(NamedTuple):
    """The parameters of eqs. (4), (7), (10) as :func:`rk4_step` uses them, SI units.

    Damping and inertia differences are divided through by m and J once (``k_m``:
    K_xi / m, ``k_j``: K_Theta / J, ``j_diff``: ((J_z - J_y)/J_x, (J_x - J_z)/J_y,
    (J_y - J_x)/J_z)), so a stage needs no division.
    """

    motor_tau: float            # T_m, s (0: ideal motors)
    omega_min: float            # rad/s
    omega_max: float            # rad/s
    b: float                    # thrust coefficient, N s^2/rad^2
    inv_m: float                # 1/m, 1/kg
    k: float                    # sqrt(2)/2 b l, N m s^2/rad^2 (eq. 7)
    c_d: float                  # drag coefficient, N m s^2/rad^2
    j_r: float                  # rotor inertia, kg m^2
    spin: tuple[float, float, float, float]
    inv_j: Vec3                 # 1/J_x, 1/J_y, 1/J_z
    g: float                    # m/s^2
    k_m: Vec3
    k_j: Vec3
    j_diff: Vec3

    @classmethod
    def of(cls, p: VehicleParams) -> DynamicsConstants:
        inv_m = 1.0 / p.mass_kg
        jx, jy, jz = (float(v) for v in p.inertia_kgm2)
        ijx, ijy, ijz = 1.0 / jx, 1.0 / jy, 1.0 / jz
        kx, ky, kz = (float(v) for v in p.translational_damping)
        kr, kp, kq = (float(v) for v in p.rotational_damping)
        s1, s2, s3, s4 = (float(v) for v in ROTOR_SPIN)
        return cls(float(p.motor.time_constant_s), float(p.motor.omega_min_radps),
                   float(p.motor.omega_max_radps), float(p.thrust_coefficient), inv_m,
                   float(p.roll_pitch_torque_factor), float(p.drag_coefficient),
                   float(p.rotor_inertia_kgm2), (s1, s2, s3, s4), (ijx, ijy, ijz),
                   float(p.gravity_mps2), (kx * inv_m, ky * inv_m, kz * inv_m),
                   (kr * ijx, kp * ijy, kq * ijz), ((jz - jy) * ijx, (jx - jz) * ijy, (jy - jx) * ijz))


def hover_state(params: VehicleParams, position: Vec3 = (0.0, 0.0, 1.0), yaw: float = 0.0) -> RigidBodyState:
    """A state at rest in the air with every rotor at the hover speed of ``params``."""
    omega = math.sqrt(params.hover_collective / 4.0)
    return RigidBodyState(position=position, attitude=quat_from_euler(0.0, 0.0, yaw),
                          rotor_speeds=(omega, omega, omega, omega), on_ground=position[2] <= 0.0)


Rotor = tuple[float, float, float, float, float, float]


@jit
def rotor_terms(c: DynamicsConstants, w: Rotor4, d: Vec3) -> Rotor:
    """What rotors at speeds w (rad/s) and the torque disturbance d (N m) give one RK4 stage.

    Returns (a_T, alpha_1..3, g_1, g_2): the thrust acceleration b f_bar / m (m/s^2), the
    angular accelerations (tau_i of eq. 7 + d_i) / J_i (rad/s^2), and the gyroscopic
    coefficients J_r omega_r / J_x, J_r omega_r / J_y (1/s) of tau_g = Omega x (J_r omega_r e3).
    """
    q1, q2, q3, q4 = w[0] * w[0], w[1] * w[1], w[2] * w[2], w[3] * w[3]
    s, ij = c.spin, c.inv_j
    jr_or = c.j_r * (s[0] * w[0] + s[1] * w[1] + s[2] * w[2] + s[3] * w[3])
    return (c.b * (q1 + q2 + q3 + q4) * c.inv_m,
            (c.k * (-q1 - q2 + q3 + q4) + d[0]) * ij[0], (c.k * (-q1 + q2 + q3 - q4) + d[1]) * ij[1],
            (c.c_d * (q1 - q2 + q3 - q4) + d[2]) * ij[2], jr_or * ij[0], jr_or * ij[1])


Point = tuple[Vec3, Vec3, Quat, Vec3]      # (position, velocity, attitude, body rates)


@jit
def derivative(c: DynamicsConstants, f: Rotor, accel_ext: Vec3, x: Point) -> Point:
    """d/dt of (xi, xi_dot, q, Omega) at x under the rotor terms f (eqs. 10, 2, 4 and 6).

    ``accel_ext``: F_ext / m - g e3, m/s^2 (independent of the state).
    """
    _, (vx, vy, vz), (qw, qx, qy, qz), (ox, oy, oz) = x
    a_t, al1, al2, al3, gy1, gy2 = f
    zx = 2.0 * (qx * qz + qw * qy)                 # R e3: third column of R(q), eq. (1)
    zy = 2.0 * (qy * qz - qw * qx)
    zz = 1.0 - 2.0 * (qx * qx + qy * qy)
    km, kj, jd = c.k_m, c.k_j, c.j_diff
    accel = (a_t * zx - km[0] * vx + accel_ext[0], a_t * zy - km[1] * vy + accel_ext[1],
             a_t * zz - km[2] * vz + accel_ext[2])
    q_dot = (-0.5 * (qx * ox + qy * oy + qz * oz), 0.5 * (qw * ox + qy * oz - qz * oy),
             0.5 * (qw * oy - qx * oz + qz * ox), 0.5 * (qw * oz + qx * oy - qy * ox))
    omega_dot = (al1 - gy1 * oy - kj[0] * ox - jd[0] * oy * oz,
                 al2 + gy2 * ox - kj[1] * oy - jd[1] * ox * oz,
                 al3 - kj[2] * oz - jd[2] * ox * oy)
    return ((vx, vy, vz), accel, q_dot, omega_dot)


@jit
def _add3(a: Vec3, h: float, b: Vec3) -> Vec3:
    return (a[0] + h * b[0], a[1] + h * b[1], a[2] + h * b[2])


@jit
def _add4(a: Quat, h: float, b: Quat) -> Quat:
    return (a[0] + h * b[0], a[1] + h * b[1], a[2] + h * b[2], a[3] + h * b[3])


@jit
def along(x: Point, h: float, k: Point) -> Point:
    """x + h k: the point an RK4 stage evaluates."""
    return (_add3(x[0], h, k[0]), _add3(x[1], h, k[1]), _add4(x[2], h, k[2]), _add3(x[3], h, k[3]))


@jit
def _rk4_3(x: Vec3, s: float, k1: Vec3, k2: Vec3, k3: Vec3, k4: Vec3) -> Vec3:
    return (x[0] + s * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]),
            x[1] + s * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]),
            x[2] + s * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]))


@jit
def _rk4_4(x: Quat, s: float, k1: Quat, k2: Quat, k3: Quat, k4: Quat) -> Quat:
    return (x[0] + s * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]),
            x[1] + s * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]),
            x[2] + s * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]),
            x[3] + s * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]))


@jit
def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if v > hi else v)


@jit
def motor_response(c: DynamicsConstants, body: Any, cmd: Any, dt: float) -> tuple[Rotor4, Rotor4, Rotor4]:
    """Rotor speeds (rad/s) at the RK4 stage times 0, dt/2, dt: the exact first-order response
    to the command (clamped to [omega_min, omega_max]) held over the step."""
    lo, hi = c.omega_min, c.omega_max
    c1, c2, c3, c4 = _clamp(cmd[0], lo, hi), _clamp(cmd[1], lo, hi), _clamp(cmd[2], lo, hi), _clamp(cmd[3], lo, hi)
    r1, r2, r3, r4 = body.rotor_speeds[0], body.rotor_speeds[1], body.rotor_speeds[2], body.rotor_speeds[3]
    if not c.motor_tau > 0.0:
        return (c1, c2, c3, c4), (c1, c2, c3, c4), (c1, c2, c3, c4)   # ideal motors follow at once
    e_half = math.exp(-0.5 * dt / c.motor_tau)
    e_full = e_half * e_half
    return ((r1, r2, r3, r4),
            (c1 + (r1 - c1) * e_half, c2 + (r2 - c2) * e_half, c3 + (r3 - c3) * e_half, c4 + (r4 - c4) * e_half),
            (c1 + (r1 - c1) * e_full, c2 + (r2 - c2) * e_full, c3 + (r3 - c3) * e_full, c4 + (r4 - c4) * e_full))


@jit
def read_point(body: Any) -> Point:
    """(position, velocity, attitude, body rates) of ``body`` as tuples."""
    return ((body.position[0], body.position[1], body.position[2]),
            (body.velocity[0], body.velocity[1], body.velocity[2]),
            (body.attitude[0], body.attitude[1], body.attitude[2], body.attitude[3]),
            (body.body_rates[0], body.body_rates[1], body.body_rates[2]))


@jit
def write_point(body: Any, x: Point) -> None:
    """Store x into ``body`` (the rotor speeds and the ground flag are left alone)."""
    body.position[0], body.position[1], body.position[2] = x[0]
    body.velocity[0], body.velocity[1], body.velocity[2] = x[1]
    body.attitude[0], body.attitude[1], body.attitude[2], body.attitude[3] = x[2]
    body.body_rates[0], body.body_rates[1], body.body_rates[2] = x[3]


@jit
def rk4_step(c: DynamicsConstants, body: Any, drive: Any, dt: float) -> bool:
    """Advance the :data:`BODY` record ``body`` by ``dt`` s under the :data:`DRIVE` record
    ``drive`` (the rotor command held over the step), in place (records as ``rec[0]``).

    Returns False, with ``body`` unchanged, when the attitude integrates to a zero quaternion
    (a state that was not finite to begin with).
    """
    w0, w_half, w_end = motor_response(c, body, drive.command, dt)
    torque, force = drive.torque, drive.force
    d = (torque[0], torque[1], torque[2])
    f_start, f_half, f_end = rotor_terms(c, w0, d), rotor_terms(c, w_half, d), rotor_terms(c, w_end, d)
    accel_ext = (force[0] * c.inv_m, force[1] * c.inv_m, force[2] * c.inv_m - c.g)
    x = read_point(body)
    h = 0.5 * dt
    k1 = derivative(c, f_start, accel_ext, x)
    k2 = derivative(c, f_half, accel_ext, along(x, h, k1))
    k3 = derivative(c, f_half, accel_ext, along(x, h, k2))
    k4 = derivative(c, f_end, accel_ext, along(x, dt, k3))
    s = dt / 6.0
    qw, qx, qy, qz = _rk4_4(x[2], s, k1[2], k2[2], k3[2], k4[2])
    norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if norm == 0.0:
        return False
    n = 1.0 / norm
    new_p = _rk4_3(x[0], s, k1[0], k2[0], k3[0], k4[0])
    write_point(body, (new_p, _rk4_3(x[1], s, k1[1], k2[1], k3[1], k4[1]), (qw * n, qx * n, qy * n, qz * n),
                       _rk4_3(x[3], s, k1[3], k2[3], k3[3], k4[3])))
    body.rotor_speeds[0], body.rotor_speeds[1], body.rotor_speeds[2], body.rotor_speeds[3] = w_end
    body.on_ground = 0.0
    if not new_p[2] > 0.0:
        ground_contact(body)
    return True


@jit
def ground_contact(body: Any) -> None:
    """The ground plane z = 0 (called when z <= 0 or NaN): no falling through; at rest on it,
    level and still.

    A vehicle that touches down keeps its heading and loses its roll, pitch, rates and
    velocity (a stiff, high-friction floor: enough for take-off and landing, not a crash model).
    """
    body.position[2] = 0.0
    if body.velocity[2] > 0.0:
        return                              # lifting off from below the plane: keep the climb
    x = read_point(body)
    yaw = euler_from_quat_jit(x[2])[2]
    write_point(body, (x[0], (0.0, 0.0, 0.0), quat_from_euler_jit(0.0, 0.0, yaw), (0.0, 0.0, 0.0)))
    body.on_ground = 1.0


@jit
def physics_step(c: DynamicsConstants, body: Any, drive: Any, dt: float) -> bool:
    """:func:`rk4_step` on the records' ``data`` containers (what Python callers pass)."""
    return rk4_step(c, body[0], drive[0], dt)


class QuadrotorDynamics:
    """The true world's quadrotor: ``step(state, omega_cmd, ...) -> state``. Pure, no I/O.

    :func:`rk4_step` on snapshots (scratch records per instance): for tests and tools that
    step a state by hand; the simulated world runs :func:`rk4_step` on its records directly.
    """

    def __init__(self, params: VehicleParams) -> None:
        self.params = params
        self.constants = DynamicsConstants.of(params)
        self._body = BODY.new()
        self._drive = DRIVE.new()

    def step(self, state: RigidBodyState, omega_cmd: Rotor4, dt: float,
             torque_disturbance: Vec3 = ZERO3, force_disturbance: Vec3 = ZERO3) -> RigidBodyState:
        """Advance ``dt`` seconds with the rotor command held.

        Args:
            omega_cmd: commanded rotor speeds, rad/s (clamped to the motor limits).
            torque_disturbance: d(t) of eq. (6), body FLU, N m.
            force_disturbance: external force, world ENU, N (Remark 3's horizontal wind).

        Raises:
            ValueError: the attitude integrated to a zero quaternion.
        """
        write_body(self._body, state)
        put(self._drive, "command", omega_cmd)
        put(self._drive, "torque", torque_disturbance)
        put(self._drive, "force", force_disturbance)
        if not physics_step(self.constants, self._body.data, self._drive.data, float(dt)):
            raise ValueError(f"physics step of {state}: the attitude integrated to a zero "
                             "quaternion (expected a finite state)")
        return body_snapshot(self._body)
