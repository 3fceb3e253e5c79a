"""``quadii log`` info / export / recover / import (tools in quadii/tools/log_command.py, log_import.py).

Everything is local files; the one flight flown here (``quadii fly --sim`` killed with SIGKILL) runs
on 127.0.0.1 and is bounded in time. The tlog and the ULog are written by the tests themselves:
the tlog with pymavlink's generated encoder (8-byte big-endian µs timestamp + frame, the format
QGroundControl and MAVProxy write), the ULog by hand following the ULog file format (header,
flag bits, formats, subscriptions, data and logging messages), read back by pyulog in the import.
"""

from __future__ import annotations

import argparse
import base64
import csv
import io
import json
import math
import signal
import struct
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from pymavlink.dialects.v20 import common as mavlink2

from link.codec import MavlinkCodec
from link.messages import CommandLong, Heartbeat, RadioStatus, SetAttitudeTarget
from link.modes import px4_custom_mode
from quadii.flightlog import FlightLogWriter, LogError, read_log
from quadii.tools.log_command import (
    add_log_parser,
    check_mcap_file,
    export_csv,
    log_info,
    main,
    recover,
)
from quadii.tools.log_import import detect_format, import_log, import_tlog, import_ulog

from .conftest import ROOT

SAMPLE = ROOT / "logs" / "samples" / "paper-case1-sim.mcap"
S = math.sqrt(0.5)


def _cli(*argv: str) -> int:
    parser = argparse.ArgumentParser()
    add_log_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["log", *argv])
    code: int = args.func(args)
    return code


def _close(a: Sequence[float], b: Sequence[float], tol: float = 1e-6) -> bool:
    return len(a) == len(b) and all(abs(x - y) <= tol for x, y in zip(a, b, strict=True))


# ----------------------------------------------------------------------------- info and export


@pytest.mark.integration
def test_sample_log_is_shipped_small_and_clean() -> None:
    assert SAMPLE.is_file(), "logs/samples/paper-case1-sim.mcap is the sample users try first"
    assert SAMPLE.stat().st_size <= 400_000, "issue 5: a few hundred kB at most (logs/samples/README.md)"
    out = subprocess.run(["git", "check-ignore", "-q", str(SAMPLE.relative_to(ROOT))], cwd=ROOT,
                         capture_output=True, timeout=30)
    assert out.returncode == 1, "the sample flight log must not be git-ignored"


def test_info_of_the_sample_flight(capsys: pytest.CaptureFixture[str]) -> None:
    info = log_info(SAMPLE)
    assert info.clean and info.has_summary and info.end_error is None
    assert info.vehicle == "paper-table1" and info.controller == "ii" and info.attitude_law == "do"
    topics = {t.topic: t for t in info.topics}
    lp = topics["/vehicle/local_position"]
    # logs/samples/sample-ground.yaml: 40 Hz telemetry
    assert lp.count > 400 and lp.vehicle_rate_hz is not None and abs(lp.vehicle_rate_hz - 40.0) < 2.0
    # a lockstep flight runs faster than the wall clock: the wall rate is higher than the vehicle rate
    assert lp.rate_hz is not None and lp.rate_hz > 2 * lp.vehicle_rate_hz
    hb = topics["/vehicle/heartbeat"]
    assert hb.vehicle_rate_hz is not None and abs(hb.vehicle_rate_hz - 1.0) < 0.2   # mapped through t_s
    phases = [p["phase"] for p in info.phases]
    assert phases[0] == "connect" and "trajectory" in phases and phases[-1] == "done"
    traj = next(p for p in info.phases if p["phase"] == "trajectory")
    assert abs(traj["duration_s"] - 3.0) < 0.05
    # recorded with --log-content compact: it says what it left out, the frames received are in
    assert info.content == "compact" and info.log_format == "quadii-flightlog/2"
    assert "/vehicle/pose" in info.left_out and "/mavlink/tx" in info.left_out and "/mavlink/rx" not in info.left_out
    assert "/mavlink/rx" in topics and "/vehicle/pose" not in topics and "/mavlink/tx" not in topics
    assert info.failsafes == []
    assert info.dropped_by_writer == 0 and info.sequence_gaps == 0
    assert info.vehicle_duration_s is not None and info.vehicle_duration_s > info.duration_s
    assert _cli("info", str(SAMPLE)) == 0
    text = capsys.readouterr().out
    assert "closed cleanly: yes" in text and "/vehicle/local_position" in text and "trajectory" in text
    assert "log content: compact (left out: /vehicle/pose" in text
    assert _cli("info", str(SAMPLE), "--json") == 0
    js = json.loads(capsys.readouterr().out)
    assert js["clean"] is True and js["vehicle"] == "paper-table1"


def test_info_counts_dropped_messages_as_sequence_gaps(tmp_path: Path) -> None:
    path = tmp_path / "drops.mcap"
    w = FlightLogWriter(path, queue_size=1, stats_interval_s=10.0)
    for i in range(20000):
        w.write("/ground/phase", {"t_s": float(i), "phase": "p", "previous": ""})
    deadline = time.monotonic() + 10
    while w.stats.queued and time.monotonic() < deadline:
        time.sleep(0.01)
    assert w.write("/ground/phase", {"t_s": -1.0, "phase": "last", "previous": ""})   # drops after it show as gaps
    stats = w.close()
    assert stats.dropped_queue_full > 0   # a queue of one message cannot keep up with a tight loop
    info = log_info(path)
    assert info.sequence_gaps == stats.dropped_queue_full
    assert info.dropped_by_writer == stats.dropped
    assert {t.topic: t.count for t in info.topics}["/ground/phase"] == 20001 - stats.dropped


def test_export_csv_one_file_per_topic(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "csv"
    assert _cli("export", str(SAMPLE), "--csv", str(out)) == 0
    data = read_log(SAMPLE)
    files = {p.name for p in out.glob("*.csv")}
    assert files == {t.strip("/").replace("/", "_") + ".csv" for t in data.messages}
    with open(out / "vehicle_local_position.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["log_time_ns", "log_time_s", "t_s", "position_m.x", "position_m.y", "position_m.z",
                       "velocity_mps.x", "velocity_mps.y", "velocity_mps.z"]
    first = data.messages["/vehicle/local_position"][0]
    assert len(rows) - 1 == len(data.messages["/vehicle/local_position"])
    assert int(rows[1][0]) == first[0] and _close([float(x) for x in rows[1][3:6]], first[1]["position_m"], 0.0)
    with open(out / "vehicle_attitude.csv", newline="") as f:
        header = next(csv.reader(f))
    # a compact log has no euler_rad (derived from q_wxyz)
    assert header[3:10] == ["q_wxyz.w", "q_wxyz.x", "q_wxyz.y", "q_wxyz.z", "body_rates_radps.x",
                            "body_rates_radps.y", "body_rates_radps.z"]
    with open(out / "mavlink_rx.csv", newline="") as f:
        rx = list(csv.DictReader(f))
    assert bytes.fromhex(rx[0]["data_hex"]) == data.frames("rx")[0].data and "data_b64" not in rx[0]
    with open(out / "ground_phase.csv", newline="") as f:
        phases = list(csv.DictReader(f))
    assert phases[0]["phase"] == "connect" and phases[0]["t_s"] == ""   # null -> empty cell
    # base64 and a topic filter
    out2 = tmp_path / "b64"
    written = export_csv(SAMPLE, out2, topics=["/mavlink/rx"], binary="base64")
    assert list(written) == ["/mavlink/rx"]
    with open(out2 / "mavlink_rx.csv", newline="") as f:
        rx_b64 = next(csv.DictReader(f))
    assert base64.b64decode(rx_b64["data_b64"]) == data.frames("rx")[0].data
    with pytest.raises(LogError, match="no messages on /no/such"):
        export_csv(SAMPLE, out2, topics=["/no/such"])


# ----------------------------------------------------------------------------- errors


def test_bad_inputs_are_one_line_log_errors(tmp_path: Path) -> None:
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    text = tmp_path / "notes.mcap"
    text.write_text("not a log\n")
    weird = tmp_path / "flight.bin"
    weird.write_bytes(b"\x00\x01garbage that is no log at all")
    cases: list[tuple[Any, str]] = [
        (lambda: log_info(empty), "empty.mcap is empty (0 bytes): expected a quadii flight log"),
        (lambda: log_info(text), "notes.mcap is not an MCAP file"),
        (lambda: log_info(tmp_path / "missing.mcap"), "missing.mcap: no such file"),
        (lambda: log_info(tmp_path), "is not a file"),
        (lambda: recover(text), "notes.mcap is not an MCAP file"),
        (lambda: export_csv(empty, tmp_path / "o"), "empty.mcap is empty"),
        (lambda: import_log(weird), "flight.bin: unknown log format"),
        (lambda: import_log(empty), "empty.mcap is empty"),
        (lambda: import_log(SAMPLE), "is already an MCAP log"),
        (lambda: import_ulog(weird, tmp_path / "w.mcap"), "flight.bin: cannot parse as a PX4 ULog"),
        (lambda: import_tlog(weird, tmp_path / "w2.mcap"), "flight.bin: no valid MAVLink frame"),
    ]
    for call, message in cases:
        with pytest.raises(LogError) as err:
            call()
        assert message in str(err.value) and "\n" not in str(err.value), str(err.value)
    assert not (tmp_path / "notes.recovered.mcap").exists()   # nothing left behind by a failed recover
    assert not (tmp_path / "w.mcap").exists()
    # the module's own entry point: one line on stderr, exit code 2
    err_out = io.StringIO()
    assert main(["info", str(text)], stderr=err_out) == 2
    assert err_out.getvalue().count("\n") == 1 and "not an MCAP file" in err_out.getvalue()


# ----------------------------------------------------------------------------- recover


@pytest.mark.integration
def test_recover_a_sigkilled_flight_opens_in_the_plain_mcap_reader(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "killed.mcap"
    # lockstep: the recovery is about the file, not the pace (the trajectory phase within ~1 s)
    proc = subprocess.Popen([sys.executable, "-m", "quadii.cli", "fly", "--sim", "--lockstep", "--json",
                             "--duration", "60", "--log", str(log)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr is not None
        deadline = time.monotonic() + 90
        for line in proc.stderr:
            if "trajectory" in line:
                break
            assert time.monotonic() < deadline, "no trajectory phase within 90 s"
        time.sleep(1.0)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    killed = read_log(log)
    assert not killed.clean and killed.counts()["/vehicle/local_position"] > 100
    info = log_info(log)
    assert not info.clean and info.end_error and "trajectory" in [p["phase"] for p in info.phases]

    assert _cli("recover", str(log)) == 0
    out = capsys.readouterr().out
    fixed = tmp_path / "killed.recovered.mcap"
    assert "ended early" in out and str(fixed) in out and "complete and indexed" in out
    # the plain mcap reader (seeking, summary-based) opens it in full
    with open(fixed, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None and summary.chunk_indexes
        counts: dict[str, int] = {}
        for _, channel, _ in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        metadata = {m.name for m in reader.iter_metadata()}
    assert counts == killed.counts()                           # everything that reached the disk
    assert summary.statistics.message_count == killed.message_count
    assert {"quadii", "config", "recovery"} <= metadata
    # an existing output is not overwritten; -o and --force choose
    with pytest.raises(LogError, match="exists: refusing to overwrite"):
        _cli("recover", str(log))
    assert _cli("recover", str(log), "-o", str(fixed), "--force") == 0
    assert _cli("recover", str(log), "-o", str(tmp_path / "other.mcap")) == 0
    assert read_log(tmp_path / "other.mcap").clean


# ----------------------------------------------------------------------------- tlog import

T0_US = 1_700_000_000_000_000


def _tlog_record(t_us: int, frame: bytes) -> bytes:
    return struct.pack(">Q", t_us) + frame


def _make_tlog(path: Path) -> dict[str, Any]:
    """A tlog as QGroundControl writes it: the vehicle's frames (pymavlink's encoder, NED on the
    wire), the ground's frames, a radio's frames, one corrupted frame and a few garbage bytes."""
    veh = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    veh.robust_parsing = True

    def vframe(msg: Any) -> bytes:
        out = bytes(msg.pack(veh))
        veh.seq = (veh.seq + 1) % 256
        return out

    gcs = MavlinkCodec(system_id=255, component_id=190)
    radio = MavlinkCodec(system_id=51, component_id=68)
    recs: list[tuple[int, bytes]] = []
    offboard = px4_custom_mode(6)
    for i in range(3):
        t = T0_US + i * 1_000_000
        recs.append((t, gcs.encode(Heartbeat(type=6, autopilot=8, base_mode=0, custom_mode=0, system_status=4))))
        recs.append((t + 10, vframe(veh.heartbeat_encode(2, 12, 1 | 128, offboard, 4, 3))))
    for i in range(50):
        t = T0_US + 100_000 + i * 20_000
        ms = 1000 + 20 * i
        # NED on the wire: 1 m north, 2 m east, 3 m up; moving 0.5 m/s north
        recs.append((t, vframe(veh.local_position_ned_encode(ms, 1.0, 2.0, -3.0, 0.5, 0.0, 0.0))))
        # level, nose north (FRD -> NED identity); rates about FRD x, y, z
        recs.append((t + 50, vframe(veh.attitude_quaternion_encode(ms, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3))))
        recs.append((t + 900, gcs.encode(SetAttitudeTarget(t=ms / 1000, target_system=1, target_component=1,
                                                           attitude=(S, 0.0, 0.0, S), body_rates=(0.0, 0.0, 0.0),
                                                           thrust=0.47))))
        if i % 5 == 0:
            recs.append((t + 100, vframe(veh.attitude_encode(ms, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3))))
        if i % 10 == 0:
            recs.append((t + 200, vframe(veh.gps_raw_int_encode(ms * 1000, 3, 0, 0, 0, 0, 0, 0, 0, 10))))
    recs.append((T0_US + 400_000, vframe(veh.statustext_encode(6, b"Takeoff detected"))))
    recs.append((T0_US + 900_000, vframe(veh.statustext_encode(4, b"Landing"))))
    recs.append((T0_US + 500_000, gcs.encode(CommandLong(target_system=1, target_component=1, command=400,
                                                          param1=1.0))))
    for k in range(2):
        recs.append((T0_US + 600_000 + k, radio.encode(RadioStatus(rssi=200, remrssi=190, txbuf=90, noise=40,
                                                                   remnoise=41))))
    recs.sort(key=lambda r: r[0])
    blob = bytearray()
    for j, (t, frame) in enumerate(recs):
        if j == 20:
            blob += b"\x00\x13\x37\x42\x99"                       # garbage between two records
        blob += _tlog_record(t, frame)
    bad = bytearray(vframe(veh.local_position_ned_encode(5000, 9.0, 9.0, 9.0, 0.0, 0.0, 0.0)))
    bad[15] ^= 0xFF                                              # a corrupted payload byte: CRC fails
    blob += _tlog_record(T0_US + 2_000_000, bytes(bad))
    path.write_bytes(bytes(blob))
    return {"n_ground": 3 + 50 + 1, "n_rx": 3 + 50 + 50 + 10 + 5 + 2 + 2, "last_us": T0_US + 2_000_000}


def test_import_tlog_topics_counts_frames_and_unmapped(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "flight.tlog"
    expect = _make_tlog(src)
    assert detect_format(src) == "tlog"
    assert _cli("import", str(src)) == 0
    printed = capsys.readouterr().out
    out = tmp_path / "flight.mcap"
    data = read_log(out)
    assert data.clean
    counts = data.counts()
    assert counts["/vehicle/local_position"] == 50 and counts["/vehicle/pose"] == 50
    assert counts["/vehicle/attitude"] == 50          # from ATTITUDE_QUATERNION; ATTITUDE is then unmapped
    assert counts["/vehicle/heartbeat"] == 3 and counts["/vehicle/statustext"] == 2
    assert counts["/ground/setpoint"] == 50
    assert counts["/mavlink/rx"] == expect["n_rx"] and counts["/mavlink/tx"] == expect["n_ground"]
    assert "/ground/controller" not in counts and "/ground/reference" not in counts
    # frames converted to ENU/FLU by the codec
    lp = data.payloads("/vehicle/local_position")[0]
    assert lp["t_s"] == 1.0 and _close(lp["position_m"], [2.0, 1.0, 3.0]) and _close(lp["velocity_mps"], [0, 0.5, 0])
    att = data.payloads("/vehicle/attitude")[0]
    assert _close(att["q_wxyz"], [S, 0, 0, S]) and _close(att["body_rates_radps"], [0.1, -0.2, -0.3])
    assert abs(att["euler_rad"][2] - math.pi / 2) < 1e-6      # nose north = yaw 90 deg from east
    sp = data.payloads("/ground/setpoint")[0]
    assert _close(sp["q_wxyz"], [S, 0, 0, S], 1e-6) and abs(sp["thrust"] - 0.47) < 1e-6
    assert sp["collective_rad2ps2"] is None
    hb = data.payloads("/vehicle/heartbeat")[0]
    assert hb["armed"] is True and hb["mode"] == "OFFBOARD" and hb["autopilot"] == 12
    assert [p["text"] for p in data.payloads("/vehicle/statustext")] == ["Takeoff detected", "Landing"]
    # raw frames keep their bytes and tlog times
    raw = src.read_bytes()
    first = data.frames("tx")[0]
    assert first.wall_time_s == T0_US / 1e6 and raw[8:8 + len(first.data)] == first.data
    assert data.log_times_ns("/vehicle/local_position")[0] == (T0_US + 100_000) * 1000
    # what could not be mapped: printed and stored
    unmapped = json.loads(data.metadata["import"]["unmapped"])
    assert unmapped == {"ATTITUDE": 10, "GPS_RAW_INT": 5, "HEARTBEAT (from the ground)": 3,
                        "COMMAND_LONG (from the ground)": 1, "RADIO_STATUS (from system 51)": 2,
                        "(frames failing the CRC or framing checks)": 1}
    assert "not mapped" in printed and "GPS_RAW_INT: 5" in printed and "RADIO_STATUS (from system 51): 2" in printed
    assert data.metadata["quadii"]["source_format"] == "tlog" and data.metadata["quadii"]["vehicle"] == "PX4 system 1"
    assert log_info(out).unmapped == unmapped
    # the output exists now: refused without --force
    with pytest.raises(LogError, match="exists"):
        _cli("import", str(src))
    assert _cli("import", str(src), "--force", "-o", str(tmp_path / "again.mcap")) == 0


def test_imported_tlog_can_be_served(tmp_path: Path) -> None:
    from quadii.tools.serve_replay import load_serve_records

    src = tmp_path / "f.tlog"
    expect = _make_tlog(src)
    result = import_tlog(src, tmp_path / "f.mcap")
    recs = load_serve_records(result.output)
    assert len(recs.records) == expect["n_rx"] and recs.timing == "wall"
    assert recs.sysids == {1: expect["n_rx"] - 2, 51: 2}


# ----------------------------------------------------------------------------- ULog import


def _ulog_msg(kind: str, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), ord(kind)) + payload


_ULOG_TYPES = {"uint64_t": "Q", "float": "f", "uint8_t": "B", "bool": "?", "int32_t": "i"}


def _field_struct(fields: Sequence[tuple[str, str]]) -> str:
    out = "<"
    for type_, _ in fields:
        base, _, count = type_.partition("[")
        out += (count.rstrip("]") if count else "") + _ULOG_TYPES[base]
    return out


def write_ulog(path: Path, topics: dict[str, tuple[list[tuple[str, str]], list[tuple[Any, ...]]]],
               logged: Sequence[tuple[int, int, str]] = (), info: dict[str, str] | None = None) -> None:
    """A minimal ULog (file format version 1) by hand: header, flag bits, info, formats,
    subscriptions (one instance each), data messages in time order, logging messages.

    ``topics``: name -> (fields as (type, name) with ``timestamp`` first, rows of values with
    arrays flattened); ``logged``: (level byte, timestamp µs, text).
    """
    out = bytearray(b"ULog\x01\x12\x35" + bytes([1]) + struct.pack("<Q", 0))
    out += _ulog_msg("B", bytes(8) + bytes(8) + bytes(24))           # no compat/incompat flags
    for key, value in (info or {}).items():
        k = f"char[{len(value)}] {key}".encode()
        out += _ulog_msg("I", bytes([len(k)]) + k + value.encode())
    for name, (fields, _) in topics.items():
        out += _ulog_msg("F", f"{name}:{''.join(f'{t} {n};' for t, n in fields)}".encode())
    items: list[tuple[int, int, bytes]] = []
    for msg_id, (name, (fields, rows)) in enumerate(topics.items()):
        out += _ulog_msg("A", struct.pack("<BH", 0, msg_id) + name.encode())
        fmt = _field_struct(fields)
        for row in rows:
            items.append((int(row[0]), 0, _ulog_msg("D", struct.pack("<H", msg_id) + struct.pack(fmt, *row))))
    for level, t_us, text in logged:
        items.append((t_us, 1, _ulog_msg("L", struct.pack("<BQ", level, t_us) + text.encode())))
    for _, _, blob in sorted(items, key=lambda x: (x[0], x[1])):
        out += blob
    path.write_bytes(bytes(out))


UTC0_US = 1_690_000_000_000_000


def _make_ulog(path: Path) -> None:
    lp = [(1_000_000 + i * 100_000, 0.1 * i, 0.5, -1.0, 0.2, 0.0, 0.0, True) for i in range(40)]
    att = [(1_000_000 + i * 100_000, 1.0, 0.0, 0.0, 0.0) for i in range(40)]
    angvel = [(1_000_000 + i * 200_000, 0.1, 0.2, 0.3) for i in range(20)]
    sp = [(1_050_000 + i * 200_000, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.5) for i in range(20)]
    status = [(1_000_000, 1, 2), (1_500_000, 2, 14), (4_000_000, 1, 18)]     # POSCTL, OFFBOARD armed, AUTO.LAND
    gyro = [(1_000_000 + i * 100_000, 0.0, 0.0, 0.0) for i in range(30)]
    gps = [(2_000_000 + i * 1_000_000, UTC0_US + 2_000_000 + i * 1_000_000) for i in range(3)]
    write_ulog(path, {
        "vehicle_local_position": ([("uint64_t", "timestamp"), ("float", "x"), ("float", "y"), ("float", "z"),
                                    ("float", "vx"), ("float", "vy"), ("float", "vz"), ("bool", "xy_valid")], lp),
        "vehicle_attitude": ([("uint64_t", "timestamp"), ("float[4]", "q")], att),
        "vehicle_angular_velocity": ([("uint64_t", "timestamp"), ("float[3]", "xyz")], angvel),
        "vehicle_attitude_setpoint": ([("uint64_t", "timestamp"), ("float[4]", "q_d"), ("float[3]", "thrust_body")],
                                      sp),
        "vehicle_status": ([("uint64_t", "timestamp"), ("uint8_t", "arming_state"), ("uint8_t", "nav_state")],
                           status),
        "sensor_combined": ([("uint64_t", "timestamp"), ("float[3]", "gyro_rad")], gyro),
        "vehicle_gps_position": ([("uint64_t", "timestamp"), ("uint64_t", "time_utc_usec")], gps),
    }, logged=[(ord("6"), 2_000_000, "Takeoff detected"), (ord("4"), 3_000_000, "a warning")],
        info={"sys_name": "PX4", "ver_hw": "TEST_BOARD"})


def test_import_ulog_topics_counts_and_frames(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "flight.ulg"
    _make_ulog(src)
    assert detect_format(src) == "ulog"
    assert _cli("import", str(src)) == 0
    printed = capsys.readouterr().out
    data = read_log(tmp_path / "flight.mcap")
    assert data.clean
    counts = data.counts()
    # heartbeats: at each vehicle_status sample (1.0, 1.5, 4.0 s) and once a second in between (2.5, 3.5 s)
    assert {k: v for k, v in counts.items() if not k.startswith("/mavlink")} == {
        "/vehicle/local_position": 40, "/vehicle/pose": 40, "/vehicle/attitude": 40,
        "/vehicle/attitude_target": 20, "/vehicle/heartbeat": 5, "/vehicle/statustext": 2, "/log": 2}
    assert counts["/mavlink/rx"] == 40 + 40 + 20 + 5 + 2           # frames synthesized for replay --serve
    lp = data.payloads("/vehicle/local_position")[3]
    assert abs(lp["t_s"] - 1.3) < 1e-9
    assert _close(lp["position_m"], [0.5, 0.3, 1.0]) and _close(lp["velocity_mps"], [0.0, 0.2, 0.0])   # NED -> ENU
    att = data.payloads("/vehicle/attitude")[2]                      # FRD -> NED identity = nose north
    assert _close(att["q_wxyz"], [S, 0, 0, S]) and _close(att["body_rates_radps"], [0.1, -0.2, -0.3])
    target = data.payloads("/vehicle/attitude_target")[0]
    assert _close(target["q_wxyz"], [S, 0, 0, S]) and abs(target["thrust"] - 0.5) < 1e-6
    beats = data.payloads("/vehicle/heartbeat")
    assert [(b["mode"], b["armed"]) for b in beats] == [("POSCTL", False), ("OFFBOARD", True), ("OFFBOARD", True),
                                                        ("OFFBOARD", True), ("AUTO.LAND", False)]
    assert beats[1]["custom_mode"] == px4_custom_mode(6) and beats[1]["base_mode"] & 128
    texts = data.payloads("/vehicle/statustext")
    assert [(t["severity"], t["text"]) for t in texts] == [(6, "Takeoff detected"), (4, "a warning")]
    # log time = boot time + the GPS's UTC offset
    assert data.log_times_ns("/vehicle/local_position")[0] == (UTC0_US + 1_000_000) * 1000
    # the synthesized frames decode (through the codec) to the same ENU values
    codec = MavlinkCodec(system_id=255, component_id=190)
    decoded = [rx.message for f in data.frames("rx") for rx in codec.feed(f.data)]
    from link.messages import LocalPosition
    positions = [m for m in decoded if isinstance(m, LocalPosition)]
    assert len(positions) == 40 and _close(positions[3].position, [0.5, 0.3, 1.0], 1e-6)
    unmapped = json.loads(data.metadata["import"]["unmapped"])
    assert unmapped == {"sensor_combined": 30, "vehicle_gps_position": 3}
    assert "sensor_combined: 30" in printed and "vehicle_gps_position: 3" in printed
    assert data.metadata["quadii"]["vehicle"] == "PX4 TEST_BOARD" and data.metadata["quadii"]["source_format"] == "ulog"
    assert "UTC from vehicle_gps_position" in data.metadata["quadii"]["log_time_clock"]


def test_import_ulog_without_gps_uses_boot_time(tmp_path: Path) -> None:
    src = tmp_path / "nogps.ulg"
    write_ulog(src, {"vehicle_local_position": ([("uint64_t", "timestamp"), ("float", "x"), ("float", "y"),
                                                 ("float", "z")], [(500_000 + i * 10_000, 0.0, 0.0, -0.5)
                                                                   for i in range(10)])})
    result = import_ulog(src)
    data = read_log(result.output)
    assert result.counts["/vehicle/local_position"] == 10
    assert data.log_times_ns("/vehicle/local_position")[0] == 500_000 * 1000
    assert data.payloads("/vehicle/local_position")[0]["velocity_mps"] == [None, None, None]   # not in the log
    assert any("boot time" in n for n in result.notes) and result.unmapped == {}


def test_check_mcap_file_accepts_the_sample() -> None:
    assert check_mcap_file(SAMPLE) == SAMPLE
