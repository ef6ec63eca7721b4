"""SCP-MPPI and baselines: numpy/scipy with compiled (numba) hot loops, no MAVLink, no
simulator.

    planner = make_planner(PlannerConfig(kind="scp_svgd"), np.random.default_rng(0))
    result = planner.plan(PlannerState(pos, vel), goal_ned_m, CylinderDistance(cylinders))
    ... fly result.controls_ned_m_s[0] for one period ...
    planner.shift(period_s)

Modules: params (parameter dataclasses), dynamics (linear point mass), spline (T x M matrix),
cost (the paper's terms), goal (the geodesic cost-to-go goal term, beyond the paper),
obstacles (distance interface, cylinders, scan field), svgd, mppi
(the shared loop, vanilla MPPI), scp (SCP-MPPI with and without SVGD), kernels (the compiled
hot loops; ``warm_up`` compiles them before the first plan), memory (the heap setting a
planner applies once so large steps reuse their temporaries).
"""

import numpy as np

from companion.planner import kernels, sampling
from companion.planner.mppi import MppiPlanner
from companion.planner.obstacles import CylinderDistance, ObstacleDistance, ScanDistanceField
from companion.planner.params import (
    CostParams,
    DynamicsParams,
    MppiParams,
    PlannerConfig,
    ScpParams,
    SvgdParams,
)
from companion.planner.scp import ScpPlanner, ScpSvgdPlanner
from companion.planner.types import PlannerState, PlanResult


def warm_up() -> None:
    """Compile (or load from the cache) every compiled kernel with the argument types the
    planner passes, so that the first plan does not pay for it."""
    kernels.warm_up()
    sampling.warm_up()


Planner = MppiPlanner  # the common interface: plan(), shift(), reset()

_KINDS: dict[str, type[MppiPlanner]] = {
    "mppi": MppiPlanner,
    "scp": ScpPlanner,
    "scp_svgd": ScpSvgdPlanner,
}


def make_planner(config: PlannerConfig, rng: np.random.Generator) -> Planner:
    """The planner named by ``config.kind``, drawing its samples from ``rng``."""
    return _KINDS[config.kind](config, rng)


__all__ = [
    "CostParams",
    "CylinderDistance",
    "DynamicsParams",
    "MppiParams",
    "MppiPlanner",
    "ObstacleDistance",
    "PlanResult",
    "Planner",
    "PlannerConfig",
    "PlannerState",
    "ScanDistanceField",
    "ScpParams",
    "ScpPlanner",
    "ScpSvgdPlanner",
    "SvgdParams",
    "make_planner",
    "warm_up",
]
