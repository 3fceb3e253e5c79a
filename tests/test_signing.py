"""MAVLink 2 signing: key files, the vehicle's and the ground's policies, timestamps, the budget.

See link/signing.py for the policy. Everything here is sans-I/O except the UdpIn peer test
(real sockets on 127.0.0.1) and one subprocess that checks no module imports mavutil.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v10 import common as v1_dialect

from link.budget import link_budget
from link.codec import MavlinkCodec, frame_length, signing_timestamp
from link.messages import (
    CommandLong,
    Heartbeat,
    LocalPosition,
    RadioStatus,
    Received,
    SetAttitudeTarget,
    StatusText,
)
from link.signing import (
    GROUND_UNSIGNED_OK,
    VEHICLE_UNSIGNED_OK,
    SignedPeerCheck,
    SigningConfig,
    enable_signing,
    key_from_passphrase,
    load_key_file,
    rejection_counts,
    signing_config_from_args,
)
from link.transport import UdpIn, open_transport
from quadii.errors import ConfigError
from quadii.ground.config import GroundConfig
from quadii.ground.flight import FlightDirector
from quadii.sim.world import SimulatedWorld
from quadii.simvehicle.autopilot import SimAutopilot
from quadii.trajectory import named_trajectory

from .mavlink_harness import default_parts, scenario

KEY = bytes(range(1, 33))
OTHER_KEY = bytes(32)
NOW = 1_765_000_000.0          # a Unix time, s (Dec 2025)


def clock_at(t: list[float]):  # type: ignore[no-untyped-def]
    return lambda: t[0]


def hb() -> Heartbeat:
    return Heartbeat(type=6, autopilot=8, base_mode=0, custom_mode=0, system_status=4)


def arm() -> CommandLong:
    return CommandLong(target_system=1, target_component=1, command=400, param1=1.0)


def setpoint() -> SetAttitudeTarget:
    return SetAttitudeTarget(t=1.0, target_system=1, target_component=1, attitude=(1.0, 0.0, 0.0, 0.0), thrust=0.5)


def radio() -> RadioStatus:
    return RadioStatus(rssi=200, remrssi=190, txbuf=90, noise=40, remnoise=41, rxerrors=0, fixed=0)


def vehicle_codec(t: list[float]) -> MavlinkCodec:
    codec = MavlinkCodec(1, 1)
    enable_signing(codec, SigningConfig(KEY), VEHICLE_UNSIGNED_OK, clock=clock_at(t))
    return codec


def ground_codec(t: list[float], key: bytes = KEY) -> MavlinkCodec:
    codec = MavlinkCodec(255, 190)
    enable_signing(codec, SigningConfig(key), GROUND_UNSIGNED_OK, clock=clock_at(t))
    return codec


# ------------------------------------------------------------------------- key loading


def test_key_file_raw_and_hex(tmp_path: Path) -> None:
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    assert load_key_file(raw) == KEY
    hexed = tmp_path / "hex.key"
    hexed.write_text("  " + KEY.hex().upper() + "\n")
    assert load_key_file(hexed) == KEY
    # 32 raw bytes that happen to be whitespace or hex digits are still the raw key
    digits = tmp_path / "digits.key"
    digits.write_bytes(b"0123456789abcdef" * 2)
    assert load_key_file(digits) == b"0123456789abcdef" * 2


@pytest.mark.parametrize(("content", "message"), [
    (b"", "is empty"),
    (bytes(range(200, 231)), "31 bytes that are not hex: expected exactly 32 raw bytes or 64 hex"),
    (b"ab" * 31 + b"\n", "62 hex characters: expected 64"),
    (b"zz" * 32, "64 bytes that are not hex"),
    (b"\x00" * 33, "33 bytes that are not hex"),
])
def test_bad_key_files_name_the_file_and_what_was_expected(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "bad.key"
    path.write_bytes(content)
    with pytest.raises(ConfigError, match=message) as err:
        load_key_file(path)
    assert str(path) in str(err.value)


def test_unreadable_key_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read it"):
        load_key_file(tmp_path / "missing.key")
    with pytest.raises(ConfigError, match="cannot read it"):
        load_key_file(tmp_path)          # a directory


def test_passphrase_is_sha256_as_mavproxy_makes_it() -> None:
    # MAVProxy: hashlib.sha256(passphrase.encode('ascii')).digest()
    assert key_from_passphrase("hello").hex() == "2cf24dba5fb0a30e26e83b2ac5b9e29e1b161e5c1fa7425e73043362938b9824"
    assert key_from_passphrase("hélico") == hashlib.sha256("hélico".encode()).digest()
    with pytest.raises(ConfigError, match="empty"):
        key_from_passphrase("")


def test_config_from_args(tmp_path: Path) -> None:
    path = tmp_path / "k"
    path.write_bytes(KEY)
    assert signing_config_from_args(None, None) is None
    cfg = signing_config_from_args(str(path), None)
    assert cfg is not None and cfg.key == KEY
    assert KEY.hex() not in repr(cfg) and str(KEY) not in repr(cfg)      # the key is never printed
    p = signing_config_from_args(None, "pass")
    assert p is not None and p.key == key_from_passphrase("pass")
    with pytest.raises(ConfigError, match="not both"):
        signing_config_from_args(str(path), "pass")
    with pytest.raises(ConfigError, match="link id 300"):
        SigningConfig(KEY, link_id=300)


# ------------------------------------------------------------------------ the policy


def test_vehicle_accepts_only_signed_commands_and_setpoints() -> None:
    t = [NOW]
    vehicle, ground = vehicle_codec(t), ground_codec(t)
    stranger = MavlinkCodec(255, 190)                                  # no key at all
    forger = ground_codec(t, key=OTHER_KEY)                            # the wrong key
    for m in (arm(), setpoint()):
        assert vehicle.feed(stranger.encode(m)) == []
        assert vehicle.feed(forger.encode(m)) == []
    assert rejection_counts(vehicle.counters) == {"unsigned": 2, "bad_signature": 2, "replayed": 0}
    good = ground.encode(arm())
    rx = vehicle.feed(good)
    assert [r.message for r in rx] == [arm()] and rx[0].signed
    assert vehicle.feed(good) == []                                    # the same frame again: a replay
    assert vehicle.counters.replayed == 1
    # unsigned HEARTBEAT and RADIO_STATUS are accepted (PX4), but not marked signed
    rx = vehicle.feed(stranger.encode(hb()) + stranger.encode(radio()))
    assert [type(r.message) for r in rx] == [Heartbeat, RadioStatus] and not any(r.signed for r in rx)
    assert vehicle.counters.frames_received == 3


def test_ground_accepts_unsigned_radio_status_only() -> None:
    t = [NOW]
    ground = ground_codec(t)
    fake_vehicle = MavlinkCodec(1, 1)
    position = LocalPosition(t=1.0, position=(0.0, 0.0, 1.0), velocity=(0.0, 0.0, 0.0))
    rx = ground.feed(fake_vehicle.encode(hb()) + fake_vehicle.encode(position) + fake_vehicle.encode(radio()))
    assert [type(r.message) for r in rx] == [RadioStatus]
    assert ground.counters.unsigned_rejected == 2


def test_mavlink1_frames_count_as_unsigned() -> None:
    """MAVLink 1 cannot carry a signature: with a key, v1 commands are rejected, v1 HEARTBEAT
    is accepted on the vehicle, and our own frames stay signed MAVLink 2 afterwards."""
    t = [NOW]
    vehicle = vehicle_codec(t)
    mav1 = v1_dialect.MAVLink(None, 255, 190)
    v1_hb = bytes(v1_dialect.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav1))
    v1_cmd = bytes(v1_dialect.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav1))
    assert v1_hb[0] == 0xFE
    rx = vehicle.feed(v1_hb + v1_cmd)
    assert [r.mavlink_version for r in rx] == [1] and isinstance(rx[0].message, Heartbeat)
    assert vehicle.counters.unsigned_rejected == 1
    out = vehicle.encode(hb())
    assert out[0] == 0xFD and out[2] & 0x01 and len(out) == frame_length(0, signed=True)


def test_signing_survives_what_drops_it_in_mavutil() -> None:
    """A trap of mavutil: its automatic MAVLink 1 -> 2 switch re-creates its MAVLink object
    and loses the signing setup. The codec is MAVLink 2 from the start and never switches:
    after v1 and v2 traffic in both directions every frame it sends is still signed."""
    t = [NOW]
    vehicle, ground = vehicle_codec(t), ground_codec(t)
    mav1 = v1_dialect.MAVLink(None, 1, 1)
    ground.feed(bytes(v1_dialect.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(mav1)))
    for _ in range(3):
        ground.feed(vehicle.encode(hb()))
        sent = ground.encode(setpoint())
        assert sent[2] & 0x01
        assert vehicle.feed(sent)[0].signed


@pytest.mark.integration
def test_no_module_imports_mavutil() -> None:
    code = ("import os, sys; import link.codec, link.signing, link.transport, quadii.ground.runner, "
            "quadii.simvehicle.runner, quadii.ground.fly_command, quadii.cli; "
            "assert 'pymavlink.mavutil' not in sys.modules, 'mavutil imported'; "
            "assert 'MAVLINK_DIALECT' not in os.environ and 'MAVLINK20' not in os.environ")
    env = {k: v for k, v in os.environ.items() if k not in ("MAVLINK_DIALECT", "MAVLINK20")}
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[1])
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr


# ------------------------------------------------------------------------ timestamps


def test_timestamps_start_from_the_clock_follow_it_and_never_go_back() -> None:
    t = [NOW]
    ground = ground_codec(t)
    assert ground.signing_timestamp == signing_timestamp(NOW)
    first = int.from_bytes(ground.encode(hb())[-12:-6], "little")
    assert first == signing_timestamp(NOW)
    t[0] = NOW + 10.0
    assert int.from_bytes(ground.encode(hb())[-12:-6], "little") == signing_timestamp(NOW + 10.0)
    t[0] = NOW - 100.0                                                   # the clock steps back
    stamps = [int.from_bytes(ground.encode(hb())[-12:-6], "little") for _ in range(3)]
    assert stamps[0] > signing_timestamp(NOW + 10.0) and stamps == sorted(set(stamps))


def test_a_restarted_vehicle_accepts_a_long_running_ground() -> None:
    """Without the clock a ground that has sent 200 frames/s for two hours is ~2 h behind the
    wall clock (each frame only adds 10 us): a vehicle restarted from its clock would take it
    for a replay (a new stream more than a minute behind). With the clock it is accepted."""
    sent = 200 * 7200
    for follows_clock, accepted in ((False, False), (True, True)):
        t = [NOW]
        ground = MavlinkCodec(255, 190)
        ground.setup_signing(KEY, initial_timestamp=signing_timestamp(NOW), allow_unsigned=None,
                             clock=clock_at(t) if follows_clock else None)
        ground.encode(hb())
        ground._tx.signing.timestamp += sent      # what 1.44 M frames did to the counter
        t[0] = NOW + 7200.0
        restarted = vehicle_codec(t)
        assert bool(restarted.feed(ground.encode(arm()))) is accepted, follows_clock
        assert restarted.counters.replayed == (0 if accepted else 1)


def test_new_stream_one_minute_rule_and_forged_future_timestamps() -> None:
    t = [NOW]
    vehicle = vehicle_codec(t)
    old = MavlinkCodec(255, 190)
    old.setup_signing(KEY, initial_timestamp=signing_timestamp(NOW - 61.0))
    assert vehicle.feed(old.encode(arm())) == [] and vehicle.counters.replayed == 1
    recent = MavlinkCodec(255, 191)
    recent.setup_signing(KEY, initial_timestamp=signing_timestamp(NOW - 59.0))
    assert len(vehicle.feed(recent.encode(arm()))) == 1
    # a forged frame with a far-future timestamp is rejected for its signature and does not
    # make the genuine stream's next frames look replayed
    ground = ground_codec(t)
    assert len(vehicle.feed(ground.encode(setpoint()))) == 1
    forger = MavlinkCodec(255, 190)
    forger.setup_signing(OTHER_KEY, initial_timestamp=signing_timestamp(NOW + 3600.0))
    assert vehicle.feed(forger.encode(setpoint())) == []
    assert len(vehicle.feed(ground.encode(setpoint()))) == 1
    assert rejection_counts(vehicle.counters) == {"unsigned": 0, "bad_signature": 1, "replayed": 1}


# ------------------------------------------------------------------------ link budget


def test_budget_adds_13_bytes_per_signed_frame() -> None:
    for msg_id in (0, 31, 32, 82, 83, 253):
        assert frame_length(msg_id, signed=True) - frame_length(msg_id) == 13
    up, down = [(82, 100.0), (0, 1.0)], [(32, 100.0), (31, 100.0), (0, 1.0)]
    plain, signed = link_budget(115200, up, down), link_budget(115200, up, down, signed=True)
    assert signed.uplink.bytes_per_s - plain.uplink.bytes_per_s == pytest.approx(13 * 101.0)
    assert signed.downlink.bytes_per_s - plain.downlink.bytes_per_s == pytest.approx(13 * 201.0)
    # the ground's preflight budget uses it when flying signed
    nominal, controller = default_parts()
    d = [FlightDirector(GroundConfig(), nominal, controller, named_trajectory("hover"), baud=57600, signed=s)
         for s in (False, True)]
    b0, b1 = d[0].link_budget(), d[1].link_budget()
    assert b0 is not None and b1 is not None and b1.signed and not b0.signed
    assert b1.uplink.bytes_per_s > b0.uplink.bytes_per_s and b1.utilisation > b0.utilisation


# ------------------------------------------------------------------ who the link answers


@pytest.mark.integration
def test_udpin_answers_only_a_sender_with_the_key() -> None:
    t = [time.time()]
    vehicle = open_transport("udpin:127.0.0.1:0")
    assert isinstance(vehicle, UdpIn)
    vehicle.accept_peer = SignedPeerCheck(KEY)
    port = vehicle.local_address[1]
    ground_t, intruder_t = open_transport(f"udpout:127.0.0.1:{port}"), open_transport(f"udpout:127.0.0.1:{port}")
    ground, forger, stranger = ground_codec(t), ground_codec(t, key=OTHER_KEY), MavlinkCodec(255, 190)
    try:
        def recv() -> bytes:
            data = vehicle.recv(1.0)
            assert data
            return data
        intruder_t.send(stranger.encode(hb()))
        recv()
        assert vehicle.peer is None
        captured = ground.encode(hb())
        ground_t.send(captured)
        recv()
        ground_addr = vehicle.peer
        assert ground_addr is not None
        for frame in (stranger.encode(arm()), forger.encode(arm()), captured):   # unsigned, wrong key, replay
            intruder_t.send(frame)
            assert recv() == frame                             # delivered (for the codec to count)...
            assert vehicle.peer == ground_addr                 # ...not answered
        vehicle.send(b"\xfd telemetry")
        assert ground_t.recv(1.0) == b"\xfd telemetry" and intruder_t.recv(0.05) == b""
    finally:
        for tr in (vehicle, ground_t, intruder_t):
            tr.close()


# --------------------------------------------------------------------- the autopilot


def _rx(message: object, *, signed: bool, msg_id: int) -> Received:
    return Received(message, 255, 190, 0, msg_id, 2, signed, 0 if signed else None, b"")  # type: ignore[arg-type]


def test_autopilot_drops_unsigned_commands_when_signing_is_required() -> None:
    ap = SimAutopilot(SimulatedWorld(scenario("paper-case1")))
    ap.require_signed = True
    assert ap.handle(_rx(arm(), signed=False, msg_id=76)) == []
    assert not ap.armed and ap.counters.frames_ignored == 1 and ap.counters.commands == 0
    ap.handle(_rx(hb(), signed=False, msg_id=0))                    # a ground station: fine
    assert ap.counters.frames_ignored == 1
    replies = ap.handle(_rx(arm(), signed=True, msg_id=76))
    assert ap.armed and ap.counters.commands == 1 and replies


def test_autopilot_reports_link_rejections_every_2_s_while_they_grow() -> None:
    ap = SimAutopilot(SimulatedWorld(scenario("paper-case1")))
    counts = {"unsigned": 0, "bad_signature": 0, "replayed": 0}
    ap.link_rejections = lambda: counts
    texts: list[tuple[float, str]] = []

    def run(seconds: float) -> None:
        for _ in range(round(seconds / ap.world.dt)):
            texts.extend((ap.t, m.text) for m in ap.tick() if isinstance(m, StatusText))

    run(1.5)
    assert texts == []                                              # nothing rejected: nothing said
    counts.update(unsigned=5, bad_signature=3, replayed=1)
    run(4.5)
    assert [txt for _, txt in texts] == ["Sign rej: unsigned 5 bad 3 replay 1"]   # no repeat while flat
    counts["unsigned"] = 9
    run(2.0)
    assert texts[-1][1] == "Sign rej: unsigned 9 bad 3 replay 1" and len(texts) == 2
    assert texts[1][0] - texts[0][0] >= 2.0
    assert ap.counters.link_rejected == counts


def test_a_key_path_that_never_ends_is_read_bounded() -> None:
    """#12.7: a key path of /dev/zero reads 4 KiB at most and is refused in one line."""
    from link.errors import ConfigError
    from link.signing import load_key_file

    with pytest.raises(ConfigError, match="/dev/zero"):
        load_key_file("/dev/zero")
