"""Signing timestamps survive a restart: a frame captured before it is refused after it (#12.6).

Without the state file, a signed ARM captured and replayed within a minute into a
restarted vehicle arms it (the new-stream rule of the signing spec accepts a timestamp up
to a minute behind ours), and on ``udpin`` the replayer becomes the peer answered. With it
(``<key file>.state``, see link/signing_state.py), both refuse it. Sans-I/O with injected
clocks, plus one test over real UDP on 127.0.0.1.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import time
from pathlib import Path

import pytest

from link.codec import MavlinkCodec, signing_timestamp
from link.messages import CommandLong, Heartbeat
from link.signing import (
    GROUND_UNSIGNED_OK,
    VEHICLE_UNSIGNED_OK,
    SignedPeerCheck,
    SigningConfig,
    enable_signing,
    signing_config_from_args,
)
from link.signing_state import (
    MAX_STATE_BYTES,
    RESTART_MARGIN_S,
    SigningState,
    read_state,
    state_path_for,
    write_state,
)
from link.transport import UdpIn, UdpOut

KEY = bytes(range(1, 33))
NOW = 1_765_000_000.0


def arm() -> CommandLong:
    return CommandLong(target_system=1, target_component=1, command=400, param1=1.0)


def hb() -> Heartbeat:
    return Heartbeat(type=6, autopilot=8, base_mode=0, custom_mode=0, system_status=4)


def _key_file(tmp_path: Path) -> Path:
    p = tmp_path / "signing.key"
    p.write_text(KEY.hex() + "\n")
    p.chmod(0o600)
    return p


def _config(tmp_path: Path) -> SigningConfig:
    cfg = signing_config_from_args(str(_key_file(tmp_path)), None)
    assert cfg is not None
    return cfg


def _vehicle(cfg: SigningConfig, t: list[float]) -> tuple[MavlinkCodec, object]:
    codec = MavlinkCodec(1, 1)
    persister = enable_signing(codec, cfg, VEHICLE_UNSIGNED_OK, clock=lambda: t[0])
    return codec, persister


def _ground(cfg: SigningConfig, t: list[float]) -> MavlinkCodec:
    codec = MavlinkCodec(255, 190)
    enable_signing(codec, SigningConfig(cfg.key), GROUND_UNSIGNED_OK, clock=lambda: t[0])
    return codec


def test_the_state_file_lives_beside_the_key(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    assert cfg.state_path == tmp_path / "signing.key.state" == state_path_for(tmp_path / "signing.key")
    assert signing_config_from_args(None, "a passphrase").state_path is None  # type: ignore[union-attr]


def test_a_replayed_arm_is_refused_by_a_restarted_vehicle(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    t = [NOW]
    vehicle, persister = _vehicle(cfg, t)
    ground = _ground(cfg, t)
    captured = ground.encode(arm())
    assert [type(e.message) for e in vehicle.feed(captured)] == [CommandLong]
    t[0] += 5.0
    assert vehicle.feed(ground.encode(hb()))                       # the flight goes on a while
    persister.close()                                              # type: ignore[attr-defined]
    assert cfg.state_path is not None and cfg.state_path.exists()

    t[0] += 10.0                                                   # restarted 10 s later
    restarted, _ = _vehicle(cfg, t)
    assert restarted.feed(captured) == []
    assert restarted.counters.replayed == 1
    # the genuine ground goes on, its timestamps following its clock
    t[0] += RESTART_MARGIN_S
    assert [type(e.message) for e in restarted.feed(ground.encode(arm()))] == [CommandLong]


def test_without_the_state_file_the_replay_arms_a_restarted_vehicle(tmp_path: Path) -> None:
    """What the state file closes: the spec's new-stream window accepts the captured ARM."""
    t = [NOW]
    no_state = SigningConfig(KEY)
    vehicle, _ = _vehicle(no_state, t)
    captured = _ground(no_state, t).encode(arm())
    assert vehicle.feed(captured)
    t[0] += 15.0
    restarted, _ = _vehicle(no_state, t)
    assert [type(e.message) for e in restarted.feed(captured)] == [CommandLong]


def test_our_own_timestamp_never_goes_back_across_a_restart(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    t = [NOW]
    vehicle, persister = _vehicle(cfg, t)
    ground = _ground(cfg, t)
    for _ in range(3):
        vehicle.encode(hb())
    before = vehicle.signing_timestamp
    persister.close()                                              # type: ignore[attr-defined]
    t[0] -= 3600.0                                                 # the wall clock was set back an hour
    restarted, _ = _vehicle(cfg, t)
    assert restarted.signing_timestamp > before
    assert ground.feed(restarted.encode(hb()))                     # the ground still takes its frames


def test_the_state_is_written_periodically_from_the_codecs_clock(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    assert cfg.state_path is not None
    t = [NOW]
    vehicle, persister = _vehicle(cfg, t)
    ground = _ground(cfg, t)
    vehicle.feed(ground.encode(arm()))
    vehicle.encode(hb())                                           # the first clock reading writes
    deadline = time.monotonic() + 5.0
    while not cfg.state_path.exists() and time.monotonic() < deadline:
        time.sleep(0.01)
    first = read_state(cfg.state_path)
    assert first is not None and (0, 255, 190) in first.streams
    t[0] += 0.5
    ts_half = ground.encode(arm())
    vehicle.feed(ts_half)
    vehicle.encode(hb())                                           # within the period: not written
    time.sleep(0.05)
    assert read_state(cfg.state_path) == first
    t[0] += 1.0
    vehicle.encode(hb())
    deadline = time.monotonic() + 5.0
    while read_state(cfg.state_path) == first and time.monotonic() < deadline:
        time.sleep(0.01)
    later = read_state(cfg.state_path)
    assert later is not None and later.streams[(0, 255, 190)] > first.streams[(0, 255, 190)]
    persister.close()                                              # type: ignore[attr-defined]
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


@pytest.mark.parametrize("content", [b"", b"{not json", b'{"format": "other"}', b"\xff\xfe",
                                     json.dumps({"format": "quadii-signing-state", "version": 1, "tx": {},
                                                 "streams": [[0, 255, 190, -5]]}).encode()])
def test_a_corrupt_state_file_warns_and_falls_back_to_the_wall_clock(
        tmp_path: Path, content: bytes, caplog: pytest.LogCaptureFixture) -> None:
    cfg = _config(tmp_path)
    assert cfg.state_path is not None
    cfg.state_path.write_bytes(content)
    t = [NOW]
    with caplog.at_level(logging.WARNING, logger="link.signing_state"):
        vehicle, persister = _vehicle(cfg, t)
    assert any("is corrupt" in r.getMessage() and str(cfg.state_path) in r.getMessage() for r in caplog.records)
    assert vehicle.signing_timestamp == signing_timestamp(NOW) > 0
    assert vehicle.feed(_ground(cfg, t).encode(arm()))             # the spec's rules still apply
    persister.close()                                              # type: ignore[attr-defined]
    assert read_state(cfg.state_path) is not None                  # rewritten


def test_an_oversized_state_file_is_not_read_whole(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    path = tmp_path / "big.state"
    with open(path, "wb") as f:
        f.truncate(MAX_STATE_BYTES + 10)
    with caplog.at_level(logging.WARNING, logger="link.signing_state"):
        assert read_state(path) is None
    assert any("larger than" in r.getMessage() for r in caplog.records)


def test_two_processes_with_one_key_merge_their_state(tmp_path: Path) -> None:
    path = tmp_path / "k.state"
    write_state(path, SigningState({"1/1": 10}, {(0, 255, 190): 100}))
    write_state(path, SigningState({"255/190": 20}, {(0, 1, 1): 50, (0, 255, 190): 90}))
    assert read_state(path) == SigningState({"1/1": 10, "255/190": 20}, {(0, 1, 1): 50, (0, 255, 190): 100})
    assert oct(os.stat(path).st_mode & 0o777) == "0o600"


@pytest.mark.integration
def test_over_udp_a_restarted_vehicle_neither_obeys_nor_answers_a_replayer(tmp_path: Path) -> None:
    """The vehicle on ``udpin`` (as ``quadii sim``), the ground on ``udpout``, an attacker that
    captured the ground's signed ARM datagram: the vehicle restarts (transport, codec and peer
    check built again from the key file's state) and the attacker replays the datagram."""
    cfg = _config(tmp_path)
    t_ground = [time.time()]

    def start_vehicle(port: int) -> tuple[UdpIn, MavlinkCodec, object]:
        transport = UdpIn("127.0.0.1", port)
        transport.accept_peer = SignedPeerCheck(cfg)
        codec = MavlinkCodec(1, 1)
        persister = enable_signing(codec, cfg, VEHICLE_UNSIGNED_OK)
        return transport, codec, persister

    def receive(transport: UdpIn, codec: MavlinkCodec) -> list[CommandLong]:
        got: list[CommandLong] = []
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and not got:
            data = transport.recv(timeout=0.05)
            if data:
                got += [e.message for e in codec.feed(data) if isinstance(e.message, CommandLong)]
                if not got:
                    return got
        return got

    vehicle_t, vehicle, persister = start_vehicle(0)
    port = vehicle_t.local_address[1]
    ground_t = UdpOut("127.0.0.1", port)
    ground = _ground(cfg, t_ground)
    captured = ground.encode(arm())
    ground_t.send(captured)
    assert len(receive(vehicle_t, vehicle)) == 1
    assert vehicle_t.peer == ("127.0.0.1", ground_t.local_address[1])
    persister.close()                                              # type: ignore[attr-defined]
    vehicle_t.close()

    vehicle_t, vehicle, persister = start_vehicle(port)            # restarted, same port
    attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    attacker.bind(("127.0.0.1", 0))
    try:
        attacker.sendto(captured, ("127.0.0.1", port))
        assert receive(vehicle_t, vehicle) == []
        assert vehicle.counters.replayed == 1
        assert vehicle_t.peer is None                              # the attacker is not answered
        t_ground[0] = time.time() + RESTART_MARGIN_S               # the ground's clock, a moment later
        ground_t.send(ground.encode(arm()))
        assert len(receive(vehicle_t, vehicle)) == 1
        assert vehicle_t.peer == ("127.0.0.1", ground_t.local_address[1])
    finally:
        attacker.close()
        ground_t.close()
        persister.close()                                          # type: ignore[attr-defined]
        vehicle_t.close()
