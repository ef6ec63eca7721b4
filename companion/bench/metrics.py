"""Flight metrics for the experiments: pure functions on recorded arrays.

Every function takes plain numpy arrays so the table, the tests and the figures compute the
same numbers from the same data. Clearance is ground truth: the distance from the vehicle's
body (its centre minus its radius) to the nearest cylinder surface, so 0 means contact.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def path_length_m(pos_ned_m: np.ndarray) -> float:
    """Length of a polyline of positions. pos_ned_m: (N, 3) or (N, 2)."""
    pos = np.asarray(pos_ned_m, dtype=float)
    if pos.ndim != 2 or pos.shape[0] < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(pos, axis=0), axis=1).sum())


def clearance_m(pos_ne_m: np.ndarray, cylinders: np.ndarray) -> np.ndarray:
    """Distance from each point to the nearest cylinder surface (negative inside).

    pos_ne_m: (N, 2) north/east; cylinders: (C, 3) [north_m, east_m, radius_m] -> (N,).
    With no cylinders every clearance is +inf.
    """
    pos = np.asarray(pos_ne_m, dtype=float).reshape(-1, 2)
    cyl = np.asarray(cylinders, dtype=float).reshape(-1, 3)
    if cyl.shape[0] == 0:
        return np.full(pos.shape[0], np.inf)
    # d: (N, C)
    d = np.linalg.norm(pos[:, None, :] - cyl[None, :, :2], axis=2) - cyl[None, :, 2]
    return d.min(axis=1)


def min_clearance_m(pos_ne_m: np.ndarray, cylinders: np.ndarray,
                    vehicle_radius_m: float = 0.0) -> float:
    """Smallest clearance of a body of vehicle_radius_m along a trajectory (<= 0: contact).

    pos_ne_m: (N, 2); cylinders: (C, 3).
    """
    c = clearance_m(pos_ne_m, cylinders)
    return float(c.min()) - vehicle_radius_m if c.size else math.inf


def rms_jerk_m_s3(vel_cmd_ned_m_s: np.ndarray, dt_s: float) -> float:
    """RMS norm of the jerk of a velocity signal sampled every dt_s seconds.

    The velocity's second finite difference divided by dt_s**2 is the jerk (m/s^3).
    vel_cmd_ned_m_s: (N, 3); fewer than three samples give 0.
    """
    if dt_s <= 0.0:
        raise ValueError(f"dt_s must be > 0, got {dt_s}")
    vel = np.asarray(vel_cmd_ned_m_s, dtype=float)
    if vel.ndim != 2 or vel.shape[0] < 3:
        return 0.0
    jerk = np.diff(vel, n=2, axis=0) / dt_s**2  # (N-2, 3)
    return float(np.sqrt(np.mean(np.sum(jerk**2, axis=1))))


def average_speed_m_s(path_m: float, flight_time_s: float) -> float:
    """Path length over flight time (the paper's AS); 0 for a zero-length flight."""
    return path_m / flight_time_s if flight_time_s > 0.0 else 0.0


class ProgressMonitor:
    """Declares a flight stuck when its best distance to the goal has not shrunk by at least
    progress_m during the last window_s seconds of sim time."""

    def __init__(self, window_s: float, progress_m: float) -> None:
        if window_s <= 0.0:
            raise ValueError(f"window_s must be > 0, got {window_s}")
        if progress_m <= 0.0:
            raise ValueError(f"progress_m must be > 0, got {progress_m}")
        self._window_s = window_s
        self._progress_m = progress_m
        self._best_m = math.inf
        self._best_time_s = 0.0

    def update(self, time_s: float, dist_to_goal_m: float) -> bool:
        """Feed one sample; True once no progress has been made for window_s."""
        if dist_to_goal_m < self._best_m - self._progress_m or not math.isfinite(self._best_m):
            self._best_m = dist_to_goal_m
            self._best_time_s = time_s
        return time_s - self._best_time_s >= self._window_s


def median_or_nan(values: Sequence[float]) -> float:
    """Median of the finite values, NaN when there are none."""
    arr = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    return float(np.median(arr)) if arr.size else math.nan


def mean_or_nan(values: Sequence[float]) -> float:
    """Mean of the finite values, NaN when there are none."""
    arr = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    return float(np.mean(arr)) if arr.size else math.nan
