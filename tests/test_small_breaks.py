"""The small breaks of issue #12 item 7 and the first-contact items of #13 in the command line.

Each is a one-line error with its exit code instead of a traceback, an unbounded read or a
silent fallback. In-process through ``quadii.cli.main`` where no process or link is involved.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import random
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from link.messages import MavSeverity, Received, StatusText
from link.statustext import StatusTextAssembler, printable
from quadii import jsonout
from quadii.cli import main
from quadii.flightlog import LogError, read_log
from quadii.flightlog.fastread import read_topics
from quadii.ground import fly_command
from quadii.tools.serve_replay import load_serve_records

from .conftest import ROOT

SAMPLE = ROOT / "logs" / "samples" / "paper-case1-sim.mcap"
MAGIC = b"\x89MCAP0\r\n"


def _one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert err and err.count("\n") == 0 and "Traceback" not in err, err
    return err


# ------------------------------------------------------------------ numbers on the command line

@pytest.mark.parametrize("args,option", [
    (["--duration", "inf"], "--duration"),          # was: OverflowError traceback
    (["--duration", "nan"], "--duration"),
    (["--max-time", "nan"], "--max-time"),           # was: no time limit at all
    (["--max-time", "inf"], "--max-time"),
    (["--max-time", "-1"], "--max-time"),
    (["--baud", "0"], "--baud"),
])
def test_fly_refuses_non_finite_times(args: list[str], option: str, no_link: None,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fly", "--sim", "--no-log", *args]) == 2
    assert option in _one_line_error(capsys)


@pytest.mark.parametrize("speed", ["0", "-1", "nan", "inf"])
def test_sim_refuses_a_speed_that_is_not_a_finite_positive_factor(speed: str,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """Was: ValueError traceback (0, negative, nan); inf ran a loop with no pacing at all."""
    assert main(["sim", "--speed", speed, "--connect", "udpout:127.0.0.1:9"]) == 2
    assert "--speed" in _one_line_error(capsys)


def test_a_config_that_does_not_exist_is_an_error_not_the_defaults(no_link: None,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """Was: `fly --config configs/grund.yaml` flew on the built-in ground settings and exited 0."""
    assert main(["fly", "--sim", "--no-log", "--config", "configs/grund.yaml"]) == 2
    err = _one_line_error(capsys)
    assert "--config" in err and "grund.yaml" in err and "file not found" in err


def test_shipped_configs_are_found_by_name(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """Was: `quadii simulate paper-case1` said "file not found" while `fly --trajectory paper-case1` worked."""
    monkeypatch.chdir(tmp_path)                      # not in the checkout: names, not relative paths
    assert main(["simulate", "paper-case2", "--duration", "0.5", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["scenario"] == "paper-case2"
    from quadii.configio import find_config

    assert find_config("paper-table1", "vehicles", "--vehicle").name == "paper-table1.yaml"
    assert find_config("paper-section5.yaml", "controllers", "--controller-config").is_file()
    assert find_config("ground", "", "--config").name == "ground.yaml"
    assert find_config("paper-case1-realistic", "scenarios", "--sim-scenario").is_file()


def test_a_config_path_of_dev_zero_is_refused_quickly(no_link: None, capsys: pytest.CaptureFixture[str]) -> None:
    """Was: read without bound, OOM-killed at 24 GB."""
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero")
    t0 = time.monotonic()
    assert main(["fly", "--sim", "--no-log", "--config", "/dev/zero"]) == 2
    assert time.monotonic() - t0 < 10.0
    err = _one_line_error(capsys)
    assert "/dev/zero" in err and "larger than" in err


def test_a_waypoint_file_of_dev_zero_is_refused(tmp_path: Path) -> None:
    from quadii.errors import ConfigError
    from quadii.trajectory.waypoints import load_waypoints

    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero")
    link = tmp_path / "path.csv"
    link.symlink_to("/dev/zero")
    with pytest.raises(ConfigError, match="larger than"):
        load_waypoints(link)


def test_a_log_path_of_dev_zero_is_refused_quickly() -> None:
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero")
    with pytest.raises(LogError, match="not an MCAP file"):
        read_topics("/dev/zero", ["/vehicle/local_position"])


# ------------------------------------------------------------------ JSON

def test_json_output_has_null_where_a_number_is_not_finite() -> None:
    text = jsonout.dumps({"rms": [math.nan, 1.0, math.inf], "mb": -math.inf, "n": 3, "s": "x",
                          "nested": {"t": (math.nan,)}})
    assert json.loads(text) == {"rms": [None, 1.0, None], "mb": None, "n": 3, "s": "x", "nested": {"t": [None]}}


def test_simulate_table_says_why_there_is_no_score(capsys: pytest.CaptureFixture[str]) -> None:
    """Was: "RMS error (cm)  nan  nan  nan" and an m/b without its unit."""
    assert main(["simulate", "paper-case1", "--duration", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "nan" not in out and "no score" in out and "kg rad^2/(N s^2)" in out, out


def test_simulate_json_is_strict_json(capsys: pytest.CaptureFixture[str]) -> None:
    """A run too short to score has no RMS: null, not NaN (which no JSON parser must accept)."""
    assert main(["simulate", "paper-case1", "--duration", "0.5", "--json"]) == 0
    out = capsys.readouterr().out

    def refuse(constant: str) -> object:
        raise AssertionError(f"{constant} in the JSON output")

    summary = json.loads(out, parse_constant=refuse)
    assert summary["rms_error_m"] == [None, None, None]


# ------------------------------------------------------------------ vehicle text on the terminal

def _statustext(text: str) -> Received:
    return Received(message=StatusText(severity=MavSeverity.WARNING, text=text), sysid=1, compid=1, seq=0,
                    msg_id=253, mavlink_version=2, signed=False, link_id=None, raw=b"")


def test_status_texts_reach_the_terminal_without_control_characters() -> None:
    """Was: ESC[2J cleared the operator's screen, ESC]0; retitled the window."""
    (event,) = StatusTextAssembler().on_message(_statustext("\x1b[2J\x1b]0;owned\x07 Höhe 高度 ok\r"))
    assert "\x1b" not in event.text and "\x07" not in event.text and "\r" not in event.text
    assert event.text == "\\x1b[2J\\x1b]0;owned\\x07 Höhe 高度 ok\\x0d"
    assert "\x1b" not in event.line


def test_printable_keeps_printable_unicode_and_escapes_the_rest() -> None:
    assert printable("Preflight Fail: Accel 0 uncalibrated ✓ é") == "Preflight Fail: Accel 0 uncalibrated ✓ é"
    assert printable("a\u202eb\tc\x00") == "a\\u202eb c\\x00"      # a bidi override, a tab, a NUL


def test_the_status_view_escapes_event_text() -> None:
    import io

    from quadii.ground.flight import FlightEvent
    from quadii.ground.status import StatusView

    out = io.StringIO()
    view = StatusView(live=False, stream=out)
    view.event(FlightEvent(0.0, 1.0, "statustext", "vehicle: \x1b[2Jgone"))
    assert "\x1b" not in out.getvalue() and "\\x1b[2Jgone" in out.getvalue()


def test_an_event_is_one_line_when_stderr_is_not_a_terminal() -> None:
    """Was: rich cut events at 80 columns, mid-sentence, in a file or a pipe."""
    import io

    from quadii.ground.flight import FlightEvent
    from quadii.ground.status import StatusView

    out = io.StringIO()
    text = "geofence: position (3.21, 0.10, 1.00) m outside the box [-3.0, -3.0, -0.5] .. [3.0, 3.0, 3.0] m " \
           "for 3 samples -> land in place from the measured state"
    StatusView(live=False, stream=out).event(FlightEvent(0.0, 1.0, "failsafe", text))
    assert out.getvalue().count("\n") == 1 and text in out.getvalue()


# ------------------------------------------------------------------ damaged logs

def _flipped(tmp_path: Path, seed: int) -> Path:
    data = bytearray(SAMPLE.read_bytes())
    rng = random.Random(seed)
    for _ in range(40):
        i = rng.randrange(len(MAGIC), len(data))
        data[i] ^= 1 << rng.randrange(8)
    path = tmp_path / f"flipped-{seed}.mcap"
    path.write_bytes(bytes(data))
    return path


def test_a_bit_flipped_log_is_a_log_error_for_the_fast_reader(tmp_path: Path) -> None:
    """Was: UnicodeDecodeError / ZstdError / JSONDecodeError tracebacks in replay and plot."""
    errors = 0
    for seed in range(6):
        path = _flipped(tmp_path, seed)
        try:
            read_topics(path, ["/vehicle/local_position", "/ground/setpoint", "/mavlink/rx", "/ground/reference"])
        except LogError as err:
            errors += 1
            assert str(path) in str(err) and "\n" not in str(err)
    assert errors >= 3        # 40 flips in a 0.5 MB log: most runs hit a chunk that no longer decodes


@pytest.mark.parametrize("tool", [["replay"], ["plot", "-o", "{out}"], ["log", "info"], ["log", "info", "--json"],
                                  ["log", "export", "--csv", "{out}"]])
def test_every_log_tool_says_a_damaged_log_in_one_line_exit_2(tmp_path: Path, tool: list[str],
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "garbage.mcap"
    path.write_bytes(MAGIC + bytes(random.Random(1).randrange(256) for _ in range(20000)))
    argv = [a.format(out=tmp_path / "out") for a in tool]
    argv.insert(2 if tool[0] == "log" else 1, str(path))
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err and "Traceback" not in "\n".join(err) and str(path) in err[-1], err


def test_log_info_on_magic_and_garbage_is_not_success(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Was: exit 0."""
    path = tmp_path / "garbage.mcap"
    path.write_bytes(MAGIC + b"\xcf" * 5000)
    assert main(["log", "info", str(path)]) == 2
    assert "nothing readable after the MCAP magic" in capsys.readouterr().err


def test_log_info_on_a_log_cut_short_reports_it_and_exits_1(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    """A crash-cut log is not damaged: it reads up to the cut (exit 1 says it was not closed cleanly)."""
    data = SAMPLE.read_bytes()
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[: len(data) // 2])
    assert main(["log", "info", str(path)]) == 1
    captured = capsys.readouterr()
    assert "closed cleanly: NO" in captured.out and "log recover" in captured.out and captured.err == ""


def test_serve_refuses_a_damaged_log(tmp_path: Path) -> None:
    path = tmp_path / "garbage.mcap"
    path.write_bytes(MAGIC + b"\x01" * 300)
    with pytest.raises(LogError) as info:
        load_serve_records(path)
    assert str(path) in str(info.value)


def test_damaged_frame_payloads_are_counted_not_raised() -> None:
    data = read_log(SAMPLE, topics=["/mavlink/rx"])
    t, payload = data.messages["/mavlink/rx"][0]
    data.messages["/mavlink/rx"][0] = (t, {**payload, "data_b64": "%%% not base64"})
    frames = data.frames("rx")
    assert len(frames) == len(data.messages["/mavlink/rx"]) - 1 and data.decode_errors == 1
    assert "undecodable" in data.damage


# ------------------------------------------------------------------ the vehicle loses its link

@pytest.mark.integration
@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs pseudo-terminals")
def test_quadii_sim_ends_in_one_line_when_its_pty_closes() -> None:
    """Was: a LinkError traceback (logged with exc_info, then raised again)."""
    master, slave = os.openpty()
    name = os.ttyname(slave)
    proc = subprocess.Popen([sys.executable, "-m", "quadii.cli", "sim", "--connect", f"serial:{name}:57600"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        assert proc.stdout is not None
        banner = proc.stdout.readline()
        assert "quadii sim: vehicle" in banner, banner
        time.sleep(0.3)
        os.close(master)
        os.close(slave)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 3, err
    assert "Traceback" not in err and err.strip().count("\n") == 0 and "link error" in err, err
    assert "stopped at t =" in out


def test_the_sample_log_still_reads_clean() -> None:
    assert shutil.which(sys.executable)
    data = read_log(SAMPLE)
    assert data.clean and not data.damage


# ------------------------------------------------------------------ the fly summary (#13)

def _summary(**over: object) -> dict[str, object]:
    s: dict[str, object] = {
        "outcome": "completed", "exit_code": 0, "rms_error_m": [0.01, 0.02, 0.03], "max_error_m": [0.1, 0.1, 0.1],
        "score_after_s": 10.0, "mb_estimate": 1.2e5, "mb_true": 1.348e5, "position_law": "ii", "failsafes": [],
        "signing": {"enabled": False}, "log_path": None, "scored_samples": 2000, "trajectory_steps": 3000,
    }
    s.update(over)
    return s


def test_the_summary_gives_the_m_b_estimate_with_its_unit_and_the_truth(capsys: pytest.CaptureFixture[str]) -> None:
    fly_command._print_summary(_summary())
    out = capsys.readouterr().out
    assert "m/b estimate 1.2e+05 kg rad^2/(N s^2) (true 1.348e+05, -11.0 %)" in out, out
    fly_command._print_summary(_summary(mb_true=math.nan, mb_nominal=1.5e5))   # a real vehicle: no truth
    out = capsys.readouterr().out
    assert "kg rad^2/(N s^2) (-20.0 % from the nominal 1.5e+05)" in out and "true" not in out, out


def test_the_summary_says_what_to_do_next_with_the_log(capsys: pytest.CaptureFixture[str]) -> None:
    fly_command._print_summary(_summary(log_path="logs/f.mcap", log_written=10, log_dropped=0))
    assert "next: quadii plot logs/f.mcap" in capsys.readouterr().out


def test_the_battery_voltage_is_shown(capsys: pytest.CaptureFixture[str]) -> None:
    """Was: not shown anywhere (only the preflight's refusal mentioned it)."""
    fly_command._print_summary(_summary(battery_v=3.871))
    assert "battery: 3.87 V" in capsys.readouterr().out
    from types import SimpleNamespace

    from quadii.ground.status import StatusView

    director = SimpleNamespace(last_state=None, last_reference=None, last_setpoint=None, phase=SimpleNamespace(
        value="trajectory"), mode_name="OFFBOARD", armed=True, last_command=None, law="ii", rtt_s=None,
        record=SimpleNamespace(failsafes=[]), battery_v=3.871)
    rows = StatusView(live=False, stream=io.StringIO()).table(director).columns   # type: ignore[arg-type]
    assert "battery" in list(rows[0].cells) and "3.87 V" in list(rows[1].cells)


def test_a_failed_run_says_why_there_is_no_score(capsys: pytest.CaptureFixture[str]) -> None:
    """Was: "RMS    -      -      -" without a word why."""
    fly_command._print_summary(_summary(outcome="preflight_failed", exit_code=5, rms_error_m=[math.nan] * 3,
                                        max_error_m=[math.nan] * 3, mb_estimate=math.nan, scored_samples=0,
                                        trajectory_steps=0))
    out = capsys.readouterr().out
    assert "RMS" not in out and "no score: the flight ended (preflight_failed) before the trajectory phase" in out
    assert "the position law never ran" in out


def test_a_short_flight_is_too_short_to_score_not_an_rms_of_one_sample(capsys: pytest.CaptureFixture[str]) -> None:
    fly_command._print_summary(_summary(scored_samples=1, trajectory_steps=1001))
    out = capsys.readouterr().out
    assert "RMS" not in out and "too short to score (1 sample(s)" in out, out


# ------------------------------------------------------------------ log names (#13)

def test_two_flights_in_the_same_second_get_different_log_names(tmp_path: Path) -> None:
    """Was: the second flight's log collided with the first one's name (exit 2)."""
    path = tmp_path / "20261218-080000-paper-table1.mcap"
    first = fly_command.reserve_log_name(path)
    second = fly_command.reserve_log_name(path)
    assert first.path == path and second.path == tmp_path / "20261218-080000-paper-table1-2.mcap"
    with first.take(first.path) as f:
        f.write(b"x")
    second.release()                       # never written: nothing left behind
    assert path.read_bytes() == b"x" and not second.path.exists()


@pytest.mark.integration
def test_two_concurrent_default_logged_flights_both_fly(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "quadii.cli", "fly", "--sim", "--lockstep", "--trajectory", "hover",
           "--duration", "1", "--quiet", "--json"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    procs = [subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    outs = [p.communicate(timeout=240) for p in procs]
    for p, (_out, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err
    paths = {json.loads(out)["log_path"] for out, _ in outs}
    assert len(paths) == 2 and all(Path(tmp_path, p).is_file() for p in paths), paths


# ------------------------------------------------------------------ progress of the slow tools (#13)

class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_plot_and_export_say_what_they_do_at_a_terminal(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Was: 7-11 s without a word."""
    err = _Terminal()
    monkeypatch.setattr(sys, "stderr", err)
    assert main(["plot", str(SAMPLE), "-o", str(tmp_path / "plots")]) == 0
    assert f"quadii plot: reading {SAMPLE}" in err.getvalue() and "drawing the figures" in err.getvalue()
    assert main(["log", "export", str(SAMPLE), "--csv", str(tmp_path / "csv"), "--topic", "/ground/phase"]) == 0
    assert f"quadii log export: reading {SAMPLE}" in err.getvalue()


# ------------------------------------------------------------------ quadii sim's console (#13)

def test_the_sim_vehicle_prints_console_events_as_px4_sitl_does() -> None:
    """Was: nothing at all during a flight."""
    from link.codec import MavlinkCodec
    from link.messages import CommandLong, MavCmd
    from link.modes import PX4_MODES
    from link.transport import loopback_pair
    from quadii.sim.scenario import load_scenario
    from quadii.sim.world import SimulatedWorld
    from quadii.simvehicle.autopilot import SimAutopilot, SimVehicleConfig
    from quadii.simvehicle.runner import SimVehicleRunner

    ap = SimAutopilot(SimulatedWorld(load_scenario(ROOT / "configs" / "scenarios" / "paper-case1.yaml")),
                      SimVehicleConfig())
    lines: list[str] = []
    vehicle_end, ground_end = loopback_pair()
    ground = MavlinkCodec(255, 190)
    runner = SimVehicleRunner(vehicle_end, ap, lockstep=True, console=lines.append)
    runner.run(duration_s=0.1)
    assert lines == []                                   # nothing happened: nothing said
    ground_end.send(ground.encode_all([CommandLong(1, 1, MavCmd.COMPONENT_ARM_DISARM, 0, 1.0, 0, 0, 0, 0, 0, 0)]))
    runner.run(duration_s=0.1)
    offboard = PX4_MODES["OFFBOARD"]                     # no setpoints streamed: refused
    ground_end.send(ground.encode_all([CommandLong(1, 1, MavCmd.DO_SET_MODE, 0, 1.0, float(offboard[0]),
                                                   float(offboard[1]), 0, 0, 0, 0)]))
    runner.run(duration_s=0.1)
    text = "\n".join(lines)
    assert "] armed" in text and "INFO: Armed by external command" in text, text
    assert "CRITICAL: Switching to Offboard rejected" in text, text


# ------------------------------------------------------------------ the simulated vehicle dies with fly (#13)

def _children(pid: int) -> list[int]:
    out: list[int] = []
    for task in os.listdir(f"/proc/{pid}/task"):
        with contextlib.suppress(OSError):
            out += [int(c) for c in Path(f"/proc/{pid}/task/{task}/children").read_text().split()]
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.integration
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads children from /proc (Linux)")
@pytest.mark.parametrize("sig", ["SIGTERM", "SIGKILL"])
def test_the_simulated_vehicle_dies_with_fly_in_its_first_second(sig: str) -> None:
    """Was: SIGTERM (or SIGKILL) to fly --sim while the child started left it running, orphaned, with no limit."""
    import signal

    proc = subprocess.Popen([sys.executable, "-m", "quadii.cli", "fly", "--sim", "--lockstep", "--no-log",
                             "--duration", "5"], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    kids: list[int] = []
    deadline = time.monotonic() + 60
    while not kids and time.monotonic() < deadline and proc.poll() is None:
        kids = _children(proc.pid)
        time.sleep(0.005)
    assert kids, "fly --sim started no vehicle"
    os.kill(proc.pid, getattr(signal, sig))      # the child is still starting (imports, scenario)
    proc.wait(timeout=30)
    try:
        end = time.monotonic() + 5.0
        while _alive(kids[0]) and time.monotonic() < end:
            time.sleep(0.05)
        assert not _alive(kids[0]), f"the simulated vehicle {kids[0]} outlived quadii fly ({sig})"
    finally:
        if _alive(kids[0]):
            os.kill(kids[0], signal.SIGKILL)
