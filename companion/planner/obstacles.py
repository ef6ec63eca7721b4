"""Obstacle distances for the cost: exact cylinders, or a grid field built from sensed points.

Both measure the horizontal (north, east) distance in metres from a point to the nearest
obstacle surface; the down component of a query is ignored (trunks are infinite vertical
cylinders), so its gradient's down component is always 0.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from companion.errors import PlannerError
from companion.planner.grids import bilinear_coefficients, point_distance_grid

FAR_DISTANCE_M = 1000.0  # distance reported when nothing was sensed


@runtime_checkable
class ObstacleDistance(Protocol):
    """pts: (..., 3) NED metres -> distance (...) in metres; gradient (..., 3), down = 0."""

    def distance(self, pts_ned_m: np.ndarray) -> np.ndarray: ...

    def distance_and_gradient(self, pts_ned_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


def distance_ne(obstacles: ObstacleDistance, north_m: np.ndarray, east_m: np.ndarray) -> np.ndarray:
    """Distance at north/east positions (two arrays that broadcast together), (...).

    Cheaper than building (..., 3) points when one coordinate is shared (the numeric gradient
    moves one axis at a time); uses the model's own ``distance_ne`` when it has one.
    """
    own = getattr(obstacles, "distance_ne", None)
    if own is not None:
        return own(north_m, east_m)
    north, east = np.broadcast_arrays(north_m, east_m)
    return obstacles.distance(np.stack([north, east, np.zeros_like(north)], axis=-1))


def _check_points(pts_ned_m: np.ndarray) -> np.ndarray:
    pts = np.asarray(pts_ned_m)
    if pts.ndim < 1 or pts.shape[-1] != 3:
        raise PlannerError(f"pts_ned_m must have shape (..., 3), got {pts.shape}")
    return pts


class CylinderDistance:
    """Exact distance to vertical cylinders (N, 3) [north_m, east_m, radius_m] (negative inside)."""

    def __init__(self, cylinders: np.ndarray) -> None:
        cyl = np.asarray(cylinders, dtype=float)
        if cyl.size == 0:
            cyl = np.zeros((0, 3))
        elif cyl.ndim != 2 or cyl.shape[1] != 3:
            raise PlannerError(f"cylinders must have shape (N, 3), got {cyl.shape}")
        if not np.all(np.isfinite(cyl)) or np.any(cyl[:, 2] < 0):
            raise PlannerError("cylinders must be finite with radius_m >= 0")
        self.cylinders = cyl

    def _nearest(
        self, north_m: np.ndarray, east_m: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Surface distance and north/east offset from the nearest cylinder, flat (P,)."""
        north, east = np.broadcast_arrays(north_m, east_m)
        dn = north.reshape(-1, 1) - self.cylinders[None, :, 0]  # (P, N)
        de = east.reshape(-1, 1) - self.cylinders[None, :, 1]
        centre = np.sqrt(dn * dn + de * de)
        surface = centre - self.cylinders[None, :, 2]
        nearest = np.argmin(surface, axis=1)
        rows = np.arange(len(surface))
        return surface[rows, nearest], dn[rows, nearest], de[rows, nearest]

    def distance(self, pts_ned_m: np.ndarray) -> np.ndarray:
        pts = _check_points(pts_ned_m)
        return self.distance_ne(pts[..., 0], pts[..., 1])

    def distance_ne(self, north_m: np.ndarray, east_m: np.ndarray) -> np.ndarray:
        """Distance at north/east positions given as two arrays that broadcast together."""
        shape = np.broadcast_shapes(np.shape(north_m), np.shape(east_m))
        if len(self.cylinders) == 0:
            return np.full(shape, FAR_DISTANCE_M)
        return self._nearest(north_m, east_m)[0].reshape(shape)

    def distance_and_gradient(self, pts_ned_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pts = _check_points(pts_ned_m)
        if len(self.cylinders) == 0:
            return np.full(pts.shape[:-1], FAR_DISTANCE_M), np.zeros(pts.shape)
        d, dn, de = self._nearest(pts[..., 0], pts[..., 1])
        norm = np.maximum(np.hypot(dn, de), 1e-12)
        grad = np.stack([dn / norm, de / norm, np.zeros_like(dn)], axis=-1)
        return d.reshape(pts.shape[:-1]), grad.reshape(pts.shape)


class ScanDistanceField:
    """Distance to sensed 2D points on a square grid, bilinearly interpolated.

    Node (i, j) sits at ``origin + (i, j) * resolution``; its value is the exact distance to
    the sensed point in the occupied cell nearest the node (``grids.point_distance_grid``). Each
    cell stores its bilinear coefficients (float32, (cells, 4); the grid is edge-padded by one
    node so the last row and column have cells too) so a lookup is one flat-index gather
    (``np.take``, far faster than fancy indexing) and a few multiply-adds; the gradient is
    that of the interpolant. A query outside the grid is clamped to the border and the
    distance from the border is added (continuous, never smaller than the clamped value,
    which is what "nothing sensed out there" means). With no points every value is
    ``FAR_DISTANCE_M``.
    """

    def __init__(self, values_m: np.ndarray, origin_ne_m: np.ndarray, resolution_m: float) -> None:
        values = np.ascontiguousarray(values_m, dtype=np.float32)  # (nx, ny)
        if values.ndim != 2 or min(values.shape) < 2:
            raise PlannerError(f"values_m must be a 2D grid of at least 2 x 2, got {values.shape}")
        self.values_m = values
        self.origin_ne_m = np.asarray(origin_ne_m, dtype=float).reshape(2)
        self.resolution_m = float(resolution_m)
        self._shape = values.shape  # (nx, ny)
        self._coef = bilinear_coefficients(values)  # (nx*ny, 4) float32
        self._inv_res = 1.0 / self.resolution_m
        # built once: the kernels ask for it ~10 times a planner step
        self._kernel_grid = (self._coef, np.array(self._shape, dtype=np.int64),
                             np.array([*self.origin_ne_m, self._inv_res, self.resolution_m]))

    @classmethod
    def from_points(
        cls,
        points_ne_m: np.ndarray,
        center_ne_m: np.ndarray,
        half_width_m: float = 15.0,
        resolution_m: float = 0.1,
    ) -> ScanDistanceField:
        """Grid of side 2 * half_width_m centred on the vehicle.

        The default 15 m covers the 12 m sensor range plus a margin; farther queries get the
        border value plus their distance to the border. points_ne_m: (P, 2) north/east of
        sensed hits (P may be 0); points outside the grid (farther than half_width_m from the
        centre) and non-finite ones are dropped.
        """
        pts = np.asarray(points_ne_m, dtype=float)
        if pts.size == 0:
            pts = np.zeros((0, 2))
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise PlannerError(f"points_ne_m must have shape (P, 2), got {pts.shape}")
        center = np.asarray(center_ne_m, dtype=float)
        if center.shape != (2,) or not np.all(np.isfinite(center)):
            raise PlannerError(f"center_ne_m must be 2 finite numbers, got {center_ne_m!r}")
        if not (np.isfinite(half_width_m) and half_width_m > 0):
            raise PlannerError(f"half_width_m must be > 0, got {half_width_m!r}")
        if not (np.isfinite(resolution_m) and 0 < resolution_m < half_width_m):
            raise PlannerError(f"resolution_m must be in (0, half_width_m), got {resolution_m!r}")
        n = int(np.ceil(2 * half_width_m / resolution_m)) + 1
        origin = center - half_width_m
        values = point_distance_grid((pts - origin) / resolution_m, n)  # (n, n) grid units
        if len(pts) == 0 or not np.isfinite(values[0, 0]):  # no point inside the grid
            return cls(np.full((n, n), FAR_DISTANCE_M), origin, resolution_m)
        values *= np.float32(resolution_m)  # at most the grid diagonal, far below FAR_DISTANCE_M
        return cls(values, origin, resolution_m)

    def kernel_grid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The grid as the compiled kernels read it: coefficients (nx*ny, 4) float32, shape
        (nx, ny), and (origin north, origin east, 1 / resolution, resolution) in m; the same
        arrays every call, which the kernels only read."""
        return self._kernel_grid

    def _locate(self, north_m: np.ndarray, east_m: np.ndarray):
        """Bilinear coefficients (..., 4) of each point's cell, its in-cell fractions (fn, fe)
        and how far (grid units) the clamp to the grid moved it north and east (each None when
        that coordinate is inside everywhere, the usual case). north_m and east_m broadcast
        together; the fractions keep their own shapes."""
        nx, ny = self._shape
        gn, on = _clamp((north_m - self.origin_ne_m[0]) * self._inv_res, nx - 1)
        ge, oe = _clamp((east_m - self.origin_ne_m[1]) * self._inv_res, ny - 1)
        i = gn.astype(np.int32)
        j = ge.astype(np.int32)
        gn -= i
        ge -= j
        i *= ny
        coef = np.take(self._coef, i + j, axis=0)  # (..., 4), one gather per point
        return coef, gn, ge, on, oe

    def _outside_m(self, on: np.ndarray | None, oe: np.ndarray | None) -> np.ndarray:
        """Distance (m) of each point from the grid, given the clamp offsets of ``_locate``."""
        if oe is None:
            return np.abs(on) * self.resolution_m
        if on is None:
            return np.abs(oe) * self.resolution_m
        return np.sqrt(on * on + oe * oe) * self.resolution_m  # bounded: no need for hypot

    def distance(self, pts_ned_m: np.ndarray) -> np.ndarray:
        pts = _check_points(pts_ned_m)
        return self.distance_ne(pts[..., 0], pts[..., 1])

    def distance_ne(self, north_m: np.ndarray, east_m: np.ndarray) -> np.ndarray:
        """Distance at north/east positions given as two arrays that broadcast together."""
        c, fn, fe, on, oe = self._locate(north_m, east_m)
        d = c[..., 3] * fn  # d = c0 + c1 fn + (c2 + c3 fn) fe, in place
        d += c[..., 2]
        d *= fe
        d += c[..., 0]
        d += c[..., 1] * fn
        if on is not None or oe is not None:
            d += self._outside_m(on, oe)
        return d

    def distance_and_gradient(self, pts_ned_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pts = _check_points(pts_ned_m)
        c, fn, fe, on, oe = self._locate(pts[..., 0], pts[..., 1])
        d = c[..., 0] + c[..., 1] * fn + (c[..., 2] + c[..., 3] * fn) * fe
        grad = np.zeros(pts.shape)
        grad[..., 0] = (c[..., 1] + c[..., 3] * fe) * self._inv_res
        grad[..., 1] = (c[..., 2] + c[..., 3] * fn) * self._inv_res
        if on is not None or oe is not None:
            outside_m = self._outside_m(on, oe)
            d = d + outside_m
            safe = np.maximum(outside_m * self._inv_res, 1e-12)  # grid units
            if on is not None:
                grad[..., 0] = np.where(on != 0, on / safe, grad[..., 0])
            if oe is not None:
                grad[..., 1] = np.where(oe != 0, oe / safe, grad[..., 1])
        return d, grad


def _clamp(g: np.ndarray, top: float) -> tuple[np.ndarray, np.ndarray | None]:
    """g clamped to [0, top] and how far the clamp moved it (None, and g itself, if inside)."""
    if g.min() >= 0 and g.max() <= top:
        return g, None
    clamped = np.clip(g, 0.0, top)
    return clamped, g - clamped
