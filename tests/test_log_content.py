"""``quadii fly --log-content``: what full, compact and minimal logs hold, and the tools on each."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadii.flightlog import read_log
from quadii.tools.log_command import export_csv, log_info
from quadii.tools.plot_data import load_flight
from quadii.tools.replay import replay

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "logs" / "samples" / "paper-case1-sim.mcap"       # recorded with --log-content compact
SAMPLE_GROUND = ROOT / "logs" / "samples" / "sample-ground.yaml"


def _quadii(*args: str, timeout: float = 180.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "quadii.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A short flight (the sample's ground settings) recorded as full and as minimal (flown at once:
    each is mostly waiting for the vehicle's HEARTBEAT and the preflight window)."""
    out_dir = tmp_path_factory.mktemp("content")
    paths = {content: out_dir / f"{content}.mcap" for content in ("full", "minimal")}
    procs = {content: subprocess.Popen(
        [sys.executable, "-m", "quadii.cli", "fly", "--sim", "--lockstep", "--duration", "1", "--config",
         str(SAMPLE_GROUND), "--log-content", content, "--log", str(path), "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for content, path in paths.items()}
    try:
        for proc in procs.values():
            out, _ = proc.communicate(timeout=180)
            assert proc.returncode == 0, out
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return {**paths, "compact": SAMPLE}


def _message_index_bytes(path: Path) -> int:
    data, o, total = path.read_bytes(), 8, 0
    while o + 9 <= len(data):
        op, length = data[o], int.from_bytes(data[o + 1:o + 9], "little")
        total += 9 + length if op == 0x07 else 0
        if op == 0x02:
            break
        o += 9 + length
    return total


def test_each_content_holds_what_it_says(logs: dict[str, Path]) -> None:
    derived = {"/vehicle/pose", "/vehicle/tf", "/vehicle/path", "/ground/reference_pose"}
    full, compact, minimal = (set(read_log(logs[c]).messages) for c in ("full", "compact", "minimal"))
    assert derived | {"/mavlink/rx", "/mavlink/tx"} <= full
    assert not (derived | {"/mavlink/tx"}) & compact and "/mavlink/rx" in compact
    assert not (derived | {"/mavlink/tx", "/mavlink/rx"}) & minimal
    # what replay and plot read is in every one of them
    for topics in (full, compact, minimal):
        assert {"/vehicle/local_position", "/vehicle/attitude", "/ground/reference", "/ground/setpoint",
                "/ground/controller", "/ground/phase"} <= topics
    assert "euler_rad" in read_log(logs["full"]).payloads("/vehicle/attitude")[0]
    assert "euler_rad" not in read_log(logs["compact"]).payloads("/ground/setpoint")[0]
    assert _message_index_bytes(logs["full"]) > 0 and _message_index_bytes(logs["compact"]) == 0
    # the diagnostic topics at 10 Hz in a compact log, at the full rate in a full one
    rates = {c: {t.topic: t.vehicle_rate_hz for t in log_info(logs[c]).topics} for c in ("full", "compact")}
    assert rates["compact"]["/ground/controller"] is not None and rates["compact"]["/ground/controller"] < 11.0
    assert rates["full"]["/ground/controller"] is not None and rates["full"]["/ground/controller"] > 35.0
    info = log_info(logs["minimal"])
    assert info.content == "minimal" and "/mavlink/rx" in info.left_out


@pytest.mark.parametrize("content", ["full", "compact", "minimal"])
def test_replay_is_bit_identical_on_every_content(logs: dict[str, Path], content: str) -> None:
    r = replay(logs[content], check_internals=True)
    assert r.identical and r.frames > 30 and r.compared > 30 and r.max_abs_diff == 0.0


def test_plot_derives_the_euler_angles_a_compact_log_left_out(logs: dict[str, Path]) -> None:
    from quadii.rotation import euler_from_quat

    flight = load_flight(logs["compact"])
    att = read_log(logs["compact"]).payloads("/vehicle/attitude")
    assert flight.attitude.v.shape[0] > 100 and np.isfinite(flight.attitude.v).all()
    last = att[-1]
    assert list(flight.attitude.v[-1]) == list(euler_from_quat(tuple(last["q_wxyz"])))
    assert np.isfinite(flight.desired.v).all()


def test_serve_on_a_minimal_log_is_a_one_line_error(logs: dict[str, Path]) -> None:
    out = _quadii("replay", str(logs["minimal"]), "--serve", "udpout:127.0.0.1:9")
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "--log-content minimal" in lines[0] and "/mavlink/rx" in lines[0]
    assert "Traceback" not in out.stderr


def test_export_of_a_full_log_has_the_pose_topics(logs: dict[str, Path], tmp_path: Path) -> None:
    export_csv(logs["full"], tmp_path)
    with open(tmp_path / "vehicle_pose.csv", newline="") as f:
        header = next(csv.reader(f))
    assert "pose.position.x" in header and "pose.orientation.w" in header and "timestamp.sec" in header
    with open(tmp_path / "vehicle_attitude.csv", newline="") as f:
        header = next(csv.reader(f))
    assert header[7:10] == ["euler_rad.phi", "euler_rad.theta", "euler_rad.psi"]


def test_fly_refuses_an_unknown_log_content() -> None:
    out = _quadii("fly", "--sim", "--log-content", "tiny")
    assert out.returncode == 2 and "invalid choice: 'tiny'" in out.stderr
