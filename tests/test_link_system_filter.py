"""MavlinkCodec.accept_only_system: other systems' frames are counted and dropped undecoded."""

from __future__ import annotations

import pytest

from link import codec as codec_mod
from link.codec import CodecError, MavlinkCodec
from link.messages import Heartbeat, LocalPosition, StatusText

KEY = bytes(range(32))


def _pos(i: int) -> LocalPosition:
    return LocalPosition(t=0.01 * i, position=(1.0, 2.0, 3.0), velocity=(0.0, 0.0, 0.0))


def _hb() -> Heartbeat:
    return Heartbeat(type=2, autopilot=12, base_mode=129, custom_mode=0, system_status=4)


def test_every_system_passes_until_a_filter_is_set() -> None:
    rx = MavlinkCodec(255, 190)
    a, b = MavlinkCodec(1, 1), MavlinkCodec(2, 1)
    assert rx.accepted_system is None
    assert [e.sysid for e in rx.feed(a.encode(_pos(0)) + b.encode(_pos(0)))] == [1, 2]


def test_other_systems_are_counted_per_system_and_not_decoded(monkeypatch: pytest.MonkeyPatch) -> None:
    rx = MavlinkCodec(255, 190)
    rx.accept_only_system(1)
    ours, other, echo = MavlinkCodec(1, 1), MavlinkCodec(42, 1), MavlinkCodec(255, 190)
    decoded: list[int] = []
    real = codec_mod._unpack
    monkeypatch.setattr(codec_mod, "_unpack", lambda spec, *a: (decoded.append(1), real(spec, *a))[1])
    data = b"".join(other.encode(StatusText(severity=2, text="land now")) + echo.encode(_pos(i)) + ours.encode(_pos(i))
                    for i in range(5))
    events = rx.feed(data, now=0.0)
    assert [e.sysid for e in events] == [1] * 5
    assert len(decoded) == 5                                    # only the vehicle's frames were unpacked
    assert rx.foreign_dropped == {42: 5, 255: 5}
    assert rx.counters.foreign_dropped == 10 and rx.counters.frames_received == 5
    assert rx.sender_stats(42, 1) is None                       # no bookkeeping for them either


def test_one_heartbeat_per_other_system_per_period_gets_through() -> None:
    rx = MavlinkCodec(255, 190)
    rx.accept_only_system(1, heartbeat_period_s=1.0)
    s42, s43 = MavlinkCodec(42, 1), MavlinkCodec(43, 1)
    passed = []
    for i in range(40):                                         # 4 s at 10 Hz from each
        now = 0.1 * i
        passed += [(round(now, 1), e.sysid) for e in rx.feed(s42.encode(_hb()) + s43.encode(_hb()), now=now)]
    assert passed == [(float(t), s) for t in range(4) for s in (42, 43)]
    assert rx.foreign_dropped == {42: 36, 43: 36}
    # without a receive time no HEARTBEAT of another system gets through
    assert rx.feed(s42.encode(_hb())) == [] and rx.foreign_dropped[42] == 37


def test_a_foreign_system_is_dropped_before_its_signature_is_checked() -> None:
    rx = MavlinkCodec(255, 190)
    rx.setup_signing(KEY, allow_unsigned=None)
    rx.accept_only_system(1)
    forger = MavlinkCodec(42, 1)
    forger.setup_signing(bytes(32))                             # the wrong key
    assert rx.feed(forger.encode(_pos(0)), now=0.0) == []
    assert rx.counters.signature_errors == 0 and rx.foreign_dropped == {42: 1}


def test_a_corrupted_frame_claiming_another_system_still_cannot_swallow_the_vehicles() -> None:
    """The filter reads the system id of a CRC-checked frame only: a noise byte that looks like
    a long frame of another system is refuted by its CRC, and the frames inside it come out."""
    rx = MavlinkCodec(255, 190)
    rx.accept_only_system(1)
    ours = MavlinkCodec(1, 1)
    good = b"".join(ours.encode(_pos(i)) for i in range(4))
    false_start = bytes([0xFD, 200, 0, 0, 0, 42, 1, 32, 0, 0])   # LOCAL_POSITION_NED of system 42, 200 bytes
    events = rx.feed(false_start + good + bytes(300), now=0.0)
    assert [e.sysid for e in events] == [1] * 4
    assert rx.foreign_dropped == {} and rx.counters.crc_errors >= 1


def test_bad_filter_arguments_are_refused() -> None:
    rx = MavlinkCodec(255, 190)
    with pytest.raises(CodecError, match="expected a system id"):
        rx.accept_only_system(256)
    with pytest.raises(CodecError, match="expected a number > 0"):
        rx.accept_only_system(1, heartbeat_period_s=0.0)
    rx.accept_only_system(1)
    rx.accept_only_system(None)
    assert rx.accepted_system is None
