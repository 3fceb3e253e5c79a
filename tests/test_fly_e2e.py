"""`quadii fly --sim` end to end: a child process for the vehicle, real UDP, the CLI as users run it."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .conftest import SCENARIOS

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
    assert FLY_KEYS <= set(s), set(s) ^ FLY_KEYS
    assert s["outcome"] == "completed" and s["landed"] is True and s["disarmed"] is True
    assert [p["phase"] for p in s["phases"]][-1] == "done"      # type: ignore[index, union-attr]
    rms = s["rms_error_m"]
    assert isinstance(rms, list) and max(rms) < 0.01           # realistic vehicle, measured telemetry
    mb, mb_true = float(s["mb_estimate"]), float(s["mb_true"])  # type: ignore[arg-type]
    assert abs(mb / mb_true - 1.0) < 0.1
    assert s["failsafes"] == [] and s["diverged"] is False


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


@pytest.mark.parametrize("args,message", [
    (["--trajectory", "no-such-path"], "--trajectory"),
    (["--vehicle", "/nonexistent.yaml"], "file not found"),
    (["--duration", "-3"], "--duration"),
])
def test_bad_input_is_one_line_exit_2(args: list[str], message: str) -> None:
    out = subprocess.run([sys.executable, "-m", "quadii.cli", "fly", "--sim", "--no-log", *args],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert message in out.stderr and "Traceback" not in out.stderr
    assert out.stderr.strip().count("\n") == 0
