"""A SITL's own simulated state, in the frame of the firmware's estimate.

The firmware's LOCAL_POSITION_NED is its EKF's estimate: on PX4 SITL (SIH) it strays
0.12-0.22 m (std) from where the simulated vehicle is (docs/vehicle-model.md), so a virtual
forest placed by it judges clearance to about that much, and casts the LiDAR from a place the
vehicle is not. Both SITLs also say where the vehicle really is, when asked:

- PX4: HIL_STATE_QUATERNION (its ``*_groundtruth`` topics): lat / lon degE7, alt mm AMSL,
  vx / vy / vz cm/s, attitude quaternion (w, x, y, z).
- ArduPilot: SIM_STATE (its physics): lat_int / lon_int degE7, alt m AMSL, vn / ve / vd m/s,
  yaw rad.

Projected about GPS_GLOBAL_ORIGIN (the EKF origin) as each firmware projects, the truth is in
the frame LOCAL_POSITION_NED reports in; the two differ by the estimate's error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.mavlink.geodesy import lat_lon_to_ne_m

TRUTH_MESSAGE = {  # MAV_AUTOPILOT -> (message id, name)
    mavlink.MAV_AUTOPILOT_PX4: (mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION,
                                "HIL_STATE_QUATERNION"),
    mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA: (mavlink.MAVLINK_MSG_ID_SIM_STATE, "SIM_STATE"),
}
PROJECTION = {mavlink.MAV_AUTOPILOT_PX4: "aeqd", mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA: "equirect"}


@dataclass(frozen=True)
class Origin:
    """The EKF origin from GPS_GLOBAL_ORIGIN: degrees and metres AMSL."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    @classmethod
    def from_msg(cls, msg: Any) -> Origin | None:
        """None for an origin that is not one (unset: zeros, or out of range)."""
        lat, lon, alt = msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1e3
        if (lat, lon) == (0.0, 0.0) or not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return None
        return cls(lat, lon, alt)


@dataclass(frozen=True)
class Pose:
    """Position (3,) m and velocity (3,) m/s in local NED, yaw rad (0 = north)."""

    pos_ned_m: np.ndarray
    vel_ned_m_s: np.ndarray
    yaw_rad: float


def truth_pose(msg: Any, origin: Origin, autopilot: int) -> Pose | None:
    """The true pose a HIL_STATE_QUATERNION / SIM_STATE gives, None if it is not finite."""
    kind = msg.get_type()
    if kind == "HIL_STATE_QUATERNION":
        lat, lon, alt = msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1e3
        vel = np.array([msg.vx, msg.vy, msg.vz], dtype=float) / 100.0
        w, x, y, z = msg.attitude_quaternion
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    elif kind == "SIM_STATE":
        lat, lon, alt = msg.lat_int / 1e7, msg.lon_int / 1e7, float(msg.alt)
        vel = np.array([msg.vn, msg.ve, msg.vd], dtype=float)
        yaw = float(msg.yaw)
    else:
        return None
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0) or (lat, lon) == (0.0, 0.0):
        return None
    north, east = lat_lon_to_ne_m(lat, lon, origin.lat_deg, origin.lon_deg,
                                  PROJECTION[autopilot])
    pos = np.array([north, east, origin.alt_m - alt])
    if not (np.isfinite(pos).all() and np.isfinite(vel).all() and math.isfinite(yaw)):
        return None
    return Pose(pos, vel, yaw)
