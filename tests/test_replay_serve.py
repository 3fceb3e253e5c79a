"""``quadii replay LOG --serve CONN``: the pacing core on a fake clock, and real UDP on 127.0.0.1.

The timing test serves a 2 s slice of the sample flight (about 700 frames) from a child process
(``python -m quadii.tools.serve_replay``, the same ``run_serve`` the cli calls) to a pymavlink
``mavutil`` listener in this process, and compares the inter-arrival times with the recorded
ones. Everything is bounded in time and stays on the loopback interface.
"""

from __future__ import annotations

import math
import socket
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from link.codec import MavlinkCodec, message_name
from link.messages import CommandLong, Heartbeat
from quadii.errors import ConfigError
from quadii.flightlog import FlightLogWriter, LogError
from quadii.tools.serve_replay import FramePacer, ServeStats, load_serve_records, main, serve

from .conftest import ROOT

SAMPLE = ROOT / "logs" / "samples" / "paper-case1-sim.mcap"
LOOPBACK = "127.0.0.1"


class FakeClock:
    """A clock and a sleep that advances it (optionally only part of the way: an early wake-up)."""

    def __init__(self, start: float = 100.0, fraction: float = 1.0) -> None:
        self.t = start
        self.fraction = fraction
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.sleeps.append(dt)
        self.t += dt * self.fraction if dt > 1e-9 else dt


def _released(pacer: FramePacer, clock: FakeClock) -> list[tuple[float, bytes]]:
    return [(clock.t, f.data) for f in pacer]


# ----------------------------------------------------------------------------- pacing core


def test_pacer_releases_each_frame_at_its_recorded_time_scaled_by_speed() -> None:
    recs = [(10.0, b"a"), (10.5, b"b"), (10.5, b"c"), (12.0, b"d")]
    clock = FakeClock()
    out = _released(FramePacer(recs, clock=clock, sleep=clock.sleep), clock)
    assert out == [(100.0, b"a"), (100.5, b"b"), (100.5, b"c"), (102.0, b"d")]
    clock = FakeClock()
    out = _released(FramePacer(recs, speed=2.0, clock=clock, sleep=clock.sleep), clock)
    assert [t for t, _ in out] == [100.0, 100.25, 100.25, 101.0]
    # a sleep that wakes up early (waiting on a link that received data) changes nothing
    clock = FakeClock(fraction=0.3)
    out = _released(FramePacer(recs, speed=2.0, clock=clock, sleep=clock.sleep), clock)
    assert all(abs(a - b) < 1e-6 for a, b in zip([t for t, _ in out], [100.0, 100.25, 100.25, 101.0], strict=True))


def test_pacer_loops_with_a_gap_and_stops() -> None:
    recs = [(0.0, b"a"), (1.0, b"b")]
    clock = FakeClock(start=0.0)
    pacer = FramePacer(recs, loop=True, loop_gap_s=0.5, max_passes=3, clock=clock, sleep=clock.sleep)
    out = [(clock.t, f.pass_index, f.data) for f in pacer]
    assert out == [(0.0, 0, b"a"), (1.0, 0, b"b"), (1.5, 1, b"a"), (2.5, 1, b"b"), (3.0, 2, b"a"), (4.0, 2, b"b")]
    assert pacer.passes_done == 3
    clock = FakeClock(start=0.0)
    pacer = FramePacer(recs, loop=True, clock=clock, sleep=clock.sleep)
    got = []
    for f in pacer:
        got.append(f.data)
        if len(got) == 5:
            pacer.stop()
    assert got == [b"a", b"b", b"a", b"b", b"a"]
    # without loop one pass only, whatever max_passes says
    clock = FakeClock(start=0.0)
    assert len(list(FramePacer(recs, max_passes=4, clock=clock, sleep=clock.sleep))) == 2


def test_pacer_keeps_an_absolute_schedule_when_late_and_cleans_bad_times() -> None:
    clock = FakeClock(start=0.0)
    recs = [(0.0, b"a"), (1.0, b"b"), (2.0, b"c"), (3.0, b"d")]
    pacer = FramePacer(recs, clock=clock, sleep=clock.sleep)
    out = []
    for f in pacer:
        out.append((clock.t, f.late_s))
        if f.data == b"b":
            clock.t += 1.5            # the sender was stalled for 1.5 s after "b"
    assert [t for t, _ in out] == [0.0, 1.0, 2.5, 3.0]   # "c" late, "d" on time again
    assert out[2][1] == pytest.approx(0.5) and pacer.max_late_s == pytest.approx(0.5)
    clock = FakeClock(start=0.0)
    recs = [(5.0, b"a"), (4.0, b"b"), (math.nan, b"c"), (6.0, b"d")]
    assert [t for t, _ in _released(FramePacer(recs, clock=clock, sleep=clock.sleep), clock)] == [0.0, 0.0, 0.0, 1.0]
    assert list(FramePacer([], clock=clock, sleep=clock.sleep)) == []


@pytest.mark.parametrize("speed", [0.0, -1.0, math.nan, math.inf])
def test_pacer_refuses_a_bad_speed(speed: float) -> None:
    with pytest.raises(ConfigError, match="expected a finite number > 0"):
        FramePacer([(0.0, b"a")], speed=speed)


# ----------------------------------------------------------------------------- the log side


@pytest.fixture(scope="module")
def slice_log(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[tuple[float, bytes]]]:
    """2 s of the sample flight's vehicle-side frames (trajectory phase), re-recorded as if received
    in real time (wall_time_s = vehicle time), so ``auto`` timing paces them by the wall clock."""
    recs = load_serve_records(SAMPLE, timing="vehicle", start_s=5.5, duration_s=2.0).records
    path = tmp_path_factory.mktemp("serve") / "slice.mcap"
    t0 = recs[0][0]
    base = 1_700_000_000.0
    with FlightLogWriter(path, metadata={"vehicle": "slice of the sample"}, stats_interval_s=None) as w:
        for t, data in recs:
            msg_id = data[7] | data[8] << 8 | data[9] << 16
            assert w.write_raw_frame("rx", data, base + (t - t0), msg_id=msg_id, msg_name=message_name(msg_id),
                                     sysid=data[5], compid=data[6], seq=data[4], vehicle_time_s=t)
    return path, [(t - t0, d) for t, d in recs]


def test_serve_records_of_a_lockstep_log_are_paced_by_vehicle_time(
        slice_log: tuple[Path, list[tuple[float, bytes]]]) -> None:
    recs = load_serve_records(SAMPLE)
    assert recs.timing == "vehicle" and "lockstep" in recs.reason
    span = recs.records[-1][0] - recs.records[0][0]
    assert 10.5 < span < 12.5            # the flight's vehicle time, not its 1.6 s of wall clock
    assert recs.sysids == {1: len(recs.records)}
    wall = load_serve_records(SAMPLE, timing="wall")
    assert wall.records[-1][0] - wall.records[0][0] < span / 2
    path, expected = slice_log
    sliced = load_serve_records(path)
    assert sliced.timing == "wall" and [d for _, d in sliced.records] == [d for _, d in expected]
    assert 430 < len(expected) < 570     # 2 s of trajectory at 40 Hz telemetry (about 250 frames/s)


def test_serve_refuses_a_log_without_frames(tmp_path: Path) -> None:
    path = tmp_path / "noframes.mcap"
    with FlightLogWriter(path, stats_interval_s=None) as w:
        w.write("/ground/phase", {"t_s": 0.0, "phase": "x", "previous": ""})
    with pytest.raises(LogError, match=r"noframes.mcap: no vehicle-side MAVLink frames \(/mavlink/rx\)"):
        serve(path, "udpout:127.0.0.1:9")
    with pytest.raises(SystemExit) as exit_info:
        main([str(path), "--serve", "udpout:127.0.0.1:9", "--speed", "0"])
    assert exit_info.value.code == 2
    assert main([str(path), "--serve", "udpout:127.0.0.1:9"]) == 2


# ----------------------------------------------------------------------------- real UDP


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((LOOPBACK, 0))
        port: int = s.getsockname()[1]
        return port


@pytest.fixture
def mavutil_module(monkeypatch: pytest.MonkeyPatch) -> Any:
    monkeypatch.setenv("MAVLINK20", "1")     # pymavlink: parse MAVLink 2 from the first frame
    from pymavlink import mavutil

    return mavutil


def _listen(mavutil: Any, port: int, n: int, timeout_s: float, start: Iterator[None]) -> list[tuple[float, bytes]]:
    """Receive ``n`` frames on udpin:127.0.0.1:port with pymavlink; (perf_counter s, bytes) each."""
    conn = mavutil.mavlink_connection(f"udpin:{LOOPBACK}:{port}", dialect="common", source_system=255)
    got: list[tuple[float, bytes]] = []
    try:
        next(start)
        deadline = time.monotonic() + timeout_s
        while len(got) < n and time.monotonic() < deadline:
            m = conn.recv_match(blocking=True, timeout=0.05)
            if m is not None and m.get_type() != "BAD_DATA":
                got.append((time.perf_counter(), bytes(m.get_msgbuf())))
    finally:
        conn.close()
    return got


def _serve_child(log: Path, port: int, speed: float) -> Iterator[None]:
    proc = subprocess.Popen([sys.executable, "-m", "quadii.tools.serve_replay", str(log), "--serve",
                             f"udpout:{LOOPBACK}:{port}", "--speed", str(speed)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        yield
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, err
        assert "sent" in out and "peer frames ignored: 0" in out, out
        print(out.strip().splitlines()[-1])
        yield
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


def _timing_errors(got: list[tuple[float, bytes]], recs: list[tuple[float, bytes]], speed: float) -> dict[str, float]:
    assert [d for _, d in got] == [d for _, d in recs], "frames out of order, lost or changed"
    arrival = [t for t, _ in got]
    recorded = [t for t, _ in recs]
    errs = sorted(abs((arrival[i] - arrival[i - 1]) - (recorded[i] - recorded[i - 1]) / speed)
                  for i in range(1, len(got)))
    drift = max(abs((arrival[i] - arrival[0]) - (recorded[i] - recorded[0]) / speed) for i in range(len(got)))

    def pct(p: float) -> float:
        return errs[min(len(errs) - 1, int(p * len(errs)))]

    return {"median_ms": 1e3 * statistics.median(errs), "p95_ms": 1e3 * pct(0.95), "p99_ms": 1e3 * pct(0.99),
            "max_ms": 1e3 * errs[-1], "drift_ms": 1e3 * drift, "span_s": arrival[-1] - arrival[0]}


@pytest.mark.integration
@pytest.mark.alone          # inter-arrival times within 1 ms median, 5 ms p95 of the recorded ones
@pytest.mark.parametrize("speed", [1.0, 4.0])
def test_serve_to_a_pymavlink_listener_keeps_order_and_timing(
        speed: float, slice_log: tuple[Path, list[tuple[float, bytes]]], mavutil_module: Any) -> None:
    path, recs = slice_log
    port = _free_udp_port()
    child = _serve_child(path, port, speed)
    got = _listen(mavutil_module, port, len(recs), timeout_s=30.0, start=child)
    next(child, None)
    m = _timing_errors(got, recs, speed)
    print(f"\nserve x{speed:g}: {len(got)} frames over {m['span_s']:.3f} s; inter-arrival error vs recorded: "
          f"median {m['median_ms']:.3f} ms, p95 {m['p95_ms']:.3f} ms, p99 {m['p99_ms']:.3f} ms, "
          f"max {m['max_ms']:.3f} ms; schedule drift max {m['drift_ms']:.3f} ms")
    recorded_span = recs[-1][0] - recs[0][0]
    assert m["span_s"] == pytest.approx(recorded_span / speed, abs=0.05)
    assert m["median_ms"] < 1.0 and m["p95_ms"] < 5.0


@pytest.mark.integration
def test_serve_ignores_and_counts_what_the_peer_sends(slice_log: tuple[Path, list[tuple[float, bytes]]]) -> None:
    path, recs = slice_log
    port = _free_udp_port()
    result: list[ServeStats] = []
    bound = threading.Event()
    thread = threading.Thread(target=lambda: result.append(
        serve(path, f"udpin:{LOOPBACK}:{port}", speed=8.0, wait_for_peer_s=20.0,
              on_start=lambda recs, link: bound.set())), daemon=True)
    thread.start()
    gcs = MavlinkCodec(system_id=255, component_id=190)
    received: list[bytes] = []
    assert bound.wait(20.0), "serve did not open udpin"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer:
        peer.settimeout(2.0)
        # udpin serves only once it has heard a peer: a ground station's heartbeat, then a command
        peer.sendto(gcs.encode(Heartbeat(type=6, autopilot=8, base_mode=0, custom_mode=0, system_status=4)),
                    (LOOPBACK, port))
        received.append(peer.recv(4096))
        peer.sendto(gcs.encode(CommandLong(target_system=1, target_component=1, command=400, param1=1.0)),
                    (LOOPBACK, port))
        deadline = time.monotonic() + 20.0
        while len(received) < len(recs) and time.monotonic() < deadline:
            try:
                received.append(peer.recv(4096))
            except TimeoutError:
                break
        thread.join(timeout=20.0)
    assert not thread.is_alive() and result
    stats = result[0]
    assert stats.frames_sent == len(recs) and received == [d for _, d in recs]   # the arm changed nothing
    assert stats.peer_messages == {"HEARTBEAT": 1, "COMMAND_LONG": 1} and stats.peer_frames == 2
    assert stats.frames_dropped == 0 and not stats.interrupted
    assert stats.timing == "wall" and stats.passes == 1
