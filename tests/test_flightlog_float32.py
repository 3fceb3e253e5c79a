"""Log format 2: float32 telemetry with float32's digits reads back bit for bit; a float64 is marked."""

from __future__ import annotations

import json
import math
import re
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from quadii.flightlog import FlightLogWriter, read_log
from quadii.flightlog.fastread import iter_topic_messages, read_topics
from quadii.flightlog.float32 import as_float32, float32_text, restore_float32
from quadii.flightlog.topics import FLOAT32_FIELDS_KEY, FULL_PRECISION_KEY, TOPICS

T0_NS = 1_750_000_000_000_000_000

#: every finite float32, by its bits (hypothesis picks the hard ones: subnormals, extremes, ...)
float32_bits = st.integers(min_value=0, max_value=2**32 - 1).map(
    lambda b: struct.unpack("<f", struct.pack("<I", b))[0]).filter(math.isfinite)


@pytest.mark.integration
@given(float32_bits)
@settings(max_examples=3000, deadline=None)
def test_float32_text_reads_back_through_float32_exactly(x: float) -> None:
    text = float32_text(x)
    assert text is not None
    back = as_float32(float(json.loads(text)))
    assert back == x and math.copysign(1.0, back) == math.copysign(1.0, x)     # -0.0 stays -0.0


def test_float32_text_is_short_and_refuses_a_float64() -> None:
    x = float(np.float32(0.18170765))
    assert repr(x) == "0.18170765042304993" and float32_text(x) == "0.18170765"
    assert float32_text(0.1) is None            # 0.1 is not a float32: no float32 digits for it
    assert float32_text(1e300) is None          # beyond float32's range


def _channels(path: Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return {c.topic: dict(c.metadata) for c in summary.channels.values()}


def test_float32_fields_round_trip_through_every_reader(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    path = tmp_path / "f32.mcap"
    sent: list[dict[str, Any]] = []
    with FlightLogWriter(path, stats_interval_s=None) as w:
        for i in range(300):
            # the values a MAVLink float32 decodes to (widened to float64), as the recorder gets them
            pos = tuple(float(v) for v in rng.normal(0.0, 3.0, 3).astype(np.float32))
            vel = tuple(float(v) for v in rng.normal(0.0, 1e-3, 3).astype(np.float32))
            payload = {"t_s": i / 100, "position_m": pos, "velocity_mps": vel}
            sent.append({"t_s": i / 100, "position_m": list(pos), "velocity_mps": list(vel)})
            assert w.write("/vehicle/local_position", payload, log_time_ns=T0_NS + i)
    assert _channels(path)["/vehicle/local_position"] == {FLOAT32_FIELDS_KEY: "position_m,velocity_mps"}
    # the file holds float32's digits (at most 9 significant), not float64's 17
    with open(path, "rb") as f:
        texts = [m.data.decode() for _, _, m in make_reader(f).iter_messages()]
    numbers = [m for t in texts for m in re.findall(r'"(?:position_m|velocity_mps)":\[([^\]]*)\]', t)]
    mantissas = [n.split("e")[0].replace("-", "").replace(".", "").lstrip("0") for m in numbers for n in m.split(",")]
    assert len(mantissas) == 6 * 300 and max(map(len, mantissas)) <= 9 and FULL_PRECISION_KEY not in texts[0]
    # and every reader gives the values the controller saw, bit for bit
    assert read_log(path).payloads("/vehicle/local_position") == sent
    assert [p for _, p in read_topics(path, ["/vehicle/local_position"])["/vehicle/local_position"]] == sent
    assert [p for _, _, p in iter_topic_messages(path, ["/vehicle/local_position"])] == sent


def test_a_float64_in_a_float32_field_is_written_in_full_and_marked(tmp_path: Path) -> None:
    path = tmp_path / "f64.mcap"
    exact = float(np.float32(0.5123))
    with FlightLogWriter(path, stats_interval_s=None) as w:
        w.write("/vehicle/local_position", {"t_s": 1.0, "position_m": (0.1, exact, 2.0), "velocity_mps": (0.0,) * 3})
        w.write("/vehicle/local_position", {"t_s": 2.0, "position_m": (math.nan, exact, 2.0),
                                            "velocity_mps": (0.0,) * 3})
        w.write("/vehicle/attitude_target", {"t_s": 3.0, "q_wxyz": (1.0, 0.0, 0.0, 0.0),
                                             "body_rates_radps": (0.0, 0.0, 0.0), "thrust": 1, "type_mask": 0})
    got = read_log(path)
    first, second = got.payloads("/vehicle/local_position")
    # 0.1 is not a float32: the message keeps float64's digits and says so, so no reader rounds it
    assert first == {"t_s": 1.0, "position_m": [0.1, exact, 2.0], "velocity_mps": [0.0] * 3, FULL_PRECISION_KEY: True}
    assert second == {"t_s": 2.0, "position_m": [None, exact, 2.0], "velocity_mps": [0.0] * 3}  # NaN: null
    assert w.stats.nonfinite == 1 and w.stats.dropped == 0
    # an int thrust is not a float32 either: kept as written (an int)
    (target,) = got.payloads("/vehicle/attitude_target")
    assert target["thrust"] == 1 and type(target["thrust"]) is int and target[FULL_PRECISION_KEY] is True
    assert read_topics(path, ["/vehicle/local_position"])["/vehicle/local_position"][0][1] == first


def test_restore_float32_handles_nulls_and_marked_messages() -> None:
    x = float(np.float32(1.1))
    short = float("1.1")                        # what json gives for float32's digits of x
    assert short != x
    payloads = [{"v": [short, None, short], "s": short}, {"v": [short] * 3, "s": short, FULL_PRECISION_KEY: True},
                {"v": [short] * 3, "s": None}]
    restore_float32(payloads, ("v", "s"))
    assert payloads[0] == {"v": [x, None, x], "s": x}
    assert payloads[1]["v"] == [short] * 3 and payloads[1]["s"] == short     # marked: as written
    assert payloads[2] == {"v": [x] * 3, "s": None}


def test_the_catalogue_declares_the_float32_telemetry_fields() -> None:
    assert TOPICS["/vehicle/local_position"].float32_fields == ("position_m", "velocity_mps")
    assert TOPICS["/vehicle/attitude"].float32_fields == ("body_rates_radps",)   # q is normalized in float64
    assert TOPICS["/ground/setpoint"].float32_fields == ()                        # the ground's own float64
    for spec in TOPICS.values():
        for name in spec.float32_fields:
            assert name in spec.schema["properties"], (spec.name, name)
        if spec.float32_fields:
            assert FULL_PRECISION_KEY in spec.schema["properties"]


@pytest.mark.parametrize("fields", [(), ("missing",)])
def test_restore_float32_without_fields_changes_nothing(fields: tuple[str, ...]) -> None:
    payloads = [{"v": [0.1, 0.2, 0.3]}]
    restore_float32(payloads, fields)
    assert payloads == [{"v": [0.1, 0.2, 0.3]}]


def test_replay_rounds_raw_positions_as_the_reader_does(tmp_path: Path) -> None:
    """The replay reads positions with raw_float32 and rounds them itself: the same state either way."""
    from quadii.tools.replay import _state

    rng = np.random.default_rng(11)
    path = tmp_path / "pos.mcap"
    with FlightLogWriter(path, stats_interval_s=None) as w:
        for i in range(200):
            pos = tuple(float(v) for v in rng.normal(0.0, 2.0, 3).astype(np.float32))
            w.write("/vehicle/local_position", {"t_s": i / 100, "position_m": pos, "velocity_mps": pos})
        w.write("/vehicle/local_position", {"t_s": 9.0, "position_m": (0.1, 0.2, 0.3), "velocity_mps": (0.0,) * 3})
    fields: dict[str, tuple[str, ...]] = {}
    raw = read_topics(path, ["/vehicle/local_position"], raw_float32=["/vehicle/local_position"],
                      float32_fields=fields)["/vehicle/local_position"]
    restored = read_log(path).payloads("/vehicle/local_position")
    assert fields["/vehicle/local_position"] == ("position_m", "velocity_mps")
    assert raw[0][1]["position_m"] != restored[0]["position_m"]          # float32's digits, as read
    assert [_state(p, True) for _, p in raw] == [_state(p) for p in restored]
    assert _state(raw[-1][1], True).position == (0.1, 0.2, 0.3)         # marked full precision: as written
