"""Cost-to-go goal term: geodesic (obstacle-avoiding) distance to the goal over the sensed map.

Beyond the paper, whose goal term sum_t dx'Q dx pulls every state along the straight line and
so has local minima in U-shaped pockets of trees. Once per plan() call the obstacle distance is
sampled on a coarse square grid around the vehicle; nodes with d <= blocked_distance_m are
blocked (unsensed space is free); Dijkstra (8-connected, no corner cutting) from a virtual
source gives every free node its path length to the goal, each metre weighted by
1 + clearance_weight * near^2, near = 1 at the blocked distance falling linearly to 0
``clearance_width_m`` further out, so the route prefers wide gaps without closing narrow ones.
The source connects to the four nodes of the goal's cell, or, when the goal lies outside the
grid, to every free border node, each with its straight-line distance to the goal. Nodes Dijkstra
does not reach (blocked, or cut off) take the value of the nearest reached node plus the
distance to it, so the field is finite and leads out of blocked cells. The term is

    sum_t Q_h geo(x_t)^2 + Q_down (x_t,down - goal_down)^2

with geo interpolated bilinearly (a query outside the grid: border value plus the distance to
the border), so its weights mean what the paper's Q means on open ground, where geo is the
horizontal straight-line distance.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from companion.errors import PlannerError
from companion.planner.grids import (
    bilinear_coefficients,
    clearance_factor,
    fill_unreached,
    grid_dijkstra,
)
from companion.planner.kernels import field_on_grid
from companion.planner.obstacles import ObstacleDistance, ScanDistanceField, distance_ne


class GeodesicGoal:
    """The geodesic goal term for one plan() call; built by ``GeodesicGoal.build``."""

    def __init__(
        self,
        values_m: np.ndarray,
        origin_ne_m: np.ndarray,
        resolution_m: float,
        goal_ned_m: np.ndarray,
        weight_ned: np.ndarray,
    ) -> None:
        values = np.ascontiguousarray(values_m, dtype=float)  # (n, n) geodesic distance, m
        if values.ndim != 2 or min(values.shape) < 2 or not np.all(np.isfinite(values)):
            raise PlannerError(f"values_m must be a finite 2D grid of >= 2 x 2, got {values.shape}")
        self.values_m = values
        self.origin_ne_m = np.asarray(origin_ne_m, dtype=float).reshape(2)
        self.resolution_m = float(resolution_m)
        self.goal_ned_m = np.asarray(goal_ned_m, dtype=float).reshape(3)
        w = np.asarray(weight_ned, dtype=float).reshape(3)
        if w[0] != w[1]:
            raise PlannerError(
                f"cost.goal_weight: geodesic needs equal north and east weights, got {tuple(w)}"
            )
        self.weight_h = float(w[0])  # Q_h
        self.weight_down = float(w[2])  # Q_down
        n = values.shape[0]
        self._coef = bilinear_coefficients(values)  # (n*n, 4): one gather per lookup, as the field
        self._n = n
        self._inv_res = 1.0 / self.resolution_m
        # built once: the kernels ask for it ~10 times a planner step
        self._kernel_grid = (self._coef, np.array([self._n, *self.origin_ne_m, self._inv_res,
                                                   self.resolution_m]))

    @classmethod
    def build(
        cls,
        obstacles: ObstacleDistance,
        goal_ned_m: np.ndarray,
        center_ne_m: np.ndarray,
        weight_ned: np.ndarray,
        blocked_distance_m: float,
        half_width_m: float,
        resolution_m: float,
        clearance_weight: float,
        clearance_width_m: float,
    ) -> GeodesicGoal:
        """Sample ``obstacles`` on the grid centred at ``center_ne_m`` and run Dijkstra.

        ``clearance_weight`` 0 gives plain path length (see the module docstring)."""
        goal = np.asarray(goal_ned_m, dtype=float).reshape(3)
        center = np.asarray(center_ne_m, dtype=float).reshape(2)
        n = int(np.ceil(2 * half_width_m / resolution_m)) + 1
        origin = center - half_width_m
        if isinstance(obstacles, ScanDistanceField):
            d = field_on_grid(*obstacles.kernel_grid(), origin[0], origin[1], resolution_m, n)
        else:
            axis = np.arange(n) * resolution_m
            d = np.asarray(
                distance_ne(obstacles, origin[0] + axis[:, None], origin[1] + axis[None, :]),
                dtype=float,
            )  # (n, n)
        free, factor = clearance_factor(d, blocked_distance_m, clearance_weight,
                                        clearance_width_m)  # (n*n,) each
        goal_grid = (goal[:2] - origin) / resolution_m  # goal in grid units
        if np.all((goal_grid >= 0) & (goal_grid <= n - 1)):
            lo = np.minimum(np.floor(goal_grid).astype(int), n - 2)
            cells = np.array([[lo[0] + a, lo[1] + b] for a in (0, 1) for b in (0, 1)])
            seeds = cells[:, 0] * n + cells[:, 1]
            free[seeds] = True  # the goal's own cell is always open
        else:
            nodes, border_cells = _border(n)
            open_ = free[nodes]
            seeds, cells = nodes[open_], border_cells[open_]
        seed_cells = np.hypot(*(cells - goal_grid).T)  # (S,) straight line to the goal
        cells_to_go = fill_unreached(grid_dijkstra(free, n, seeds, seed_cells, factor)
                                     .reshape(n, n))  # (n, n)
        if not np.isfinite(cells_to_go[0, 0]):  # nothing reached: the straight line
            cells_to_go = np.hypot(*np.meshgrid(np.arange(n) - goal_grid[0],
                                                np.arange(n) - goal_grid[1], indexing="ij"))
        return cls(cells_to_go * resolution_m, origin, resolution_m, goal, weight_ned)

    def kernel_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """The grid as the compiled kernels read it: coefficients (n*n, 4) and (n, origin
        north, origin east, 1 / resolution, resolution) in m; the same arrays every call,
        which the kernels only read."""
        return self._kernel_grid

    def _locate(self, north_m: np.ndarray, east_m: np.ndarray):
        """Cell coefficients (..., 4), in-cell fractions (fn, fe) and the distance (m) the
        clamp to the grid moved each point (None when every point is inside)."""
        top = self._n - 1
        gn = (np.asarray(north_m, dtype=float) - self.origin_ne_m[0]) * self._inv_res
        ge = (np.asarray(east_m, dtype=float) - self.origin_ne_m[1]) * self._inv_res
        gn, ge = np.broadcast_arrays(gn, ge)
        on = oe = None
        if gn.min() < 0 or gn.max() > top or ge.min() < 0 or ge.max() > top:
            cn, ce = np.clip(gn, 0.0, top), np.clip(ge, 0.0, top)
            on, oe = (gn - cn) * self.resolution_m, (ge - ce) * self.resolution_m
            gn, ge = cn, ce
        i = np.minimum(gn.astype(np.int64), top - 1)
        j = np.minimum(ge.astype(np.int64), top - 1)
        c = np.take(self._coef, i * self._n + j, axis=0)  # (..., 4)
        return c, gn - i, ge - j, on, oe

    def geodesic_ne(self, north_m: np.ndarray, east_m: np.ndarray) -> np.ndarray:
        """Geodesic distance (m) at north/east positions that broadcast together, (...)."""
        c, fn, fe, on, oe = self._locate(north_m, east_m)
        geo = c[..., 3] * fn
        geo += c[..., 2]
        geo *= fe
        geo += c[..., 0]
        geo += c[..., 1] * fn
        if on is not None:
            geo += np.hypot(on, oe)
        return geo

    def geodesic_and_gradient_ne(
        self, north_m: np.ndarray, east_m: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(geo, d geo / d north, d geo / d east), each (...)."""
        c, fn, fe, on, oe = self._locate(north_m, east_m)
        geo = c[..., 0] + c[..., 1] * fn + (c[..., 2] + c[..., 3] * fn) * fe
        g_n = (c[..., 1] + c[..., 3] * fe) * self._inv_res
        g_e = (c[..., 2] + c[..., 3] * fn) * self._inv_res
        if on is not None:
            out = np.hypot(on, oe)
            safe = np.maximum(out, 1e-12)
            g_n = np.where(on != 0, on / safe, g_n)
            g_e = np.where(oe != 0, oe / safe, g_e)
            geo = geo + out
        return geo, g_n, g_e

    def horizontal_cost_ne(self, north_m: np.ndarray, east_m: np.ndarray) -> np.ndarray:
        """sum over the last axis of Q_h geo^2 at north/east positions, (...)."""
        geo = self.geodesic_ne(north_m, east_m)
        return self.weight_h * np.einsum("...t,...t->...", geo, geo)

    def cost(self, pos: np.ndarray) -> np.ndarray:
        """sum_t Q_h geo^2 + Q_down dz^2 over pos[..., 1:, :]; pos (..., T+1, 3) -> (...)."""
        states = pos[..., 1:, :]
        dz = states[..., 2] - self.goal_ned_m[2]
        return self.horizontal_cost_ne(states[..., 0], states[..., 1]) + self.weight_down * (
            dz * dz
        ).sum(axis=-1)

    def gradient(self, pos: np.ndarray) -> np.ndarray:
        """d cost / d pos[..., 1:, :], (..., T, 3)."""
        states = pos[..., 1:, :]
        geo, g_n, g_e = self.geodesic_and_gradient_ne(states[..., 0], states[..., 1])
        grad = np.empty(states.shape)
        scale = 2.0 * self.weight_h * geo
        grad[..., 0] = scale * g_n
        grad[..., 1] = scale * g_e
        grad[..., 2] = 2.0 * self.weight_down * (states[..., 2] - self.goal_ned_m[2])
        return grad


@lru_cache(maxsize=4)
def _border(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The border nodes of an n x n grid in flat index order: flat indices (B,) and (i, j)
    (B, 2), built once per grid size (rebuilding them each plan cost ~0.07 ms)."""
    border = np.zeros((n, n), dtype=bool)
    border[[0, -1], :] = True
    border[:, [0, -1]] = True
    nodes = np.flatnonzero(border.ravel())
    return nodes, np.stack(np.divmod(nodes, n), axis=1)
