"""The fast topic reader (replay, plot) reads exactly what the plain reader reads, clean or cut short."""

from __future__ import annotations

from pathlib import Path

import pytest

from quadii.flightlog import FlightLogWriter, LogError, fastread, read_log
from quadii.flightlog.fastread import fast_read_log, iter_topic_messages

TOPICS = ["/vehicle/local_position", "/ground/phase", "/ground/setpoint"]


def _log(path: Path, n: int = 3000) -> Path:
    with FlightLogWriter(path, metadata={"quadii": {"vehicle": "test"}, "config": {"a": "b: 1"}},
                         queue_size=4 * n + 100) as w:
        for k in range(n):
            t = 0.01 * k
            w.write("/vehicle/local_position", {"t_s": t, "position_m": [t, -t, 1.0 / 3.0],
                                                "velocity_mps": [0.1, 0.2, float("nan")]})
            w.write("/ground/setpoint", {"t_s": t, "q_wxyz": [1.0, 0.0, 0.0, 0.0], "euler_rad": [0.0, 0.0, 0.0],
                                         "body_rates_radps": [0.0, 0.0, 0.0], "thrust": 0.5 + 1e-17 * k,
                                         "collective_rad2ps2": 1.3e6})
            w.write_raw_frame("rx", bytes(40), 1.0 + t, msg_id=32, msg_name="LOCAL_POSITION_NED", sysid=1,
                              compid=1, seq=k % 256)
            if k % 500 == 0:
                w.write("/ground/phase", {"t_s": t, "phase": f"p{k}", "previous": ""})
    return path


def test_same_messages_and_metadata_as_the_plain_reader(tmp_path: Path) -> None:
    path = _log(tmp_path / "a.mcap")
    fast, plain = fast_read_log(path, TOPICS), read_log(path, TOPICS)
    assert fast.messages == plain.messages and fast.metadata == plain.metadata
    assert fast.clean and plain.clean and not fast.truncated
    assert len(fast.messages["/vehicle/local_position"]) == 3000


@pytest.mark.parametrize("fraction", [0.3, 0.61, 0.97])
def test_a_cut_short_file_reads_like_the_plain_reader(tmp_path: Path, fraction: float) -> None:
    path = _log(tmp_path / "b.mcap")
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * fraction)])
    fast, plain = fast_read_log(cut, TOPICS), read_log(cut, TOPICS)
    assert fast.truncated and plain.truncated
    assert fast.messages == plain.messages and fast.metadata == plain.metadata


def test_not_mcap_is_a_log_error(tmp_path: Path) -> None:
    bad = tmp_path / "x.mcap"
    bad.write_text("hello")
    with pytest.raises(LogError, match="not an MCAP"):
        list(iter_topic_messages(bad, TOPICS))
    with pytest.raises(LogError, match="cannot read"):
        fast_read_log(tmp_path / "missing.mcap", TOPICS)


def _first_message_index_offset(data: bytes, topic: str) -> int:
    """File offset of the first entry's offset field in the first Message Index of ``topic``."""
    channels = fastread._summary_channels(data)
    assert channels is not None
    o = len(fastread.MAGIC)
    while o + 9 <= len(data):
        op, length = data[o], int.from_bytes(data[o + 1:o + 9], "little")
        if op == 0x07 and channels.get(int.from_bytes(data[o + 9:o + 11], "little")) == topic:
            return o + 9 + 2 + 4 + 8
        o += 9 + length
    raise AssertionError(f"no message index of {topic} in the file")


def test_read_topics_uses_the_message_indexes_and_falls_back_on_a_bad_one(tmp_path: Path,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    path = _log(tmp_path / "c.mcap")
    plain = read_log(path, TOPICS)
    walked = fastread._read_topics(path.read_bytes(), set(TOPICS), {}, use_index=False)
    assert walked == plain.messages
    with monkeypatch.context() as m:      # a clean file is read through the indexes: no chunk is walked
        m.setattr(fastread, "_walk_chunk", lambda *a: pytest.fail("walked a chunk of a clean file"))
        meta: dict[str, dict[str, str]] = {}
        assert fastread.read_topics(path, TOPICS, metadata=meta) == plain.messages
        assert meta == plain.metadata
    data = bytearray(path.read_bytes())
    at = _first_message_index_offset(bytes(data), "/ground/setpoint")
    data[at:at + 8] = (int.from_bytes(data[at:at + 8], "little") + 1).to_bytes(8, "little")
    bad = tmp_path / "bad-index.mcap"
    bad.write_bytes(bytes(data))
    walks = []
    real_walk = fastread._walk_chunk
    monkeypatch.setattr(fastread, "_walk_chunk", lambda *a: walks.append(1) or real_walk(*a))
    assert fastread.read_topics(bad, TOPICS) == plain.messages   # an index that lies: walked instead
    assert walks
