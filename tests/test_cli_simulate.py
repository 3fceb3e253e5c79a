"""`quadii simulate --json` prints the documented keys; the table mode prints the scores."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from .conftest import SCENARIOS

KEYS = {"rms_error_m", "max_error_m", "mb_estimate", "mb_true", "sim_seconds", "wall_seconds",
        "realtime_factor", "diverged"}


@pytest.mark.integration
def test_simulate_json_subprocess() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "quadii.cli", "simulate", str(SCENARIOS / "paper-case2.yaml"),
         "--controller", "nominal", "--duration", "12", "--json"],
        capture_output=True, text=True, timeout=120, check=True)
    data = json.loads(out.stdout)
    assert set(data) >= KEYS
    assert data["position_law"] == "nominal" and data["attitude_law"] == "nominal"
    assert data["sim_seconds"] == 12.0 and data["diverged"] is False
    assert len(data["rms_error_m"]) == 3 and all(v >= 0 for v in data["rms_error_m"])


def test_simulate_table(capsys) -> None:  # type: ignore[no-untyped-def]
    from quadii.cli import main
    assert main(["simulate", str(SCENARIOS / "paper-case1.yaml"), "--duration", "11"]) == 0
    out = capsys.readouterr().out
    assert "RMS error (cm)" in out and "m/b estimate" in out and "real time" in out
