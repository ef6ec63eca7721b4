"""The paper's trajectory cost, one small function per term, and its analytic gradient.

S_k = sum_t [dx' Q dx + 0.5 u' R u + w_d / d + C(u) + M(d)] + collision_cost * #(d <= r_collision)

M(d), the soft margin, is 0 unless configured.

The sum runs over the T predicted states x_1..x_T that follow the T controls u_0..u_{T-1}
(the paper writes x_0..x_{T-1}; x_0 is the measured state, common to every sample, so this
index shift only makes every control count). Arrays: pos (..., T+1, 3), ctrl (..., T, 3),
d (..., T) = distance at pos[..., 1:, :]. Each term returns (...).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.planner.goal import GeodesicGoal
from companion.planner.kernels import (
    NO_CYLINDERS,
    NO_FIELD,
    NO_GEODESIC,
    analytic_gradient,
    batch_costs,
)
from companion.planner.obstacles import CylinderDistance, ObstacleDistance, ScanDistanceField
from companion.planner.params import CostParams


def goal_cost(pos: np.ndarray, goal_ned_m: np.ndarray, q: np.ndarray) -> np.ndarray:
    """sum_t dx' Q dx with Q = diag(q); pos (..., T+1, 3)."""
    states = pos[..., 1:, :]
    T = states.shape[-2]
    # subtract on the flattened (t, j) with the goal tiled: broadcasting a trailing axis of
    # 3 is several times slower
    dx = states.reshape(*states.shape[:-2], 3 * T) - np.tile(goal_ned_m, T)  # (..., 3T)
    dx *= dx
    return dx @ np.tile(q, T)


def control_cost(ctrl: np.ndarray, r: np.ndarray) -> np.ndarray:
    """sum_t 0.5 u' R u with R = diag(r); ctrl (..., T, 3)."""
    return 0.5 * _weighted_sum(ctrl * ctrl, r)


def _weighted_sum(sq: np.ndarray, w: np.ndarray) -> np.ndarray:
    """sum_t sum_j w_j sq[..., t, j] as one matrix-vector product over the flattened (t, j)."""
    T = sq.shape[-2]
    return sq.reshape(*sq.shape[:-2], 3 * T) @ np.tile(w, T)


def speed_cost(ctrl: np.ndarray, speed_max_m_s: float, w_v: float) -> np.ndarray:
    """sum_t C(u): 1 + w_v (|u| - |u_max|) where |u| > |u_max|, else 0."""
    return speed_cost_from_speed(np.sqrt(_axis_sum(ctrl * ctrl)), speed_max_m_s, w_v)


def _axis_sum(sq: np.ndarray) -> np.ndarray:
    """sq (..., 3) summed over north/east/down, as a matrix product (far faster than .sum)."""
    return sq @ np.ones(3)


def speed_cost_from_speed(speed_m_s: np.ndarray, speed_max_m_s: float, w_v: float) -> np.ndarray:
    """sum_t C(u) given |u_t|: speed (..., T) -> (...)."""
    excess = speed_m_s - speed_max_m_s
    steps_over = np.count_nonzero(excess > 0, axis=-1)  # each adds the 1 of C(u)
    return steps_over + w_v * np.maximum(excess, 0.0, out=excess).sum(axis=-1)


def obstacle_cost(d: np.ndarray, w_d: float, min_distance_m: float) -> np.ndarray:
    """sum_t w_d / max(d, min_distance_m); d (..., T)."""
    return (w_d / np.maximum(d, min_distance_m)).sum(axis=-1)


def collision_cost(d: np.ndarray, collision_distance_m: float, cost: float) -> np.ndarray:
    """cost per step with d <= collision_distance_m."""
    return cost * np.count_nonzero(d <= collision_distance_m, axis=-1)


def soft_margin_cost(d: np.ndarray, collision_distance_m: float, margin_m: float,
                     weight: float) -> np.ndarray:
    """sum_t weight * ((collision_distance_m + margin_m - d) / margin_m)^2 over the steps
    with d inside that margin (capped at weight below the collision distance); d (..., T)."""
    if margin_m <= 0.0 or weight <= 0.0:
        return np.zeros(d.shape[:-1])
    depth = np.clip((collision_distance_m + margin_m - d) / margin_m, 0.0, 1.0)
    return weight * (depth * depth).sum(axis=-1)


COLLISION_RAMP_M = 0.05  # depth over which the gradient's collision ramp climbs (see below)


@dataclass(frozen=True)
class CostGradient:
    """dS/dpos (K, T, 3) at pos[:, 1:] and dS/dctrl (K, T, 3).

    The collision term is an indicator with no gradient of its own. For the gradient only,
    each step inside the collision distance gets the slope of a ramp that climbs the whole
    ``collision_cost`` over ``COLLISION_RAMP_M``, so a colliding sample is pushed out along
    the distance gradient, as the numeric differences push it (their jump of collision_cost
    over a step of a few cm); without it SVGD at a wall lowered the collision-free share.
    """

    d_pos: np.ndarray
    d_ctrl: np.ndarray


def _obstacle_args(obstacles: ObstacleDistance) -> tuple | None:
    """(fcoef, f_shape, f_grid, cylinders) for the compiled kernels, None for an obstacle
    model they do not read (the numpy path)."""
    if isinstance(obstacles, ScanDistanceField):
        return (*obstacles.kernel_grid(), NO_CYLINDERS)
    if isinstance(obstacles, CylinderDistance):
        return NO_FIELD, np.array([2, 2], dtype=np.int64), np.zeros(4), obstacles.cylinders
    return None


class TrajectoryCost:
    """Sums the terms for a batch of rollouts; weights come from ``CostParams``."""

    def __init__(self, params: CostParams) -> None:
        self.params = params
        self.q = np.asarray(params.goal_weight)
        self.r = np.asarray(params.control_weight)
        # -dS/dd inside the collision distance, for ``gradient`` only (see CostGradient)
        self._collision_slope = params.collision_cost / COLLISION_RAMP_M

    def distances(self, pos: np.ndarray, obstacles: ObstacleDistance) -> np.ndarray:
        """d (..., T) at the predicted states pos[..., 1:, :], as float64."""
        return np.asarray(obstacles.distance(pos[..., 1:, :]), dtype=float)

    def from_parts(
        self,
        pos: np.ndarray,
        ctrl: np.ndarray,
        d: np.ndarray,
        goal_ned_m: np.ndarray,
        geodesic: GeodesicGoal | None = None,
    ) -> np.ndarray:
        """S (...) from rollouts and their distances (``geodesic``: replaces dx'Q dx)."""
        p = self.params
        goal = goal_cost(pos, goal_ned_m, self.q) if geodesic is None else geodesic.cost(pos)
        return (
            goal
            + control_cost(ctrl, self.r)
            + speed_cost(ctrl, p.speed_max_m_s, p.speed_weight_s_m)
            + self.obstacle_part(d)
        )

    def score(
        self,
        pos: np.ndarray,
        ctrl: np.ndarray,
        obstacles: ObstacleDistance,
        goal_ned_m: np.ndarray,
        geodesic: GeodesicGoal | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(d (K, T), S (K,)) for rollouts pos (K, T+1, 3), ctrl (K, T, 3): ``distances``
        then ``from_parts``; on the scan field and on exact cylinders in one compiled pass
        (``kernels.batch_costs``)."""
        grids = _obstacle_args(obstacles)
        if grids is None:
            d = self.distances(pos, obstacles)
            return d, self.from_parts(pos, ctrl, d, goal_ned_m, geodesic)
        return batch_costs(np.ascontiguousarray(pos), np.ascontiguousarray(ctrl), *grids,
                           *self._term_args(geodesic), *self._state_args(goal_ned_m))

    def theta_gradient(
        self,
        pos: np.ndarray,
        ctrl: np.ndarray,
        goal_ned_m: np.ndarray,
        obstacles: ObstacleDistance,
        geodesic: GeodesicGoal | None,
        G: np.ndarray,
        B: np.ndarray,
    ) -> np.ndarray:
        """dS/dtheta (K, M, 3) = G' dS/dpos + B' dS/dctrl for rollouts pos = origin + G theta
        (G (T, M), the predicted states), ctrl = B theta (B (T, M)): ``gradient`` and the
        chain rule, in one compiled pass on the scan field and exact cylinders
        (``kernels.analytic_gradient``)."""
        grids = _obstacle_args(obstacles)
        if grids is None:
            _, _, g = self.gradient(pos, ctrl, goal_ned_m, obstacles, geodesic)
            return G.T @ g.d_pos + B.T @ g.d_ctrl
        return analytic_gradient(np.ascontiguousarray(pos), np.ascontiguousarray(ctrl), *grids,
                                 *self._term_args(geodesic), *self._state_args(goal_ned_m),
                                 self._collision_slope, np.ascontiguousarray(G.T),
                                 np.ascontiguousarray(B.T))

    def _state_args(self, goal_ned_m: np.ndarray) -> tuple:
        """(goal, q, r, (u_max, w_v)) as the kernels take them."""
        p = self.params
        # a writable copy: the planner's goal is read-only, and numba compiles (or loads) a
        # kernel once per argument type, read-only arrays being a type of their own
        return (np.array(goal_ned_m, dtype=float), self.q, self.r,
                np.array([p.speed_max_m_s, p.speed_weight_s_m]))

    def kernel_args(self, obstacles: ObstacleDistance,
                    geodesic: GeodesicGoal | None) -> tuple | None:
        """The obstacle, cost-term and geodesic arguments of ``kernels.fd_ne_costs``, in
        order; None for an obstacle model the kernels do not read."""
        grids = _obstacle_args(obstacles)
        return None if grids is None else (*grids, *self._term_args(geodesic))

    def _term_args(self, geodesic: GeodesicGoal | None) -> tuple:
        """(cost_terms, gcoef, g_grid, q_h) as the kernels take them."""
        p = self.params
        terms = np.array([p.obstacle_weight_m, p.min_distance_m, p.collision_distance_m,
                          p.collision_cost, p.soft_margin_m, p.soft_margin_weight])
        if geodesic is None:
            return terms, NO_GEODESIC, np.zeros(5), 0.0
        return terms, *geodesic.kernel_grid(), geodesic.weight_h

    def obstacle_part(self, d: np.ndarray) -> np.ndarray:
        """The distance-dependent terms: w_d / d and collisions, (...)."""
        p = self.params
        return (obstacle_cost(d, p.obstacle_weight_m, p.min_distance_m)
                + collision_cost(d, p.collision_distance_m, p.collision_cost)
                + soft_margin_cost(d, p.collision_distance_m, p.soft_margin_m,
                                   p.soft_margin_weight))

    def gradient(
        self,
        pos: np.ndarray,
        ctrl: np.ndarray,
        goal_ned_m: np.ndarray,
        obstacles: ObstacleDistance,
        geodesic: GeodesicGoal | None = None,
    ) -> tuple[np.ndarray, np.ndarray, CostGradient]:
        """(S (K,), d (K, T), gradient) for rollouts pos (K, T+1, 3), ctrl (K, T, 3)."""
        p = self.params
        d32, grad_d = obstacles.distance_and_gradient(pos[:, 1:, :])
        d = np.asarray(d32, dtype=float)
        S = self.from_parts(pos, ctrl, d, goal_ned_m, geodesic)
        if geodesic is None:
            d_pos = 2.0 * (pos[:, 1:, :] - goal_ned_m) * self.q
        else:
            d_pos = geodesic.gradient(pos)
        barrier = np.where(d > p.min_distance_m, -p.obstacle_weight_m / (d * d), 0.0)
        barrier -= np.where(d <= p.collision_distance_m, self._collision_slope, 0.0)
        if p.soft_margin_m > 0.0 and p.soft_margin_weight > 0.0:
            depth = (p.collision_distance_m + p.soft_margin_m - d) / p.soft_margin_m
            inside = (depth > 0.0) & (depth < 1.0)
            barrier -= np.where(inside, 2.0 * p.soft_margin_weight * depth / p.soft_margin_m,
                                0.0)
        d_pos += barrier[..., None] * grad_d
        speed = np.linalg.norm(ctrl, axis=-1, keepdims=True)
        over = speed > p.speed_max_m_s
        d_ctrl = ctrl * self.r + np.where(
            over, p.speed_weight_s_m * ctrl / np.maximum(speed, 1e-12), 0.0
        )
        return S, d, CostGradient(d_pos=d_pos, d_ctrl=d_ctrl)
