"""The shared MPPI loop and vanilla MPPI (noise on every one of the T controls).

One step (Williams et al.; Miura et al., Algorithm 1):
    sample noise dU (K, P, 3) around the warm-started mean theta (P, 3)
    -> lift theta + dU to controls (K, T, 3) -> roll out (K, T+1, 3) -> score S (K,)
    -> [transport: SVGD in the subclass] -> w = softmax(-S / lambda) -> theta += gamma w @ dU.
Beyond the paper (``MppiParams``): each control (point) of theta + dU is projected into
|u| <= u_max, the last sample is the stop (theta + dU = 0; SVGD does not move it), gamma
defaults to 0.3 (the paper: 1), and the goal term may be the geodesic cost-to-go
(``goal.GeodesicGoal``, built once per step).
The weights are softmax(-S / lambda) as in DESIGN.md: the paper's weight equation also carries
a lambda * sum_t (u_hat - u_tilde)' Sigma^-1 v term, which is zero here because the nominal
sequence is the warm-started mean itself (u_hat = u_tilde).
Subclasses override only what differs: the parameterisation (``_lift``, ``_positions``,
``_shift_matrix``) and ``_transport``. theta holds P = T controls here, M control points in SCP.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from companion.errors import PlannerError
from companion.planner.cost import TrajectoryCost
from companion.planner.dynamics import PointMassDynamics
from companion.planner.goal import GeodesicGoal
from companion.planner.memory import keep_freed_memory
from companion.planner.obstacles import ObstacleDistance
from companion.planner.params import PlannerConfig
from companion.planner.sampling import scaled_normal
from companion.planner.types import PlannerState, PlanResult, finite_vector


@dataclass(frozen=True)
class Samples:
    """One batch: perturbations, controls, rollouts, distances and costs."""

    noise: np.ndarray  # (K, P, 3)
    ctrl: np.ndarray  # (K, T, 3)
    pos: np.ndarray  # (K, T+1, 3)
    d: np.ndarray  # (K, T)
    cost: np.ndarray  # (K,)


@dataclass(frozen=True)
class StepContext:
    """What every part of one step reads: the zero-control rollout, the goal, the obstacles,
    and the geodesic goal term (None: the paper's straight-line term)."""

    origin: np.ndarray  # (T+1, 3) positions with zero control (x0 + free response)
    goal_ned_m: np.ndarray  # (3,)
    obstacles: ObstacleDistance
    geodesic: GeodesicGoal | None = None
    stop_theta: np.ndarray | None = None  # (P, 3) the parameters that stop the vehicle


def softmax_weights(cost: np.ndarray, temperature: float) -> np.ndarray:
    """w (K,) = softmax(-S / lambda), shifted by min S for numerical safety."""
    z = -(cost - cost.min()) / temperature
    w = np.exp(z)
    return w / w.sum()


def project_to_ball(theta: np.ndarray, radius: float) -> np.ndarray:
    """Scale every row of theta (..., 3) whose norm exceeds radius back onto the ball."""
    norm = np.sqrt(np.einsum("...j,...j->...", theta, theta))[..., None]
    return theta * np.minimum(1.0, radius / np.maximum(norm, 1e-12))


class MppiPlanner:
    """Vanilla MPPI; the base of the SCP planners."""

    def __init__(self, config: PlannerConfig, rng: np.random.Generator) -> None:
        if not isinstance(config, PlannerConfig):
            raise PlannerError(f"config must be a PlannerConfig, got {type(config).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise PlannerError(f"rng must be a numpy Generator, got {type(rng).__name__}")
        self.config = config
        self._rng = rng
        keep_freed_memory()  # reuse each step's large temporaries instead of page-faulting
        self._dynamics = PointMassDynamics(config.dynamics)
        self._use_dynamics()
        self._K = config.mppi.num_samples
        self._T = config.dynamics.horizon_steps
        self._dt = config.dynamics.dt_s
        self._mean = np.zeros((self._num_params(), 3))  # theta (P, 3)
        # sigma repeated per parameter: (K, P, 3) * (P, 3) runs far faster than * (3,)
        self._sigma = np.tile(config.mppi.noise_sigma_m_s, (self._num_params(), 1))  # (P, 3)

    def use_autopilot(self, kind: str | None) -> None:
        """Predict with the velocity loop fitted to this autopilot (``dynamics.loop: auto``);
        call before planning, once the autopilot is known."""
        self._dynamics = PointMassDynamics(self.config.dynamics, kind)
        self._use_dynamics()

    @property
    def loop_model(self):
        """The autopilot loop the planner predicts with (LoopModel), None for other models."""
        return self._dynamics.loop

    def _use_dynamics(self) -> None:
        """What follows from the dynamics: the cost with the margin for the loop's drift
        (``cost_params``); the SCP planners also fold the spline into the rollout."""
        p = self.config.cost
        loop = self._dynamics.loop
        extra = 0.0 if loop is None else p.drift_margin_s * loop.params.drift_m_s
        self.cost_params = dataclasses.replace(p, safety_margin_m=p.safety_margin_m + extra)
        self._cost = TrajectoryCost(self.cost_params)

    # --- parameterisation: vanilla MPPI optimises the T controls directly -------------------
    def _num_params(self) -> int:
        return self._T

    def _lift(self, theta: np.ndarray) -> np.ndarray:
        """theta (..., P, 3) -> controls (..., T, 3)."""
        return theta

    def _theta_of(self, controls: np.ndarray) -> np.ndarray:
        """The parameters (P, 3) whose controls come closest to controls (T, 3)."""
        return controls

    def _positions(self, origin: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """theta (..., P, 3) -> positions (..., T+1, 3)."""
        return self._dynamics.rollout(origin, self._lift(theta))

    def _shift_matrix(self, elapsed_s: float) -> np.ndarray:
        """S (P, P) with theta_new = S @ theta: control at t*dt + elapsed, last one held."""
        t = np.arange(self._T) * self._dt
        src = np.clip((t + elapsed_s) / self._dt, 0, self._T - 1)
        lo = np.floor(src).astype(int)
        hi = np.minimum(lo + 1, self._T - 1)
        frac = src - lo
        S = np.zeros((self._T, self._T))
        S[np.arange(self._T), lo] += 1.0 - frac
        S[np.arange(self._T), hi] += frac
        return S

    # --- the loop ---------------------------------------------------------------------------
    def _evaluate(self, ctx: StepContext, noise: np.ndarray) -> Samples:
        theta = self._mean + noise
        if not np.all(np.isfinite(theta)):  # e.g. an SVGD step blew up: no lookups with NaN
            self.reset()
            raise PlannerError("planner produced non-finite samples; warm start reset")
        if self.config.mppi.project_samples:
            theta = project_to_ball(theta, self.cost_params.speed_max_m_s)
            noise = theta - self._mean
        ctrl = self._lift(theta)
        pos = self._positions(ctx.origin, theta)
        d, cost = self._cost.score(pos, ctrl, ctx.obstacles, ctx.goal_ned_m, ctx.geodesic)
        return Samples(noise=noise, ctrl=ctrl, pos=pos, d=d, cost=cost)

    def _geodesic(
        self, state: PlannerState, goal_ned_m: np.ndarray, distances: ObstacleDistance
    ) -> GeodesicGoal | None:
        """The cost-to-go of this step (once per plan() call), or None for the paper's term."""
        p = self.cost_params
        if p.goal_metric != "geodesic":
            return None
        return GeodesicGoal.build(
            distances,
            goal_ned_m,
            state.pos_ned_m[:2],
            self._cost.q,
            p.collision_distance_m + p.goal_grid_margin_m,
            p.goal_grid_half_width_m,
            p.goal_grid_resolution_m,
            p.goal_grid_clearance_weight,
            p.goal_grid_clearance_width_m,
        )

    def _stop_theta(self, state: PlannerState) -> np.ndarray:
        """The parameters of the stop: all zero, but on an autopilot loop with an integrator
        (PX4) the setpoints that take its wound-up integral out."""
        loop = self._dynamics.loop
        if loop is None:
            return np.zeros_like(self._mean)
        return self._theta_of(loop.brake_controls(self._T, state.vel_ned_m_s, state.loop))

    def _retreat_theta(self, state: PlannerState, distances: ObstacleDistance,
                       stop_theta: np.ndarray) -> np.ndarray:
        """The stop plus a constant horizontal move at ``retreat_speed_m_s`` up the distance
        gradient at the vehicle (P, 3); the stop itself where the gradient is flat."""
        _, grad = distances.distance_and_gradient(state.pos_ned_m[None, :])
        away = np.array([grad[0, 0], grad[0, 1], 0.0])
        norm = float(np.hypot(away[0], away[1]))
        if not (np.isfinite(norm) and norm > 1e-6):
            return stop_theta
        move = away * (self.config.mppi.retreat_speed_m_s / norm)
        return stop_theta + self._theta_of(np.tile(move, (self._T, 1)))

    def _transport(self, ctx: StepContext, samples: Samples) -> Samples:
        """Hook between scoring and weighting; vanilla MPPI keeps the samples as drawn."""
        return samples

    def plan(
        self, state: PlannerState, goal_ned_m: np.ndarray, distances: ObstacleDistance
    ) -> PlanResult:
        """One MPPI step from ``state`` toward ``goal_ned_m``; updates the warm start."""
        if not isinstance(state, PlannerState):
            raise PlannerError(f"state must be a PlannerState, got {type(state).__name__}")
        goal = finite_vector("goal_ned_m", goal_ned_m)
        if not isinstance(distances, ObstacleDistance):
            raise PlannerError("distances must provide distance() and distance_and_gradient()")
        ctx = StepContext(
            origin=self._dynamics.origin(state.pos_ned_m, state.vel_ned_m_s, state.loop),
            goal_ned_m=goal,
            obstacles=distances,
            geodesic=self._geodesic(state, goal, distances),
            stop_theta=self._stop_theta(state),
        )
        noise = scaled_normal(self._rng, self._K, self._sigma)  # (K, P, 3)
        if self.config.mppi.brake_sample:
            noise[-1] = ctx.stop_theta - self._mean
        if self.config.mppi.retreat_sample:
            noise[-2] = self._retreat_theta(state, distances, ctx.stop_theta) - self._mean
        samples = self._transport(ctx, self._evaluate(ctx, noise))
        w = softmax_weights(samples.cost, self.config.mppi.temperature)
        step = np.tensordot(w, samples.noise, axes=1)  # (P, 3)
        self._mean = self._mean + self.config.mppi.update_rate * step
        controls = self._lift(self._mean)
        if not np.all(np.isfinite(controls)):
            self.reset()
            raise PlannerError("planner produced non-finite controls; warm start reset")
        free = np.all(samples.d > self.cost_params.collision_distance_m, axis=1)
        return PlanResult(
            controls_ned_m_s=controls,
            dt_s=self._dt,
            path_ned_m=self._positions(ctx.origin, self._mean),
            samples_path_ned_m=samples.pos,
            sample_costs=samples.cost,
            collision_free_share=float(np.mean(free)),
        )

    def shift(self, elapsed_s: float) -> None:
        """Warm start: drop the part of the solution already flown (``elapsed_s`` seconds)."""
        if isinstance(elapsed_s, bool) or not np.isfinite(elapsed_s) or elapsed_s < 0:
            raise PlannerError(f"elapsed_s must be a finite number >= 0, got {elapsed_s!r}")
        self._mean = self._shift_matrix(float(elapsed_s)) @ self._mean

    def reset(self) -> None:
        """Forget the warm start (zero velocity everywhere)."""
        self._mean = np.zeros((self._num_params(), 3))
