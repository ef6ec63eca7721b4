"""The compiled kernels return what the numpy / scipy forms return, on seeded inputs."""

import numpy as np
import pytest

from companion.planner import (
    CylinderDistance,
    PlannerConfig,
    PlannerState,
    ScanDistanceField,
    make_planner,
)
from companion.planner.goal import GeodesicGoal
from companion.planner.kernels import fd_state_costs, field_on_grid
from companion.planner.mppi import StepContext
from companion.planner.svgd import svgd_direction
from tests.unit.planner import oracles

GOAL_NED_M = np.array([14.0, 1.0, -2.0])


class Generic:
    """The field behind the bare ObstacleDistance protocol: the planners' numpy path."""

    def __init__(self, field: ScanDistanceField) -> None:
        self.field = field

    def distance(self, pts):
        return self.field.distance(pts)

    def distance_and_gradient(self, pts):
        return self.field.distance_and_gradient(pts)


def _forest_field(rng: np.random.Generator) -> ScanDistanceField:
    """A field from the surface points of 25 random trunks, around the origin."""
    centres = rng.uniform([-4.0, -8.0], [16.0, 8.0], size=(25, 2))
    centres = centres[np.hypot(*centres.T) > 2.0]
    angles = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
    ring = 0.4 * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    return ScanDistanceField.from_points((centres[:, None, :] + ring).reshape(-1, 2), np.zeros(2))


@pytest.mark.parametrize("geodesic", [True, False])
def test_fused_numeric_gradient_matches_numpy(rng, geodesic):
    field = _forest_field(rng)
    planner = make_planner(PlannerConfig(), np.random.default_rng(0))
    geo = None
    if geodesic:
        geo = GeodesicGoal.build(field, GOAL_NED_M, np.zeros(2), planner._cost.q, 0.5, 15.0,
                                 0.25, 4.0, 0.5)
    K, T, M = 50, 150, 4
    pos = np.zeros((K, T + 1, 3))
    # states spread over the forest, some past the grid's edge (the clamp) and some inside
    # the collision distance of a trunk
    pos[:, 1:, :2] = rng.uniform([-20.0, -20.0], [20.0, 20.0], size=(K, T, 2))
    hG = 0.01 * rng.uniform(size=(M, T))
    d = planner._cost.distances(pos, field)
    assert (d <= planner.cost_params.collision_distance_m).any()
    assert (np.abs(pos[:, 1:, :2]) > 15.0).any()
    ctx = StepContext(np.zeros((T + 1, 3)), GOAL_NED_M, field, geo)
    fused = planner._moved_ne_costs(ctx, pos, hG, d)
    generic = planner._moved_ne_costs(
        StepContext(np.zeros((T + 1, 3)), GOAL_NED_M, Generic(field), geo), pos, hG, d)
    assert np.abs(generic).max() > 1.0
    np.testing.assert_allclose(fused, generic, rtol=1e-9, atol=1e-7)


@pytest.mark.parametrize("geodesic", [True, False])
def test_fused_numeric_gradient_with_soft_margin_and_long_moves_matches_numpy(rng, geodesic):
    """The field path's vectorised in-cell pass with the soft margin on, and moves of both
    signs up to 3 field cells, so that many leave their cell (the looked-up pass)."""
    field = _forest_field(rng)
    config = PlannerConfig().with_changes(cost={"soft_margin_m": 0.5, "soft_margin_weight": 3.0})
    planner = make_planner(config, np.random.default_rng(0))
    geo = (GeodesicGoal.build(field, GOAL_NED_M, np.zeros(2), planner._cost.q, 0.5, 15.0,
                              0.25, 4.0, 0.5) if geodesic else None)
    K, T, M = 40, 150, 4
    pos = np.zeros((K, T + 1, 3))
    pos[:, 1:, :2] = rng.uniform([-20.0, -20.0], [20.0, 20.0], size=(K, T, 2))
    hG = 0.3 * rng.uniform(-1.0, 1.0, size=(M, T))
    d = planner._cost.distances(pos, field)
    p = planner.cost_params
    assert ((d > p.collision_distance_m) & (d < p.collision_distance_m + 0.5)).any()
    ctx = StepContext(np.zeros((T + 1, 3)), GOAL_NED_M, field, geo)
    fused = planner._moved_ne_costs(ctx, pos, hG, d)
    generic = planner._moved_ne_costs(
        StepContext(np.zeros((T + 1, 3)), GOAL_NED_M, Generic(field), geo), pos, hG, d)
    assert np.abs(generic).max() > 1.0
    np.testing.assert_allclose(fused, generic, rtol=1e-9, atol=1e-7)


@pytest.mark.parametrize("count", [0, 40])
def test_fused_numeric_gradient_on_cylinders_matches_numpy(rng, count):
    cylinders = CylinderDistance(np.column_stack([rng.uniform(-15.0, 15.0, size=(count, 2)),
                                                  rng.uniform(0.2, 0.8, size=count)]))
    planner = make_planner(PlannerConfig(), np.random.default_rng(0))
    geo = GeodesicGoal.build(_forest_field(rng), GOAL_NED_M, np.zeros(2), planner._cost.q, 0.5,
                             15.0, 0.25, 4.0, 0.5)
    K, T, M = 30, 150, 4
    pos = np.zeros((K, T + 1, 3))
    pos[:, 1:, :2] = np.cumsum(rng.normal(0.0, 0.3, size=(K, T, 2)), axis=1)  # walks
    hG = 0.05 * rng.uniform(-1.0, 1.0, size=(M, T))
    d = planner._cost.distances(pos, cylinders)
    if count:
        assert (d <= planner.cost_params.collision_distance_m).any()
    ctx = StepContext(np.zeros((T + 1, 3)), GOAL_NED_M, cylinders, geo)
    fused = planner._moved_ne_costs(ctx, pos, hG, d)
    generic = planner._moved_ne_costs(
        StepContext(np.zeros((T + 1, 3)), GOAL_NED_M, Generic(cylinders), geo), pos, hG, d)
    np.testing.assert_allclose(fused, generic, rtol=1e-9, atol=1e-9 * np.abs(generic).max())


@pytest.mark.parametrize("geodesic", [True, False])
def test_fused_batch_score_matches_numpy(rng, geodesic):
    field = _forest_field(rng)
    planner = make_planner(PlannerConfig(), np.random.default_rng(0))
    cost = planner._cost
    geo = (GeodesicGoal.build(field, GOAL_NED_M, np.zeros(2), cost.q, 0.5, 15.0, 0.25, 4.0, 0.5)
           if geodesic else None)
    pos = np.zeros((50, 151, 3))
    pos[:, 1:, :2] = rng.uniform([-20.0, -20.0], [20.0, 20.0], size=(50, 150, 2))
    pos[:, 1:, 2] = rng.uniform(-3.0, -1.0, size=(50, 150))
    ctrl = rng.normal(0.0, 1.2, size=(50, 150, 3))
    d, score = cost.score(pos, ctrl, field, GOAL_NED_M, geo)
    d_np, score_np = cost.score(pos, ctrl, Generic(field), GOAL_NED_M, geo)
    assert (d_np <= planner.cost_params.collision_distance_m).any()  # collisions counted too
    np.testing.assert_allclose(d, d_np, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(score, score_np, rtol=1e-10)


@pytest.mark.parametrize("count", [0, 40])
def test_fused_batch_score_on_cylinders_matches_numpy(rng, count):
    cylinders = np.column_stack([rng.uniform(-15.0, 15.0, size=(count, 2)),
                                 rng.uniform(0.2, 0.8, size=count)])
    exact = CylinderDistance(cylinders)
    cost = make_planner(PlannerConfig(), np.random.default_rng(0))._cost
    pos = np.zeros((30, 101, 3))
    pos[:, 1:, :2] = rng.uniform(-16.0, 16.0, size=(30, 100, 2))
    pos[:, 1:, 2] = rng.uniform(-3.0, -1.0, size=(30, 100))
    ctrl = rng.normal(0.0, 1.2, size=(30, 100, 3))
    d, score = cost.score(pos, ctrl, exact, GOAL_NED_M)
    d_np = cost.distances(pos, exact)
    score_np = cost.from_parts(pos, ctrl, d_np, GOAL_NED_M)
    if count:
        assert (d_np < 0).any()  # inside a trunk: negative distances, collisions counted
    np.testing.assert_allclose(d, d_np, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(score, score_np, rtol=1e-10)


@pytest.mark.parametrize("obstacles", ["field", "field+geodesic", "cylinders", "nothing"])
def test_compiled_analytic_gradient_matches_numpy(rng, obstacles):
    field = _forest_field(rng)
    planner = make_planner(PlannerConfig(), np.random.default_rng(0))
    cost = planner._cost
    geo = None
    if obstacles == "field+geodesic":
        geo = GeodesicGoal.build(field, GOAL_NED_M, np.zeros(2), cost.q, 0.5, 15.0, 0.25, 4.0,
                                 0.5)
    model = {"cylinders": CylinderDistance(np.column_stack([
        rng.uniform(-15.0, 15.0, size=(40, 2)), rng.uniform(0.2, 0.8, size=40)])),
        "nothing": CylinderDistance(np.zeros((0, 3)))}.get(obstacles, field)
    K, T, M = 40, 150, 4
    pos = np.zeros((K, T + 1, 3))
    # spread over the forest and past the grid's edge (its clamp), some in collision
    pos[:, 1:, :2] = rng.uniform(-20.0, 20.0, size=(K, T, 2))
    pos[:, 1:, 2] = rng.uniform(-3.0, -1.0, size=(K, T))
    ctrl = rng.normal(0.0, 1.2, size=(K, T, 3))
    G, B = rng.uniform(-0.1, 0.1, size=(T, M)), rng.uniform(-1.0, 1.0, size=(T, M))
    got = cost.theta_gradient(pos, ctrl, GOAL_NED_M, model, geo, G, B)
    generic = Generic(field) if model is field else model
    _, d, g = cost.gradient(pos, ctrl, GOAL_NED_M, generic, geo)
    want = G.T @ g.d_pos + B.T @ g.d_ctrl
    if obstacles != "nothing":
        assert (d <= planner.cost_params.collision_distance_m).any()
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


@pytest.mark.parametrize("K", [1, 2, 50])
def test_svgd_direction_matches_numpy(rng, K):
    x = rng.normal(0.0, 0.5, size=(K, 12))
    grad_logp = rng.normal(0.0, 1e-3, size=(K, 12))
    np.testing.assert_allclose(svgd_direction(x, grad_logp), oracles.svgd_direction(x, grad_logp),
                               rtol=1e-9, atol=1e-12)
    zero = np.zeros((K, 12))  # bandwidth 0 falls back to 1
    np.testing.assert_allclose(svgd_direction(zero, grad_logp),
                               oracles.svgd_direction(zero, grad_logp), rtol=1e-9, atol=1e-12)


def test_field_on_grid_matches_the_fields_lookup(rng):
    field = _forest_field(rng)
    n, step, origin = 121, 0.25, np.array([-18.0, -12.0])  # reaches past the field's edge
    got = field_on_grid(*field.kernel_grid(), origin[0], origin[1], step, n)
    axis = np.arange(n) * step
    want = field.distance_ne(origin[0] + axis[:, None], origin[1] + axis[None, :])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_fd_state_costs_match_numpy(rng):
    K, T, M = 50, 150, 4
    pos = rng.uniform(-10.0, 10.0, size=(K, T + 1, 3))
    ctrl = rng.normal(0.0, 1.2, size=(K, T, 3))  # about half the controls over 1.5 m/s
    hG = 0.01 * rng.uniform(-1.0, 1.0, size=(M, T))
    hB = 0.01 * rng.uniform(-1.0, 1.0, size=(M, T))
    args = (pos, ctrl, hG, hB, np.array([3.0, -1.0, -2.0]), np.array([0.5, 0.5, 2.0]),
            np.array([0.1, 0.2, 0.3]), 1.5, 10.0)
    got = fd_state_costs(*args)
    want = oracles.fd_state_costs(*args)
    speed_only = oracles.fd_state_costs(*args[:5], np.zeros(3), np.zeros(3), *args[7:])
    assert np.abs(speed_only).max() > 1.0  # some moves cross the limit (the step of C's 1)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def test_plans_on_the_compiled_and_the_numpy_path_agree(rng):
    field = _forest_field(rng)
    # a speed limit no sample reaches: projected samples sit exactly on |u| = u_max, where
    # the speed term steps by 1 and rounding decides the side (the step is tested above)
    config = PlannerConfig().with_changes(cost={"speed_max_m_s": 6.0})
    state = PlannerState(np.array([0.0, 0.0, -2.0]), np.array([0.5, 0.0, 0.0]))
    plans = []
    for obstacles in (field, Generic(field)):
        planner = make_planner(config, np.random.default_rng(3))
        for _ in range(5):
            result = planner.plan(state, GOAL_NED_M, obstacles)
            planner.shift(0.1)
        plans.append(result.controls_ned_m_s)
    assert np.abs(plans[0]).max() > 0.3
    np.testing.assert_allclose(plans[0], plans[1], atol=1e-6)


CHECK_WARM_UP = """
import numpy as np
from numba.core.registry import CPUDispatcher
from companion.planner import PlannerConfig, PlannerState, ScanDistanceField, grids, kernels
from companion.planner import make_planner, sampling, svgd, warm_up

def signatures():
    return {f"{m.__name__}.{n}": len(o.signatures) for m in (kernels, grids, svgd, sampling)
            for n, o in vars(m).items() if isinstance(o, CPUDispatcher)}

warm_up()
before = signatures()
rng = np.random.default_rng(0)
field = ScanDistanceField.from_points(rng.uniform(-10.0, 10.0, size=(300, 2)), np.zeros(2))
configs = [PlannerConfig().with_changes(svgd={"gradient": g}) for g in ("numeric", "analytic")]
configs.append(PlannerConfig(kind="mppi").with_changes(dynamics={"model": "velocity"}))
for config in configs:
    planner = make_planner(config, rng)
    state = PlannerState(np.array([0.0, 0.0, -2.0]), np.array([0.5, 0.0, 0.0]))
    for _ in range(3):
        planner.plan(state, np.array([14.0, 1.0, -2.0]), field)
        planner.shift(0.1)
after = signatures()
print({k: (before[k], after[k]) for k in before if before[k] != after[k]})
"""


def test_planning_compiles_nothing_beyond_warm_up():
    """The daemon compiles before its first tick (warm_up); a type seen only later (a
    read-only array is a type of its own) would compile mid-flight and hold every thread.
    In a fresh interpreter: earlier tests here have compiled whatever they used."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", CHECK_WARM_UP], capture_output=True,
                         text=True, timeout=240, check=True).stdout
    assert out.strip().splitlines()[-1] == "{}", out
