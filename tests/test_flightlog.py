"""The MCAP flight log: catalogue, writer (non-blocking, crash safe), reader (truncated files)."""

from __future__ import annotations

import errno
import itertools
import json
import logging
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Mapping
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from quadii.errors import QuadiiError
from quadii.flightlog import (
    TOPICS,
    FlightLogWriter,
    LogError,
    TopicSpec,
    default_log_path,
    flight_metadata,
    read_log,
    recover_log,
    topic_counts,
    topic_table_markdown,
    with_topics,
)
from quadii.flightlog import payloads as pl
from quadii.flightlog.float32 import as_float32
from quadii.flightlog.topics import (
    FULL_PRECISION_KEY,
    JSON_SCHEMA_DIALECT,
    LOG_STATS_TOPIC,
    LOG_TOPIC,
    message_schema,
    number,
)
from quadii.types import AttitudeThrustSetpoint, ReferenceSample, VehicleState

ROOT = Path(__file__).resolve().parents[1]
T0_NS = 1_750_000_000_000_000_000

# ------------------------------------------------------------------------------- samples

STATE = VehicleState(t=12.34, position=(0.5, -0.25, 1.0), velocity=(0.1, 0.0, -0.05),
                     attitude=(0.9998, 0.01, -0.015, 0.005), body_rates=(0.01, -0.02, 0.3))
REF = ReferenceSample(t=12.34, position=(0.5, -0.2, 1.0), velocity=(0.1, 0.0, 0.0),
                      acceleration=(0.0, 0.01, 0.0), jerk=(0.0, 0.0, 0.001), yaw=0.2, yaw_rate=0.01)
SP = AttitudeThrustSetpoint(t=12.34, attitude=(0.999, 0.02, -0.01, 0.03), body_rates=(0.0, 0.01, 0.0),
                            thrust=0.476, collective=2.6e6)
INTERNALS = {"e_I": (0.01, -0.02, 0.003), "e_P": (0.001, 0.002, -0.003), "e_D": (0.01, 0.0, 0.0),
             "theta_hat_1": (0.1, 0.1, 0.1), "theta_hat_2": (0.0, 0.0, 1.155e5),
             "beta_1": (0.0, 0.0, 0.0), "beta_2": (0.0, 0.0, 12.5), "r": (0.0, 0.01, 9.81),
             "u": (10.0, 20.0, 2.6e6), "mb_estimate": 1.348e5}
FRAME = bytes.fromhex("fd090000010101000000") + bytes(range(9)) + b"\x12\x34"

SAMPLES: dict[str, dict[str, Any]] = {
    "/vehicle/local_position": pl.state_messages(STATE, T0_NS)[0],
    "/vehicle/attitude": pl.state_messages(STATE, T0_NS)[1],
    "/vehicle/pose": pl.state_messages(STATE, T0_NS)[2],
    "/vehicle/tf": pl.frame_transform(T0_NS, STATE.position, STATE.attitude),
    "/vehicle/path": pl.poses_in_frame(T0_NS, [(STATE.position, STATE.attitude), ((0.0, 0.0, 1.0), (1.0, 0, 0, 0))]),
    "/vehicle/heartbeat": {"sysid": 1, "compid": 1, "type": 2, "autopilot": 12, "base_mode": 129,
                           "custom_mode": 393216, "system_status": 4, "mavlink_version": 3,
                           "armed": True, "mode": "OFFBOARD"},
    "/vehicle/sys_status": {"battery_voltage_v": 3.9, "battery_current_a": None,
                            "battery_remaining_pct": 80.0, "load": 0.3, "drop_rate_comm": 0.0,
                            "errors_comm": 0, "sensors_present": 1, "sensors_enabled": 1,
                            "sensors_health": 1},
    "/vehicle/extended_sys_state": {"landed_state": 2, "landed_state_name": "IN_AIR", "vtol_state": 0},
    "/vehicle/attitude_target": {"t_s": 12.3, "q_wxyz": SP.attitude, "euler_rad": (0.04, -0.02, 0.06),
                                 "body_rates_radps": SP.body_rates, "thrust": 0.476, "type_mask": 0},
    "/vehicle/onboard_estimates": {"t_s": 12.3, "d_hat": (0.1, -0.2, 0.0), "eta_hat": (0.01, 0.01, 0.02)},
    "/vehicle/statustext": {"sysid": 1, "compid": 1, "severity": 4, "severity_name": "WARNING",
                            "text": "Preflight Fail: ü", "incomplete": False},
    "/ground/reference": pl.reference(REF),
    "/ground/reference_pose": pl.reference_pose(REF, T0_NS),
    "/ground/setpoint": pl.setpoint(SP, type_mask=0),
    "/ground/controller": pl.controller(12.34, "ii", INTERNALS),
    "/ground/phase": pl.phase(12.0, "track", "takeoff"),
    "/ground/failsafe": pl.failsafe(None, "telemetry_timeout", "no LOCAL_POSITION for 0.5 s", "land"),
    "/ground/link": {"t_s": 12.3, "rtt_s": 0.004, "offset_s": -0.12, "rx_frames": 1000, "tx_frames": 500,
                     "dropped": 2, "crc_errors": 0, "rx_bytes_per_s": 4000.0, "tx_bytes_per_s": 2500.0,
                     "signing_errors": 0},
}
WRITER_TOPICS = {LOG_TOPIC, LOG_STATS_TOPIC, "/mavlink/rx", "/mavlink/tx"}


def jsonish(payload: Any) -> Any:
    """What a payload reads back as (tuples become lists)."""
    return json.loads(json.dumps(payload))


def fake_clock(start: int = T0_NS, step: int = 1_000) -> Any:
    return itertools.count(start, step).__next__


class GatedFile:
    """A real file whose writes block while ``gate`` is clear (a stuck disk)."""

    def __init__(self, path: Path) -> None:
        self._f = open(path, "wb")  # noqa: SIM115
        self.gate = threading.Event()
        self.gate.set()
        self.blocked = threading.Event()

    def write(self, data: bytes) -> int:
        if not self.gate.is_set():
            self.blocked.set()
            self.gate.wait()
        return self._f.write(data)

    def flush(self) -> None:
        self._f.flush()

    def tell(self) -> int:
        return self._f.tell()

    def fileno(self) -> int:
        return self._f.fileno()

    def close(self) -> None:
        self._f.close()


class FailingFile(GatedFile):
    """A real file that raises ENOSPC on every write once ``fail`` is set (a full disk)."""

    fail = False

    def write(self, data: bytes) -> int:
        if self.fail:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return super().write(data)


# ------------------------------------------------------------------------------ catalogue

_FOXGLOVE_TYPES = {"boolean", "string", "number", "integer", "object", "array"}


def _walk_foxglove(schema: Mapping[str, Any], where: str) -> None:
    """What Foxglove's JSON Schema reader (parseJsonSchema) accepts, plus a description everywhere."""
    assert schema.get("type") == "object", where
    assert isinstance(schema.get("properties"), dict), f"{where}: an object needs properties"
    for name, field in schema["properties"].items():
        at = f"{where}.{name}"
        assert field.get("description"), f"{at}: no description"
        if "oneOf" in field:
            assert all(isinstance(a.get("const"), int) and a.get("title") for a in field["oneOf"]), at
            continue
        kind = field.get("type")
        assert isinstance(kind, str) and kind in _FOXGLOVE_TYPES, f"{at}: type {kind!r}"
        if kind == "string":
            assert field.get("contentEncoding") in (None, "base64"), at
        elif kind == "object":
            _walk_foxglove(field, at)
        elif kind == "array":
            item = field["items"]
            assert item.get("type") in _FOXGLOVE_TYPES - {"array"}, f"{at}: items {item!r}"
            if item["type"] == "object":
                _walk_foxglove(item, at)


def test_catalogue_has_the_required_topics_with_foxglove_readable_schemas() -> None:
    required = {
        "/vehicle/local_position", "/vehicle/attitude", "/vehicle/pose", "/vehicle/heartbeat",
        "/vehicle/sys_status", "/vehicle/extended_sys_state", "/vehicle/attitude_target",
        "/vehicle/onboard_estimates", "/vehicle/statustext", "/ground/reference", "/ground/setpoint",
        "/ground/controller", "/ground/phase", "/ground/failsafe", "/ground/link", "/ground/log_stats",
        "/mavlink/rx", "/mavlink/tx",
    }
    assert required <= set(TOPICS)
    for name, spec in TOPICS.items():
        assert spec.name == name and name.startswith("/")
        assert spec.schema["$schema"] == JSON_SCHEMA_DIALECT
        assert spec.schema_name == spec.schema["title"] and spec.schema.get("description")
        assert spec.rate and spec.summary
        assert spec.rate_hz is None or spec.rate_hz > 0
        _walk_foxglove(spec.schema, name)
        json.loads(spec.schema_bytes())
    assert TOPICS["/vehicle/pose"].schema_name == "foxglove.PoseInFrame"
    assert TOPICS[LOG_TOPIC].schema_name == "foxglove.Log"
    assert set(SAMPLES) | WRITER_TOPICS == set(TOPICS)


def _validator(schema: Mapping[str, Any]) -> Any:
    """A draft 2020-12 validator with the log's convention: ``null`` may stand for a number
    (not sent, or not finite); the schemas say ``number`` because Foxglove reads one type only."""
    jsonschema = pytest.importorskip("jsonschema")
    base = jsonschema.Draft202012Validator
    checker = base.TYPE_CHECKER.redefine(
        "number", lambda c, v: v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)))
    return jsonschema.validators.extend(base, type_checker=checker)(schema)


def test_schemas_are_valid_json_schema_and_samples_validate() -> None:
    jsonschema = pytest.importorskip("jsonschema")
    for name, spec in TOPICS.items():
        jsonschema.Draft202012Validator.check_schema(spec.schema)
        if name in SAMPLES:
            _validator(spec.schema).validate(jsonish(SAMPLES[name]))


def test_readme_topic_table_is_the_catalogue() -> None:
    text = (ROOT / "quadii" / "flightlog" / "README_TOPICS.md").read_text(encoding="utf-8")
    assert topic_table_markdown() in text


def test_with_topics_adds_topics_and_refuses_duplicates(tmp_path: Path) -> None:
    extra = TopicSpec("/ground/extra", message_schema("test.Extra", "an added topic",
                                                      {"x_m": number("x, m")}), "10 Hz", 10.0, "x")
    topics = with_topics(TOPICS, extra)
    with pytest.raises(ValueError, match="already"):
        with_topics(topics, extra)
    with FlightLogWriter(tmp_path / "x.mcap", topics=topics) as w:
        assert w.write("/ground/extra", {"x_m": 1.5})
    assert read_log(tmp_path / "x.mcap").payloads("/ground/extra") == [{"x_m": 1.5}]


# --------------------------------------------------------------------------------- writer


def as_written(topic: str, payload: dict[str, Any]) -> dict[str, Any]:
    """The payload as the file holds it: marked full precision if a float32 field is not a float32."""
    fields = TOPICS[topic].float32_fields
    values = [x for k in fields for x in np.atleast_1d(np.asarray(payload.get(k, []), dtype=float))]
    if fields and any(as_float32(float(x)) != x for x in values):
        return {**payload, FULL_PRECISION_KEY: True}
    return payload


def test_round_trip_with_plain_mcap_reader_and_ours(tmp_path: Path) -> None:
    path = tmp_path / "flight.mcap"
    meta = flight_metadata(vehicle_name="sim", controller_law="ii+do",
                           config={"vehicle": "mass_kg: 0.0337\n", "trajectory": "kind: hover\n"},
                           command_line=["quadii", "fly", "my scenario.yaml"], extra={"site": {"room": 3}})
    expected: dict[str, list[tuple[int, Any]]] = {}
    clock = fake_clock()
    with FlightLogWriter(path, metadata=meta, clock=clock) as w:
        for i in range(500):
            for topic in ("/vehicle/local_position", "/vehicle/attitude", "/vehicle/pose",
                          "/ground/controller", "/ground/setpoint"):
                payload = {**SAMPLES[topic], "i": i} if topic == "/ground/controller" else SAMPLES[topic]
                t = T0_NS + 10_000_000 * i
                assert w.write(topic, payload, log_time_ns=t)
                expected.setdefault(topic, []).append((t, jsonish(as_written(topic, payload))))
            wall = 1_750_000_000.0 + 0.01 * i
            assert w.write_raw_frame("rx", FRAME, wall, msg_id=0, msg_name="HEARTBEAT", sysid=1, compid=1,
                                     seq=i % 256, vehicle_time_s=0.01 * i)
        for topic in ("/vehicle/statustext", "/ground/phase", "/ground/failsafe", "/vehicle/heartbeat"):
            assert w.write(topic, SAMPLES[topic])
    stats = w.stats
    assert stats.dropped == 0 and stats.error is None and stats.closed

    # the plain mcap reader (seeking: summary and chunk indexes)
    got: dict[str, list[tuple[int, Any]]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert channel.message_encoding == "json"
            assert schema is not None and schema.encoding == "jsonschema"
            assert json.loads(schema.data)["title"] == schema.name == TOPICS[channel.topic].schema_name
            got.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    for topic, msgs in expected.items():
        assert got[topic] == msgs, topic
    assert len(got["/mavlink/rx"]) == 500
    assert summary.statistics.message_count == sum(len(m) for m in got.values()) == stats.written
    assert metadata["quadii"]["vehicle"] == "sim"
    assert metadata["quadii"]["controller_law"] == "ii+do"
    assert metadata["quadii"]["command_line"] == "quadii fly 'my scenario.yaml'"
    assert metadata["quadii"]["software_version"]
    assert metadata["quadii"]["format"] == "quadii-flightlog/2"
    assert metadata["config"] == {"vehicle": "mass_kg: 0.0337\n", "trajectory": "kind: hover\n"}
    assert metadata["site"] == {"room": "3"}

    # ours
    data = read_log(path)
    assert data.clean and not data.truncated and data.error is None and data.has_summary
    assert data.metadata == metadata
    for topic, msgs in expected.items():
        assert data.messages[topic] == msgs
    assert data.counts() == topic_counts(path) == {t: len(m) for t, m in got.items()}
    assert data.topics["/vehicle/pose"].schema_name == "foxglove.PoseInFrame"
    assert data.topics["/vehicle/pose"].schema == TOPICS["/vehicle/pose"].schema
    frames = data.frames("rx")
    assert [f.data for f in frames] == [FRAME] * 500
    assert frames[3].seq == 3 and frames[3].vehicle_time_s == pytest.approx(0.03)
    assert frames[3].log_time_ns == round((1_750_000_000.0 + 0.03) * 1e9)
    # format 2: the name, the receive time and the length are not in the payload, the reader says them
    assert "msg_name" not in got["/mavlink/rx"][3][1] and "wall_time_s" not in got["/mavlink/rx"][3][1]
    assert frames[3].msg_name == "HEARTBEAT" and frames[3].wall_time_s == pytest.approx(1_750_000_000.03, abs=1e-6)
    # events mirrored to the Log panel topic
    logs = data.payloads(LOG_TOPIC)
    assert [entry["name"] for entry in logs] == ["/vehicle/statustext", "/ground/phase", "/ground/failsafe"]
    assert logs[0]["level"] == 3 and "Preflight Fail: ü" in logs[0]["message"]
    assert logs[2]["level"] == 4 and "land" in logs[2]["message"]
    assert data.payloads(LOG_STATS_TOPIC)[-1]["dropped"] == 0

    # the writer's own messages conform to their schemas, as do the raw frames
    for topic in (LOG_TOPIC, LOG_STATS_TOPIC, "/mavlink/rx"):
        for payload in data.payloads(topic)[:5]:
            _validator(TOPICS[topic].schema).validate(payload)


def test_sequence_numbers_count_calls(tmp_path: Path) -> None:
    path = tmp_path / "seq.mcap"
    with FlightLogWriter(path, stats_interval_s=None) as w:
        for i in range(100):
            w.write("/vehicle/local_position", pl.local_position(float(i), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
            w.write_raw_frame("tx", FRAME, 1.0 + i, msg_id=82, msg_name="SET_ATTITUDE_TARGET", sysid=255,
                              compid=190, seq=i)
    with open(path, "rb") as f:
        seqs = [m.sequence for _, _, m in make_reader(f).iter_messages(log_time_order=False)]
    assert sorted(seqs) == list(range(200))


def test_write_never_blocks_when_the_queue_is_full(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    sink = GatedFile(tmp_path / "stuck.mcap")
    w = FlightLogWriter(tmp_path / "stuck.mcap", opener=lambda _p: sink, queue_size=50,
                        flush_interval_s=0.02, stats_interval_s=None, fsync_interval_s=None)
    sink.gate.clear()  # the disk hangs from now on
    assert w.write("/ground/phase", SAMPLES["/ground/phase"])
    assert sink.blocked.wait(5.0), "the writer thread should be stuck in the sink"
    caplog.set_level(logging.WARNING, logger="quadii.flightlog.writer")
    results, durations = [], []
    t0 = time.perf_counter()
    for _ in range(1000):
        a = time.perf_counter()
        results.append(w.write("/vehicle/local_position", SAMPLES["/vehicle/local_position"]))
        durations.append(time.perf_counter() - a)
    total = time.perf_counter() - t0
    assert not sink.gate.is_set()  # still stuck: no write() waited for it
    assert sum(results) == 50 and results[:50] == [True] * 50
    assert w.stats.dropped_queue_full == 950 == w.stats.dropped
    assert total < 1.0 and max(durations) < 0.1
    warnings = [r for r in caplog.records if "queue full" in r.getMessage()]
    assert len(warnings) == 1  # rate-limited
    sink.gate.set()
    stats = w.close()
    assert stats.dropped_queue_full == 950
    data = read_log(tmp_path / "stuck.mcap")
    assert data.clean and len(data.payloads("/vehicle/local_position")) == 50


def test_data_reaches_the_file_within_the_flush_interval(tmp_path: Path) -> None:
    path = tmp_path / "live.mcap"
    with FlightLogWriter(path, stats_interval_s=None) as w:
        for i in range(10):
            w.write("/ground/reference", {**SAMPLES["/ground/reference"], "t_s": float(i)})
        time.sleep(0.6)
        live = read_log(path)  # the writer is still open: no summary yet
        assert live.truncated and not live.clean
        assert [p["t_s"] for p in live.payloads("/ground/reference")] == [float(i) for i in range(10)]
        assert w.stats.written == 10 and w.stats.flushes >= 2
        assert w.stats.max_flush_gap_s < 0.25 + 0.1
    assert read_log(path).clean


_CHILD = r"""
import sys, time
from quadii.flightlog import FlightLogWriter
w = FlightLogWriter(sys.argv[1], metadata={"vehicle": "kill-test"})
print("ready", flush=True)
i = 0
tick = time.perf_counter()
while True:
    now = time.time_ns()
    w.write("/vehicle/local_position",
            {"t_s": now / 1e9, "position_m": (float(i), 0.0, 0.0), "velocity_mps": (0.0, 0.0, 0.0)},
            log_time_ns=now)
    i += 1
    tick += 0.001
    delay = tick - time.perf_counter()
    if delay > 0:
        time.sleep(delay)
"""


@pytest.mark.integration
@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
def test_sigkill_loses_at_most_the_flush_interval(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, str(path)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, cwd=ROOT, env=env)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.strip() == b"ready", proc.stderr.read() if proc.stderr else line
        time.sleep(1.5)
        t_kill = time.time_ns()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    data = read_log(path)
    assert data.truncated and not data.clean and data.error
    assert data.metadata["quadii"]["vehicle"] == "kill-test"
    msgs = data.messages["/vehicle/local_position"]
    assert len(msgs) > 1000  # ~1.5 s at 1 kHz
    assert [p["position_m"][0] for _, p in msgs] == [float(i) for i in range(len(msgs))]  # no holes
    loss_s = (t_kill - msgs[-1][0]) / 1e9
    assert 0.0 <= loss_s <= 0.35, f"lost {loss_s:.3f} s of data"

    # recovered, the file is complete again for tools that need the summary
    fixed = tmp_path / "recovered.mcap"
    recover_log(path, fixed)
    with open(fixed, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert sum(1 for _ in reader.iter_messages(topics=["/vehicle/local_position"])) == len(msgs)
    again = read_log(fixed)
    assert again.clean and again.messages["/vehicle/local_position"] == msgs
    assert again.metadata["recovery"]["source_clean"] == "false"


@pytest.mark.integration
def test_interpreter_exit_without_close_still_closes_the_file(tmp_path: Path) -> None:
    path = tmp_path / "exit.mcap"
    code = ("import sys; from quadii.flightlog import FlightLogWriter\n"
            "w = FlightLogWriter(sys.argv[1])\n"
            "for i in range(100): w.write('/ground/phase', {'t_s': i, 'phase': 'p', 'previous': ''})\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    subprocess.run([sys.executable, "-c", code, str(path)], check=True, cwd=ROOT, env=env, timeout=60)
    data = read_log(path)
    assert data.clean and len(data.payloads("/ground/phase")) == 100


def test_out_of_range_log_time_is_dropped_not_fatal(tmp_path: Path) -> None:
    path = tmp_path / "t.mcap"
    with FlightLogWriter(path) as w:
        w.write("/ground/phase", pl.phase(0.0, "a", ""), log_time_ns=-5)
        w.write("/ground/phase", pl.phase(1.0, "b", "a"), log_time_ns=2**64)
        w.write("/ground/phase", pl.phase(2.0, "c", "b"), log_time_ns=T0_NS)
        w.write_raw_frame("tx", FRAME, math.nan, msg_id=0, msg_name="HEARTBEAT", sysid=255, compid=190, seq=0)
    assert w.stats.dropped_invalid == 2 and w.stats.error is None
    data = read_log(path)
    assert data.messages["/ground/phase"] == [(T0_NS, jsonish(pl.phase(2.0, "c", "b")))]
    assert len(data.frames("tx")) == 1


def test_unwritable_paths_raise_log_error_before_anything_is_written(tmp_path: Path) -> None:
    threads = threading.active_count()
    a_file = tmp_path / "not-a-dir"
    a_file.write_text("x")
    with pytest.raises(LogError, match="not-a-dir") as err:
        FlightLogWriter(a_file / "flight.mcap")
    assert "not a directory" in str(err.value)
    assert isinstance(err.value, QuadiiError)
    with pytest.raises(LogError, match="/proc/quadii-no-such-dir"):
        FlightLogWriter("/proc/quadii-no-such-dir/sub/flight.mcap")
    with pytest.raises(LogError, match="does not exist"):
        FlightLogWriter(tmp_path / "missing" / "flight.mcap", create_dirs=False)
    existing = tmp_path / "old.mcap"
    existing.write_bytes(b"precious")
    with pytest.raises(LogError, match="exists"):
        FlightLogWriter(existing)
    assert existing.read_bytes() == b"precious"

    def refuse(p: Path) -> Any:
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(p))

    with pytest.raises(LogError, match="Permission denied"):
        FlightLogWriter(tmp_path / "locked.mcap", opener=refuse)
    assert threading.active_count() == threads
    # a missing directory that can be created is created
    with FlightLogWriter(tmp_path / "new" / "dir" / "f.mcap"):
        pass
    assert read_log(tmp_path / "new" / "dir" / "f.mcap").clean


def test_write_error_mid_flight_is_counted_not_raised(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.ERROR, logger="quadii.flightlog.writer")
    sink = FailingFile(tmp_path / "full.mcap")
    w = FlightLogWriter(tmp_path / "full.mcap", opener=lambda _p: sink, flush_interval_s=0.02,
                        stats_interval_s=None)
    sink.fail = True  # the disk is full from now on
    for _ in range(100):
        w.write("/vehicle/local_position", SAMPLES["/vehicle/local_position"])
    deadline = time.monotonic() + 5.0
    while w.stats.error is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert w.stats.error is not None and "No space left" in w.stats.error
    later = [w.write("/vehicle/attitude", SAMPLES["/vehicle/attitude"]) for _ in range(50)]
    assert not any(later)
    assert not w.write_raw_frame("rx", FRAME, 1.0, msg_id=0, msg_name="HEARTBEAT", sysid=1, compid=1, seq=0)
    stats = w.close()
    assert stats.dropped_error == 151 and stats.written == 0
    assert w.close() == stats
    errors = [r for r in caplog.records if r.levelno == logging.ERROR and "write failed" in r.getMessage()]
    assert len(errors) == 1 and "full.mcap" in errors[0].getMessage()


def test_nonfinite_numbers_become_null_and_are_counted(tmp_path: Path) -> None:
    path = tmp_path / "nan.mcap"
    with FlightLogWriter(path) as w:
        w.write("/vehicle/local_position", {"t_s": math.nan, "position_m": (math.inf, 1.0, -math.inf),
                                            "velocity_mps": np.array([np.nan, 0.5, 0.0])})
        internals = {**INTERNALS, "mb_estimate": np.float64("nan"), "u": np.array([1.0, 2.0, 3.0])}
        w.write("/ground/controller", pl.controller(1.0, "nominal", internals))
        w.write("/vehicle/sys_status", {"battery_voltage_v": np.float32(3.5),
                                        "battery_remaining_pct": np.int64(7)})
    assert w.stats.nonfinite == 5 and w.stats.dropped == 0
    data = read_log(path)
    assert data.payloads("/vehicle/local_position") == [
        {"t_s": None, "position_m": [None, 1.0, None], "velocity_mps": [None, 0.5, 0.0]}]
    ctrl = data.payloads("/ground/controller")[0]
    assert ctrl["mb_estimate"] is None and ctrl["u"] == [1.0, 2.0, 3.0]
    assert data.payloads("/vehicle/sys_status") == [{"battery_voltage_v": 3.5, "battery_remaining_pct": 7}]
    assert data.payloads(LOG_STATS_TOPIC)[-1]["nonfinite"] == 5


def test_unserializable_payload_is_dropped_and_counted(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.WARNING, logger="quadii.flightlog.writer")
    path = tmp_path / "bad.mcap"
    with FlightLogWriter(path) as w:
        assert w.write("/ground/phase", {"t_s": 1.0, "phase": object(), "previous": ""})
        assert w.write("/ground/phase", {"t_s": 1.0, "phase": object(), "previous": ""})
        assert w.write("/ground/phase", pl.phase(2.0, "hover", "takeoff"))
        with pytest.raises(ValueError, match="unknown flight log topic"):
            w.write("/no/such/topic", {})
        with pytest.raises(ValueError, match="direction"):
            w.write_raw_frame("up", FRAME, 1.0, msg_id=0, msg_name="", sysid=0, compid=0, seq=0)  # type: ignore[arg-type]
    assert w.stats.dropped_invalid == 2
    assert sum("not JSON-serializable" in r.getMessage() for r in caplog.records) == 1
    assert read_log(path).payloads("/ground/phase") == [jsonish(pl.phase(2.0, "hover", "takeoff"))]


def test_close_is_idempotent_and_later_writes_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "c.mcap"
    w = FlightLogWriter(path)
    w.write("/ground/phase", pl.phase(0.0, "connect", ""))
    first = w.close()
    assert first.closed and w.closed
    assert w.close() == first
    with w:
        pass
    assert w.write("/ground/phase", pl.phase(1.0, "arm", "connect")) is False
    assert w.stats.dropped_closed == 1
    assert read_log(path).clean
    assert topic_counts(path)["/ground/phase"] == 1


def test_concurrent_writers(tmp_path: Path) -> None:
    path = tmp_path / "threads.mcap"
    n = 2000
    with FlightLogWriter(path, queue_size=2 * n + 10) as w:
        def rx() -> None:
            for i in range(n):
                w.write_raw_frame("rx", FRAME, 1.0 + i * 1e-3, msg_id=0, msg_name="HEARTBEAT", sysid=1,
                                  compid=1, seq=i % 256)

        t = threading.Thread(target=rx)
        t.start()
        for i in range(n):
            w.write("/ground/setpoint", {**SAMPLES["/ground/setpoint"], "t_s": float(i)})
        t.join()
    counts = topic_counts(path)
    assert counts["/mavlink/rx"] == n and counts["/ground/setpoint"] == n
    assert w.stats.dropped == 0


# --------------------------------------------------------------------------------- reader


def _bursty_log(path: Path, *, chunked: bool = True) -> list[Any]:
    """A clean log with several chunks (bursts longer than the flush interval)."""
    payloads = []
    with FlightLogWriter(path, flush_interval_s=0.01, chunked=chunked, stats_interval_s=None) as w:
        for burst in range(6):
            for i in range(40):
                p = {**SAMPLES["/ground/reference"], "t_s": burst + i / 100}
                w.write("/ground/reference", p)
                payloads.append(jsonish(p))
            w.write("/vehicle/statustext", {"severity": 6, "text": f"burst {burst}"})
            time.sleep(0.04)
    return payloads


def _cuts(size: int, count: int = 60) -> Iterator[int]:
    yield from sorted({0, 1, 7, 8, 9, 30, size - 1, *(size * k // count for k in range(1, count))})


@pytest.mark.parametrize("chunked", [True, False])
def test_truncated_files_read_without_raising(tmp_path: Path, chunked: bool) -> None:
    full = tmp_path / "full.mcap"
    payloads = _bursty_log(full, chunked=chunked)
    whole = read_log(full)
    assert whole.clean and whole.payloads("/ground/reference") == payloads
    blob = full.read_bytes()
    seen_partial = False
    for cut in _cuts(len(blob)):
        part = tmp_path / f"cut{cut}.mcap"
        part.write_bytes(blob[:cut])
        data = read_log(part)
        assert data.truncated and not data.clean and data.error, cut
        got = data.payloads("/ground/reference")
        assert got == payloads[: len(got)], cut  # a prefix, nothing invented
        seen_partial = seen_partial or 0 < len(got) < len(payloads)
        assert sum(topic_counts(part).values()) == data.message_count
    assert seen_partial
    # damaged in the middle (a flipped byte in a chunk): read up to there, do not raise
    bad = bytearray(blob)
    bad[len(bad) // 2] ^= 0xFF
    (tmp_path / "bad.mcap").write_bytes(bytes(bad))
    damaged = read_log(tmp_path / "bad.mcap")
    got = damaged.payloads("/ground/reference")
    if chunked:     # the chunk's CRC fails: read up to the chunk before it
        assert got == payloads[: len(got)]
    else:           # no CRC: a message whose JSON the flip broke is skipped; nothing invented, order kept
        where = [payloads.index(p) for p in got]
        assert where == sorted(where) and len(got) >= len(payloads) // 3


def test_recover_a_truncated_log(tmp_path: Path) -> None:
    full = tmp_path / "full.mcap"
    payloads = _bursty_log(full)
    blob = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(blob[: int(len(blob) * 0.4)])
    before = read_log(cut)
    assert before.truncated and 0 < len(before.payloads("/ground/reference")) < len(payloads)
    fixed = tmp_path / "fixed.mcap"
    recover_log(cut, fixed)
    after = read_log(fixed)
    assert after.clean and after.messages == before.messages
    assert {k: v for k, v in after.metadata.items() if k != "recovery"} == before.metadata
    with pytest.raises(LogError, match="exists"):
        recover_log(cut, fixed)


def test_reader_errors(tmp_path: Path) -> None:
    with pytest.raises(LogError, match=r"nothing\.mcap"):
        read_log(tmp_path / "nothing.mcap")
    (tmp_path / "text.mcap").write_text("hello, this is not an MCAP file")
    with pytest.raises(LogError, match="not an MCAP file"):
        read_log(tmp_path / "text.mcap")
    (tmp_path / "empty.mcap").write_bytes(b"")
    empty = read_log(tmp_path / "empty.mcap")
    assert empty.truncated and empty.message_count == 0 and empty.error and "empty" in empty.error


def test_default_log_path() -> None:
    now = datetime(2025, 1, 2, 3, 4, 5)
    assert default_log_path("logs", "crazy-34g", now) == Path("logs/20250102-030405-crazy-34g.mcap")
    assert default_log_path("logs", "my drone/#1", now).name == "20250102-030405-my_drone_1.mcap"
    assert default_log_path("/var/log", "../../etc", now) == Path("/var/log/20250102-030405-etc.mcap")
    assert default_log_path("logs", "", now).name == "20250102-030405-vehicle.mcap"
    assert default_log_path("logs", "x" * 200, now).name == f"20250102-030405-{'x' * 64}.mcap"
    assert default_log_path(Path("a"), "v").parent == Path("a")


def test_recover_keeps_a_clean_file_identical_in_content(tmp_path: Path) -> None:
    src = tmp_path / "src.mcap"
    _bursty_log(src)
    shutil.copy(src, tmp_path / "copy.mcap")
    out = tmp_path / "out.mcap"
    state = recover_log(tmp_path / "copy.mcap", out)
    assert state.clean
    assert read_log(out).messages == read_log(src).messages
