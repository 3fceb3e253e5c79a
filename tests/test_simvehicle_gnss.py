"""The simulated vehicle's global position (scenario ``gnss:``): what a stock client needs.

With GNSS (the default) it streams GLOBAL_POSITION_INT and GPS_RAW_INT (a 3D fix) from its home
and sets SYS_STATUS's GPS bit (MAVSDK's ``is_global_position_ok``); without it (``gnss: false``:
indoor, motion capture) none of the three, and still HOME_POSITION and the local position.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest

from link.messages import GlobalPosition, GpsRaw, HomePosition, LocalPosition, Message, SysStatus
from quadii.errors import ConfigError
from quadii.model.dynamics import RigidBodyState
from quadii.sim.scenario import load_scenario
from quadii.sim.world import SimulatedWorld
from quadii.simvehicle.autopilot import SimAutopilot
from quadii.simvehicle.gnss import EARTH_RADIUS_M, SENSOR_GPS, compass_heading_deg, geodetic
from quadii.simvehicle.reports import HOME_LAT_LON_ALT

from .conftest import SCENARIOS

SCENARIO = SCENARIOS / "paper-case1.yaml"


def _telemetry(gnss: bool, seconds: float = 2.0) -> list[Message]:
    scenario = replace(load_scenario(SCENARIO), gnss=gnss)
    ap = SimAutopilot(SimulatedWorld(scenario))
    out: list[Message] = []
    for _ in range(round(seconds / ap.world.dt)):
        first, later = ap.telemetry_parts()
        out += first + later
        ap.advance(1)
    return out


def test_with_gnss_the_vehicle_sends_its_global_position_and_the_gps_bit() -> None:
    sent = _telemetry(gnss=True)
    fixes = [m for m in sent if isinstance(m, GlobalPosition)]
    raw = [m for m in sent if isinstance(m, GpsRaw)]
    assert 9 <= len(fixes) <= 11 and 1 <= len(raw) <= 3          # 5 Hz and 1 Hz over 2 s
    lat, lon, _ = HOME_LAT_LON_ALT
    on_ground = fixes[-1]
    assert on_ground.latitude == pytest.approx(lat, abs=1e-9) and on_ground.longitude == pytest.approx(lon, abs=1e-9)
    assert on_ground.relative_altitude == pytest.approx(0.0, abs=0.01)
    assert raw[-1].fix_type == 3 and (raw[-1].satellites_visible or 0) >= 8
    status = [m for m in sent if isinstance(m, SysStatus)]
    assert status and all(s.sensors_present & s.sensors_health & SENSOR_GPS for s in status)
    assert any(isinstance(m, HomePosition) for m in sent)


def test_without_gnss_no_global_position_and_no_gps_bit() -> None:
    sent = _telemetry(gnss=False)
    assert not [m for m in sent if isinstance(m, (GlobalPosition, GpsRaw))]
    status = [m for m in sent if isinstance(m, SysStatus)]
    assert status and not any(s.sensors_present & SENSOR_GPS or s.sensors_health & SENSOR_GPS for s in status)
    # a ground station still gets the local position and a home
    assert any(isinstance(m, LocalPosition) for m in sent) and any(isinstance(m, HomePosition) for m in sent)


def test_the_global_position_follows_the_local_offset_from_home() -> None:
    home = (47.0, 8.0, 500.0)
    lat, lon, alt = geodetic(home, (1.0, 2.0, 0.0), (1.0 + 10.0, 2.0 + 20.0, 3.0))   # 10 m east, 20 m north
    assert (lat - 47.0) * math.pi / 180.0 * EARTH_RADIUS_M == pytest.approx(20.0, rel=1e-9)
    assert (lon - 8.0) * math.pi / 180.0 * EARTH_RADIUS_M * math.cos(math.radians(47.0)) == pytest.approx(10.0)
    assert alt == pytest.approx(503.0)
    # ENU yaw 0 faces east: compass 90; yaw +90 deg faces north: compass 0; -90: south, 180
    assert [compass_heading_deg(math.radians(y)) for y in (0.0, 90.0, -90.0, 180.0)] == pytest.approx(
        [90.0, 0.0, 180.0, 270.0])


def test_a_flying_vehicle_reports_where_it_is_and_how_fast() -> None:
    scenario = load_scenario(SCENARIO)
    world = SimulatedWorld(scenario)
    world.state = RigidBodyState(position=(3.0, -4.0, 1.5), velocity=(0.5, 1.0, -0.2), on_ground=False)
    ap = SimAutopilot(world)
    fix = ap._one_message(33)
    assert isinstance(fix, GlobalPosition)
    lat = HOME_LAT_LON_ALT[0]
    assert (fix.latitude - lat) * math.pi / 180.0 * EARTH_RADIUS_M == pytest.approx(-4.0, rel=1e-6)
    assert fix.relative_altitude == pytest.approx(1.5) and fix.velocity == (0.5, 1.0, -0.2)


def test_the_scenario_key_is_a_boolean(tmp_path: Path) -> None:
    text = SCENARIO.read_text().replace("../vehicles/", str(SCENARIO.parent.parent / "vehicles") + "/").replace(
        "../controllers/", str(SCENARIO.parent.parent / "controllers") + "/")
    off = tmp_path / "indoor.yaml"
    off.write_text(text + "gnss: false\n")
    assert load_scenario(off).gnss is False and load_scenario(SCENARIO).gnss is True
    bad = tmp_path / "bad.yaml"
    bad.write_text(text + "gnss: maybe\n")
    with pytest.raises(ConfigError, match="gnss"):
        load_scenario(bad)
