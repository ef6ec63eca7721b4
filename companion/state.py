"""Latest vehicle state and how fresh each part of it is (monotonic seconds).

The link delivers typed events (``companion.link.events``); :class:`VehicleStateTracker`
keeps the newest of each kind with its timestamp, a short history of odometry so a scan can be
rotated with the yaw the vehicle had when the scan was taken, and answers "how old is it"
against an injected ``now_s``.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from companion.angles import wrap_angle_rad
from companion.link.events import (
    EkfStatus,
    GpsFix,
    Health,
    LandedStateChanged,
    LinkStatus,
    Odometry,
    VehicleStatus,
)


@dataclass(frozen=True)
class Pose:
    """Vehicle pose at a time: pos_ned_m (3,), yaw_rad (0 = north, clockwise positive)."""

    time_s: float
    pos_ned_m: np.ndarray
    yaw_rad: float


class VehicleStateTracker:
    """Newest odometry, status, landed state and health, with their arrival times."""

    def __init__(self, history_s: float = 2.0) -> None:
        if not (math.isfinite(history_s) and history_s > 0):
            raise ValueError(f"history_s must be a finite number > 0, got {history_s!r}")
        self._history_s = history_s
        self._odometry_history: deque[Odometry] = deque()
        self.odometry: Odometry | None = None
        self.status: VehicleStatus | None = None
        self.landed_state: str = "undefined"
        self.armable: bool | None = None
        self.ekf_pos_ok: bool | None = None
        self.gps_ok: bool | None = None
        self.gps_was_ok = False  # the GPS has been healthy once: its loss now counts
        self.gps_fix: GpsFix | None = None
        self.gps_had_fix = False  # a 3D fix once: losing it now counts
        self.link_connected = False
        self.link_changed_s: float | None = None
        self.status_time_s: float | None = None

    def update(self, event: object) -> bool:
        """Take one link event; True if it was a state event this tracker keeps."""
        if isinstance(event, Odometry):
            self._add_odometry(event)
        elif isinstance(event, VehicleStatus):
            self.status = event
            self.status_time_s = event.time_s
        elif isinstance(event, LandedStateChanged):
            self.landed_state = event.landed_state
        elif isinstance(event, Health):
            if event.armable is not None:
                self.armable = event.armable
            self.gps_ok = event.gps_ok
            self.gps_was_ok = self.gps_was_ok or event.gps_ok is True
        elif isinstance(event, GpsFix):
            self.gps_fix = event
            self.gps_had_fix = self.gps_had_fix or event.has_3d_fix
        elif isinstance(event, EkfStatus):
            self.ekf_pos_ok = event.position_ok
        elif isinstance(event, LinkStatus):
            self.link_connected = event.connected
            self.link_changed_s = event.time_s
        else:
            return False
        return True

    def _add_odometry(self, odom: Odometry) -> None:
        if self.odometry is not None and odom.time_s < self.odometry.time_s:
            # out-of-order sample: keep it for yaw lookups, never as "latest"
            times = [o.time_s for o in self._odometry_history]
            self._odometry_history.insert(bisect.bisect(times, odom.time_s), odom)
            return
        self.odometry = odom
        self._odometry_history.append(odom)
        while self._odometry_history and (
            odom.time_s - self._odometry_history[0].time_s > self._history_s
        ):
            self._odometry_history.popleft()

    def odometry_age_s(self, now_s: float) -> float:
        """Seconds since the newest odometry sample (inf before the first)."""
        return math.inf if self.odometry is None else max(0.0, now_s - self.odometry.time_s)

    def position_fault(self) -> str | None:
        """Why the autopilot's own position is not to be flown on, or None (fine, or never
        reported): GPS_RAW_INT below a 3D fix after it had one (the first sign); ArduPilot's
        EKF_STATUS_REPORT without an absolute horizontal position (or in constant-position
        mode) after the GPS was good; SYS_STATUS's GPS no longer healthy, or no longer
        present, after it was healthy. The odometry keeps coming on a GPS loss (dead
        reckoning; PX4's ODOMETRY stream has no validity check,
        src/modules/mavlink/streams/ODOMETRY.hpp), so its age alone does not show it."""
        if self.gps_had_fix and self.gps_fix is not None and not self.gps_fix.has_3d_fix:
            return "gps_no_fix"
        if self.ekf_pos_ok is False and (self.gps_was_ok or self.gps_had_fix):
            return "ekf_no_position"
        if self.gps_was_ok and self.gps_ok is not True:
            return "gps_lost"
        return None

    def heartbeat_age_s(self, now_s: float) -> float:
        return math.inf if self.status_time_s is None else max(0.0, now_s - self.status_time_s)

    def pose_at(self, time_s: float, max_gap_s: float = math.inf) -> Pose | None:
        """Pose at time_s: interpolated in the odometry history, its end sample up to
        max_gap_s past either end, None beyond (or before any odometry).

        The end sample as it is, not moved on with its velocity: a late odometry may mean a
        vehicle that flew on (a delayed link) or one that did not (SITL's clock stalling with
        its physics; PX4 SITL's odometry came up to 0.4 s behind the scans), and that cannot
        be told here. Beyond max_gap_s (the odometry timeout) the estimator has stopped
        reporting; a freeze repeats one sample while the vehicle flies on, and a scan placed
        by it would sit where the vehicle was then.
        """
        hist = self._odometry_history
        if not hist:
            return None
        end = hist[0] if time_s <= hist[0].time_s else (
            hist[-1] if time_s >= hist[-1].time_s else None)
        if end is not None:
            if abs(time_s - end.time_s) > max_gap_s:
                return None
            return Pose(end.time_s, np.array(end.pos_ned_m), end.yaw_rad)
        times = [o.time_s for o in hist]
        i = bisect.bisect_right(times, time_s)
        a, b = hist[i - 1], hist[i]
        w = (time_s - a.time_s) / (b.time_s - a.time_s) if b.time_s > a.time_s else 0.0
        yaw = wrap_angle_rad(a.yaw_rad + w * wrap_angle_rad(b.yaw_rad - a.yaw_rad))
        pos = (1 - w) * np.asarray(a.pos_ned_m) + w * np.asarray(b.pos_ned_m)
        return Pose(time_s, pos, yaw)

    @property
    def armed(self) -> bool:
        return self.status is not None and self.status.armed

    @property
    def in_offboard_mode(self) -> bool:
        return self.status is not None and self.status.in_offboard_mode

    @property
    def mode_name(self) -> str:
        return self.status.mode_name if self.status is not None else "UNKNOWN"

    def in_air(self, alt_threshold_m: float = 0.3) -> bool:
        """EXTENDED_SYS_STATE when the autopilot reports it, else armed and above a threshold."""
        if self.landed_state in ("in_air", "takeoff", "landing"):
            return True
        if self.landed_state == "on_ground":
            return False
        return (
            self.armed
            and self.odometry is not None
            and -float(self.odometry.pos_ned_m[2]) > alt_threshold_m
        )
