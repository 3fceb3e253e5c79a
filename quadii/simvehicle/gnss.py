"""The simulated vehicle's global position: GLOBAL_POSITION_INT, GPS_RAW_INT, from its home.

The world is flat and local (ENU, m); a ground station that draws a map (QGroundControl) or a
client that waits for a global fix (MAVSDK's ``health.is_global_position_ok``, its
``telemetry.position()``) needs latitude and longitude. They come from the home's geodetic
position (:data:`quadii.simvehicle.reports.HOME_LAT_LON_ALT`, placed at the scenario's initial
position) and the true local offset from it, on a local tangent plane (equirectangular: an
error of about (d / R)^2 of the offset d, micrometres over a room). The simulated receiver is
perfect: a 3D fix, 12 satellites, HDOP and VDOP 0.8.

What a client reads (MAVSDK 1.x-4.x ``telemetry_impl``): ``is_global_position_ok`` is the GPS
bit (MAV_SYS_STATUS_SENSOR_GPS, 32) present and healthy in SYS_STATUS (GPS_RAW_INT's fix type
and satellite count are only its fallback when SYS_STATUS names no position sensor);
``is_home_position_ok`` is a HOME_POSITION received; ``is_local_position_ok`` follows the GPS,
optical flow (64) or vision position (128) bit. Without GNSS (scenario ``gnss: false``) the
vehicle sends neither message nor the GPS bit, as PX4 does on a motion-capture or optical-flow
vehicle: local position and home are fine, the global position is not.
"""

from __future__ import annotations

import math

from link.messages import GlobalPosition, GpsRaw
from quadii.rotation import euler_from_quat
from quadii.sim.world import SimulatedWorld

#: WGS-84 equatorial radius, m (the local tangent plane's scale)
EARTH_RADIUS_M = 6_378_137.0
#: MAV_SYS_STATUS_SENSOR_GPS
SENSOR_GPS = 32
#: GPS_FIX_TYPE_3D_FIX
FIX_3D = 3
SATELLITES = 12
DOP = 0.8


def geodetic(home: tuple[float, float, float], home_enu: tuple[float, float, float],
             position_enu: tuple[float, float, float]) -> tuple[float, float, float]:
    """(latitude deg, longitude deg, altitude m AMSL) of a local ENU position, given the home's
    geodetic position ``home`` and its local position ``home_enu`` (m)."""
    lat0, lon0, alt0 = home
    east = position_enu[0] - home_enu[0]
    north = position_enu[1] - home_enu[1]
    up = position_enu[2] - home_enu[2]
    lat = lat0 + math.degrees(north / EARTH_RADIUS_M)
    lon = lon0 + math.degrees(east / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
    return lat, lon, alt0 + up


def compass_heading_deg(yaw_enu_rad: float) -> float:
    """Heading clockwise from north in [0, 360) deg of an ENU yaw (counter-clockwise from east)."""
    return (90.0 - math.degrees(yaw_enu_rad)) % 360.0


def global_position(world: SimulatedWorld, home: tuple[float, float, float]) -> GlobalPosition:
    """GLOBAL_POSITION_INT of the true state."""
    s = world.state
    home_enu = world.scenario.initial.position
    lat, lon, alt = geodetic(home, home_enu, s.position)
    yaw = euler_from_quat(s.attitude)[2]
    return GlobalPosition(t=world.t, latitude=lat, longitude=lon, altitude=alt,
                          relative_altitude=s.position[2] - home_enu[2], velocity=s.velocity,
                          heading_deg=compass_heading_deg(yaw))


def gps_raw(world: SimulatedWorld, home: tuple[float, float, float]) -> GpsRaw:
    """GPS_RAW_INT of a perfect receiver at the true position."""
    s = world.state
    lat, lon, alt = geodetic(home, world.scenario.initial.position, s.position)
    ve, vn = s.velocity[0], s.velocity[1]
    speed = math.hypot(ve, vn)
    course = math.degrees(math.atan2(ve, vn)) % 360.0 if speed > 0.01 else None
    return GpsRaw(t=world.t, fix_type=FIX_3D, latitude=lat, longitude=lon, altitude=alt, hdop=DOP, vdop=DOP,
                  ground_speed=speed, course_deg=course, satellites_visible=SATELLITES)
