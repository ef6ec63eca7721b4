"""The geodesic cost-to-go goal term: path lengths, gradients, unreachable goals, the planners."""

import numpy as np
import pytest

from companion.errors import PlannerError
from companion.planner import CylinderDistance, PlannerConfig, PlannerState, make_planner
from companion.planner.goal import GeodesicGoal
from companion.planner.mppi import StepContext
from companion.planner.params import CostParams
from companion.planner.scp import ScpSvgdPlanner

Q = np.array([1.0, 1.0, 5.0])
PLAIN = (0.0, 0.5)  # no clearance weight: the path length itself


def _build(obstacles, goal_ne_m, blocked_m=0.5, clearance=PLAIN) -> GeodesicGoal:
    """The goal term around a vehicle at the origin on the default 15 m / 0.25 m grid."""
    goal = np.array([*goal_ne_m, -2.0])
    return GeodesicGoal.build(obstacles, goal, np.zeros(2), Q, blocked_m, 15.0, 0.25, *clearance)


def _wall(north_m: float, east_lo_m: float, east_hi_m: float) -> CylinderDistance:
    """Thin trunks 0.1 m apart along east at ``north_m``: an east-west wall."""
    east = np.arange(east_lo_m, east_hi_m + 1e-9, 0.1)
    return CylinderDistance(np.stack([np.full_like(east, north_m), east, 0.0 * east], axis=1))


def test_open_ground_geodesic_is_straight_line_along_axis():
    goal = _build(CylinderDistance(np.zeros((0, 3))), (8.0, 0.0), blocked_m=0.6)
    np.testing.assert_allclose(goal.geodesic_ne(np.array([0.0, 3.0]), np.zeros(2)), [8.0, 5.0])
    # goal outside the grid: border distance to the goal plus the way to the border
    far = _build(CylinderDistance(np.zeros((0, 3))), (40.0, 0.0), blocked_m=0.6)
    assert far.geodesic_ne(np.array(0.0), np.array(0.0)) == pytest.approx(40.0)


def test_geodesic_around_a_wall_is_longer_and_matches_hand_value():
    # wall at north 5 from east -2 to 2; blocked out to 0.5 m: nodes with |east| <= 2.5 on the
    # rows 4.5 < north < 5.5 (north 4.5 and 5.5 themselves are at d = 0.5: blocked too).
    # From (5, -2.75) ... the shortest 8-connected path from (0, 0) to the goal (10, 0) rounds
    # a wall end: diagonal from (0, 0) to (2.75, -2.75), straight to (7.25, -2.75), diagonal to
    # (10, 0): 2 * 2.75 * sqrt(2) + 4.5 (octile, the 8-connected metric).
    wall = _wall(5.0, -2.0, 2.0)
    goal = _build(wall, (10.0, 0.0))
    geo = float(goal.geodesic_ne(np.array(0.0), np.array(0.0)))
    hand = 2 * 2.75 * np.sqrt(2) + 4.5
    assert geo > 10.0 + 1.0  # longer than the straight line
    assert abs(geo - hand) <= 0.25


def test_gradient_matches_central_differences():
    wall = _wall(5.0, -2.0, 2.0)
    goal = _build(wall, (10.0, 0.0))
    rng = np.random.default_rng(3)
    pos = np.concatenate([rng.uniform(-14, 14, (6, 9, 2)), rng.uniform(-3, -1, (6, 9, 1))], -1)
    pos[0, 3, :2] = [20.0, 3.0]  # outside the grid
    grad = goal.gradient(pos)  # (6, 8, 3)
    h = 1e-6
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        up = np.stack([goal.cost(_moved(pos, t, e)) for t in range(1, 9)], axis=1)
        low = np.stack([goal.cost(_moved(pos, t, -e)) for t in range(1, 9)], axis=1)
        np.testing.assert_allclose(grad[..., j], (up - low) / (2 * h), rtol=1e-4, atol=1e-4)


def _moved(pos, t, e):
    out = pos.copy()
    out[:, t] += e
    return out


def test_unreachable_goal_gives_finite_field_and_no_error():
    # goal inside a closed ring of trunks: the outside is cut off
    angles = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    ring = np.stack([8 + 2 * np.cos(angles), 2 * np.sin(angles), 0 * angles], axis=1)
    goal = _build(CylinderDistance(ring), (8.0, 0.0))
    assert np.all(np.isfinite(goal.values_m))
    inside = goal.geodesic_ne(np.array(8.5), np.array(0.0))
    outside = goal.geodesic_ne(np.array([3.0, 0.0]), np.array([0.0, 0.0]))
    assert inside < 1.0 and np.all(outside > 2.0) and outside[1] > outside[0]
    # everything blocked (the vehicle in a dense block, the goal outside the grid): still finite
    dense = _build(CylinderDistance(np.array([[0.0, 0.0, 30.0]])), (40.0, 0.0))
    assert np.all(np.isfinite(dense.values_m))


def test_geodesic_needs_equal_horizontal_weights():
    with pytest.raises(PlannerError, match="goal_weight"):
        CostParams(goal_metric="geodesic", goal_weight=(1.0, 2.0, 5.0))
    with pytest.raises(PlannerError, match="goal_metric"):
        CostParams(goal_metric="manhattan")


def _geo_setup(rng):
    config = PlannerConfig(kind="scp_svgd").with_changes(
        mppi={"num_samples": 8, "project_samples": False}, cost={"goal_metric": "geodesic"}
    )
    planner = ScpSvgdPlanner(config, rng)
    state = PlannerState(np.array([0.0, 0.3, -2.0]), np.zeros(3))
    wall = CylinderDistance(np.array([[5.0, e, 0.3] for e in np.arange(-1.0, 1.01, 0.5)]))
    goal = np.array([10.0, 0.0, -2.0])
    ctx = StepContext(
        origin=planner._dynamics.origin(state.pos_ned_m, state.vel_ned_m_s),
        goal_ned_m=goal,
        obstacles=wall,
        geodesic=planner._geodesic(state, goal, wall),
    )
    noise = rng.normal(size=(8, 4, 3)) * np.array([0.6, 0.6, 0.1]) + [1.0, 0.0, 0.0]
    return planner, ctx, noise


def test_planner_gradients_with_geodesic_goal(rng):
    planner, ctx, noise = _geo_setup(rng)
    samples = planner._evaluate(ctx, noise)
    analytic = planner._analytic_gradient(ctx, samples)
    numeric = planner._numeric_gradient(ctx, samples)
    h = planner.config.svgd.fd_step_m_s
    full = np.zeros_like(noise)
    central = np.zeros_like(noise)
    for m in range(4):
        for j in range(3):
            e = np.zeros_like(noise)
            e[:, m, j] = h
            full[:, m, j] = (planner._evaluate(ctx, noise + e).cost - samples.cost) / h
            e[:, m, j] = 1e-5
            up, low = planner._evaluate(ctx, noise + e).cost, planner._evaluate(ctx, noise - e).cost
            central[:, m, j] = (up - low) / 2e-5
    # the numeric shortcut equals re-evaluating the whole cost at each perturbation
    np.testing.assert_allclose(numeric, full, rtol=1e-6, atol=1e-4)
    free = np.all(samples.d > planner.cost_params.collision_distance_m, axis=1)
    assert free.sum() >= 4
    # the interpolant has kinks at cell edges: compare in norm, relative to the gradient size
    err = np.linalg.norm((analytic - central)[free].reshape(free.sum(), -1), axis=1)
    size = np.linalg.norm(central[free].reshape(free.sum(), -1), axis=1)
    assert np.all(err <= 1e-3 * size + 1e-2)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_geodesic_plan_rounds_a_wall_the_straight_line_term_stops_at(seed):
    """An 8 m wall across the way: after ten warm-started steps the geodesic plan passes a
    wall end (beyond north 5, |east| > 4), the paper's term ends in front of the wall."""
    wall = _wall(5.0, -4.0, 4.0)
    goal = np.array([10.0, 0.0, -2.0])
    state = PlannerState(np.array([0.0, 0.0, -2.0]), np.zeros(3))
    ends = {}
    for metric in ("geodesic", "euclidean"):
        # the goal terms compared on the first-order model the thresholds were set with
        config = PlannerConfig(kind="scp_svgd").with_changes(
            cost={"goal_metric": metric}, dynamics={"model": "acceleration"})
        planner = make_planner(config, np.random.default_rng(seed))
        for _ in range(10):
            result = planner.plan(state, goal, wall)
        ends[metric] = result.path_ned_m
    north, east = ends["geodesic"][-1, 0], ends["geodesic"][-1, 1]
    assert north > 5.0 and abs(east) > 4.0
    assert ends["euclidean"][:, 0].max() < 4.5


def test_clearance_weight_prefers_a_wide_gap_over_a_narrow_one():
    # a wall at north 5 from east -6 to 4 with a 1.4 m gap on the straight line (east
    # -0.7..0.7): unweighted the route goes straight through it, weighted it pays for passing
    # close to the trunks, so the gap costs more than its length
    wall = CylinderDistance(
        np.concatenate([_wall(5.0, -6.0, -0.7).cylinders, _wall(5.0, 0.7, 4.0).cylinders])
    )
    plain = _build(wall, (10.0, 0.0))
    weighted = _build(wall, (10.0, 0.0), clearance=(4.0, 0.5))
    start = np.array(0.0), np.array(0.0)
    assert float(plain.geodesic_ne(*start)) == pytest.approx(10.0, abs=0.3)
    assert float(weighted.geodesic_ne(*start)) > float(plain.geodesic_ne(*start)) + 0.5
    # far from every trunk the weight changes nothing but the path length behind it
    assert float(weighted.geodesic_ne(np.array(9.0), np.array(0.0))) == pytest.approx(1.0)


@pytest.mark.parametrize(
    "key, value",
    [("goal_grid_resolution_m", 0.05), ("goal_grid_resolution_m", 6.0),
     ("goal_grid_half_width_m", 31.0), ("goal_grid_clearance_weight", -1.0),
     ("goal_grid_clearance_width_m", 0.0)],
)
def test_goal_grid_sizes_are_bounded(key, value):
    """A grid too fine or too wide would take seconds per plan(); check-config says so."""
    with pytest.raises(PlannerError, match=rf"cost\.{key}"):
        CostParams(**{key: value})
