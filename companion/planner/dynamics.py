"""Linear prediction models: positions = x0 + free(state) + A @ controls, no time loop.

Every model is linear in the controls, so a whole batch of rollouts is one matrix product
(or a cumulative sum for the velocity model) and a perturbation of the controls moves the
rollout by a known matrix column; the SCP planner folds the spline into ``A``.
"""

from __future__ import annotations

import numpy as np

from companion.planner.loop import LoopModel, LoopState
from companion.planner.params import DynamicsParams
from companion.planner.sampling import velocity_rollout


class PointMassDynamics:
    """``velocity``: x[t+1] = x[t] + u[t] dt; ``acceleration``: first-order velocity lag;
    ``loop``: the autopilot's velocity loop (companion/planner/loop.py).

    Acceleration model: v[t+1] = (1 - a) v[t] + a u[t], a = 1 - exp(-dt / tau),
    x[t+1] = x[t] + v[t+1] dt, with v[0] the measured velocity.
    """

    def __init__(self, params: DynamicsParams, autopilot: str | None = None) -> None:
        self.params = params
        T = params.horizon_steps
        dt = params.dt_s
        self.loop: LoopModel | None = None
        if params.model == "loop":
            self.loop = LoopModel(params.loop_params(autopilot), dt)
            self.control_matrix = self.loop.control_matrix(T)
            return
        decay = 0.0 if params.model == "velocity" else float(np.exp(-dt / params.tau_s))
        lag = np.arange(T + 1)[:, None] - np.arange(T)[None, :]  # t - s
        # A[t, s] = dt * (1 - decay^(t - s)) for t > s, else 0: effect of u[s] on x[t].
        self.control_matrix = np.where(lag > 0, dt * (1.0 - decay ** np.maximum(lag, 0)), 0.0)
        # free[t] = dt * sum_{tau=1..t} decay^tau: effect of v0 on x[t].
        powers = decay ** np.arange(1, T + 1)
        self.free_response = np.concatenate([[0.0], dt * np.cumsum(powers)])  # (T+1,)

    def origin(self, pos0_ned_m: np.ndarray, vel0_ned_m_s: np.ndarray,
               loop_state: LoopState | None = None) -> np.ndarray:
        """Positions with zero control, (T+1, 3): x0 plus the motion already under way (the
        measured velocity, and for the loop model its internal state, steady when None)."""
        if self.loop is not None:
            return pos0_ned_m[None, :] + self.loop.free_response(
                self.params.horizon_steps, vel0_ned_m_s, loop_state)
        return pos0_ned_m[None, :] + self.free_response[:, None] * vel0_ned_m_s[None, :]

    def rollout(self, origin: np.ndarray, ctrl_ned_m_s: np.ndarray) -> np.ndarray:
        """Predicted positions. origin (T+1, 3), ctrl (..., T, 3) -> pos (..., T+1, 3)."""
        if self.params.model == "velocity":  # one compiled pass (sampling.velocity_rollout)
            lead, T = ctrl_ned_m_s.shape[:-2], ctrl_ned_m_s.shape[-2]
            ctrl = np.ascontiguousarray(ctrl_ned_m_s, dtype=float).reshape(-1, T, 3)
            pos = velocity_rollout(np.array(origin, dtype=float), ctrl, self.params.dt_s)
            return pos.reshape(*lead, T + 1, 3)
        return origin + self.control_matrix @ ctrl_ned_m_s
