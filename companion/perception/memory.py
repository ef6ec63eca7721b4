"""A short memory of recently seen obstacle points (north, east) in local NED.

Obstacles that leave the field of view (a narrow sensor, dropouts, the trunk behind the
vehicle while it turns) must still be avoided for a while. Points are kept for ``memory_s``
on a voxel grid (one point per cell, the newest wins and refreshes the cell's time), at most
``max_points`` of them (the newest kept). Where a newer scan sees through a remembered point
(its ray passes within ``voxel_m / 2`` of the point and ends a margin beyond it), the point is
forgotten at once: the newest scan wins over memory in the sensor's view.
"""

from __future__ import annotations

import math

import numpy as np

from companion.angles import wrap_angle_rad

_KEY_OFFSET = 2**31


def _check_positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value}")


def _voxel_keys(points_ne_m: np.ndarray, voxel_m: float) -> np.ndarray:
    """(P,) int64 key of each point's grid cell."""
    cells = np.floor(points_ne_m / voxel_m).astype(np.int64) + _KEY_OFFSET  # (P, 2)
    return (cells[:, 0] << 32) | cells[:, 1]


class PointMemory:
    """Recent obstacle points with the time each was last seen."""

    def __init__(self, memory_s: float, max_points: int, voxel_m: float) -> None:
        _check_positive("memory_s", memory_s)
        _check_positive("voxel_m", voxel_m)
        if isinstance(max_points, bool) or not isinstance(max_points, int) or max_points < 1:
            raise ValueError(f"max_points must be an integer >= 1, got {max_points!r}")
        self._memory_s = float(memory_s)
        self._max_points = max_points
        self._voxel_m = float(voxel_m)
        self._points_ne_m = np.empty((0, 2))  # (M, 2), newest first
        self._times_s = np.empty(0)  # (M,)

    def __len__(self) -> int:
        return self._points_ne_m.shape[0]

    def add(self, points_ne_m: np.ndarray, time_s: float) -> None:
        """Remember points (P, 2) seen at time_s; forget what is older than memory_s."""
        pts = np.asarray(points_ne_m, dtype=np.float64).reshape(-1, 2)
        if not math.isfinite(time_s):
            raise ValueError(f"time_s must be finite, got {time_s}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("points_ne_m must all be finite")
        keep = self._times_s >= time_s - self._memory_s
        all_pts = np.concatenate([pts, self._points_ne_m[keep]])  # newest first
        all_times = np.concatenate([np.full(pts.shape[0], float(time_s)), self._times_s[keep]])
        _, first = np.unique(_voxel_keys(all_pts, self._voxel_m), return_index=True)
        first = np.sort(first)[: self._max_points]  # newest per cell, newest cells first
        self._points_ne_m = all_pts[first]
        self._times_s = all_times[first]

    def forget_seen_through(
        self,
        origin_ne_m: np.ndarray,
        bearings_ned_rad: np.ndarray,
        ranges_m: np.ndarray,
        margin_m: float,
        range_max_m: float = math.inf,
    ) -> int:
        """Forget points that a scan from origin_ne_m (2,) saw through; returns how many.

        bearings_ned_rad, ranges_m: (N,) the scan's beams (from north, clockwise); nan beams
        clear nothing, inf beams (no return) clear up to range_max_m only: the sensor says
        nothing about what lies beyond its range. A point is seen through when a beam passes
        within voxel_m / 2 of it and ends more than margin_m beyond it (a negative margin_m:
        less than -margin_m short of it).
        """
        valid = ~np.isnan(ranges_m)
        if len(self) == 0 or not np.any(valid):
            return 0
        beam_b = wrap_angle_rad(np.asarray(bearings_ned_rad, dtype=np.float64)[valid])  # (V,)
        ranges = np.asarray(ranges_m, dtype=np.float64)[valid]
        beam_r = np.minimum(ranges, range_max_m)  # (V,)
        # a beam with no return hit no surface: it forgets nothing behind its range
        beam_m = np.where(np.isinf(ranges), max(margin_m, 0.0), margin_m)  # (V,)
        order = np.argsort(beam_b)
        beam_b, beam_r, beam_m = beam_b[order], beam_r[order], beam_m[order]
        rel = self._points_ne_m - np.asarray(origin_ne_m, dtype=np.float64)  # (M, 2)
        pt_r = np.hypot(rel[:, 0], rel[:, 1])  # (M,)
        pt_b = np.arctan2(rel[:, 1], rel[:, 0])  # (M,)
        idx = np.searchsorted(beam_b, pt_b)  # (M,) neighbours idx-1, idx (wrapping)
        seen = np.zeros(len(self), dtype=bool)
        for nb in (idx - 1, idx):
            nb = nb % beam_b.shape[0]
            d_b = wrap_angle_rad(pt_b - beam_b[nb])
            lateral = pt_r * np.abs(np.sin(d_b))
            seen |= (
                (np.abs(d_b) < 0.5 * np.pi)
                & (lateral <= 0.5 * self._voxel_m)
                & (beam_r[nb] > pt_r + beam_m[nb])
            )
        self._points_ne_m = self._points_ne_m[~seen]
        self._times_s = self._times_s[~seen]
        return int(seen.sum())

    def points(self, now_s: float) -> np.ndarray:
        """(Q, 2) remembered points seen within memory_s before now_s, newest first."""
        keep = self._times_s >= now_s - self._memory_s
        return self._points_ne_m[keep]

    def clear(self) -> None:
        """Forget everything (e.g. after a position reset)."""
        self._points_ne_m = np.empty((0, 2))
        self._times_s = np.empty(0)
