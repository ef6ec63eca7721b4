"""Local NED <-> latitude / longitude as each firmware's estimator maps it (for
GLOBAL_POSITION_INT and HOME_POSITION, and the proxy's reading of a SITL's true position).

- PX4 (``src/lib/geo/geo.cpp``, ``MapProjection::reproject``): azimuthal equidistant
  projection on a sphere of 6 371 000 m about the origin.
- ArduPilot (``libraries/AP_Common/Location.cpp``, ``Location::offset``): 1e-7 degree =
  0.011131884502145034 m (a sphere of 6 378 100 m), east scaled by cos of the mean latitude.

The simulator's origin is home (``--home``); ``companion.mission.geo`` holds the
daemon's own copy (this package imports nothing from ``companion``).
"""

from __future__ import annotations

import math

PX4_EARTH_RADIUS_M = 6371000.0
ARDUPILOT_EARTH_RADIUS_M = 6378100.0


def ned_to_lat_lon_deg(north_m: float, east_m: float, lat0_deg: float, lon0_deg: float,
                       projection: str) -> tuple[float, float]:
    """(lat_deg, lon_deg) of a point north_m / east_m from the origin."""
    if projection == "equirect":
        r = ARDUPILOT_EARTH_RADIUS_M
        dlat = math.degrees(north_m / r)
        scale = math.cos(math.radians(lat0_deg + 0.5 * dlat))
        return lat0_deg + dlat, lon0_deg + math.degrees(east_m / (r * scale))
    x, y = north_m / PX4_EARTH_RADIUS_M, east_m / PX4_EARTH_RADIUS_M
    c = math.hypot(x, y)
    if c == 0.0:
        return lat0_deg, lon0_deg
    lat0, lon0 = math.radians(lat0_deg), math.radians(lon0_deg)
    sin_c, cos_c = math.sin(c), math.cos(c)
    lat = math.asin(cos_c * math.sin(lat0) + x * sin_c * math.cos(lat0) / c)
    lon = lon0 + math.atan2(y * sin_c, c * math.cos(lat0) * cos_c - x * math.sin(lat0) * sin_c)
    return math.degrees(lat), math.degrees(lon)


def lat_lon_to_ne_m(lat_deg: float, lon_deg: float, lat0_deg: float, lon0_deg: float,
                    projection: str) -> tuple[float, float]:
    """(north_m, east_m) of a point from the origin (inverse of ``ned_to_lat_lon_deg``)."""
    dlon = math.radians((lon_deg - lon0_deg + 180.0) % 360.0 - 180.0)
    if projection == "equirect":
        r = ARDUPILOT_EARTH_RADIUS_M
        scale = math.cos(math.radians(0.5 * (lat_deg + lat0_deg)))
        return r * math.radians(lat_deg - lat0_deg), r * dlon * scale
    lat, lat0 = math.radians(lat_deg), math.radians(lat0_deg)
    cos_dlon = math.cos(dlon)
    arg = math.sin(lat0) * math.sin(lat) + math.cos(lat0) * math.cos(lat) * cos_dlon
    c = math.acos(max(-1.0, min(1.0, arg)))
    k = c / math.sin(c) if c > 0.0 else 1.0
    north = k * (math.cos(lat0) * math.sin(lat) - math.sin(lat0) * math.cos(lat) * cos_dlon)
    east = k * math.cos(lat) * math.sin(dlon)
    return north * PX4_EARTH_RADIUS_M, east * PX4_EARTH_RADIUS_M
