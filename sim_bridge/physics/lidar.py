"""A 2D 360-degree LiDAR: exact ray / vertical-cylinder intersection with occlusion.

Frames: beam bearings are in the body FRD frame, radians, 0 = vehicle forward, positive
clockwise (to the right), beam i at ``i * 2*pi / beams`` in [0, 2*pi). The vehicle yaw is NED
(0 = north, clockwise), so a beam points along ``bearing_ned = yaw + bearing_frd``, i.e. the
direction (north, east) = (cos, sin) of that angle.

Special ranges (the same convention as companion.perception.ObstacleScan):

- finite: the nearest hit (occlusion: only the first surface along the ray counts);
- ``np.inf``: nothing within ``range_max_m``;
- ``np.nan``: unknown, i.e. a dropout, or a return closer than ``range_min_m`` (a real
  sensor reports nothing it can trust below its minimum range).

Noise is added to true hits before the range limits are applied, so a noisy hit can fall
below ``range_min_m`` (-> nan) or beyond ``range_max_m`` (-> inf).
A sensor inside a cylinder (the vehicle has collided) is blind: every beam is ``np.nan``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LidarParams:
    """Sensor model: beam count, range limits, Gaussian range noise, per-beam dropout."""

    beams: int = 360
    range_min_m: float = 0.15
    range_max_m: float = 12.0
    noise_std_m: float = 0.0
    dropout_prob: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.beams, bool) or not isinstance(self.beams, int) or self.beams < 1:
            raise ValueError(f"beams must be an integer >= 1, got {self.beams!r}")
        if not (math.isfinite(self.range_min_m) and self.range_min_m >= 0.0):
            raise ValueError(f"range_min_m must be finite and >= 0, got {self.range_min_m}")
        if not (math.isfinite(self.range_max_m) and self.range_max_m > self.range_min_m):
            raise ValueError(
                f"range_max_m must be finite and > range_min_m, got {self.range_max_m}"
            )
        if not (math.isfinite(self.noise_std_m) and self.noise_std_m >= 0.0):
            raise ValueError(f"noise_std_m must be finite and >= 0, got {self.noise_std_m}")
        if not (0.0 <= self.dropout_prob <= 1.0):
            raise ValueError(f"dropout_prob must be in [0, 1], got {self.dropout_prob}")

    @property
    def bearings_frd_rad(self) -> np.ndarray:
        """(B,) beam bearings, body FRD, clockwise from forward, in [0, 2*pi)."""
        return np.arange(self.beams) * (2.0 * math.pi / self.beams)


@dataclass(frozen=True, eq=False)
class LidarScan:
    """One revolution: bearings_frd_rad (B,), ranges_m (B,) (finite | inf | nan, see module)."""

    bearings_frd_rad: np.ndarray
    ranges_m: np.ndarray
    range_min_m: float = LidarParams.range_min_m
    range_max_m: float = LidarParams.range_max_m

    def __post_init__(self) -> None:
        b = np.asarray(self.bearings_frd_rad, dtype=float)
        r = np.asarray(self.ranges_m, dtype=float)
        if b.ndim != 1 or b.shape != r.shape:
            raise ValueError(
                f"bearings_frd_rad and ranges_m must be equal-length 1-D, got {b.shape}, {r.shape}"
            )
        object.__setattr__(self, "bearings_frd_rad", b)
        object.__setattr__(self, "ranges_m", r)


def ray_ranges(
    cylinders: np.ndarray, pos_ne_m: np.ndarray, bearings_ned_rad: np.ndarray
) -> np.ndarray:
    """Exact distance along each ray to the nearest cylinder surface ahead (np.inf if none).

    cylinders: (N, 3) [north_m, east_m, radius_m]; pos_ne_m: (2,); bearings_ned_rad: (B,).
    Returns (B,). A ray from inside a cylinder reports its exit distance; cast_scan handles
    that case separately. Tangent rays (miss distance == radius) count as hits.
    """
    bearings = np.asarray(bearings_ned_rad, dtype=float)
    if len(cylinders) == 0:
        return np.full(bearings.shape, np.inf)
    d = np.stack([np.cos(bearings), np.sin(bearings)], axis=-1)  # (B, 2)
    m = cylinders[:, :2] - pos_ne_m  # (N, 2) sensor -> centre
    r2 = cylinders[:, 2] ** 2  # (N,)
    t_ca = d @ m.T  # (B, N) distance along the ray to the closest approach
    perp2 = (m * m).sum(axis=1) - t_ca**2  # (B, N) squared miss distance
    half = np.sqrt(np.maximum(r2 - perp2, 0.0))  # (B, N) half chord
    inside = (m * m).sum(axis=1) < r2  # (N,)
    t_hit = np.where(inside, t_ca + half, t_ca - half)  # (B, N) first crossing ahead
    valid = (perp2 <= r2) & (t_hit >= 0.0)
    return np.where(valid, t_hit, np.inf).min(axis=1)


def cast_scan(
    cylinders: np.ndarray,
    pos_ne_m: np.ndarray,
    yaw_rad: float,
    params: LidarParams,
    rng: np.random.Generator | None = None,
) -> LidarScan:
    """Cast one scan from a horizontal position and NED yaw; rng is needed for noise/dropout.

    cylinders: (N, 3) [north_m, east_m, radius_m]; pos_ne_m: (2,).
    """
    cyl = np.asarray(cylinders, dtype=float).reshape(-1, 3)
    pos = np.asarray(pos_ne_m, dtype=float)
    if pos.shape != (2,) or not np.isfinite(pos).all():
        raise ValueError(f"pos_ne_m must be 2 finite numbers, got {pos_ne_m!r}")
    if not math.isfinite(yaw_rad):
        raise ValueError(f"yaw_rad must be finite, got {yaw_rad}")
    if rng is None and (params.noise_std_m > 0.0 or params.dropout_prob > 0.0):
        raise ValueError("rng is required when noise_std_m or dropout_prob is non-zero")
    bearings = params.bearings_frd_rad  # (B,)
    # Cull trunks whose nearest surface is beyond range: they cannot be seen.
    centre_dist = np.linalg.norm(cyl[:, :2] - pos, axis=1)
    if (centre_dist < cyl[:, 2]).any():
        ranges = np.full(bearings.shape, np.nan)
        return LidarScan(bearings, ranges, params.range_min_m, params.range_max_m)
    near = cyl[centre_dist - cyl[:, 2] <= params.range_max_m]
    ranges = ray_ranges(near, pos, bearings + yaw_rad)
    hit = np.isfinite(ranges)
    if params.noise_std_m > 0.0:
        ranges[hit] += rng.normal(0.0, params.noise_std_m, int(hit.sum()))
    ranges[hit & (ranges > params.range_max_m)] = np.inf
    ranges[hit & (ranges < params.range_min_m)] = np.nan
    if params.dropout_prob > 0.0:
        ranges[rng.random(ranges.shape) < params.dropout_prob] = np.nan
    return LidarScan(bearings, ranges, params.range_min_m, params.range_max_m)
