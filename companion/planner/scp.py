"""SCP-MPPI: noise on M sparse control points, cubic spline to T controls, optional SVGD.

With linear dynamics the controls are ``B @ theta`` (B: T x M spline matrix) and the positions
``origin + G @ theta`` with ``G = A @ B`` ((T+1) x M), so a batch is two small products.
``ScpSvgdPlanner`` transports the K perturbations with L SVGD iterations before the MPPI
average (Miura et al., Algorithm 1); with L = 0 it is exactly ``ScpPlanner``.
"""

from __future__ import annotations

import numpy as np

from companion.planner.cost import speed_cost_from_speed
from companion.planner.mppi import MppiPlanner, Samples, StepContext
from companion.planner.params import PlannerConfig
from companion.planner.spline import knot_times_s, spline_matrix
from companion.planner.svgd import grad_log_likelihood, svgd_direction


class ScpPlanner(MppiPlanner):
    """SCP-MPPI without SVGD."""

    def __init__(self, config: PlannerConfig, rng: np.random.Generator) -> None:
        dyn, scp = config.dynamics, config.scp
        self._knots_s = knot_times_s(scp.num_control_points, dyn.horizon_steps, dyn.dt_s)
        times = np.arange(dyn.horizon_steps) * dyn.dt_s
        super().__init__(config, rng)
        self.spline = spline_matrix(self._knots_s, times, scp.spline_bc)  # B (T, M)
        self.rollout_matrix = self._dynamics.control_matrix @ self.spline  # G (T+1, M)

    def _num_params(self) -> int:
        return self.config.scp.num_control_points

    def _lift(self, theta: np.ndarray) -> np.ndarray:
        return self.spline @ theta  # (T, M) @ (..., M, 3)

    def _positions(self, origin: np.ndarray, theta: np.ndarray) -> np.ndarray:
        return origin + self.rollout_matrix @ theta

    def _shift_matrix(self, elapsed_s: float) -> np.ndarray:
        """Re-sample the current spline at knot + elapsed (held at the last knot)."""
        return spline_matrix(self._knots_s, self._knots_s + elapsed_s, self.config.scp.spline_bc)


class ScpSvgdPlanner(ScpPlanner):
    """SCP-MPPI with SVGD on the control-point perturbations (numeric or analytic gradient)."""

    def _transport(self, ctx: StepContext, samples: Samples) -> Samples:
        svgd = self.config.svgd
        gradient = self._numeric_gradient if svgd.gradient == "numeric" else self._analytic_gradient
        K = self._K
        for _ in range(svgd.iterations):
            grad_cost = gradient(ctx, samples)  # (K, M, 3)
            grad_logp = grad_log_likelihood(samples.cost, grad_cost).reshape(K, -1)
            phi = svgd_direction(samples.noise.reshape(K, -1), grad_logp)
            samples = self._evaluate(ctx, samples.noise + svgd.step_size * phi.reshape(K, -1, 3))
        return samples

    def _analytic_gradient(self, ctx: StepContext, samples: Samples) -> np.ndarray:
        """dS/dtheta (K, M, 3) = G' dS/dpos + B' dS/dctrl (chain rule through A, B, the field)."""
        _, _, g = self._cost.gradient(samples.pos, samples.ctrl, ctx.goal_ned_m, ctx.obstacles)
        return self.rollout_matrix[1:].T @ g.d_pos + self.spline.T @ g.d_ctrl

    def _numeric_gradient(self, ctx: StepContext, samples: Samples) -> np.ndarray:
        """Forward differences (S(theta + h e_mj) - S(theta)) / h, (K, M, 3), as the paper.

        Perturbing theta[m, j] by h moves pos[:, 1:, j] by h G[1:, m] and ctrl[:, :, j] by
        h B[:, m], so no rollout is redone. The goal and control terms are quadratic per axis:
        their change is 2h sum_t G e + h^2 sum_t G^2 (exact, no lookup). The speed term is
        re-evaluated on the moved speeds |u + h B e_j|; the distance terms need new lookups
        only for north/east moves (the distance ignores down, so a down move changes nothing).
        """
        h = self.config.svgd.fd_step_m_s
        p = self.config.cost
        cost, q, r = self._cost, self._cost.q, self._cost.r
        pos, ctrl = samples.pos, samples.ctrl
        G = self.rollout_matrix[1:].T  # (M, T)
        B = self.spline.T  # (M, T)
        err = pos[:, 1:, :] - ctx.goal_ned_m  # (K, T, 3)
        quadratic = q * (2 * h * (G @ err) + h * h * (G * G).sum(axis=1)[:, None]) + 0.5 * r * (
            2 * h * (B @ ctrl) + h * h * (B * B).sum(axis=1)[:, None]
        )
        speed2 = np.einsum("ktj,ktj->kt", ctrl, ctrl)  # (K, T)
        moved2 = (
            speed2[:, None, None, :]
            + 2 * h * B[None, :, None, :] * ctrl.transpose(0, 2, 1)[:, None, :, :]
            + h * h * (B * B)[None, :, None, :]
        )  # (K, M, 3, T)
        speed = (
            speed_cost_from_speed(np.sqrt(moved2), p.speed_max_m_s, p.speed_weight_s_m)
            - speed_cost_from_speed(np.sqrt(speed2), p.speed_max_m_s, p.speed_weight_s_m)[
                :, None, None
            ]
        )
        shift_ne = h * G[:, None, :, None] * np.eye(3)[:2][None, :, None, :]  # (M, 2, T, 3)
        d_moved = np.asarray(
            ctx.obstacles.distance(pos[:, None, None, 1:, :] + shift_ne), dtype=float
        )  # (K, M, 2, T)
        obstacle = np.zeros_like(quadratic)
        obstacle[:, :, :2] = (
            cost.obstacle_part(d_moved) - cost.obstacle_part(samples.d)[:, None, None]
        )
        return (quadratic + speed + obstacle) / h
