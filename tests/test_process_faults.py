"""Process-level faults (issue #6, item 6): busy ports, missing devices, unwritable logs, a full
disk in flight, a vehicle that refuses to disarm.

Every case ends in a clear message and a meaningful exit code, with nothing sent to a vehicle
when the flight cannot start, and nothing lost that had been recorded. The serial device
unplugged mid-flight is in ``test_process_faults_serial.py``; a SIGKILLed ``quadii fly`` whose
log ``quadii log recover`` repairs is ``test_log_tools.py::test_recover_a_sigkilled_flight...``.
"""

from __future__ import annotations

import errno
import gc
import itertools
import json
import os
import re
import socket
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from link.messages import CommandLong, MavResult
from link.transport import SerialTransport, Transport, open_transport
from quadii import cli
from quadii.errors import ConfigError, LinkError
from quadii.flightlog import read_log, recover_log
from quadii.ground import flight_recorder
from quadii.ground.config import GroundConfig, load_ground_config
from quadii.ground.flight import FlightDirector, Outcome
from quadii.ground.runner import GroundRunner
from quadii.simvehicle.autopilot import FORCE_DISARM_MAGIC
from quadii.trajectory import named_trajectory

from .mavlink_harness import CONFIGS, default_parts, fly, scenario, sim_thread

FAST = GroundConfig(trajectory_duration_s=6.0, heartbeat_timeout_s=5.0, mode_timeout_s=2.0,
                    command_timeout_s=0.3, command_tries=2)


def _quadii_fly(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "quadii.cli", "fly", *args], capture_output=True, text=True,
                          timeout=timeout)


def _one_line(err: str) -> str:
    assert "Traceback" not in err, err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    return lines[0]


# ------------------------------------------------------------------------------ the link


@pytest.mark.integration
def test_udp_port_in_use_is_a_clear_error_before_anything(tmp_path: Path) -> None:
    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)     # another ground station has the port
    holder.bind(("127.0.0.1", 0))
    port = holder.getsockname()[1]
    log = tmp_path / "f.mcap"
    try:
        t0 = time.monotonic()
        out = _quadii_fly("--connect", f"udpin:127.0.0.1:{port}", "--log", str(log), "--json")
        took = time.monotonic() - t0
        holder.settimeout(0.2)
        with pytest.raises(TimeoutError):
            holder.recv(2048)                                   # nothing reached the port's owner
    finally:
        holder.close()
    assert out.returncode == 3, out.stderr                      # link error
    line = _one_line(out.stderr)
    assert f"udpin:127.0.0.1:{port}" in line and "address already in use" in line, line
    assert out.stdout == "" and not log.exists()                # no flight, no summary, no log file
    assert took < 30.0


@pytest.mark.integration
def test_missing_serial_device_is_a_clear_error(tmp_path: Path) -> None:
    dev = tmp_path / "ttyUSB9"
    out = _quadii_fly("--connect", f"serial:{dev}:115200", "--no-log")
    assert out.returncode == 3
    line = _one_line(out.stderr)
    assert str(dev) in line and "No such file or directory" in line, line


@pytest.mark.integration
@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal")
def test_busy_serial_device_is_a_clear_error_and_nothing_is_sent() -> None:
    master, slave = os.openpty()
    path = os.ttyname(slave)
    other = SerialTransport(path, 115200, exclusive=True)      # another program holds the port
    try:
        out = _quadii_fly("--connect", f"serial:{path}:115200", "--no-log")
        # not one byte reached the device: no heartbeat, let alone an arm command
        os.set_blocking(master, False)
        try:
            sent = os.read(master, 4096)
        except BlockingIOError:
            sent = b""
    finally:
        other.close()
        os.close(slave)
        os.close(master)
    assert out.returncode == 3
    line = _one_line(out.stderr)
    assert path in line and "busy" in line, line
    assert sent == b""


class _DeadTransport(Transport):
    """A device that is gone on the first read."""

    def fileno(self) -> int | None:
        return None

    def _send(self, data: bytes) -> bool:
        return True

    def _recv(self, timeout: float) -> bytes:
        raise self._die("device lost (test)")

    def _close(self) -> None:
        pass


def test_link_lost_before_arming_ends_without_reopening() -> None:
    nominal, controller = default_parts()
    director = FlightDirector(FAST, nominal, controller, named_trajectory("paper-case1"))
    tries: list[float] = []

    def reopen() -> Transport:
        tries.append(time.monotonic())
        raise LinkError("not again")

    seen: list[str] = []
    runner = GroundRunner(_DeadTransport("serial:/dev/ttyTEST:57600"), director, reopen=reopen,
                          on_event=lambda e: seen.append(f"{e.kind}: {e.text}"))
    assert runner.reopen_for_s == FAST.reopen_for_s == 5.0      # from the ground config by default
    assert runner.run(max_wall_s=5) is Outcome.LINK_LOST
    assert tries == []                                          # nothing armed: no point in waiting
    assert any(t.startswith("error: link lost before arming: serial:/dev/ttyTEST:57600: device lost")
               and t.endswith("nothing was armed") for t in seen), seen
    assert director.summary()["link_losses"] == 1


def test_reopen_for_s_is_validated(tmp_path: Path) -> None:
    cfg = tmp_path / "ground.yaml"
    for text, key in (("reopen_for_s: -1\n", "reopen_for_s"), ("reopen_for_s: fast\n", "reopen_for_s"),
                      ("disarm_warn_after: 0\n", "disarm_warn_after"), ("disarm_timeout_s: 0.1\n", "disarm_timeout_s"),
                      ("log_min_free_mb: -5\n", "log_min_free_mb")):
        cfg.write_text(text, encoding="utf-8")
        with pytest.raises(ConfigError, match=key) as err:
            load_ground_config(cfg)
        assert "ground.yaml" in str(err.value) and "expected" in str(err.value)
    cfg.write_text("reopen_for_s: 0\n", encoding="utf-8")
    assert load_ground_config(cfg).reopen_for_s == 0.0
    # the shipped file documents the defaults
    assert load_ground_config(CONFIGS / "ground.yaml") == GroundConfig()
    nominal, controller = default_parts()
    director = FlightDirector(FAST, nominal, controller, named_trajectory("paper-case1"))
    with pytest.raises(ValueError, match="reopen_for_s"):
        GroundRunner(_DeadTransport("x"), director, reopen_for_s=float("nan"))


# ------------------------------------------------------------------------------ the log before the flight


def _unwritable_dir(tmp_path: Path) -> Path:
    """A directory nobody may create files in (root ignores permission bits: use /sys then)."""
    if os.geteuid() == 0:
        return Path("/sys")
    ro = tmp_path / "read-only"
    ro.mkdir()
    ro.chmod(0o555)
    return ro


@pytest.mark.integration
@pytest.mark.parametrize("case", ["directory", "missing_parent", "read_only", "exists", "disk_full"])
def test_unwritable_log_refuses_to_start_before_connecting(tmp_path: Path, case: str) -> None:
    cfg = tmp_path / "ground.yaml"
    cfg.write_text("log_min_free_mb: 1.0e12\n" if case == "disk_full" else "{}\n", encoding="utf-8")
    expect = {"directory": "it is a directory", "missing_parent": "does not exist", "read_only": "Permission denied",
              "exists": "the file exists", "disk_full": "MB free"}[case]
    log = {"directory": tmp_path, "missing_parent": tmp_path / "no" / "such" / "dir" / "f.mcap",
           "read_only": _unwritable_dir(tmp_path) / "quadii-test-flight.mcap", "exists": tmp_path / "old.mcap",
           "disk_full": tmp_path / "f.mcap"}[case]
    if case == "exists":
        log.write_bytes(b"an earlier flight")
    # a "vehicle" listening where the ground would send: a connected ground sends HEARTBEATs at once
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    try:
        out = _quadii_fly("--connect", f"udpout:127.0.0.1:{vehicle.getsockname()[1]}", "--log", str(log),
                          "--config", str(cfg), "--json")
        vehicle.settimeout(0.3)
        with pytest.raises(TimeoutError):
            vehicle.recv(2048)
    finally:
        vehicle.close()
    assert out.returncode == 2, out.stderr
    line = _one_line(out.stderr)
    assert line.startswith("quadii: log error:") and str(log) in line and expect in line, line
    assert out.stdout == ""
    if case == "exists":
        assert log.read_bytes() == b"an earlier flight"
    if case == "missing_parent":
        assert not (tmp_path / "no").exists()                 # not created behind the user's back
    leftovers = [p.name for p in log.parent.glob("*quadii-probe*")] if log.parent.is_dir() else []
    assert leftovers == []


def test_check_log_path_creates_only_the_default_directory(tmp_path: Path) -> None:
    target = tmp_path / "logs" / "f.mcap"
    flight_recorder.check_log_path(target, create_dirs=True, min_free_mb=0.0)
    assert target.parent.is_dir() and list(target.parent.iterdir()) == []


# ------------------------------------------------------------------------------ a full disk in flight


class _DiskFillsUp:
    """A real file on which the disk fills after ``limit`` bytes: the write that crosses it writes
    what fits and raises ENOSPC, as ``write(2)`` on a full file system does; so does every later one."""

    def __init__(self, path: Path, limit: int) -> None:
        self._f = open(path, "xb")  # noqa: SIM115 (closed by close())
        self.limit = limit
        self.written = 0
        self.failures = 0

    def write(self, data: bytes, /) -> int:
        room = self.limit - self.written
        if len(data) > room:
            if room > 0:
                self._f.write(data[:room])
                self.written += room
            self.failures += 1
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.written += len(data)
        return self._f.write(data)

    def flush(self) -> None:
        self._f.flush()

    def tell(self) -> int:
        return self._f.tell()

    def fileno(self) -> int:
        return self._f.fileno()

    def close(self) -> None:
        self._f.close()


@pytest.mark.integration
def test_disk_full_in_flight_keeps_flying_warns_once_and_counts(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "full.mcap"
    sinks: list[_DiskFillsUp] = []
    real_open = flight_recorder.open_flight_recorder

    def open_with_small_disk(*args: Any, **kw: Any) -> flight_recorder.FlightRecorder:
        # ~800 kB is about half of this flight's log: the disk fills in the air
        kw["opener"] = lambda p: sinks.append(_DiskFillsUp(p, 800_000)) or sinks[-1]
        return real_open(*args, **kw)

    monkeypatch.setattr(flight_recorder, "open_flight_recorder", open_with_small_disk)
    try:
        code = cli.main(["fly", "--sim", "--lockstep", "--json", "--duration", "4", "--log", str(log),
                         "--sim-scenario", str(CONFIGS / "scenarios" / "paper-case1.yaml")])
    finally:
        gc.unfreeze()           # run_fly froze the test process's objects for its flight
    out, err = capsys.readouterr()
    s = json.loads(out)
    assert sinks and sinks[0].failures >= 1
    # the flight went on to the end: landed and disarmed (a controller failsafe on a loaded machine
    # may make it exit 7; nothing here is about the log)
    assert s["landed"] is True and s["disarmed"] is True and s["phases"][-1]["phase"] == "done"
    assert code == s["exit_code"] and (code == 0 or {f["kind"] for f in s["failsafes"]} == {"controller"}), s
    # counted and reported
    assert "No space left on device" in str(s["log_error"]) and s["log_complete"] is False
    assert s["log_dropped"] > 1000 and s["log_dropped_by_reason"]["write_error"] == s["log_dropped"]
    assert s["log_written"] > 1000
    # shown once, while flying, as one error (not a flood; the console wraps long lines)
    flat = re.sub(r"\s+", "", err)
    assert flat.count("writefailed") == 1, err
    t_err = float(re.search(r"\[\s*([0-9.]+) s\] error\s+flight log", err).group(1))  # type: ignore[union-attr]
    times = {p["phase"]: p["t_vehicle_s"] for p in s["phases"]}
    assert times["takeoff"] <= t_err <= times["done"], (t_err, times)
    assert "Traceback" not in err
    # what was written before the disk filled is readable, and recover makes it a complete file
    data = read_log(log)
    assert not data.clean and data.truncated
    counts = data.counts()
    assert counts["/vehicle/local_position"] > 300 and counts["/ground/setpoint"] > 100
    assert [p["phase"] for _, p in data.messages["/ground/phase"]][:3] == ["connect", "preflight", "stream"]
    recover_log(log, tmp_path / "fixed.mcap")
    fixed = read_log(tmp_path / "fixed.mcap")
    assert fixed.clean and fixed.counts() == counts


def test_summary_line_says_the_log_is_incomplete() -> None:
    from quadii.ground.fly_command import _log_line

    line = _log_line({"log_path": "x.mcap", "log_written": 10, "log_dropped": 5,
                      "log_error": "OSError: No space left on device"})
    assert "INCOMPLETE" in line and "No space left" in line and "5 dropped" in line
    assert "quadii log recover x.mcap" in line
    assert _log_line({"log_path": "x.mcap", "log_written": 10, "log_dropped": 0, "log_error": None}) == "log: x.mcap"


# ------------------------------------------------------------------------------ a refused disarm


def _refuse_disarm(autopilot: Any, *, rc_disarm_on: int | None = None) -> list[float]:
    """Make the simulated vehicle refuse every (unforced) disarm; return the request times.

    With ``rc_disarm_on`` = n, the pilot disarms by RC right when the n-th request is refused.
    """
    calls: list[float] = []
    original = autopilot._arm_disarm

    def refusing(cmd: CommandLong) -> MavResult:
        if cmd.param1 == 0.0 and cmd.param2 != FORCE_DISARM_MAGIC and autopilot.armed:
            calls.append(time.monotonic())
            if rc_disarm_on is not None and len(calls) == rc_disarm_on:
                autopilot._disarm("Disarmed by RC")
            return MavResult.DENIED
        result: MavResult = original(cmd)
        return result

    autopilot._arm_disarm = refusing
    return calls


def _udp_pair() -> tuple[Transport, Transport]:
    vehicle = open_transport("udpin:127.0.0.1:0")
    port = vehicle.local_address[1]  # type: ignore[attr-defined]
    return vehicle, open_transport(f"udpout:127.0.0.1:{port}")


@pytest.mark.integration
def test_refused_disarm_backs_off_tells_the_operator_once_and_gives_up() -> None:
    config = replace(FAST, disarm_warn_after=3, disarm_timeout_s=8.0)
    vehicle, ground = _udp_pair()
    with sim_thread(vehicle, scenario("paper-case1")) as handle:
        calls = _refuse_disarm(handle.autopilot)
        outcome, director, events = fly(ground, config=config, max_wall_s=90)
        assert not handle.error, handle.error
        still_armed = handle.autopilot.armed
    assert outcome is Outcome.LEFT_ARMED and int(outcome) == 10      # its own exit code
    assert still_armed
    # asked after 0, 1, 2 and 4 s (back-off), not every second: 4 requests in the 8 s allowed
    assert len(calls) == 4 == director.stats.disarm_refusals, calls
    gaps = [b - a for a, b in itertools.pairwise(calls)]
    for gap, want in zip(gaps, (1.0, 2.0, 4.0), strict=True):
        assert want - 0.05 <= gap <= want + 1.0, gaps
    texts = [f"{e.kind}: {e.text}" for e in events]
    tell = [t for t in texts if "disarm it by RC or its kill switch" in t and "refused to disarm 3 times" in t]
    assert len(tell) == 1 and tell[0].startswith("error:"), texts   # an error: --quiet shows it too
    assert any(t.startswith("error:") and "still ARMED" in t and "quadii stops" in t for t in texts), texts
    # zero thrust, level, all along the wait
    assert director.last_setpoint is not None and director.last_setpoint.thrust == 0.0
    assert director.summary()["disarm_refusals"] == 4


@pytest.mark.integration
def test_disarm_by_rc_after_a_refusal_is_noticed_from_the_heartbeat() -> None:
    vehicle, ground = _udp_pair()
    with sim_thread(vehicle, scenario("paper-case1")) as handle:
        calls = _refuse_disarm(handle.autopilot, rc_disarm_on=2)
        outcome, director, events = fly(ground, config=FAST, max_wall_s=90)
        assert not handle.error, handle.error
        assert not handle.autopilot.armed
    assert outcome is Outcome.COMPLETED, [e.text for e in events]
    assert len(calls) == 2 == director.stats.disarm_refusals       # no third request: it saw the disarm
    assert any("HEARTBEAT shows it" in e.text for e in events)


# ------------------------------------------------------------------------------ the link dies in flight


class _Unpluggable(Transport):
    """The ground's transport; once ``pull`` is set it is dead, as a serial device that vanished."""

    def __init__(self, inner: Transport) -> None:
        super().__init__(inner.description)
        self.inner = inner
        self.pull = threading.Event()

    def fileno(self) -> int | None:
        return self.inner.fileno()

    def _send(self, data: bytes) -> bool:
        if self.pull.is_set():
            raise self._die("device lost (unplugged by the test)")
        self.inner.send(data)
        return True

    def _recv(self, timeout: float) -> bytes:
        if self.pull.is_set():
            raise self._die("device lost (unplugged by the test)")
        return self.inner.recv(timeout)

    def _close(self) -> None:
        self.inner.close()


def _fly_and_pull(reopen_for_s: float, *, reopen: bool) -> tuple[Outcome, FlightDirector, list[str], Any, int]:
    vehicle = open_transport("udpin:127.0.0.1:0")
    port = vehicle.local_address[1]  # type: ignore[attr-defined]
    ground = _Unpluggable(open_transport(f"udpout:127.0.0.1:{port}"))
    reopened: list[Transport] = []

    def reopen_link() -> Transport:
        reopened.append(open_transport(f"udpout:127.0.0.1:{port}"))    # the same vehicle, a new socket
        return reopened[-1]

    with sim_thread(vehicle, scenario("paper-case1")) as handle:
        world = handle.world

        def puller() -> None:
            while world.t < 10.0:          # in the trajectory phase
                time.sleep(0.001)
            ground.pull.set()

        th = threading.Thread(target=puller, daemon=True)
        th.start()
        nominal, controller = default_parts()
        config = replace(FAST, reopen_for_s=reopen_for_s, trajectory_duration_s=10.0, telemetry_stale_s=1.0)
        director = FlightDirector(config, nominal, controller, named_trajectory("paper-case1"))
        seen: list[str] = []
        runner = GroundRunner(ground, director, on_event=lambda e: seen.append(f"{e.kind}: {e.text}"),
                              reopen=reopen_link if reopen else None)
        try:
            outcome = runner.run(max_wall_s=60)
        finally:
            runner.transport.close()
        th.join(5)
        deadline = time.monotonic() + 20
        while handle.autopilot.armed and time.monotonic() < deadline:
            time.sleep(0.05)        # (the vehicle on its own lands and disarms itself)
        assert not handle.error, handle.error
    return outcome, director, seen, handle, len(reopened)


@pytest.mark.integration
def test_link_back_at_once_the_ground_lands_the_vehicle_itself() -> None:
    outcome, director, seen, handle, reopens = _fly_and_pull(2.0, reopen=True)
    assert reopens == 1
    assert outcome is Outcome.FAILSAFE_LANDED, seen
    # the outage was far shorter than the vehicle's offboard-loss timeout (0.5 s): it stayed in
    # OFFBOARD and the ground's own landing brought it down (a stall of this loaded machine may add
    # a stale-telemetry failsafe, or even the vehicle's, which the "mode" failsafe then reports)
    kinds = [k for k, _, _ in director.record.failsafes]
    assert kinds[0] == "link", seen
    assert ("mode" in kinds) == (handle.autopilot.counters.failsafes > 0), kinds
    phases = [p for p, _, _ in director.record.phases]
    assert phases[phases.index("trajectory") + 1:] == ["land", "disarm", "done"], phases
    assert any(t.startswith("warning: link reopened after") for t in seen), seen
    assert not handle.autopilot.armed and handle.autopilot.landed


@pytest.mark.integration
def test_reopen_off_ends_at_once_with_link_lost() -> None:
    t0 = time.monotonic()
    outcome, director, seen, handle, reopens = _fly_and_pull(0.0, reopen=True)
    assert reopens == 0 and outcome is Outcome.LINK_LOST and int(outcome) == 3
    last = [t for t in seen if t.startswith("error: link lost:")]
    assert len(last) == 1 and "reopening is off: reopen_for_s = 0" in last[0], seen
    assert "own offboard-loss failsafe must land it" in last[0]
    assert [k for k, _, _ in director.record.failsafes] == ["link"]
    assert director.summary()["outcome"] == "link_lost"
    assert handle.autopilot.counters.failsafes == 1 and not handle.autopilot.armed   # it landed itself
    assert time.monotonic() - t0 < 60
