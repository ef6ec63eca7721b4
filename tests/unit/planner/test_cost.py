"""Each cost term on hand-made rollouts, and the analytic gradient against central differences."""

import numpy as np

from companion.planner import CylinderDistance, PlannerConfig, PlannerState, ScanDistanceField
from companion.planner.cost import (
    TrajectoryCost,
    collision_cost,
    control_cost,
    goal_cost,
    obstacle_cost,
    soft_margin_cost,
    speed_cost,
)
from companion.planner.kernels import fd_ne_costs
from companion.planner.mppi import StepContext
from companion.planner.params import CostParams
from companion.planner.scp import ScpSvgdPlanner


def test_goal_cost_sums_predicted_states_only():
    pos = np.array([[[9.0, 9.0, 9.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0]]])  # (1, T+1=3, 3)
    assert goal_cost(pos, np.zeros(3), np.array([1.0, 2.0, 3.0])) == 1.0 + 8.0


def test_control_cost_half_quadratic():
    ctrl = np.array([[[1.0, 2.0, 0.0], [0.0, 0.0, 2.0]]])
    assert control_cost(ctrl, np.array([1.0, 1.0, 0.5])) == 0.5 * (1 + 4 + 2)


def test_speed_cost_is_paper_indicator():
    ctrl = np.array([[[1.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 0.0, 2.5]]])
    # |u| = 1 (under 2), 3 (1 over), 2.5 (0.5 over): (1 + 10 * 1) + (1 + 10 * 0.5)
    assert speed_cost(ctrl, 2.0, 10.0) == 11.0 + 6.0


def test_obstacle_and_collision_terms():
    d = np.array([[2.0, 0.5, 0.01], [4.0, 4.0, 4.0]])
    np.testing.assert_allclose(obstacle_cost(d, 2.0, 0.05), [1.0 + 4.0 + 40.0, 1.5])
    np.testing.assert_allclose(collision_cost(d, 0.5, 1e5), [2e5, 0.0])


def _assert_fd_ne_is_a_reevaluation(cost, pos, tree, hG):
    """fd_ne_costs' change of the distance terms, every state moved by hG[0] north or east,
    against the numpy terms evaluated again at the moved states."""
    moved = fd_ne_costs(pos[:, 1:, 0], pos[:, 1:, 1], hG, *cost.kernel_args(tree, None))
    for axis in (0, 1):
        shifted = pos.copy()
        shifted[:, 1:, axis] += hG[0]
        change = (cost.obstacle_part(cost.distances(shifted, tree))
                  - cost.obstacle_part(cost.distances(pos, tree)))
        np.testing.assert_allclose(moved[:, 0, axis], change, rtol=1e-9, atol=1e-6)


def test_the_compiled_costs_count_collisions_as_the_numpy_formula_does():
    # a sample that crosses the trunk, one that grazes it, one clear of it: batch_costs (one
    # pass) against the numpy terms, then the numeric differences against a re-evaluation
    cost = TrajectoryCost(CostParams())
    T = 40
    t = np.arange(T + 1)[:, None] * 0.05
    tree = CylinderDistance(np.array([[1.0, 0.0, 0.3]]))
    pos = np.stack([np.concatenate([t * v, 0 * t + e, 0 * t], axis=1)
                    for v, e in ((3.0, 0.0), (1.0, 0.45), (0.5, 3.0))])
    ctrl = np.diff(pos, axis=1) / 0.05
    goal = np.array([5.0, 0.0, 0.0])
    d, fast = cost.score(pos, ctrl, tree, goal)
    np.testing.assert_allclose(fast, cost.from_parts(pos, ctrl, d, goal), rtol=1e-12)
    assert np.count_nonzero(d[:2] <= CostParams().collision_distance_m, axis=1).min() > 0
    hG = np.array([np.linspace(0.0, 0.3, T)])
    _assert_fd_ne_is_a_reevaluation(cost, pos, tree, hG)


def test_collision_costs_more_than_a_long_detour():
    cost = TrajectoryCost(CostParams())
    T = 150
    t = np.arange(T + 1)[:, None] * 0.05
    straight = np.concatenate([t * 1.0, 0 * t, 0 * t], axis=1)[None]  # through the tree
    detour = straight + np.array([0.0, 5.0, 0.0])  # 5 m to the side all the way
    goal = np.array([10.0, 0.0, 0.0])
    tree = CylinderDistance(np.array([[3.0, 0.0, 0.5]]))
    ctrl = np.tile([1.0, 0.0, 0.0], (1, T, 1))
    s = [cost.from_parts(p, ctrl, cost.distances(p, tree), goal) for p in (straight, detour)]
    assert s[0] > s[1]


def _setup(distances, rng):
    # the projection onto the speed ball is not part of the cost: test the cost alone
    config = PlannerConfig(kind="scp_svgd").with_changes(
        mppi={"num_samples": 8, "project_samples": False}
    )
    planner = ScpSvgdPlanner(config, rng)
    state = PlannerState(np.array([0.0, 0.3, -2.0]), np.zeros(3))
    ctx = StepContext(
        origin=planner._dynamics.origin(state.pos_ned_m, state.vel_ned_m_s),
        goal_ned_m=np.array([10.0, 0.0, -2.0]),
        obstacles=distances,
    )
    noise = rng.normal(size=(8, 4, 3)) * np.array([0.6, 0.6, 0.1]) + [1.0, 0.0, 0.0]
    return planner, ctx, noise


def _differences(planner, ctx, noise, h, central):
    grad = np.zeros_like(noise)
    base = planner._evaluate(ctx, noise).cost
    for m in range(noise.shape[1]):
        for j in range(3):
            e = np.zeros_like(noise)
            e[:, m, j] = h
            up = planner._evaluate(ctx, noise + e).cost
            low = planner._evaluate(ctx, noise - e).cost if central else base
            grad[:, m, j] = (up - low) / (2 * h if central else h)
    return grad


def _gradient_check(distances, rng):
    planner, ctx, noise = _setup(distances, rng)
    samples = planner._evaluate(ctx, noise)
    analytic = planner._analytic_gradient(ctx, samples)
    central = _differences(planner, ctx, noise, 1e-5, central=True)
    collides = np.any(samples.d <= planner.cost_params.collision_distance_m, axis=1)
    return analytic[~collides], central[~collides]


def test_analytic_gradient_matches_central_differences_cylinders(rng):
    analytic, central = _gradient_check(CylinderDistance(np.array([[4.0, 0.0, 0.5]])), rng)
    assert len(analytic) >= 4
    np.testing.assert_allclose(analytic, central, rtol=1e-4, atol=1e-3)


def test_analytic_gradient_matches_central_differences_scan_field(rng):
    from companion.bench.speed import ray_cast_points_ne

    cyl = np.array([[4.0, 0.0, 0.5], [6.0, 2.0, 0.5]])
    points = ray_cast_points_ne(cyl, np.zeros(2))
    field = ScanDistanceField.from_points(points, np.zeros(2))
    analytic, central = _gradient_check(field, rng)
    assert len(analytic) >= 4
    # the interpolant has kinks at cell edges: compare in norm, relative to the gradient size
    err = np.linalg.norm((analytic - central).reshape(len(analytic), -1), axis=1)
    size = np.linalg.norm(central.reshape(len(central), -1), axis=1)
    assert np.all(err <= 1e-3 * size + 1e-2)


def test_numeric_gradient_equals_full_forward_differences(rng):
    """The term-by-term shortcut equals re-evaluating the whole cost at each perturbation."""
    cyl = CylinderDistance(np.array([[4.0, 0.0, 0.5], [7.0, -1.0, 0.4]]))
    planner, ctx, noise = _setup(cyl, rng)
    numeric = planner._numeric_gradient(ctx, planner._evaluate(ctx, noise))
    full = _differences(planner, ctx, noise, planner.config.svgd.fd_step_m_s, central=False)
    np.testing.assert_allclose(numeric, full, rtol=1e-6, atol=1e-4)


def test_the_soft_margin_prices_clearance_inside_it_and_nothing_beyond():
    d = np.array([[1.0, 0.6, 0.5, 0.4, 0.3]])  # collision distance 0.4, margin 0.2
    expected = 50.0 * (0.0 + 0.0 + 0.25 + 1.0 + 1.0)
    np.testing.assert_allclose(soft_margin_cost(d, 0.4, 0.2, 50.0), [expected])
    np.testing.assert_allclose(soft_margin_cost(d, 0.4, 0.0, 50.0), [0.0])


def test_the_compiled_soft_margin_matches_the_numpy_cost_and_gradient():
    params = CostParams(safety_margin_m=0.05, soft_margin_m=0.25, soft_margin_weight=50.0)
    cost = TrajectoryCost(params)
    T = 40
    t = np.arange(T + 1)[:, None] * 0.05
    tree = CylinderDistance(np.array([[1.0, 0.0, 0.3]]))
    pos = np.stack([np.concatenate([t * v, 0 * t + e, 0 * t - 1.0], axis=1)
                    for v, e in ((1.0, 0.72), (1.2, -0.8), (0.8, 0.88))])  # 0.42-0.58 m off
    ctrl = np.diff(pos, axis=1) / 0.05
    goal = np.array([5.0, 0.0, -1.0])
    d, fast = cost.score(pos, ctrl, tree, goal)
    assert np.all(d > params.collision_distance_m)
    assert np.any(d < params.collision_distance_m + params.soft_margin_m)
    np.testing.assert_allclose(fast, cost.from_parts(pos, ctrl, d, goal), rtol=1e-12)
    hG = np.array([np.linspace(0.0, 0.02, T)])
    _assert_fd_ne_is_a_reevaluation(cost, pos, tree, hG)
    # the gradient's distance part against central differences of the cost
    _, _, grad = cost.gradient(pos, ctrl, goal, tree)
    h = 1e-6
    for k, step in ((0, 10), (1, 20)):
        for axis in (0, 1):
            up, low = pos.copy(), pos.copy()
            up[k, step + 1, axis] += h
            low[k, step + 1, axis] -= h
            numeric = (cost.from_parts(up, ctrl, cost.distances(up, tree), goal)[k]
                       - cost.from_parts(low, ctrl, cost.distances(low, tree), goal)[k]) / (2 * h)
            np.testing.assert_allclose(grad.d_pos[k, step, axis], numeric, rtol=1e-5, atol=1e-5)
    G, B = np.random.default_rng(0).standard_normal((2, T, 4))
    compiled = cost.theta_gradient(pos, ctrl, goal, tree, None, G, B)
    np.testing.assert_allclose(compiled, G.T @ grad.d_pos + B.T @ grad.d_ctrl, rtol=1e-9,
                               atol=1e-9)
