"""``quadii fly --check``: connect, every preflight check and the link budget, a report, never arm.

Against the loopback vehicle (``--sim --lockstep``, real UDP): a passing check exits 0 and a
failing one 5, and in neither case is anything armed or a setpoint streamed. The report's
link-budget line is checked on a director that believes it is on a serial link.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from quadii.control.gains import load_controller_config
from quadii.ground.check_report import CheckReport
from quadii.ground.config import GroundConfig
from quadii.ground.flight import FlightDirector, FlightEvent
from quadii.model.params import VehicleParams
from quadii.trajectory import Hover

from .conftest import CONFIGS, ROOT


def _check(*extra: str) -> tuple[int, dict[str, object], str]:
    done = subprocess.run([sys.executable, "-m", "quadii.cli", "fly", "--sim", "--lockstep", "--check", "--no-log",
                           "--json", *extra], cwd=ROOT, capture_output=True, text=True, timeout=240)
    return done.returncode, json.loads(done.stdout.strip().splitlines()[-1]), done.stderr


def _never_armed(summary: dict[str, object]) -> None:
    assert summary["setpoints_sent"] == 0
    assert summary["armed_at_end"] is False
    phases = [p["phase"] for p in summary["phases"]]  # type: ignore[attr-defined]
    assert not {"stream", "arm", "offboard", "takeoff"} & set(phases), phases


@pytest.mark.integration
def test_a_passing_check_reports_and_exits_0_without_arming() -> None:
    code, summary, err = _check()
    assert code == 0, err
    check = summary["check"]
    assert isinstance(check, dict)
    assert check["passed"] is True and check["problems"] == [] and check["vehicle_system_id"] == 1
    assert check["link_budget"] is None          # UDP: no serial budget
    _never_armed(summary)
    assert "Armed" not in err                     # the vehicle's own STATUSTEXT would say so


@pytest.mark.integration
def test_a_failing_check_names_the_problem_and_exits_5_without_arming(tmp_path: Path) -> None:
    ground = tmp_path / "ground.yaml"
    text = (CONFIGS / "ground.yaml").read_text()
    assert "battery_min_v: 3.6" in text
    ground.write_text(text.replace("battery_min_v: 3.6", "battery_min_v: 4.9"))   # above a full 1S cell
    code, summary, err = _check("--config", str(ground))
    assert code == 5, err
    check = summary["check"]
    assert isinstance(check, dict) and check["passed"] is False
    assert any("battery" in p for p in check["problems"]), check
    _never_armed(summary)


def test_the_report_states_the_serial_link_budget(nominal: VehicleParams) -> None:
    controller = load_controller_config(CONFIGS / "controllers" / "paper-section5.yaml")
    slow = FlightDirector(GroundConfig(), nominal, controller, Hover((0.0, 0.0, 1.0)), baud=57600)
    report = CheckReport()
    report.event(FlightEvent(1.0, None, "error", "preflight failed: no valid position estimate; battery low"))
    lines = report.lines(slow)
    budget = next(line for line in lines if "link budget" in line)
    assert "DOES NOT FIT" in budget and "57600" in budget      # 100 Hz SET_ATTITUDE_TARGET over 57600 baud
    assert "  problem: no valid position estimate" in lines and "  problem: battery low" in lines
    fast = FlightDirector(GroundConfig(), nominal, controller, Hover((0.0, 0.0, 1.0)), baud=921600)
    assert any(line.startswith("  link budget: fits") for line in CheckReport().lines(fast))
