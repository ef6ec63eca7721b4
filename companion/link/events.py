"""Typed, validated, frozen events the link turns MAVLink messages into.

Every event carries ``time_s``: ``time.monotonic()`` seconds on this computer (autopilot
``time_boot_ms`` is converted in ``companion.link.timesync``). Constructors validate their
fields and raise ValueError naming the field, so a malformed message is rejected and counted
by the link instead of reaching the planner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Union

import numpy as np

from companion.angles import wrap_angle_rad

if TYPE_CHECKING:
    from companion.perception import ObstacleScan

POS_LIMIT_M = 1.0e5        # local NED positions beyond 100 km are garbage, not a flight
VEL_LIMIT_M_S = 200.0      # faster than any multicopter: garbage
EKF_CONST_POS_MODE = 128   # MAVLink EKF_STATUS_FLAGS: no aiding, the position is held constant

AutopilotKind = Literal["px4", "ardupilot", "other"]
LandedState = Literal["undefined", "on_ground", "in_air", "takeoff", "landing"]


def _vector3(name: str, value: object, limit: float) -> np.ndarray:
    """A read-only (3,) float64 copy of value, or ValueError naming the field."""
    arr = np.array(value, dtype=np.float64).reshape(-1)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have 3 components, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    if np.any(np.abs(arr) > limit):
        raise ValueError(f"{name} must be within +-{limit:g}, got {arr.tolist()}")
    arr.flags.writeable = False
    return arr


def _check_time(time_s: float) -> None:
    if not math.isfinite(time_s):
        raise ValueError(f"time_s must be finite, got {time_s}")


@dataclass(frozen=True, eq=False)
class Odometry:
    """Vehicle position, velocity and heading in local NED.

    pos_ned_m: (3,) metres; vel_ned_m_s: (3,) m/s; yaw_rad: 0 = north, positive clockwise,
    wrapped to [-pi, pi); source: the MAVLink message(s) it came from.
    """

    time_s: float
    pos_ned_m: np.ndarray
    vel_ned_m_s: np.ndarray
    yaw_rad: float
    source: Literal["local_position_ned", "odometry"]

    def __post_init__(self) -> None:
        _check_time(self.time_s)
        object.__setattr__(self, "pos_ned_m", _vector3("pos_ned_m", self.pos_ned_m, POS_LIMIT_M))
        object.__setattr__(
            self, "vel_ned_m_s", _vector3("vel_ned_m_s", self.vel_ned_m_s, VEL_LIMIT_M_S)
        )
        if not math.isfinite(self.yaw_rad):
            raise ValueError(f"yaw_rad must be finite, got {self.yaw_rad}")
        object.__setattr__(self, "yaw_rad", wrap_angle_rad(float(self.yaw_rad)))
        if self.source not in ("local_position_ned", "odometry"):
            raise ValueError(f"source must be local_position_ned or odometry, got {self.source!r}")


@dataclass(frozen=True)
class VehicleStatus:
    """What the autopilot's HEARTBEAT says: who it is, armed, which mode.

    custom_mode is the raw HEARTBEAT field; mode_name its decoded name ("OFFBOARD",
    "AUTO.LOITER", "GUIDED", ...; "UNKNOWN(n)" when not in the table); in_offboard_mode is
    True in PX4 OFFBOARD or ArduPilot GUIDED, the modes in which we may command velocity.
    """

    time_s: float
    sysid: int
    compid: int
    autopilot: AutopilotKind
    vehicle_type: int
    armed: bool
    base_mode: int
    custom_mode: int
    mode_name: str
    in_offboard_mode: bool
    system_status: int

    def __post_init__(self) -> None:
        _check_time(self.time_s)
        if not 1 <= self.sysid <= 255:
            raise ValueError(f"sysid must be in [1, 255], got {self.sysid}")


@dataclass(frozen=True)
class LandedStateChanged:
    """EXTENDED_SYS_STATE landed_state, decoded."""

    time_s: float
    landed_state: LandedState

    def __post_init__(self) -> None:
        _check_time(self.time_s)


@dataclass(frozen=True)
class Health:
    """SYS_STATUS digest. armable: the pre-arm check bit (None when the autopilot does not
    report it); battery_remaining_pct: None when unknown; gps_ok: the GPS health bit while the
    GPS is marked present, None while it is not (ArduPilot clears present as well once its
    GPS driver has timed out, libraries/GCS_MAVLink/GCS_Common.cpp
    update_sensor_status_flags)."""

    time_s: float
    armable: bool | None
    battery_voltage_v: float | None
    battery_remaining_pct: int | None
    gps_ok: bool | None = None

    def __post_init__(self) -> None:
        _check_time(self.time_s)


@dataclass(frozen=True)
class EkfStatus:
    """ArduPilot EKF_STATUS_REPORT digest: has the EKF an absolute horizontal position.

    EKF3 (libraries/AP_NavEKF3, updateFilterStatus: horiz_pos_abs = doingNormalGpsNav) clears
    horiz_pos_abs once no position has been fused for its timeout (the GPS lost) and sets
    const_pos_mode when it has no aiding at all; either way the position is dead reckoned.
    """

    time_s: float
    pos_horiz_abs: bool
    flags: int

    def __post_init__(self) -> None:
        _check_time(self.time_s)

    @property
    def position_ok(self) -> bool:
        """An absolute horizontal position, and not the no-aiding constant-position mode."""
        return self.pos_horiz_abs and not self.flags & EKF_CONST_POS_MODE


@dataclass(frozen=True)
class GpsFix:
    """GPS_RAW_INT digest: the fix type (GPS_FIX_TYPE: 0-1 none, 2 2D, 3 3D and better).
    The first sign of a GPS loss: ArduCopter SITL with SIM_GPS1_ENABLE 0 reported fix 1
    0.5 s after, while SYS_STATUS kept its GPS bits healthy and the EKF its absolute
    position for 7.2 s (measured, docs/faults.md row 10)."""

    time_s: float
    fix_type: int

    def __post_init__(self) -> None:
        _check_time(self.time_s)

    @property
    def has_3d_fix(self) -> bool:
        return self.fix_type >= 3


@dataclass(frozen=True)
class HomePosition:
    """HOME_POSITION: home altitude above mean sea level, home in local NED, and its
    latitude / longitude in degrees (None when not given)."""

    time_s: float
    alt_amsl_m: float
    pos_ned_m: np.ndarray
    lat_deg: float | None = None
    lon_deg: float | None = None

    def __post_init__(self) -> None:
        _check_time(self.time_s)
        if not math.isfinite(self.alt_amsl_m) or abs(self.alt_amsl_m) > 20000.0:
            raise ValueError(f"alt_amsl_m must be finite within +-20000, got {self.alt_amsl_m}")
        object.__setattr__(self, "pos_ned_m", _vector3("pos_ned_m", self.pos_ned_m, POS_LIMIT_M))
        if self.lat_deg is not None and not (math.isfinite(self.lat_deg)
                                             and -90.0 <= self.lat_deg <= 90.0):
            raise ValueError(f"lat_deg must be in [-90, 90], got {self.lat_deg}")
        if self.lon_deg is not None and not (math.isfinite(self.lon_deg)
                                             and -180.0 <= self.lon_deg <= 180.0):
            raise ValueError(f"lon_deg must be in [-180, 180], got {self.lon_deg}")


@dataclass(frozen=True)
class CommandAck:
    """COMMAND_ACK addressed to us: command id and MAV_RESULT, with their names."""

    time_s: float
    command: int
    command_name: str
    result: int
    result_name: str
    progress: int

    def __post_init__(self) -> None:
        _check_time(self.time_s)


@dataclass(frozen=True)
class ParamValue:
    """PARAM_VALUE from the autopilot: one of its parameters (answer to a read or a set);
    param_type is MAV_PARAM_TYPE (PX4 sends integers bytewise in value: only REAL32 is a
    number as it stands)."""

    time_s: float
    name: str
    value: float
    param_type: int

    def __post_init__(self) -> None:
        _check_time(self.time_s)
        if not self.name:
            raise ValueError("param name is empty")
        if not math.isfinite(self.value):
            raise ValueError(f"param {self.name} value must be finite, got {self.value}")


@dataclass(frozen=True)
class StatusText:
    """STATUSTEXT from the autopilot (pre-arm messages, failsafes)."""

    time_s: float
    severity: int
    text: str


@dataclass(frozen=True)
class MissionCurrent:
    """MISSION_CURRENT: the autopilot's current item and mission size as it announces them
    (PX4: ``total`` = items, 65535 when empty, and ``mission_id`` = the mission's CRC32, new
    on every upload; ArduPilot: ``total`` = items without home, no ``mission_id`` (None))."""

    time_s: float
    seq: int
    total: int
    mission_id: int | None = None


@dataclass(frozen=True)
class MissionCount:
    """MISSION_COUNT addressed to us: the answer to our MISSION_REQUEST_LIST."""

    time_s: float
    count: int
    mission_type: int = 0


@dataclass(frozen=True)
class MissionItem:
    """MISSION_ITEM_INT addressed to us: one item of the mission we download (x, y: degrees
    x 1e7 in the global frames, z: metres)."""

    time_s: float
    seq: int
    frame: int
    command: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float
    mission_type: int = 0


@dataclass(frozen=True)
class MissionAck:
    """MISSION_ACK addressed to us (MAV_MISSION_RESULT ``result``, with its name)."""

    time_s: float
    result: int
    result_name: str
    mission_type: int = 0


@dataclass(frozen=True)
class LinkStatus:
    """The link went down (no autopilot HEARTBEAT for the timeout, or the port failed) or
    came back (first HEARTBEAT after that)."""

    time_s: float
    connected: bool
    reason: str


# ObstacleScan (companion.perception) is named as a string so the link imports perception
# only where it decodes a scan.
Event = Union[
    Odometry,
    VehicleStatus,
    LandedStateChanged,
    Health,
    EkfStatus,
    GpsFix,
    HomePosition,
    CommandAck,
    StatusText,
    MissionCurrent,
    MissionCount,
    MissionItem,
    MissionAck,
    LinkStatus,
    "ObstacleScan",
]
