"""Link budget numbers (docs/configuration.md, "Link budget": frame sizes and rates of MAVLink 2)."""

from __future__ import annotations

import pytest

from link.budget import Stream, link_budget
from quadii.errors import ConfigError

SET_ATTITUDE_TARGET = 82
HEARTBEAT = 0
LOCAL_POSITION_NED = 32
ATTITUDE = 30
ATTITUDE_QUATERNION = 31


def test_100hz_setpoints_at_57600_is_5_1_of_5_76_kBps_and_does_not_fit() -> None:
    b = link_budget(57600, [(SET_ATTITUDE_TARGET, 100.0)])
    assert b.capacity_bytes_per_s == 5760.0
    assert b.uplink.streams[0].frame_bytes == 51
    assert b.uplink.bytes_per_s == pytest.approx(5100.0)
    assert b.uplink.utilisation == pytest.approx(5100 / 5760)
    assert not b.fits  # 88.5 % > 80 %
    assert b.min_standard_baud == 115200
    assert "5.10 kB/s of 5.76 kB/s" in b.message and "88.5 %" in b.message
    assert "NOT fit" in b.message and "115200" in b.message


def test_signed_setpoints_are_64_bytes() -> None:
    b = link_budget(115200, [Stream(SET_ATTITUDE_TARGET, 100.0)], signed=True)
    assert b.uplink.streams[0].frame_bytes == 64
    assert b.uplink.bytes_per_s == pytest.approx(6400.0)
    assert b.fits and b.utilisation == pytest.approx(6400 / 11520)
    assert "signed" in b.message


def test_mavsdk_rate_fits_at_57600() -> None:
    b = link_budget(57600, [(SET_ATTITUDE_TARGET, 20.0), (HEARTBEAT, 1.0)])
    assert b.uplink.bytes_per_s == pytest.approx(20 * 51 + 21)
    assert b.fits and b.message.startswith("fits at 57600 baud")


def test_100hz_telemetry_needs_115200() -> None:
    down = [(LOCAL_POSITION_NED, 100.0), (ATTITUDE, 100.0), (HEARTBEAT, 1.0)]
    slow = link_budget(57600, [(HEARTBEAT, 1.0)], down)
    assert slow.downlink.bytes_per_s == pytest.approx(100 * 40 + 100 * 40 + 21)
    assert not slow.fits and slow.min_standard_baud == 115200
    assert link_budget(115200, [(HEARTBEAT, 1.0)], down).fits
    # ATTITUDE_QUATERNION is 60 bytes: 100 Hz with LOCAL_POSITION_NED is too much even at
    # 115200 with the 80 % margin.
    heavy = link_budget(115200, [], [(LOCAL_POSITION_NED, 100.0), (ATTITUDE_QUATERNION, 100.0)])
    assert heavy.downlink.bytes_per_s == pytest.approx(10000.0)
    assert not heavy.fits and heavy.min_standard_baud == 230400


def test_half_duplex_sums_both_directions() -> None:
    up, down = [(SET_ATTITUDE_TARGET, 60.0)], [(LOCAL_POSITION_NED, 60.0)]
    full = link_budget(57600, up, down)
    half = link_budget(57600, up, down, half_duplex=True)
    assert full.fits and full.utilisation == pytest.approx(3060 / 5760)
    assert not half.fits and half.utilisation == pytest.approx((3060 + 2400) / 5760)
    assert "half duplex" in half.message


def test_streams_sorted_and_validation() -> None:
    b = link_budget(921600, [(HEARTBEAT, 1.0), (SET_ATTITUDE_TARGET, 100.0)])
    assert [s.name for s in b.uplink.streams] == ["SET_ATTITUDE_TARGET", "HEARTBEAT"]
    assert link_budget(57600, [], margin=0.9).margin == 0.9
    with pytest.raises(ConfigError):
        link_budget(0, [])
    with pytest.raises(ConfigError):
        link_budget(57600, [], margin=1.5)
    with pytest.raises(ConfigError, match="SET_ATTITUDE_TARGET"):
        link_budget(57600, [(SET_ATTITUDE_TARGET, -1.0)])
