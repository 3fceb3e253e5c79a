"""`quadii replay`: a fresh flight log re-runs bit for bit; a what-if says so; bad input is one line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from quadii.tools.replay import replay

from .conftest import CONFIGS

pytestmark = pytest.mark.integration


def _quadii(*args: str, timeout: float = 180.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "quadii.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def flight_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    log = tmp_path_factory.mktemp("replay") / "flight.mcap"
    out = _quadii("fly", "--sim", "--lockstep", "--duration", "12", "--log", str(log), "--quiet")
    assert out.returncode == 0, out.stderr
    return log


def test_replay_of_a_fresh_log_is_bit_identical(flight_log: Path) -> None:
    out = _quadii("replay", str(flight_log), "--check-internals")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "bit-identical" in out.stdout
    r = replay(flight_log, check_internals=True)
    assert r.frames > 1000 and r.compared > 1000 and r.mismatches == 0 and r.max_abs_diff == 0.0


def test_a_lockstep_flight_never_predicts_the_state(flight_log: Path) -> None:
    """``fly --sim --lockstep``: the vehicle's clock waits for the ground, so no step predicts
    (horizon 0, no sample age), however near real time the lockstep runs on a busy machine."""
    from quadii.flightlog import read_log

    steps = read_log(flight_log, topics=["/ground/reference"]).payloads("/ground/reference")
    assert len(steps) > 1000
    assert {s["horizon_s"] for s in steps} == {0.0} and {s["sample_age_s"] for s in steps} == {None}


def test_replay_detects_a_changed_controller(flight_log: Path) -> None:
    """The check can fail: a different gain set must not pass as identical."""
    r = replay(flight_log, overrides=["position.k_d=[4, 4, 21]"])
    assert r.what_if and r.mismatches > 0 and r.max_abs_diff > 0.0


def test_what_if_changes_outputs_says_so_and_writes_a_log(flight_log: Path, tmp_path: Path) -> None:
    out_log = tmp_path / "whatif.mcap"
    out = _quadii("replay", str(flight_log), "--set", "position.law=nominal", "-o", str(out_log))
    assert out.returncode == 0, out.stderr
    assert "telemetry is the logged flight's, fixed" in out.stdout
    assert "setpoints differ" in out.stdout
    from quadii.flightlog import read_log
    data = read_log(out_log)
    assert data.clean
    assert {c["law"] for c in data.payloads("/ground/controller")} == {"nominal"}
    assert len(data.payloads("/ground/setpoint")) == len(data.payloads("/ground/reference")) > 1000
    assert "replay" in data.metadata


@pytest.mark.parametrize("policy", ["nominal", "land"])
def test_replay_with_a_failsafe_switch_to_nominal_is_bit_identical(tmp_path: Path, policy: str) -> None:
    """The law switch on a controller fault is the control step's, in the flight and in the replay:
    with ``on_estimator_fault: land`` too (the flight built a fresh eq. (47) with e_I = 0 there,
    while the replay carried the I&I's e_I over: the replay was not bit-identical)."""
    text = (CONFIGS / "controllers" / "paper-section5.yaml").read_text()
    narrow = tmp_path / "narrow.yaml"
    narrow.write_text(text.replace("mb_bounds_ratio: [0.5, 3.0]", "mb_bounds_ratio: [0.8, 1.1]"))
    ground = tmp_path / "ground.yaml"
    shipped = (CONFIGS / "ground.yaml").read_text()
    assert "on_estimator_fault: nominal" in shipped
    ground.write_text(shipped.replace("on_estimator_fault: nominal", f"on_estimator_fault: {policy}"))
    log = tmp_path / "switch.mcap"
    out = _quadii("fly", "--sim", "--lockstep", "--duration", "10", "--controller-config", str(narrow),
                  "--config", str(ground), "--log", str(log), "--quiet")
    assert out.returncode == 7, out.stderr          # a failsafe fired, landed and disarmed
    from quadii.flightlog import read_log
    kinds = [f["kind"] for f in read_log(log).payloads("/ground/failsafe")]
    assert "controller" in kinds, kinds
    r = replay(log, check_internals=True)
    assert r.mismatches == 0 and r.frames > 500, (r.mismatches, r.first_mismatch_t)


def test_replay_of_a_flight_that_never_lifted_off_is_bit_identical(tmp_path: Path) -> None:
    """Twice the nominal mass (docs/safety.md, ``no_liftoff``): the failsafe lands it and the
    replay of the steps on the ground, and of the landing after the failsafe, matches bit for bit."""
    text = (CONFIGS / "scenarios" / "paper-case1-realistic.yaml").read_text()
    heavy = tmp_path / "heavy.yaml"
    heavy.write_text(text.replace("mass_kg: {scale: 1.3}", "mass_kg: {scale: 2.0}")
                     .replace("../", f"{CONFIGS}/"))
    log = tmp_path / "heavy.mcap"
    out = _quadii("fly", "--sim", "--lockstep", "--duration", "5", "--sim-scenario", str(heavy), "--log", str(log),
                  "--quiet")
    assert out.returncode == 7, out.stderr
    from quadii.flightlog import read_log
    assert [f["kind"] for f in read_log(log).payloads("/ground/failsafe")] == ["no_liftoff"]
    r = replay(log, check_internals=True)
    assert r.mismatches == 0 and r.compared > 200, (r.mismatches, r.first_mismatch_t)


def test_replay_of_a_delayed_real_time_flight_with_the_predictor_is_bit_identical(tmp_path: Path) -> None:
    """30 +- 5 ms each way in real time: every step ran at its predicted time on a predicted state
    (the horizon from the wall clock's TIMESYNC, logged); the replay feeds the logged times and
    flags back and gets every setpoint bit for bit."""
    from quadii.flightlog import read_log

    log = tmp_path / "delayed.mcap"
    out = _quadii("fly", "--sim", "--duration", "4", "--sim-fault", "delay_s=0.03", "--sim-fault",
                  "jitter_s=0.005", "--log", str(log), "--quiet")
    assert out.returncode == 0, out.stderr
    refs = read_log(log, topics=["/ground/reference"]).payloads("/ground/reference")
    predicted = [r for r in refs if r["t_s"] > r["t_sample_s"] + 0.05]
    assert len(predicted) > len(refs) // 2               # the predictor did run (60 ms and more ahead)
    r = replay(log, check_internals=True)
    assert r.frames > 300 and r.compared > 300 and r.mismatches == 0 and r.max_abs_diff == 0.0


def test_duplicated_telemetry_logs_each_control_step_once_and_replays(tmp_path: Path) -> None:
    """The link duplicates 5 % of the frames: the ground rejects a repeated position sample (no
    control step), and the log must not hold its step twice (the 30-minute soak showed more
    setpoints logged than sent)."""
    from quadii.flightlog import read_log
    log = tmp_path / "dup.mcap"
    out = _quadii("fly", "--sim", "--lockstep", "--duration", "4", "--log", str(log), "--quiet",
                  "--sim-fault", "duplicate=0.05")
    assert out.returncode == 0, out.stderr
    data = read_log(log)
    positions = [m["t_s"] for m in data.payloads("/vehicle/local_position")]
    assert len(positions) > len(set(positions))             # the link did duplicate samples
    for topic in ("/ground/setpoint", "/ground/reference", "/ground/controller"):
        stamps = [m["t_s"] for m in data.payloads(topic)]
        assert len(stamps) == len(set(stamps)) > 300, topic
    r = replay(log, check_internals=True)
    assert r.mismatches == 0 and r.max_abs_diff == 0.0 and r.compared > 300


def test_bad_inputs_are_one_line_errors(tmp_path: Path, flight_log: Path) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("not a flight log\n")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    from quadii.flightlog import FlightLogWriter
    grounded = tmp_path / "grounded.mcap"
    with FlightLogWriter(grounded, metadata={"quadii": {"vehicle": "x"}}) as w:
        w.write("/vehicle/heartbeat", {"type": 2, "autopilot": 12, "base_mode": 0, "custom_mode": 0,
                                       "system_status": 3})
    cases = [([str(text)], "not an MCAP"), ([str(empty)], "not an MCAP"),
             ([str(grounded)], "configuration"), ([str(tmp_path / "missing.mcap")], "cannot read"),
             ([str(flight_log), "--set", "position.k_q=1"], "position.k_q"),
             ([str(flight_log), "--set", "k_p"], "section.key=value")]
    for args, message in cases:
        out = _quadii("replay", *args, timeout=60)
        assert out.returncode != 0, args
        assert message in out.stderr, (args, out.stderr)
        assert "Traceback" not in out.stderr and out.stderr.strip().count("\n") == 0, out.stderr
