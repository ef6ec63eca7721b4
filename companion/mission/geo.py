"""Latitude / longitude <-> local north / east, the way the autopilot's estimator maps them.

The vehicle's local position (LOCAL_POSITION_NED) is the autopilot's own projection of its
GPS fix about its origin, so a waypoint given in lat/lon must be projected the same way to
land where the autopilot will say the vehicle is:

- PX4 (``src/lib/geo/geo.cpp``, ``MapProjection::project``): azimuthal equidistant
  projection on a sphere of ``CONSTANTS_RADIUS_OF_EARTH`` = 6 371 000 m ("aeqd").
- ArduPilot (``libraries/AP_Common/Location.cpp``, ``Location::get_distance_NE``):
  equirectangular, ``LOCATION_SCALING_FACTOR`` = 0.011131884502145034 m per 1e-7 degree
  (a sphere of 6 378 100 m), east scaled by cos of the mean latitude ("equirect").

The reference is HOME_POSITION (its lat/lon and its local x, y, z), not the EKF origin the
firmware projects about; both firmwares put home at or next to the origin. Measured at
47.4 deg latitude (docs/missions.md): the two forms on one sphere differ by 0.85 mm at 100 m
east, 8.5 cm at 1 km and 8.5 m at 10 km (a great circle leaves the parallel by about
d^2 tan(lat) / 2R), and the two firmwares' radii by 0.11 % (0.11 m per 100 m). Against the
WGS-84 ellipsoid either sphere is off by up to ~0.5 % of the distance, which does not
matter here: the autopilot's local frame makes the same error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

Projection = Literal["aeqd", "equirect"]
PX4_EARTH_RADIUS_M = 6371000.0
ARDUPILOT_EARTH_RADIUS_M = 6378100.0  # 0.011131884502145034 m per 1e-7 deg


def projection_for(autopilot_kind: str | None) -> Projection:
    """The projection of an autopilot kind ("px4", "ardupilot"; anything else: PX4's)."""
    return "equirect" if autopilot_kind == "ardupilot" else "aeqd"


def check_lat_lon(lat_deg: float, lon_deg: float) -> None:
    """ValueError unless -90 <= lat <= 90 and -180 <= lon <= 180 (finite)."""
    if not (math.isfinite(lat_deg) and -90.0 <= lat_deg <= 90.0):
        raise ValueError(f"lat_deg must be in [-90, 90], got {lat_deg:g}")
    if not (math.isfinite(lon_deg) and -180.0 <= lon_deg <= 180.0):
        raise ValueError(f"lon_deg must be in [-180, 180], got {lon_deg:g}")


def _wrap_deg(d: float) -> float:
    return (d + 180.0) % 360.0 - 180.0


def project_ne_m(lat_deg: float, lon_deg: float, ref_lat_deg: float, ref_lon_deg: float,
                 projection: Projection = "aeqd") -> tuple[float, float]:
    """(north_m, east_m) of a point from the reference point, as the firmware projects it."""
    check_lat_lon(lat_deg, lon_deg)
    check_lat_lon(ref_lat_deg, ref_lon_deg)
    dlon = math.radians(_wrap_deg(lon_deg - ref_lon_deg))
    if projection == "equirect":
        mean_lat = math.radians(0.5 * (lat_deg + ref_lat_deg))
        r = ARDUPILOT_EARTH_RADIUS_M
        return r * math.radians(lat_deg - ref_lat_deg), r * dlon * math.cos(mean_lat)
    lat, lat0 = math.radians(lat_deg), math.radians(ref_lat_deg)
    cos_dlon = math.cos(dlon)
    arg = math.sin(lat0) * math.sin(lat) + math.cos(lat0) * math.cos(lat) * cos_dlon
    c = math.acos(max(-1.0, min(1.0, arg)))
    k = c / math.sin(c) if c > 0.0 else 1.0
    north = k * (math.cos(lat0) * math.sin(lat) - math.sin(lat0) * math.cos(lat) * cos_dlon)
    east = k * math.cos(lat) * math.sin(dlon)
    return north * PX4_EARTH_RADIUS_M, east * PX4_EARTH_RADIUS_M


def unproject_deg(north_m: float, east_m: float, ref_lat_deg: float, ref_lon_deg: float,
                  projection: Projection = "aeqd") -> tuple[float, float]:
    """(lat_deg, lon_deg) of a point north_m / east_m from the reference (inverse of
    project_ne_m; equirect solved by fixed-point iteration on the mean latitude)."""
    check_lat_lon(ref_lat_deg, ref_lon_deg)
    if projection == "equirect":
        r = ARDUPILOT_EARTH_RADIUS_M
        lat = ref_lat_deg + math.degrees(north_m / r)
        mean_lat = math.radians(0.5 * (lat + ref_lat_deg))
        lon = ref_lon_deg + math.degrees(east_m / (r * math.cos(mean_lat)))
        return lat, _wrap_deg(lon)
    x, y = north_m / PX4_EARTH_RADIUS_M, east_m / PX4_EARTH_RADIUS_M
    c = math.hypot(x, y)
    lat0, lon0 = math.radians(ref_lat_deg), math.radians(ref_lon_deg)
    if c == 0.0:
        return ref_lat_deg, ref_lon_deg
    sin_c, cos_c = math.sin(c), math.cos(c)
    lat = math.asin(cos_c * math.sin(lat0) + x * sin_c * math.cos(lat0) / c)
    lon = lon0 + math.atan2(y * sin_c, c * math.cos(lat0) * cos_c - x * math.sin(lat0) * sin_c)
    return math.degrees(lat), _wrap_deg(math.degrees(lon))


@dataclass(frozen=True)
class GeoAnchor:
    """One point known in both frames (the autopilot's home from HOME_POSITION): lat/lon in
    degrees and local NED in metres, and the projection of the autopilot that reported it."""

    lat_deg: float
    lon_deg: float
    ned_m: tuple[float, float, float]
    projection: Projection = "aeqd"

    def __post_init__(self) -> None:
        check_lat_lon(self.lat_deg, self.lon_deg)
        if len(self.ned_m) != 3 or not all(math.isfinite(v) for v in self.ned_m):
            raise ValueError(f"ned_m must be 3 finite numbers, got {self.ned_m!r}")

    def to_ned_m(self, lat_deg: float, lon_deg: float, alt_m: float) -> np.ndarray:
        """(3,) local NED of a point at alt_m above the anchor (home)."""
        north, east = project_ne_m(lat_deg, lon_deg, self.lat_deg, self.lon_deg,
                                   self.projection)
        n0, e0, d0 = self.ned_m
        return np.array([n0 + north, e0 + east, d0 - alt_m])

    def to_lat_lon_deg(self, ned_m: np.ndarray) -> tuple[float, float]:
        """(lat_deg, lon_deg) of a local NED point (the inverse of to_ned_m)."""
        n0, e0, _ = self.ned_m
        return unproject_deg(float(ned_m[0]) - n0, float(ned_m[1]) - e0, self.lat_deg,
                             self.lon_deg, self.projection)
