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


def test_simulate_a_scenario_with_latency_each_way(capsys) -> None:  # type: ignore[no-untyped-def]
    """The shipped latency scenario (70 ms down incl. sensing, 50 ms up, +-10 ms) flies with the
    predictor, and the scenario's latency keys are validated by name."""
    import tempfile
    from pathlib import Path

    from quadii.cli import main
    from quadii.errors import ConfigError
    from quadii.sim.scenario import load_scenario

    sc = load_scenario(SCENARIOS / "paper-case1-latency.yaml")
    assert sc.sensing.delay_s == 0.07 and sc.latency.uplink_s == 0.05 and sc.latency.jitter_s == 0.01
    assert main(["simulate", str(SCENARIOS / "paper-case1-latency.yaml"), "--duration", "20", "--json"]) == 0
    data = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert data["diverged"] is False and max(data["rms_error_m"][:2]) < 0.02
    text = (SCENARIOS / "paper-case1-latency.yaml").read_text().replace("uplink_s: 0.05", "uplink_ms: 50")
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "x.yaml"
        p.write_text(text.replace("../", str(SCENARIOS.parent) + "/"))
        with pytest.raises(ConfigError, match="uplink_ms"):
            load_scenario(p)
