"""ObstacleScan -> obstacle points (north, east) in local NED, with an optional shadow.

A 2D scan sees only the near face of each trunk, so a distance field built from the hits
alone is a thin shell that a fast sample can step across between two time steps (DESIGN.md
section 2). The shadow adds points behind every hit along its ray, so the field treats the
first ``shadow_depth_m`` behind each visible face as solid.
"""

from __future__ import annotations

import math

import numpy as np

from companion.perception.scan import FRAME_BODY_FRD, ObstacleScan


def _check_pose(pos_ned_m: np.ndarray, yaw_rad: float) -> np.ndarray:
    pos = np.asarray(pos_ned_m, dtype=np.float64)
    if pos.shape != (3,) or not np.all(np.isfinite(pos)):
        raise ValueError(f"pos_ned_m must be a finite (3,) array, got {pos_ned_m!r}")
    if not math.isfinite(yaw_rad):
        raise ValueError(f"yaw_rad must be finite, got {yaw_rad}")
    return pos


def scan_bearings_ned_rad(scan: ObstacleScan, yaw_rad: float) -> np.ndarray:
    """(N,) beam bearings from north, clockwise: body FRD bearings rotate by the yaw."""
    if scan.frame == FRAME_BODY_FRD:
        return scan.bearings_rad + yaw_rad
    return scan.bearings_rad


def scan_to_points_ne(
    scan: ObstacleScan,
    pos_ned_m: np.ndarray,
    yaw_rad: float,
    shadow_depth_m: float = 0.0,
    shadow_spacing_m: float = 0.1,
) -> np.ndarray:
    """(P, 2) north/east points of the scan's hits, plus shadow points behind each hit.

    pos_ned_m: (3,) vehicle position and yaw_rad its yaw at the scan's time. Each hit gets
    ``floor(shadow_depth_m / shadow_spacing_m)`` extra points at ``range + k * spacing``.
    Beams without a hit (inf, nan) give no points.
    """
    pos = _check_pose(pos_ned_m, yaw_rad)
    if not (math.isfinite(shadow_depth_m) and shadow_depth_m >= 0.0):
        raise ValueError(f"shadow_depth_m must be finite and >= 0, got {shadow_depth_m}")
    if not (math.isfinite(shadow_spacing_m) and shadow_spacing_m > 0.0):
        raise ValueError(f"shadow_spacing_m must be finite and > 0, got {shadow_spacing_m}")
    hit = scan.hits
    bearings = scan_bearings_ned_rad(scan, yaw_rad)[hit]  # (H,)
    n_shadow = math.floor(shadow_depth_m / shadow_spacing_m + 1e-9)
    depths = shadow_spacing_m * np.arange(n_shadow + 1)  # (S+1,)
    ranges = (scan.ranges_m[hit][:, None] + depths[None, :]).ravel()  # (H*(S+1),)
    bearings = np.repeat(bearings, n_shadow + 1)
    points = np.empty((ranges.shape[0], 2))
    points[:, 0] = pos[0] + ranges * np.cos(bearings)
    points[:, 1] = pos[1] + ranges * np.sin(bearings)
    return points
