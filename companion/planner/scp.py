"""SCP-MPPI: noise on M sparse control points, cubic spline to T controls, optional SVGD.

With linear dynamics the controls are ``B @ theta`` (B: T x M spline matrix) and the positions
``origin + G @ theta`` with ``G = A @ B`` ((T+1) x M), so a batch is two small products.
``ScpSvgdPlanner`` transports the K perturbations with L SVGD iterations before the MPPI
average (Miura et al., Algorithm 1); with L = 0 it is exactly ``ScpPlanner``.
"""

from __future__ import annotations

import numpy as np

from companion.planner.kernels import fd_ne_costs, fd_state_costs
from companion.planner.mppi import MppiPlanner, Samples, StepContext
from companion.planner.obstacles import distance_ne
from companion.planner.params import PlannerConfig
from companion.planner.spline import knot_times_s, spline_matrix
from companion.planner.svgd import grad_log_likelihood, svgd_direction


class ScpPlanner(MppiPlanner):
    """SCP-MPPI without SVGD."""

    def __init__(self, config: PlannerConfig, rng: np.random.Generator) -> None:
        dyn, scp = config.dynamics, config.scp
        self._knots_s = knot_times_s(scp.num_control_points, dyn.horizon_steps, dyn.dt_s)
        times = np.arange(dyn.horizon_steps) * dyn.dt_s
        self.spline = spline_matrix(self._knots_s, times, scp.spline_bc)  # B (T, M)
        self._spline_pinv = np.linalg.pinv(self.spline)  # (M, T) least squares onto the knots
        super().__init__(config, rng)

    def _use_dynamics(self) -> None:
        super()._use_dynamics()
        self.rollout_matrix = self._dynamics.control_matrix @ self.spline  # G (T+1, M)

    def _theta_of(self, controls: np.ndarray) -> np.ndarray:
        """Least-squares control points (M, 3) of controls (T, 3)."""
        return self._spline_pinv @ controls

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
            phi = svgd_direction(np.ascontiguousarray(samples.noise.reshape(K, -1)),
                                 np.ascontiguousarray(grad_logp))
            if self.config.mppi.brake_sample:
                phi[-1] = 0.0  # the stop sample stays the stop (it still repels the others)
            if self.config.mppi.retreat_sample:
                phi[-2] = 0.0  # and the retreat the retreat
            samples = self._evaluate(ctx, samples.noise + svgd.step_size * phi.reshape(K, -1, 3))
        return samples

    def _analytic_gradient(self, ctx: StepContext, samples: Samples) -> np.ndarray:
        """dS/dtheta (K, M, 3) = G' dS/dpos + B' dS/dctrl (chain rule through A, B, the field)."""
        return self._cost.theta_gradient(samples.pos, samples.ctrl, ctx.goal_ned_m,
                                         ctx.obstacles, ctx.geodesic, self.rollout_matrix[1:],
                                         self.spline)

    def _numeric_gradient(self, ctx: StepContext, samples: Samples) -> np.ndarray:
        """Forward differences (S(theta + h e_mj) - S(theta)) / h, (K, M, 3), as the paper.

        Perturbing theta[m, j] by h moves pos[:, 1:, j] by h G[1:, m] and ctrl[:, :, j] by
        h B[:, m], so no rollout is redone. The goal and control terms are quadratic per axis
        and the speed term depends on |u| only: their change needs no lookup
        (``kernels.fd_state_costs``); the distance terms need new lookups
        only for north/east moves (the distance ignores down, so a down move changes nothing),
        and each moves one coordinate, so the other is shared (``distance_ne``, (K, M, T)).
        With the geodesic goal only its down part is quadratic; its north/east part is looked
        up at the moved coordinates like the distance terms.
        """
        h = self.config.svgd.fd_step_m_s
        p = self.cost_params
        pos = samples.pos
        hG = h * self.rollout_matrix[1:].T  # (M, T) move of every predicted state
        q = self._cost.q
        goal_q = q if ctx.geodesic is None else q * np.array([0.0, 0.0, 1.0])  # looked up below
        change = fd_state_costs(np.ascontiguousarray(pos), np.ascontiguousarray(samples.ctrl),
                                np.ascontiguousarray(hG), np.ascontiguousarray(h * self.spline.T),
                                np.array(ctx.goal_ned_m), goal_q, self._cost.r, p.speed_max_m_s,
                                p.speed_weight_s_m)  # (K, M, 3)
        change[:, :, :2] += self._moved_ne_costs(ctx, pos, hG, samples.d)
        return change / h

    def _moved_ne_costs(
        self, ctx: StepContext, pos: np.ndarray, hG: np.ndarray, d: np.ndarray
    ) -> np.ndarray:
        """Change of the distance terms and the geodesic's horizontal term, (K, M, 2), when
        every state moves by hG (M, T) north ([..., 0]) or east ([..., 1]). On the scan
        field and exact cylinders one compiled pass (``kernels.fd_ne_costs``); on any other
        obstacle model numpy."""
        cost, geo = self._cost, ctx.geodesic
        args = cost.kernel_args(ctx.obstacles, geo)
        if args is not None:
            return fd_ne_costs(np.ascontiguousarray(pos[:, 1:, 0]),
                               np.ascontiguousarray(pos[:, 1:, 1]), np.ascontiguousarray(hG),
                               *args)
        north, east = pos[:, None, 1:, 0], pos[:, None, 1:, 1]  # (K, 1, T)
        base = cost.obstacle_part(d)[:, None]  # (K, 1)
        out = np.empty((len(pos), len(hG), 2))
        out[:, :, 0] = cost.obstacle_part(distance_ne(ctx.obstacles, north + hG, east)) - base
        out[:, :, 1] = cost.obstacle_part(distance_ne(ctx.obstacles, north, east + hG)) - base
        if geo is not None:
            base_goal = geo.horizontal_cost_ne(pos[:, 1:, 0], pos[:, 1:, 1])[:, None]  # (K, 1)
            out[:, :, 0] += geo.horizontal_cost_ne(north + hG, east) - base_goal
            out[:, :, 1] += geo.horizontal_cost_ne(north, east + hG) - base_goal
        return out
