"""`quadii fly --sim` end to end: a child process for the vehicle, real UDP, the CLI as users run it."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .conftest import SCENARIOS

pytestmark = pytest.mark.integration

SIMULATE_KEYS = {"rms_error_m", "max_error_m", "mb_estimate", "mb_true", "sim_seconds", "wall_seconds",
                 "realtime_factor", "diverged"}
FLY_KEYS = SIMULATE_KEYS | {"log_path", "phases", "failsafes", "landed", "disarmed"}


def _fly(*args: str, timeout: float = 240.0) -> tuple[int, dict[str, object], str]:
    out = subprocess.run([sys.executable, "-m", "quadii.cli", "fly", "--sim", "--lockstep", "--json", *args],
                         capture_output=True, text=True, timeout=timeout)
    assert out.stdout.strip(), out.stderr
    return out.returncode, json.loads(out.stdout), out.stderr


def test_fly_sim_case1_completes(tmp_path: Path) -> None:
    code, s, err = _fly("--trajectory", "paper-case1", "--duration", "25", "--log", str(tmp_path / "c1.mcap"))
    assert code == 0, err
    assert set(s) >= FLY_KEYS, set(s) ^ FLY_KEYS
    assert s["outcome"] == "completed" and s["landed"] is True and s["disarmed"] is True
    assert [p["phase"] for p in s["phases"]][-1] == "done"      # type: ignore[index, union-attr]
    rms = s["rms_error_m"]
    assert isinstance(rms, list) and max(rms) < 0.01           # realistic vehicle, measured telemetry
    mb, mb_true = float(s["mb_estimate"]), float(s["mb_true"])  # type: ignore[arg-type]
    assert abs(mb / mb_true - 1.0) < 0.1
    assert s["failsafes"] == [] and s["diverged"] is False
    _check_log(tmp_path / "c1.mcap", s)
    # the hand-over from the path to the landing is gentle (a 1 s blend once asked for 16 deg)
    from quadii.flightlog import read_log
    data = read_log(tmp_path / "c1.mcap", topics=["/ground/setpoint", "/ground/phase"])
    land = next(p["t_s"] for p in data.payloads("/ground/phase") if p["phase"] == "land")
    tilt = max(max(abs(a) for a in p["euler_rad"][:2]) for p in data.payloads("/ground/setpoint") if p["t_s"] >= land)
    assert tilt < math.radians(8.0)


DOCUMENTED_TOPICS = {
    "/vehicle/local_position", "/vehicle/attitude", "/vehicle/pose", "/vehicle/tf", "/vehicle/path",
    "/vehicle/heartbeat", "/vehicle/sys_status",
    "/vehicle/extended_sys_state", "/vehicle/attitude_target", "/vehicle/onboard_estimates",
    "/vehicle/statustext", "/ground/reference", "/ground/setpoint", "/ground/controller", "/ground/phase",
    "/ground/link", "/ground/log_stats", "/mavlink/rx", "/mavlink/tx", "/log",
}


def _check_log(path: Path, summary: dict[str, object]) -> None:
    """The log opens with the plain mcap reader and holds the documented topics at their rates."""
    from mcap.reader import make_reader

    counts: dict[str, int] = {}
    with path.open("rb") as f:
        reader = make_reader(f)
        summary_rec = reader.get_summary()
        assert summary_rec is not None                                   # closed cleanly
        for _schema, channel, _message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert set(counts) >= DOCUMENTED_TOPICS, DOCUMENTED_TOPICS - set(counts)
    phases = summary["phases"]
    assert isinstance(phases, list)
    t0, t1 = phases[0]["t_vehicle_s"] or 0.0, phases[-1]["t_vehicle_s"]
    span = float(t1) - float(t0)
    # 100 Hz telemetry and one setpoint per position sample: counts consistent with duration x rate
    assert counts["/vehicle/local_position"] == pytest.approx(100 * span, rel=0.1)
    assert counts["/ground/setpoint"] <= counts["/vehicle/local_position"]
    assert counts["/ground/setpoint"] == pytest.approx(100 * span, rel=0.15)
    assert counts["/vehicle/heartbeat"] == pytest.approx(span, abs=3)
    assert counts["/ground/phase"] == len(phases)
    assert counts["/mavlink/rx"] >= counts["/vehicle/local_position"] + counts["/vehicle/attitude"]


def test_fly_sim_case2_with_fan_completes(tmp_path: Path) -> None:
    code, s, err = _fly("--trajectory", "paper-case2", "--duration", "45",
                        "--sim-scenario", str(SCENARIOS / "paper-case2-realistic.yaml"),
                        "--log", str(tmp_path / "c2.mcap"))
    assert code == 0, err
    assert s["outcome"] == "completed"
    rms = s["rms_error_m"]
    assert isinstance(rms, list) and max(rms) < 0.03


def test_sigint_mid_trajectory_lands_and_disarms(tmp_path: Path) -> None:
    log = tmp_path / "int.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "quadii.cli", "fly", "--sim", "--lockstep", "--json",
                             "--duration", "120", "--log", str(log)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr is not None
        deadline = time.monotonic() + 120
        for line in proc.stderr:
            if "phase" in line and "trajectory" in line:
                break
            assert time.monotonic() < deadline, "no trajectory phase"
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 8, err
    s = json.loads(out)
    assert s["outcome"] == "aborted_landed" and s["landed"] is True and s["disarmed"] is True
    assert any(f["kind"] == "abort" for f in s["failsafes"])    # type: ignore[index, union-attr]
    from quadii.flightlog import read_log
    data = read_log(log)
    assert data.clean
    failsafes = data.payloads("/ground/failsafe")
    assert any(p["kind"] == "abort" for p in failsafes)
    phases = [p["phase"] for p in data.payloads("/ground/phase")]
    assert phases[-3:] == ["land", "disarm", "done"], phases


def test_sigkill_loses_at_most_the_last_flush(tmp_path: Path) -> None:
    """A killed ground process leaves a log readable up to its last flush (<= 250 ms before the kill)."""
    from quadii.flightlog import read_log, recover_log

    log = tmp_path / "kill.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "quadii.cli", "fly", "--sim", "--json", "--duration", "60",
                             "--log", str(log)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr is not None
        for line in proc.stderr:
            if "phase" in line and "trajectory" in line:
                break
        time.sleep(1.3)
        kill_ns = time.time_ns()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    data = read_log(log)
    assert data.truncated and not data.clean
    last = data.last_log_time_ns()
    assert last is not None
    lost_s = (kill_ns - last) / 1e9
    assert lost_s <= 0.35, f"lost {lost_s:.3f} s of log"         # 250 ms flush + scheduling slack
    assert data.counts()["/vehicle/local_position"] > 100
    # and it can be rewritten into a clean, indexed file
    fixed = tmp_path / "fixed.mcap"
    recover_log(log, fixed)
    assert read_log(fixed).clean


@pytest.mark.parametrize("args,message", [
    (["--trajectory", "no-such-path"], "--trajectory"),
    (["--vehicle", "/nonexistent.yaml"], "file not found"),
    (["--duration", "-3"], "--duration"),
    # checked before the simulated vehicle starts (it used to fail in the child: "no HEARTBEAT")
    (["--sim-fault", "seed=3"], "--sim-fault: unknown key seed"),
    (["--sim-fault", "loss=2"], "--sim-fault"),
    (["--sim-scenario", "/nonexistent.yaml"], "file not found"),
])
def test_bad_input_is_one_line_exit_2(args: list[str], message: str) -> None:
    out = subprocess.run([sys.executable, "-m", "quadii.cli", "fly", "--sim", "--no-log", *args],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert message in out.stderr and "Traceback" not in out.stderr
    assert out.stderr.strip().count("\n") == 0


def test_sim_fault_without_sim_is_one_line_exit_2() -> None:
    """--sim-fault degrades the simulated vehicle's link: with a real vehicle it is a mistake."""
    out = subprocess.run([sys.executable, "-m", "quadii.cli", "fly", "--connect", "udpout:127.0.0.1:9", "--no-log",
                          "--sim-fault", "loss=0.1"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "--sim-fault: only with --sim" in out.stderr and "Traceback" not in out.stderr
    assert out.stderr.strip().count("\n") == 0
