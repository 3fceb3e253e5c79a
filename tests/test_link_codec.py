"""MavlinkCodec: round trips, sequence numbers, robustness, signing."""

from __future__ import annotations

import dataclasses
import enum
import math
import random
import struct
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as dialect

from link import codec as codec_mod
from link.codec import (
    CodecError,
    EncodeError,
    MavlinkCodec,
    frame_length,
    message_id_of,
    message_name,
    signing_timestamp,
    whole_v2_frames,
)
from link.messages import (
    AdaptiveBoundEstimate,
    Attitude,
    AttitudeQuaternion,
    AttitudeTarget,
    AttitudeTargetMask,
    AutopilotVersion,
    CommandAck,
    CommandLong,
    DebugVect,
    DisturbanceEstimate,
    ExtendedSysState,
    GlobalPosition,
    GpsRaw,
    Heartbeat,
    HomePosition,
    LandedState,
    LocalPosition,
    MavAutopilot,
    MavCmd,
    MavModeFlag,
    MavResult,
    MavSeverity,
    MavState,
    MavType,
    Message,
    NamedValueFloat,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    RadioStatus,
    Received,
    SetAttitudeTarget,
    SetMode,
    StatusText,
    SysStatus,
    Timesync,
    Unknown,
)
from quadii.errors import QuadiiError
from quadii.rotation import quat_from_euler
from quadii.types import AttitudeThrustSetpoint

Q = quat_from_euler(0.1, -0.2, 0.3)

SAMPLES: list[Message] = [
    Heartbeat(
        type=2,
        autopilot=12,
        base_mode=MavModeFlag.CUSTOM_MODE_ENABLED | MavModeFlag.SAFETY_ARMED,
        custom_mode=6 << 16,
        system_status=4,
    ),
    LocalPosition(t=12.345, position=(1.0, 2.0, 3.0), velocity=(-0.5, 0.25, 0.125)),
    AttitudeQuaternion(t=0.001, attitude=Q, body_rates=(0.1, -0.2, 0.3)),
    Attitude(t=4294967.295, roll=0.1, pitch=-0.2, yaw=0.3, body_rates=(0.01, 0.02, -0.03)),
    AttitudeTarget(t=2.0, attitude=Q, body_rates=(0.0, 0.1, 0.0), thrust=0.48, type_mask=7),
    SetAttitudeTarget(
        t=3.0,
        target_system=1,
        target_component=1,
        attitude=Q,
        body_rates=(0.3, 0.2, 0.1),
        thrust=0.5,
        type_mask=0,
    ),
    CommandLong(1, 1, 400, 2, 1.0, 21196.0, 0.0, 0.0, 0.0, 0.0, 7.0),
    CommandAck(
        command=176,
        result=MavResult.IN_PROGRESS,
        progress=40,
        result_param2=-5,
        target_system=255,
        target_component=190,
    ),
    StatusText(severity=MavSeverity.WARNING, text="Preflight Fail: baro 25 °C"),
    StatusText(severity=6, text="x" * 50, id=7, chunk_seq=3),
    Timesync(tc1=0, ts1=1_700_000_000_123_456_789),
    Timesync(tc1=-5, ts1=2**62),
    SysStatus(
        sensors_present=0x3F,
        sensors_enabled=0x3F,
        sensors_health=0x3D,
        load=0.456,
        battery_voltage=3.912,
        battery_current=1.25,
        battery_remaining=87,
        drop_rate_comm=0.0123,
        errors_comm=4,
    ),
    SysStatus(),  # every battery field "not sent"
    ExtendedSysState(landed_state=LandedState.IN_AIR),
    HomePosition(
        latitude=47.3977418,
        longitude=8.5455938,
        altitude=488.123,
        position=(1.0, -2.0, 0.5),
        attitude=Q,
        approach=(0.0, 1.0, 0.0),
        t=10.5,
    ),
    GlobalPosition(t=12.345, latitude=47.3977418, longitude=8.5455938, altitude=489.25, relative_altitude=1.25,
                   velocity=(0.25, -0.5, 0.75), heading_deg=271.5),
    GlobalPosition(t=0.0, latitude=-33.8688197, longitude=151.2092955, altitude=-1.0, relative_altitude=0.0),
    GpsRaw(t=12.5, fix_type=3, latitude=47.3977418, longitude=8.5455938, altitude=489.25, hdop=0.8, vdop=1.25,
           ground_speed=0.56, course_deg=359.99, satellites_visible=12),
    GpsRaw(t=0.0, fix_type=0, latitude=0.0, longitude=0.0, altitude=0.0),   # no GPS: every "unknown"
    AutopilotVersion(
        capabilities=0xE4EF,
        flight_sw_version=0x010E0300,
        middleware_sw_version=1,
        os_sw_version=2,
        board_version=3,
        vendor_id=0x26AC,
        product_id=0x11,
        uid=0x1234_5678_9ABC_DEF0,
        flight_custom_version=b"abcdef01",
        uid2=bytes(range(18)),
    ),
    ParamValue(param_id="MPC_XY_P", value=0.95, param_type=9, param_count=900, param_index=12),
    ParamValue(param_id="X" * 16, value=-1.0, param_type=6, param_count=1, param_index=0),
    ParamSet(1, 1, "COM_OF_LOSS_T", 1.5, 9),
    ParamRequestRead(1, 1, "COM_OF_LOSS_T"),
    ParamRequestRead(1, 1, "", 5),
    ParamRequestList(1, 1),
    SetMode(1, 1, 20),
    NamedValueFloat(t=1.25, name="m_over_b", value=1.155e5),
    DebugVect(t=2.5, name="FOO", value=(1.0, -2.0, 3.0)),
    DisturbanceEstimate(t=3.25, d_hat=(0.5, -1.5, 2.5)),
    AdaptiveBoundEstimate(t=3.25, eta_hat=(0.1, 0.2, 0.3)),
    RadioStatus(rssi=200, remrssi=190, txbuf=95, noise=40, remnoise=42, rxerrors=3, fixed=1),
]


def assert_close(a: Any, b: Any, path: str = "") -> None:
    """Structural equality, floats to float32 precision."""
    if isinstance(a, float) or isinstance(b, float):
        assert isinstance(a, (int, float)) and isinstance(b, (int, float)), path
        assert a == pytest.approx(b, rel=2e-6, abs=2e-7), path
    elif dataclasses.is_dataclass(a) and not isinstance(a, type):
        assert type(a) is type(b), path
        for f in dataclasses.fields(a):
            assert_close(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
    elif isinstance(a, tuple):
        assert isinstance(b, tuple) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_close(x, y, f"{path}[{i}]")
    else:
        assert a == b, path


def ground_and_vehicle() -> tuple[MavlinkCodec, MavlinkCodec]:
    return MavlinkCodec(255, 190), MavlinkCodec(1, 1)


def hb(i: int = 0) -> Heartbeat:
    return Heartbeat(type=2, autopilot=12, base_mode=1, custom_mode=i, system_status=4)


def stream(codec: MavlinkCodec, n: int) -> list[bytes]:
    return [codec.encode(m) for m in (SAMPLES * (n // len(SAMPLES) + 1))[:n]]


# ---------------------------------------------------------------- round trips


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
@pytest.mark.parametrize("direction", ["ground_to_vehicle", "vehicle_to_ground"])
def test_round_trip_every_message_type(msg: Message, direction: str) -> None:
    ground, vehicle = ground_and_vehicle()
    tx, rx_codec = (ground, vehicle) if direction == "ground_to_vehicle" else (vehicle, ground)
    wire = tx.encode(msg)
    (rx,) = rx_codec.feed(wire)
    assert_close(rx.message, msg)
    assert rx.sysid == tx.system_id and rx.compid == tx.component_id
    assert rx.msg_id == message_id_of(msg)
    assert rx.raw == wire
    assert rx.mavlink_version == 2
    assert rx.signed is False and rx.nonfinite is False
    # Decode -> encode is bit exact (what makes replays and lockstep runs reproducible).
    again = MavlinkCodec(tx.system_id, tx.component_id)
    assert again.encode(rx.message) == wire


def test_every_typed_message_class_has_a_sample() -> None:
    typed = set(codec_mod._ENCODERS)
    assert typed == {type(m) for m in SAMPLES}


def test_enum_values_match_the_dialect() -> None:
    enums: list[tuple[type[enum.IntEnum] | type[enum.IntFlag], str]] = [
        (MavResult, "MAV_RESULT_"),
        (MavSeverity, "MAV_SEVERITY_"),
        (LandedState, "MAV_LANDED_STATE_"),
        (MavState, "MAV_STATE_"),
        (MavType, "MAV_TYPE_"),
        (MavAutopilot, "MAV_AUTOPILOT_"),
        (MavModeFlag, "MAV_MODE_FLAG_"),
        (MavCmd, "MAV_CMD_"),
        (AttitudeTargetMask, "ATTITUDE_TARGET_TYPEMASK_"),
    ]
    for enum_cls, prefix in enums:
        for member in enum_cls:
            name = prefix + str(member.name)
            if hasattr(dialect, name):  # CANCELLED is newer than pymavlink 2.4.50
                assert getattr(dialect, name) == member.value, name


def test_time_boot_ms_is_recovered_exactly() -> None:
    for ms in (0, 1, 999, 1001, 123_456_789, 2**32 - 1):
        m = LocalPosition(t=ms / 1000.0, position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0))
        assert m.time_boot_ms == ms


def test_sys_status_units() -> None:
    ground = MavlinkCodec(255, 190)
    raw = dialect.MAVLink_sys_status_message(1, 1, 1, 500, 3912, 125, 87, 123, 4, 0, 0, 0, 0)
    (rx,) = ground.feed(raw.pack(dialect.MAVLink(None, 1, 1)))
    m = rx.message
    assert isinstance(m, SysStatus)
    assert m.battery_voltage == pytest.approx(3.912)
    assert m.battery_current == pytest.approx(1.25)
    assert m.battery_remaining == 87
    assert m.load == pytest.approx(0.5)
    assert m.drop_rate_comm == pytest.approx(0.0123)
    raw = dialect.MAVLink_sys_status_message(0, 0, 0, 0, 0xFFFF, -1, -1, 0, 0, 0, 0, 0, 0)
    (rx,) = ground.feed(raw.pack(dialect.MAVLink(None, 1, 1)))
    assert rx.message == SysStatus()


def test_set_attitude_target_from_setpoint() -> None:
    sp = AttitudeThrustSetpoint(
        t=1.0, attitude=Q, body_rates=(0.1, 0.2, 0.3), thrust=0.48, collective=1.0e6
    )
    m = SetAttitudeTarget.from_setpoint(sp, 1)
    assert (m.target_system, m.target_component, m.type_mask) == (1, 1, 0)
    assert m.body_rates == sp.body_rates and m.thrust == 0.48 and m.attitude == Q
    m7 = SetAttitudeTarget.from_setpoint(sp, 1, send_body_rates=False)
    assert m7.type_mask == 7 and m7.body_rates == (0.0, 0.0, 0.0)


def test_onboard_estimates_wire_encoding_is_documented_frd_debug_vect() -> None:
    vehicle = MavlinkCodec(1, 1)
    wire = vehicle.encode(DisturbanceEstimate(t=1.5, d_hat=(1.0, 2.0, 3.0)))
    raw = dialect.MAVLink(None).decode(bytearray(wire))
    assert raw.get_type() == "DEBUG_VECT" and raw.name == "DOBS"
    assert (raw.x, raw.y, raw.z) == (1.0, -2.0, -3.0)  # FRD on the wire
    assert raw.time_usec == 1_500_000
    wire = vehicle.encode(AdaptiveBoundEstimate(t=1.5, eta_hat=(1.0, 2.0, 3.0)))
    raw = dialect.MAVLink(None).decode(bytearray(wire))
    assert raw.name == "ETA" and (raw.x, raw.y, raw.z) == (1.0, 2.0, 3.0)


def test_known_but_untyped_message_is_unknown_with_its_name() -> None:
    ground, _ = ground_and_vehicle()
    raw = dialect.MAVLink_system_time_message(123, 456).pack(dialect.MAVLink(None, 1, 1))
    (rx,) = ground.feed(raw)
    assert rx.message == Unknown(msg_id=2, name="SYSTEM_TIME")
    assert ground.counters.unknown_ids == 0  # in the dialect, just not typed


def v2_frame(msg_id: int, payload: bytes, seq: int = 0, sysid: int = 1, compid: int = 1) -> bytes:
    """A MAVLink 2 frame with a CRC computed without CRC_EXTRA (ok for unknown ids)."""
    header = struct.pack(
        "<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq, sysid, compid, msg_id & 0xFFFF, msg_id >> 16
    )
    crc = dialect.x25crc(header[1:] + payload).crc
    return header + payload + struct.pack("<H", crc)


def test_id_not_in_dialect_is_delivered_when_in_sync() -> None:
    ground, vehicle = ground_and_vehicle()
    data = vehicle.encode(hb()) + v2_frame(42424, b"\x01\x02\x03", seq=1) + vehicle.encode(hb())
    rxs = ground.feed(data)
    assert [type(r.message) for r in rxs] == [Heartbeat, Unknown, Heartbeat]
    assert rxs[1].message == Unknown(42424, "UNKNOWN_42424")
    assert ground.counters.unknown_ids == 1
    assert message_name(42424) == "UNKNOWN_42424"


def test_unknown_id_right_after_garbage_is_not_trusted() -> None:
    ground, vehicle = ground_and_vehicle()
    # A false start: 0xFD + a header claiming an unknown id and a payload covering the
    # next real frame. It must not swallow that frame.
    fake = bytes([0xFD, 20, 0, 0, 0, 1, 1, 0x11, 0x22, 0x33])
    data = b"\x00\x01" + fake + vehicle.encode(hb(1)) + vehicle.encode(hb(2))
    rxs = ground.feed(data)
    assert [r.message for r in rxs] == [hb(1), hb(2)]


# ------------------------------------------------------------ sequence numbers


def test_sequence_numbers_advance_and_wrap() -> None:
    ground, vehicle = ground_and_vehicle()
    frames = [vehicle.encode(hb(i)) for i in range(600)]
    assert [f[4] for f in frames] == [i % 256 for i in range(600)]
    assert vehicle.next_sequence == 600 % 256
    rxs = ground.feed(b"".join(frames))
    assert [r.seq for r in rxs] == [i % 256 for i in range(600)]
    assert ground.counters.frames_dropped == 0
    assert vehicle.counters.frames_sent == 600
    assert vehicle.counters.bytes_sent == sum(len(f) for f in frames)


def test_gap_counting_per_sender_modulo_256() -> None:
    ground = MavlinkCodec(255, 190)
    a, b = MavlinkCodec(1, 1), MavlinkCodec(2, 1)
    frames_a = [a.encode(hb(i)) for i in range(300)]
    frames_b = [b.encode(hb(i)) for i in range(10)]
    keep_a = [f for i, f in enumerate(frames_a) if i not in (3, 4, 255, 256, 299)]
    data = b"".join(keep_a[:5]) + b"".join(frames_b) + b"".join(keep_a[5:])
    ground.receive_data(data)
    # 3, 4 and the pair across the wrap (255, 0) are gaps; 299 is the last: not yet seen.
    assert ground.counters.frames_dropped == 4
    stats = ground.sender_stats(1, 1)
    assert stats is not None and stats.dropped == 4 and stats.last_seq == 298 % 256
    stats_b = ground.sender_stats(2, 1)
    assert stats_b is not None and stats_b.dropped == 0 and stats_b.frames == 10
    assert ground.sender_stats(9, 9) is None


def test_duplicate_frame_is_not_counted_as_255_drops() -> None:
    ground, vehicle = ground_and_vehicle()
    f0, f1 = vehicle.encode(hb(0)), vehicle.encode(hb(1))
    ground.feed(f0 + f1 + f1)
    c = ground.counters
    assert c.frames_dropped == 0 and c.duplicates == 1 and c.frames_received == 3


# ------------------------------------------------------------------ robustness


def test_frames_split_at_every_byte_boundary() -> None:
    _, vehicle = ground_and_vehicle()
    data = b"".join(stream(vehicle, 12))
    expected = [r.message for r in MavlinkCodec(255, 190).feed(data)]
    assert len(expected) == 12
    for k in range(len(data) + 1):
        g = MavlinkCodec(255, 190)
        got = g.feed(data[:k]) + g.feed(data[k:])
        assert [r.message for r in got] == expected, k
        assert g.counters.crc_errors == 0 and g.counters.garbage_bytes == 0
    # And one byte at a time.
    g = MavlinkCodec(255, 190)
    got = []
    for i in range(len(data)):
        got += g.feed(data[i : i + 1])
    assert [r.message for r in got] == expected
    assert g.buffered == 0


def test_garbage_between_frames() -> None:
    _, vehicle = ground_and_vehicle()
    rng = random.Random(1)
    frames = stream(vehicle, 40)
    data = b""
    for f in frames:
        # Garbage that includes magic bytes, so false frame starts happen.
        data += bytes(rng.choice([0x00, 0x55, 0xFD, 0xFE, rng.randrange(256)]) for _ in range(7))
        data += f
    data += b"".join(vehicle.encode(hb(i)) for i in range(20))  # flush false starts
    g = MavlinkCodec(255, 190)
    got = [r.message for r in g.feed(data)]
    assert got[:40] == [r.message for r in MavlinkCodec(255, 190).feed(b"".join(frames))]
    assert g.counters.garbage_bytes > 0
    assert g.counters.frames_dropped == 0


def test_mavlink1_frames_are_decoded() -> None:
    ground = MavlinkCodec(255, 190)
    mav = dialect.MAVLink(None, 1, 1)
    raw = dialect.MAVLink_heartbeat_message(2, 12, 129, 393216, 4, 3).pack(mav, force_mavlink1=True)
    assert raw[0] == 0xFE
    (rx,) = ground.feed(raw)
    assert rx.mavlink_version == 1
    assert rx.message == Heartbeat(2, 12, 129, 393216, 4, 3)
    assert isinstance(rx.message, Heartbeat) and rx.message.armed


def test_corrupted_byte_anywhere_in_a_frame_is_counted_and_the_parser_resyncs() -> None:
    _, vehicle = ground_and_vehicle()
    before = [vehicle.encode(hb(i)) for i in range(3)]
    victim = vehicle.encode(SAMPLES[5])  # SET_ATTITUDE_TARGET
    after = [vehicle.encode(hb(100 + i)) for i in range(20)]  # > 279 bytes
    good_before = [hb(i) for i in range(3)]
    good_after = [hb(100 + i) for i in range(20)]
    for pos in range(len(victim)):
        for flip in (0x01, 0x80, 0xFF):
            bad = bytearray(victim)
            bad[pos] ^= flip
            g = MavlinkCodec(255, 190)
            got = [r.message for r in g.feed(b"".join(before) + bytes(bad) + b"".join(after))]
            assert got[:3] == good_before, pos
            assert got[-20:] == good_after, pos
            middle = got[3:-20]
            # The corrupted frame never comes out as a (wrong) typed message.
            assert all(isinstance(m, Unknown) for m in middle), (pos, middle)
            c = g.counters
            if middle:
                # A flipped id byte can turn it into a well-framed frame of an id the
                # dialect does not have: indistinguishable from a real one, delivered
                # as Unknown (its sequence number is intact, so nothing is "dropped").
                assert c.unknown_ids == 1 and c.frames_dropped == 0, pos
            else:
                assert c.crc_errors + c.bad_frames + c.garbage_bytes > 0, pos
                assert c.frames_dropped == 1, pos


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=600), st.integers(min_value=1, max_value=64))
def test_random_bytes_never_raise(data: bytes, chunk: int) -> None:
    g = MavlinkCodec(255, 190)
    for i in range(0, len(data), chunk):
        g.receive_data(data[i : i + chunk])
    g.events()
    assert g.counters.bytes_received == len(data)


@settings(max_examples=100, deadline=None)
@given(
    st.lists(st.sampled_from(range(len(SAMPLES))), min_size=1, max_size=20),
    st.integers(min_value=0, max_value=2**32 - 1),
)
def test_any_stream_with_random_corruption_never_raises(idx: list[int], seed: int) -> None:
    v = MavlinkCodec(1, 1)
    data = bytearray(b"".join(v.encode(SAMPLES[i]) for i in idx))
    rng = random.Random(seed)
    for _ in range(rng.randrange(4)):
        data[rng.randrange(len(data))] = rng.randrange(256)
    g = MavlinkCodec(255, 190)
    g.receive_data(bytes(data))
    for rx in g.events():
        assert isinstance(rx, Received)


def test_non_finite_floats_decode_and_are_flagged() -> None:
    ground, vehicle = ground_and_vehicle()
    nan, inf = float("nan"), float("inf")
    wire = vehicle.encode(LocalPosition(t=1.0, position=(nan, 1.0, 2.0), velocity=(inf, 0.0, 0.0)))
    (rx,) = ground.feed(wire)
    assert rx.nonfinite
    m = rx.message
    assert isinstance(m, LocalPosition)
    assert math.isnan(m.position[0]) and m.position[1:] == (1.0, 2.0)
    assert math.isinf(m.velocity[0])
    wire = vehicle.encode(
        AttitudeQuaternion(t=1.0, attitude=(nan, nan, nan, nan), body_rates=(0.0, 0.0, 0.0))
    )
    (rx,) = ground.feed(wire)
    assert rx.nonfinite and ground.counters.nonfinite_frames == 2
    (rx,) = ground.feed(vehicle.encode(hb()))
    assert not rx.nonfinite


def test_decode_error_is_counted_not_raised(monkeypatch: pytest.MonkeyPatch) -> None:
    ground, vehicle = ground_and_vehicle()

    def broken(_: Any) -> Message:
        raise RuntimeError("boom")

    monkeypatch.setitem(codec_mod._DECODERS, dialect.MAVLINK_MSG_ID_HEARTBEAT, broken)
    rxs = ground.feed(vehicle.encode(hb()) + vehicle.encode(SAMPLES[1]))
    assert [type(r.message) for r in rxs] == [LocalPosition]
    assert ground.counters.decode_errors == 1


def test_next_event_and_events() -> None:
    ground, vehicle = ground_and_vehicle()
    ground.receive_data(vehicle.encode(hb(1)) + vehicle.encode(hb(2)))
    first = ground.next_event()
    assert first is not None and first.message == hb(1)
    assert [r.message for r in ground.events()] == [hb(2)]
    assert ground.next_event() is None and ground.events() == []


def test_counters_are_a_snapshot() -> None:
    ground, vehicle = ground_and_vehicle()
    snap = ground.counters
    ground.feed(vehicle.encode(hb()))
    assert snap.frames_received == 0 and ground.counters.frames_received == 1


# ---------------------------------------------------------------------- encode


def test_encode_errors_are_clear() -> None:
    g = MavlinkCodec(255, 190)
    with pytest.raises(EncodeError, match="STATUSTEXT text"):
        g.encode(StatusText(severity=4, text="y" * 51))
    with pytest.raises(EncodeError, match="param_id"):
        g.encode(ParamSet(1, 1, "Z" * 17, 0.0, 9))
    with pytest.raises(EncodeError):
        g.encode(CommandLong(target_system=300, target_component=1, command=400))
    with pytest.raises(EncodeError):
        g.encode(LocalPosition(t=-1.0, position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0)))
    with pytest.raises(EncodeError, match="Unknown"):
        g.encode(Unknown(2, "SYSTEM_TIME"))
    with pytest.raises(EncodeError):
        g.encode(LocalPosition(t=0.0, position=(1e300, 0.0, 0.0), velocity=(0.0, 0.0, 0.0)))
    err = EncodeError("x")
    assert isinstance(err, QuadiiError) and isinstance(err, ValueError)
    # A failed encode does not consume a sequence number.
    assert g.next_sequence == 0 and g.counters.frames_sent == 0


def test_bad_ids_rejected() -> None:
    with pytest.raises(CodecError):
        MavlinkCodec(0, 1)
    with pytest.raises(CodecError):
        MavlinkCodec(1, 256)


def test_frame_lengths_from_the_dialect() -> None:
    assert frame_length(82) == 51
    assert frame_length(82, signed=True) == 64
    assert frame_length(0) == 21  # HEARTBEAT: 9-byte payload
    assert frame_length(32) == 40  # LOCAL_POSITION_NED
    with pytest.raises(CodecError):
        frame_length(42424)
    g = MavlinkCodec(255, 190)
    sat = SetAttitudeTarget(
        t=1.0,
        target_system=1,
        target_component=1,
        attitude=Q,
        body_rates=(0.1, 0.2, 0.3),
        thrust=0.5,
        type_mask=7,
    )
    assert len(g.encode(sat)) == 51  # no trailing zeros to strip


# --------------------------------------------------------------------- signing

KEY = bytes(range(32))
T0 = signing_timestamp(1_700_000_000.0)


def signed_pair() -> tuple[MavlinkCodec, MavlinkCodec]:
    ground, vehicle = ground_and_vehicle()
    ground.setup_signing(KEY, link_id=3, initial_timestamp=T0)
    vehicle.setup_signing(KEY, link_id=1, initial_timestamp=T0)
    return ground, vehicle


def test_signing_timestamp_epoch() -> None:
    assert signing_timestamp(1_420_070_400.0) == 0
    assert signing_timestamp(1_420_070_401.0) == 100_000
    assert signing_timestamp(0.0) == 0


def test_signed_round_trip() -> None:
    ground, vehicle = signed_pair()
    sat = SAMPLES[5]
    wire = ground.encode(sat)
    assert wire[2] & 0x01  # incompat flag: signed
    assert len(wire) == len(MavlinkCodec(255, 190).encode(sat)) + 13
    assert wire[-13] == 3  # our link id
    (rx,) = vehicle.feed(wire)
    assert rx.signed and rx.link_id == 3
    assert_close(rx.message, sat)
    # Timestamps advance per frame.
    assert ground.signing_timestamp == T0 + 1
    (rx2,) = ground.feed(vehicle.encode(hb()))
    assert rx2.signed


def test_unsigned_frame_rejected_when_signing_required() -> None:
    ground, _ = signed_pair()
    plain = MavlinkCodec(1, 1)
    assert ground.feed(plain.encode(hb())) == []
    assert ground.counters.unsigned_rejected == 1
    mav1 = dialect.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(
        dialect.MAVLink(None, 1, 1), force_mavlink1=True
    )
    assert ground.feed(mav1) == []
    assert ground.counters.unsigned_rejected == 2


def test_allow_unsigned_callback() -> None:
    ground = MavlinkCodec(255, 190)
    ground.setup_signing(
        KEY,
        initial_timestamp=T0,
        allow_unsigned=lambda msg_id: msg_id == dialect.MAVLINK_MSG_ID_RADIO_STATUS,
    )
    plain = MavlinkCodec(51, 68)  # a SiK radio
    rxs = ground.feed(plain.encode(SAMPLES[-1]) + plain.encode(hb()))
    assert [type(r.message) for r in rxs] == [RadioStatus]
    assert not rxs[0].signed


def test_wrong_key_and_replay_are_rejected() -> None:
    ground, vehicle = signed_pair()
    intruder = MavlinkCodec(1, 1)
    intruder.setup_signing(bytes(32), initial_timestamp=T0 + 10**9)
    assert ground.feed(intruder.encode(hb())) == []
    assert ground.counters.signature_errors == 1
    wire = vehicle.encode(hb(1))
    assert len(ground.feed(wire)) == 1
    assert ground.feed(wire) == []  # replayed: same timestamp
    assert ground.counters.signature_errors == 1 and ground.counters.replayed == 1
    # The forged far-future frame did not poison the genuine stream.
    assert len(ground.feed(vehicle.encode(hb(2)))) == 1


def test_signed_frames_pass_without_a_key_but_are_not_verified() -> None:
    ground = MavlinkCodec(255, 190)
    _, vehicle = signed_pair()
    (rx,) = ground.feed(vehicle.encode(hb()))
    assert not rx.signed and rx.message == hb()


def test_setup_signing_validates() -> None:
    g = MavlinkCodec(255, 190)
    with pytest.raises(CodecError, match="32"):
        g.setup_signing(b"short")
    with pytest.raises(CodecError):
        g.setup_signing(KEY, link_id=256)
    g.setup_signing(KEY)
    assert g.signing_enabled
    g.disable_signing()
    assert not g.signing_enabled
    assert len(g.encode(hb())) == 21


def test_whole_v2_frames_splits_a_datagram_and_stops_at_what_is_not_a_frame() -> None:
    """Unsigned and signed frames back to back come out whole and in order; a frame cut short,
    or a byte that does not start a MAVLink 2 frame, ends the walk (nothing after it)."""
    plain, signer = MavlinkCodec(1, 1), MavlinkCodec(1, 1)
    signer.setup_signing(bytes(range(32)), initial_timestamp=1)
    frames = [plain.encode(hb(1)), signer.encode(hb(2)), plain.encode(SAMPLES[1]), signer.encode(SAMPLES[2])]
    assert len(frames[1]) == len(frames[0]) + 13          # the signature is walked over too
    data = b"".join(frames)
    assert list(whole_v2_frames(data)) == frames
    assert list(whole_v2_frames(data[:-1])) == frames[:3]
    assert list(whole_v2_frames(frames[0] + b"\x00" + frames[1])) == frames[:1]
    assert list(whole_v2_frames(b"")) == []
