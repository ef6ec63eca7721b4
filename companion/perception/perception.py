"""Perception: scans + vehicle pose -> remembered obstacle points -> the planner's field.

One object per vehicle, fed by the daemon's message pump (or in-process by the experiments)
so the planner sees exactly what the daemon sees:
``add_scan(scan, pos_ned_m, yaw_rad)`` then ``field(center_ne_m, now_s)``.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from companion.config.fields import bounded, check_fields
from companion.perception.memory import PointMemory
from companion.perception.points import scan_bearings_ned_rad, scan_to_points_ne
from companion.perception.scan import ObstacleScan, ScanRejected
from companion.planner import ObstacleDistance, ScanDistanceField

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PerceptionParams:
    """Memory, shadow and distance-field grid settings (ranges and meanings in the fields)."""

    memory_s: float = bounded(
        30.0, lo=0.0, hi=600.0, lo_open=True,
        doc="how long a point is kept after it was last seen (30 s: a trunk that left the view "
        "still closes the pocket the vehicle backed out of)",
    )
    max_points: int = bounded(
        20000, lo=1, hi=10_000_000, doc="cap on remembered points (newest kept)"
    )
    grid_resolution_m: float = bounded(
        0.1, lo=0.01, hi=5.0,
        doc="distance-field grid step; also the memory voxel and the shadow point spacing",
    )
    grid_half_size_m: float = bounded(
        15.0, lo=0.0, hi=500.0, lo_open=True,
        doc="the field covers center +- this (sensor range plus the planner's reach)",
    )
    shadow_depth_m: float = bounded(
        0.6, lo=0.0, hi=10.0, doc="depth behind each hit treated as solid (0 = off)"
    )
    see_through_margin_m: float = bounded(
        -0.3, lo=-1.0, hi=10.0,
        doc="a newer beam must end this far beyond a remembered point to forget it; negative: "
        "it also forgets points up to that far behind where it ends, older copies of the "
        "surface it sees now that the position estimate's drift has moved (docs/results.md, "
        "issue 10 fourth round); keep it above -shadow_depth_m",
    )

    def __post_init__(self) -> None:
        check_fields(self)
        if self.grid_resolution_m >= self.grid_half_size_m:
            raise ValueError(
                f"grid_resolution_m ({self.grid_resolution_m}) must be < grid_half_size_m "
                f"({self.grid_half_size_m})"
            )


def _finite_pose(pos_ned_m: object, yaw_rad: object) -> tuple[np.ndarray, float] | None:
    """(pos (3,), yaw) as floats if both are finite numbers of the right shape, else None."""
    try:
        pos = np.asarray(pos_ned_m, dtype=np.float64)
        yaw = float(yaw_rad)
    except (TypeError, ValueError):
        return None
    if pos.shape != (3,) or not np.all(np.isfinite(pos)) or not math.isfinite(yaw):
        return None
    return pos, yaw


def min_clearance_raw(scan: ObstacleScan) -> float:
    """Nearest finite hit of a raw scan in metres: inf if no beam hit, nan if all unknown.

    For the supervisor's minimum-clearance guard, which must not trust the planner or memory.
    """
    ranges = scan.ranges_m
    hits = np.isfinite(ranges)
    if hits.any():
        return float(ranges[hits].min())
    if np.isnan(ranges).all():
        return math.nan
    return math.inf


class Perception:
    """Turns scans taken at known poses into the obstacle field the planner reads."""

    def __init__(self, params: PerceptionParams | None = None) -> None:
        self.params = params if params is not None else PerceptionParams()
        self._memory = PointMemory(
            self.params.memory_s, self.params.max_points, self.params.grid_resolution_m
        )
        self._latest: ObstacleScan | None = None
        self._rejected: Counter[str] = Counter()

    @property
    def latest_scan(self) -> ObstacleScan | None:
        """The last scan accepted by add_scan (None before the first)."""
        return self._latest

    @property
    def rejected_counts(self) -> dict[str, int]:
        """Rejected scans so far, by reason (a copy)."""
        return dict(self._rejected)

    @property
    def point_count(self) -> int:
        """Points currently remembered (before the age filter of field())."""
        return len(self._memory)

    def note_rejected(self, error: ScanRejected) -> None:
        """Count (and log) a scan message the decoder rejected, so counters live in one place."""
        self._rejected[error.reason] += 1
        log.warning(
            "scan rejected reason=%s count=%d: %s",
            error.reason,
            self._rejected[error.reason],
            error,
        )

    def add_scan(self, scan: ObstacleScan, pos_ned_m: np.ndarray, yaw_rad: float) -> bool:
        """Add a scan taken at pose (pos_ned_m (3,), yaw_rad); False (counted) if rejected.

        A scan older than the latest accepted one is rejected ("out_of_order"), as are a
        non-finite pose ("pose") and anything that is not an ObstacleScan ("not_a_scan").
        """
        if not isinstance(scan, ObstacleScan):
            self.note_rejected(ScanRejected("not_a_scan", f"expected ObstacleScan, got {scan!r}"))
            return False
        pose = _finite_pose(pos_ned_m, yaw_rad)
        if pose is None:
            self.note_rejected(ScanRejected("pose", f"pose not finite: {pos_ned_m!r}, {yaw_rad!r}"))
            return False
        if self._latest is not None and scan.time_s < self._latest.time_s:
            self.note_rejected(
                ScanRejected(
                    "out_of_order", f"scan time {scan.time_s} < latest {self._latest.time_s}"
                )
            )
            return False
        pos, yaw = pose
        self._memory.forget_seen_through(
            pos[:2],
            scan_bearings_ned_rad(scan, yaw),
            scan.ranges_m,
            self.params.see_through_margin_m,
            scan.range_max_m,
        )
        points = scan_to_points_ne(
            scan, pos, yaw, self.params.shadow_depth_m, self.params.grid_resolution_m
        )
        self._memory.add(points, scan.time_s)
        self._latest = scan
        return True

    def points(self, now_s: float) -> np.ndarray:
        """(Q, 2) obstacle points the field is built from (remembered within memory_s)."""
        return self._memory.points(now_s)

    def field(self, center_ne_m: np.ndarray, now_s: float) -> ObstacleDistance:
        """The distance field around center_ne_m (2,) from the points remembered at now_s."""
        return ScanDistanceField.from_points(
            self._memory.points(now_s),
            np.asarray(center_ne_m, dtype=np.float64),
            half_width_m=self.params.grid_half_size_m,
            resolution_m=self.params.grid_resolution_m,
        )

    def min_clearance_raw(self, scan: ObstacleScan | None = None) -> float:
        """min_clearance_raw of scan, or of the latest accepted scan (nan if none yet)."""
        target = scan if scan is not None else self._latest
        return math.nan if target is None else min_clearance_raw(target)

    def reset(self) -> None:
        """Forget all points and the latest scan (counters are kept)."""
        self._memory.clear()
        self._latest = None
