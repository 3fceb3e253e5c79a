"""NED/FRD <-> ENU/FLU conversions: properties (hypothesis) and physical pictures."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from link import frames
from link.codec import MavlinkCodec
from link.messages import Attitude, AttitudeQuaternion, SetAttitudeTarget
from quadii.rotation import (
    euler_from_quat,
    quat_from_euler,
    quat_multiply,
    quat_normalize,
    quat_rotate,
)
from quadii.types import Quat, Vec3

finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False)
vec3 = st.tuples(finite, finite, finite)
angle = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)
# Keep pitch away from +-pi/2, where Z-Y-X Euler angles are singular.
pitch = st.floats(min_value=-1.5, max_value=1.5, allow_nan=False)


@st.composite
def unit_quat(draw: st.DrawFn) -> Quat:
    c = st.floats(min_value=-1.0, max_value=1.0, allow_nan=False)
    q = (draw(c), draw(c), draw(c), draw(c))
    n = math.sqrt(sum(x * x for x in q))
    if n < 1e-3:
        return (1.0, 0.0, 0.0, 0.0)
    return quat_normalize(q)


def close_vec(a: Vec3, b: Vec3, tol: float = 1e-9) -> bool:
    return all(abs(x - y) <= tol * (1.0 + abs(y)) for x, y in zip(a, b, strict=True))


def same_rotation(a: Quat, b: Quat, tol: float = 1e-9) -> bool:
    """q and -q are the same rotation."""
    d = abs(sum(x * y for x, y in zip(a, b, strict=True)))
    return abs(d - 1.0) <= tol


# ------------------------------------------------------------------ properties


@given(vec3)
def test_world_vector_round_trip_and_formula(v: Vec3) -> None:
    enu = frames.ned_to_enu(v)
    assert enu == (v[1], v[0], -v[2])
    assert frames.enu_to_ned(enu) == v


@given(vec3)
def test_body_vector_round_trip_and_formula(v: Vec3) -> None:
    flu = frames.frd_to_flu(v)
    assert flu == (v[0], -v[1], -v[2])
    assert frames.flu_to_frd(flu) == v


@given(unit_quat())
def test_quaternion_round_trip_is_identity_up_to_sign(q: Quat) -> None:
    back = frames.quat_enu_flu_to_ned_frd(frames.quat_ned_frd_to_enu_flu(q))
    assert same_rotation(back, q)
    # In fact the closed form gives q itself, to rounding.
    assert close_vec(back[:3], q[:3], 1e-12) and abs(back[3] - q[3]) < 1e-12


@given(unit_quat())
def test_closed_form_equals_the_quaternion_products(q: Quat) -> None:
    product = quat_multiply(quat_multiply(frames.Q_ENU_FROM_NED, q), frames.Q_FLU_FROM_FRD)
    assert same_rotation(frames.quat_ned_frd_to_enu_flu(q), product)


@given(unit_quat(), vec3)
def test_rotating_then_converting_equals_converting_then_rotating(q_ned: Quat, v_frd: Vec3) -> None:
    """R_enu_flu (B v) == C (R_ned_frd v): the converted attitude maps converted vectors."""
    q_enu = frames.quat_ned_frd_to_enu_flu(q_ned)
    lhs = quat_rotate(q_enu, frames.frd_to_flu(v_frd))
    rhs = frames.ned_to_enu(quat_rotate(q_ned, v_frd))
    assert close_vec(lhs, rhs, 1e-9)


@given(angle, pitch, angle)
def test_euler_conversion_matches_quaternion_path(roll: float, p: float, yaw: float) -> None:
    q_enu = frames.quat_ned_frd_to_enu_flu(quat_from_euler(roll, p, yaw))
    via_quat = euler_from_quat(q_enu)
    closed = frames.euler_ned_frd_to_enu_flu(roll, p, yaw)
    assert same_rotation(quat_from_euler(*closed), quat_from_euler(*via_quat), 1e-9)
    # Roll near +-pi may come out on the other side of the cut.
    droll = abs(closed[0] - via_quat[0])
    assert droll < 1e-9 or abs(droll - 2 * math.pi) < 1e-9
    assert abs(closed[1] - via_quat[1]) < 1e-9


@given(angle, pitch, angle)
def test_euler_round_trip(roll: float, p: float, yaw: float) -> None:
    back = frames.euler_enu_flu_to_ned_frd(*frames.euler_ned_frd_to_enu_flu(roll, p, yaw))
    assert same_rotation(quat_from_euler(*back), quat_from_euler(roll, p, yaw), 1e-9)


def test_non_finite_values_pass_through_without_raising() -> None:
    nan = float("nan")
    q = frames.quat_ned_frd_to_enu_flu((nan, 0.0, 0.0, 0.0))
    assert math.isnan(q[0])
    e = frames.euler_ned_frd_to_enu_flu(0.0, 0.0, float("inf"))
    assert math.isnan(e[2])


# ------------------------------------------------------------- physical pictures

NORTH_ENU = (0.0, 1.0, 0.0)
EAST_ENU = (1.0, 0.0, 0.0)
UP_ENU = (0.0, 0.0, 1.0)
FORWARD, LEFT, UP_BODY = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)


def test_level_facing_north_in_ned_is_yaw_plus_half_pi_in_enu() -> None:
    q_enu = frames.quat_ned_frd_to_enu_flu((1.0, 0.0, 0.0, 0.0))
    assert close_vec(quat_rotate(q_enu, FORWARD), NORTH_ENU)  # nose points north
    assert close_vec(quat_rotate(q_enu, UP_BODY), UP_ENU)  # level
    phi, theta, psi = euler_from_quat(q_enu)
    assert phi == pytest.approx(0.0, abs=1e-12)
    assert theta == pytest.approx(0.0, abs=1e-12)
    assert psi == pytest.approx(math.pi / 2)
    assert frames.euler_ned_frd_to_enu_flu(0.0, 0.0, 0.0) == pytest.approx((0.0, 0.0, math.pi / 2))


def test_facing_east_in_ned_is_yaw_zero_in_enu() -> None:
    q_ned = quat_from_euler(0.0, 0.0, math.pi / 2)  # NED yaw +90 deg = east
    q_enu = frames.quat_ned_frd_to_enu_flu(q_ned)
    assert close_vec(quat_rotate(q_enu, FORWARD), EAST_ENU)
    assert euler_from_quat(q_enu)[2] == pytest.approx(0.0, abs=1e-12)


def test_yaw_is_half_pi_minus_yaw_ned_wrapped() -> None:
    # NED yaw -135 deg (south-west... heading 225) -> ENU pi/2 + 3pi/4 = 5pi/4 -> -3pi/4.
    _, _, psi = frames.euler_ned_frd_to_enu_flu(0.0, 0.0, -3 * math.pi / 4)
    assert psi == pytest.approx(-3 * math.pi / 4)
    assert -math.pi <= psi < math.pi


def test_nose_up_pitch_stays_nose_up() -> None:
    pitch_up = math.radians(20.0)  # MAVLink: positive pitch = nose up
    q_enu = frames.quat_ned_frd_to_enu_flu(quat_from_euler(0.0, pitch_up, 0.0))
    nose = quat_rotate(q_enu, FORWARD)
    assert nose[2] == pytest.approx(math.sin(pitch_up))  # nose above the horizon
    # ... which is a negative theta about y-left in quadii's convention.
    _, theta, _ = frames.euler_ned_frd_to_enu_flu(0.0, pitch_up, 0.0)
    assert theta == pytest.approx(-pitch_up)
    assert euler_from_quat(q_enu)[1] == pytest.approx(-pitch_up)


def test_right_wing_down_roll_in_frd_is_left_wing_up_in_flu() -> None:
    roll = math.radians(30.0)  # MAVLink: positive roll = right wing down
    q_enu = frames.quat_ned_frd_to_enu_flu(quat_from_euler(roll, 0.0, 0.0))
    left_wing = quat_rotate(q_enu, LEFT)
    assert left_wing[2] == pytest.approx(math.sin(roll))  # left wing up
    right_wing_ned = quat_rotate(quat_from_euler(roll, 0.0, 0.0), (0.0, 1.0, 0.0))
    assert right_wing_ned[2] > 0.0  # right wing points down in NED (z down)
    phi, _, _ = frames.euler_ned_frd_to_enu_flu(roll, 0.0, 0.0)
    assert phi == pytest.approx(roll)  # same sign of roll


def test_body_rates_signs() -> None:
    # Yawing clockwise seen from above: +r in FRD, -r about z-up in FLU.
    assert frames.frd_to_flu((0.0, 0.0, 0.5)) == (0.0, 0.0, -0.5)
    # Pitching nose up: +q in FRD (about y-right), -q about y-left.
    assert frames.frd_to_flu((0.0, 0.5, 0.0)) == (0.0, -0.5, 0.0)
    # Rolling right: +p in both.
    assert frames.frd_to_flu((0.5, 0.0, 0.0)) == (0.5, 0.0, 0.0)


def test_position_north_east_down() -> None:
    # 1 m north, 2 m east, 3 m below the origin.
    assert frames.ned_to_enu((1.0, 2.0, 3.0)) == (2.0, 1.0, -3.0)


# ------------------------------------------------------------- through the wire


@given(unit_quat(), vec3)
def test_set_attitude_target_wire_quaternion_decodes_to_same_attitude(q: Quat, w: Vec3) -> None:
    ground = MavlinkCodec(255, 190)
    vehicle = MavlinkCodec(1, 1)
    msg = SetAttitudeTarget(
        t=1.5, target_system=1, target_component=1, attitude=q, body_rates=w, thrust=0.5
    )
    wire = ground.encode(msg)
    # On the wire: MAVLink's FRD -> NED quaternion (float32).
    from pymavlink.dialects.v20 import common as dialect

    raw = dialect.MAVLink(None).decode(bytearray(wire))
    q_wire: Quat = (float(raw.q[0]), float(raw.q[1]), float(raw.q[2]), float(raw.q[3]))
    assert same_rotation(q_wire, frames.quat_enu_flu_to_ned_frd(q), 1e-6)
    (rx,) = vehicle.feed(wire)
    assert isinstance(rx.message, SetAttitudeTarget)
    assert same_rotation(rx.message.attitude, q, 1e-6)
    assert close_vec(rx.message.body_rates, w, 1e-6)


@given(unit_quat())
def test_attitude_quaternion_and_euler_agree_after_decoding(q: Quat) -> None:
    v, g = MavlinkCodec(1, 1), MavlinkCodec(255, 190)
    phi, theta, psi = euler_from_quat(q)
    if abs(theta) > 1.5:
        return
    rxs = g.feed(
        v.encode(AttitudeQuaternion(t=0.0, attitude=q, body_rates=(0.0, 0.0, 0.0)))
        + v.encode(Attitude(t=0.0, roll=phi, pitch=theta, yaw=psi, body_rates=(0.0, 0.0, 0.0)))
    )
    aq, ae = rxs[0].message, rxs[1].message
    assert isinstance(aq, AttitudeQuaternion) and isinstance(ae, Attitude)
    assert same_rotation(aq.attitude, quat_from_euler(ae.roll, ae.pitch, ae.yaw), 1e-5)
