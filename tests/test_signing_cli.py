"""Signing on the command line: ``quadii fly --sim --lockstep --signing-key FILE`` flies signed
end to end (the child ``quadii sim`` gets the key), ``quadii sim`` counts and reports what it
rejects, and bad key arguments end in a one-line error with exit code 2."""

from __future__ import annotations

import base64
import json
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from link.codec import MavlinkCodec
from link.messages import CommandLong
from link.signing import SigningConfig, enable_signing
from quadii.cli import main
from quadii.ground.fly_command import redacted_argv

KEY = bytes(range(100, 132))


@pytest.mark.integration
def test_fly_sim_lockstep_signed_end_to_end(tmp_path: Path) -> None:
    key = tmp_path / "signing.key"
    key.write_text(KEY.hex() + "\n")
    key.chmod(0o600)
    log = tmp_path / "signed.mcap"
    out = subprocess.run([sys.executable, "-m", "quadii.cli", "fly", "--sim", "--lockstep", "--json", "--duration",
                          "4", "--signing-key", str(key), "--log", str(log)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    s = json.loads(out.stdout)
    assert s["outcome"] == "completed" and s["disarmed"] is True
    assert s["signing"] == {"enabled": True, "rejected": {"unsigned": 0, "bad_signature": 0, "replayed": 0}}
    assert s["foreign_frames"] == 0
    from quadii.flightlog import read_log
    data = read_log(log, topics=["/mavlink/rx", "/mavlink/tx", "/ground/link"])
    for topic in ("/mavlink/rx", "/mavlink/tx"):
        frames = [base64.b64decode(p["data_b64"]) for p in data.payloads(topic)]
        assert len(frames) > 500
        # every frame both ways is MAVLink 2 and signed: the vehicle had the key and used it
        # (the ground accepts nothing unsigned from it but RADIO_STATUS, which it does not send)
        assert all(f[0] == 0xFD and f[2] & 0x01 for f in frames), topic
    link = list(data.payloads("/ground/link"))
    assert link and link[-1]["signing_unsigned"] == 0 and "signing_replayed" in link[-1]


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@pytest.mark.integration
def test_sim_rejects_and_reports(tmp_path: Path) -> None:
    key = tmp_path / "k.bin"
    key.write_bytes(KEY)
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "quadii.cli", "sim", "--connect", f"udpin:127.0.0.1:{port}",
                             "--signing-key", str(key)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        banner = proc.stdout.readline()
        assert "signing on (file" in banner, banner
        arm = CommandLong(target_system=1, target_component=1, command=400, param1=1.0)
        stranger, forger, ground = MavlinkCodec(255, 190), MavlinkCodec(255, 190), MavlinkCodec(255, 190)
        enable_signing(forger, SigningConfig(bytes(32)), frozenset())
        enable_signing(ground, SigningConfig(KEY), frozenset())
        good = ground.encode(arm)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            s.settimeout(5.0)
            for frame in (stranger.encode(arm), forger.encode(arm), good):
                s.sendto(frame, ("127.0.0.1", port))
            # the vehicle answers the signed ground (an ACK, telemetry), signed
            got = s.recv(4096)
            assert got[0] == 0xFD and got[2] & 0x01
            s.sendto(good, ("127.0.0.1", port))                                  # a replay
            deadline = time.monotonic() + 0.5
            while time.monotonic() < deadline:                                   # let it be read
                s.recv(4096)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "signing: frames rejected 3 (unsigned 1, bad_signature 1, replayed 1)" in stdout, (stdout, stderr)


def test_bad_key_arguments_are_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    short = tmp_path / "short.key"
    short.write_text("abcd\n")
    for args, says in ((["fly", "--sim", "--signing-key", str(short)], "4 hex characters: expected 64"),
                       (["sim", "--signing-key", str(tmp_path / "missing.key")], "cannot read it"),
                       (["fly", "--sim", "--signing-passphrase", ""], "passphrase is empty")):
        assert main(args) == 2, args
        err = capsys.readouterr().err
        assert err.startswith("quadii: config error: signing") and says in err and err.count("\n") == 1, err
    with pytest.raises(SystemExit) as exit_:
        main(["sim", "--signing-key", str(short), "--signing-passphrase", "x"])
    assert exit_.value.code == 2 and "not allowed with" in capsys.readouterr().err


def test_the_log_never_keeps_a_passphrase() -> None:
    argv = ["quadii", "fly", "--sim", "--signing-passphrase", "s3cret", "--log", "x.mcap",
            "--signing-passphrase=other", "--signing-pass", "abbrev", "--signing-key", "k.key"]
    assert redacted_argv(argv) == ["quadii", "fly", "--sim", "--signing-passphrase", "***", "--log", "x.mcap",
                                   "--signing-passphrase=***", "--signing-pass", "***", "--signing-key", "k.key"]
