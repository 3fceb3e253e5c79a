"""Typed GNSS messages: GLOBAL_POSITION_INT and GPS_RAW_INT (re-exported by :mod:`link.messages`).

Same conventions as :mod:`link.messages` (ENU velocities, vehicle times in s, SI units; the
codec converts on the wire); kept apart only to keep that module small.
"""

from __future__ import annotations

from dataclasses import dataclass

from link.types import ZERO3, Vec3


def _ms(t: float) -> int:
    return round(t * 1000.0)


def _us(t: float) -> int:
    return round(t * 1_000_000.0)


@dataclass(frozen=True, slots=True)
class GlobalPosition:
    """GLOBAL_POSITION_INT (33): the fused global position, velocity converted to ENU.

    Attributes:
        t: vehicle time, s (wire time_boot_ms).
        latitude, longitude: degrees (wire degE7).
        altitude: m above mean sea level (wire mm).
        relative_altitude: m above home (wire mm).
        velocity: ENU, m/s (wire north, east, down in cm/s).
        heading_deg: compass heading, degrees clockwise from north in [0, 360); None if unknown
            (wire cdeg, UINT16_MAX unknown).
    """

    t: float
    latitude: float
    longitude: float
    altitude: float
    relative_altitude: float
    velocity: Vec3 = ZERO3
    heading_deg: float | None = None

    @property
    def time_boot_ms(self) -> int:
        return _ms(self.t)


@dataclass(frozen=True, slots=True)
class GpsRaw:
    """GPS_RAW_INT (24): the GNSS receiver's own fix (not the fused estimate).

    Attributes:
        t: vehicle time, s (wire time_usec).
        fix_type: GPS_FIX_TYPE (0 no GPS, 1 no fix, 2 2D, 3 3D, 4 DGPS, 5 RTK float, 6 RTK fixed).
        latitude, longitude: degrees (wire degE7). altitude: m above mean sea level (wire mm).
        hdop, vdop: dilution of precision, dimensionless; None if unknown (wire x100, UINT16_MAX).
        ground_speed: m/s, None if unknown (wire cm/s, UINT16_MAX).
        course_deg: course over ground, degrees from north, None if unknown (wire cdeg, UINT16_MAX).
        satellites_visible: count, None if unknown (wire 255).
    """

    t: float
    fix_type: int
    latitude: float
    longitude: float
    altitude: float
    hdop: float | None = None
    vdop: float | None = None
    ground_speed: float | None = None
    course_deg: float | None = None
    satellites_visible: int | None = None

    @property
    def time_usec(self) -> int:
        return _us(self.t)
