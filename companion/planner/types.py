"""What goes into and comes out of a planner step."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.errors import PlannerError
from companion.planner.loop import LoopState


def finite_vector(name: str, value: np.ndarray, size: int = 3) -> np.ndarray:
    """A float copy of ``value`` with shape (size,), or PlannerError naming ``name``."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise PlannerError(f"{name} must be {size} numbers, got {value!r}") from None
    if arr.shape != (size,):
        raise PlannerError(f"{name} must have shape ({size},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise PlannerError(f"{name} must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class PlannerState:
    """Measured vehicle state in local NED, and (optional) the autopilot's velocity-loop
    state as the daemon's observer tracks it (None: cruising steadily at the velocity)."""

    pos_ned_m: np.ndarray  # (3,)
    vel_ned_m_s: np.ndarray  # (3,)
    loop: LoopState | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "pos_ned_m", finite_vector("pos_ned_m", self.pos_ned_m))
        object.__setattr__(self, "vel_ned_m_s", finite_vector("vel_ned_m_s", self.vel_ned_m_s))


@dataclass(frozen=True)
class PlanResult:
    """One planner step. controls[t] applies over [t * dt_s, (t + 1) * dt_s)."""

    controls_ned_m_s: np.ndarray  # (T, 3) velocity commands
    dt_s: float
    path_ned_m: np.ndarray  # (T+1, 3) predicted positions of the controls from the state
    samples_path_ned_m: np.ndarray  # (K, T+1, 3) final (post-SVGD) sampled trajectories
    sample_costs: np.ndarray  # (K,)
    collision_free_share: float  # share of final samples with no step at d <= collision dist.
