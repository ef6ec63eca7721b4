"""Planners on seeded toy problems: L=0 equals no SVGD, closed-loop flights, the wall claim."""

import numpy as np
import pytest

from companion.bench.speed import ray_cast_points_ne
from companion.errors import PlannerError
from companion.planner import (
    CylinderDistance,
    PlannerConfig,
    PlannerState,
    ScanDistanceField,
    make_planner,
)
from companion.planner.mppi import project_to_ball

TREES = np.array([[4.0, 0.3, 0.5], [6.0, -1.5, 0.5], [7.0, 1.5, 0.5]])
START = np.array([0.0, 0.0, -2.0])
GOAL = np.array([12.0, 0.0, -2.0])
PERIOD_S = 0.1


def test_l0_equals_scp_without_svgd(seed):
    svgd0 = PlannerConfig(kind="scp_svgd").with_changes(svgd={"iterations": 0})
    plain = PlannerConfig(kind="scp")
    a = make_planner(svgd0, np.random.default_rng(seed))
    b = make_planner(plain, np.random.default_rng(seed))
    state = PlannerState(START, np.zeros(3))
    for _ in range(3):
        ra, rb = (
            a.plan(state, GOAL, CylinderDistance(TREES)),
            b.plan(state, GOAL, CylinderDistance(TREES)),
        )
        np.testing.assert_array_equal(ra.controls_ned_m_s, rb.controls_ned_m_s)
        np.testing.assert_array_equal(ra.samples_path_ned_m, rb.samples_path_ned_m)
        a.shift(PERIOD_S)
        b.shift(PERIOD_S)


def test_result_shapes_and_path_consistency(rng):
    config = PlannerConfig(kind="scp_svgd").with_changes(dynamics={"model": "velocity"})
    planner = make_planner(config, rng)
    r = planner.plan(PlannerState(START, np.zeros(3)), GOAL, CylinderDistance(TREES))
    assert r.controls_ned_m_s.shape == (150, 3)
    assert r.path_ned_m.shape == (151, 3) and r.samples_path_ned_m.shape == (50, 151, 3)
    assert r.sample_costs.shape == (50,) and 0.0 <= r.collision_free_share <= 1.0
    np.testing.assert_allclose(r.path_ned_m[0], START)
    np.testing.assert_allclose(np.diff(r.path_ned_m, axis=0) / r.dt_s, r.controls_ned_m_s)


def test_shift_drops_flown_part(rng):
    planner = make_planner(PlannerConfig(kind="mppi"), rng)
    state = PlannerState(START, np.zeros(3))
    before = planner.plan(state, GOAL, CylinderDistance(TREES)).controls_ned_m_s
    planner.shift(5 * 0.05)
    np.testing.assert_allclose(planner._lift(planner._mean)[:-5], before[5:])
    np.testing.assert_allclose(planner._lift(planner._mean)[-5:], np.tile(before[-1], (5, 1)))


def _fly(config, seed, sensing):
    """Vehicle applies the first control each period; returns (reached, min clearance)."""
    planner = make_planner(config, np.random.default_rng(seed))
    truth = CylinderDistance(TREES)
    pos, vel = START.copy(), np.zeros(3)
    clearance = np.inf
    for _ in range(220):
        if sensing == "scan":
            points = ray_cast_points_ne(TREES, pos[:2])
            distances = ScanDistanceField.from_points(points, pos[:2])
        else:
            distances = truth
        result = planner.plan(PlannerState(pos, vel), GOAL, distances)
        vel = result.controls_ned_m_s[0]
        pos = pos + vel * PERIOD_S
        planner.shift(PERIOD_S)
        clearance = min(clearance, float(truth.distance(pos)))
        if np.linalg.norm(pos - GOAL) < 1.0:
            return True, clearance
    return False, clearance


PAPER = {  # the paper's planner: straight-line goal term, raw samples, full MPPI step
    "cost": {"goal_metric": "euclidean"},
    "mppi": {"project_samples": False, "brake_sample": False, "update_rate": 1.0},
}
CONFIGS = {  # _fly's vehicle takes the command at once: the velocity model matches it
    # vanilla MPPI flies this toy only as the paper runs it, tuned (measured: with the default
    # projection, stop sample and 0.3 step it parks at (5.7, 0.6) between the trunks)
    "mppi": PlannerConfig(kind="mppi").with_changes(
        cost=PAPER["cost"],
        mppi={**PAPER["mppi"], "num_samples": 300, "temperature": 1000.0,
              "noise_sigma_m_s": (1.0, 1.0, 0.2)},
        dynamics={"model": "velocity"},
    ),
    "scp": PlannerConfig(kind="scp"),
    "scp_svgd_analytic": PlannerConfig(kind="scp_svgd").with_changes(svgd={"gradient": "analytic"}),
    "scp_svgd_numeric": PlannerConfig(kind="scp_svgd"),
}


@pytest.mark.parametrize(
    "name, sensing",
    [
        ("mppi", "cylinders"),
        ("mppi", "scan"),
        ("scp", "cylinders"),
        ("scp", "scan"),
        ("scp_svgd_analytic", "cylinders"),
        ("scp_svgd_numeric", "scan"),
    ],
)
def test_closed_loop_reaches_goal_without_collision(name, sensing, seed):
    reached, clearance = _fly(CONFIGS[name], seed, sensing)
    assert reached
    assert clearance > 0.3  # the vehicle radius: no collision


WALL = np.array([[4.0, east, 0.4] for east in np.arange(-4.0, 4.01, 1.6)])


def _wall_share(kind, seed, gradient="numeric"):
    config = PlannerConfig(kind=kind).with_changes(svgd={"gradient": gradient}, **PAPER)
    planner = make_planner(config, np.random.default_rng(seed))
    state = PlannerState(np.array([0.0, 0.3, -2.0]), np.zeros(3))
    shares = [
        planner.plan(
            state, np.array([10.0, 0.0, -2.0]), CylinderDistance(WALL)
        ).collision_free_share
        for _ in range(3)
    ]
    return np.mean(shares[1:])  # after the warm start has turned toward the wall


def test_svgd_raises_collision_free_share_at_a_wall():
    seeds = range(8)
    with_svgd = np.mean([_wall_share("scp_svgd", s) for s in seeds])
    without = np.mean([_wall_share("scp", s) for s in seeds])
    # measured: ~0.75 with SVGD vs ~0.53 without (8 seeds); demand a clear 0.1
    assert with_svgd > without + 0.1


def test_analytic_svgd_raises_collision_free_share_at_a_wall():
    """The analytic gradient's collision ramp pushes colliding samples out (cost.CostGradient)."""
    seeds = range(8)
    with_svgd = np.mean([_wall_share("scp_svgd", s, gradient="analytic") for s in seeds])
    without = np.mean([_wall_share("scp", s) for s in seeds])
    # measured: ~0.75 with analytic SVGD vs ~0.53 without (8 seeds; ~0.47 with no ramp)
    assert with_svgd > without + 0.1


def test_project_to_ball_scales_only_rows_outside():
    theta = np.array([[3.0, 4.0, 0.0], [0.3, 0.4, 0.0], [0.0, 0.0, 0.0]])
    out = project_to_ball(theta, 1.5)
    np.testing.assert_allclose(out, [[0.9, 1.2, 0.0], [0.3, 0.4, 0.0], [0.0, 0.0, 0.0]])


def _mean_toward_a_far_goal(config, seed):
    """The warm-started mean (P, 3) after five steps toward a goal 100 m away."""
    planner = make_planner(config, np.random.default_rng(seed))
    state = PlannerState(START, np.zeros(3))
    for _ in range(5):
        planner.plan(state, np.array([100.0, 0.0, -2.0]), CylinderDistance(TREES))
        planner.shift(PERIOD_S)
    return planner._mean


@pytest.mark.parametrize("kind", ["mppi", "scp", "scp_svgd"])
def test_samples_and_mean_stay_within_the_speed_limit(kind, seed):
    """Far goal, wide noise: the goal term pulls every sample past u_max; none gets there."""
    config = PlannerConfig(kind=kind).with_changes(mppi={"noise_sigma_m_s": (3.0, 3.0, 1.0)})
    u_max = config.cost.speed_max_m_s
    projected = _mean_toward_a_far_goal(config, seed)
    assert np.linalg.norm(projected, axis=-1).max() <= u_max + 1e-9
    unprojected = _mean_toward_a_far_goal(
        config.with_changes(mppi={"project_samples": False}), seed
    )
    assert np.linalg.norm(unprojected, axis=-1).max() > u_max + 0.5  # the test can fail


FORWARD = np.array([1.5, 0.0, 0.0])  # m/s, NED
CLOSE_WALL = CylinderDistance(np.array([[2.0, east, 0.2] for east in np.arange(-6.0, 6.01, 0.3)]))


def _plan_at_the_close_wall(config, seed):
    """One step flying FORWARD, mean warm-started at FORWARD, 1.5 m before CLOSE_WALL."""
    planner = make_planner(config, np.random.default_rng(seed))
    planner._mean[:] = FORWARD
    state = PlannerState(START, FORWARD)
    return planner, state, planner.plan(state, GOAL, CLOSE_WALL)


def test_brake_sample_is_the_way_out_when_every_other_sample_collides(seed):
    """Flying at 1.5 m/s at a wall 1.5 m ahead with no noise: only the stop sample is free,
    and the mean moves update_rate of the way to it."""
    config = PlannerConfig(kind="scp").with_changes(
        mppi={"noise_sigma_m_s": (0.0, 0.0, 0.0)}, cost={"goal_metric": "euclidean"}
    )
    planner, state, result = _plan_at_the_close_wall(config, seed)
    collision_m = planner.cost_params.collision_distance_m
    free = np.all(CLOSE_WALL.distance(result.samples_path_ned_m[:, 1:]) > collision_m, axis=1)
    assert not free[:-1].any() and free[-1]  # K - 1 copies of the mean collide, stop does not
    rate = config.mppi.update_rate
    stop = planner._stop_theta(state)
    np.testing.assert_allclose(planner._mean, (1.0 - rate) * FORWARD + rate * stop, atol=1e-12)
    no_brake, _, _ = _plan_at_the_close_wall(
        config.with_changes(mppi={"brake_sample": False}), seed
    )
    np.testing.assert_allclose(no_brake._mean, np.tile(FORWARD, (4, 1)))  # nothing better


def test_stop_sample_counter_steers_the_px4_integrator(seed):
    """On PX4's loop a long cruise leaves an integral that zero setpoints would let drift on
    (2 m here): the stop sample takes it out and stops within about 0.6 m."""
    config = PlannerConfig(kind="scp").with_changes(cost={"goal_metric": "euclidean"})
    planner, state, _ = _plan_at_the_close_wall(config, seed)
    zero_path = planner._dynamics.origin(state.pos_ned_m, state.vel_ned_m_s)
    stop = planner._stop_theta(state)
    stop_path = zero_path + planner.rollout_matrix @ stop
    assert zero_path[-1, 0] - START[0] > 1.8
    assert stop_path[-1, 0] - START[0] < 0.8 and stop[0, 0] < -0.3  # it steers backwards
    acceleration = config.with_changes(dynamics={"model": "acceleration"})
    plain = make_planner(acceleration, np.random.default_rng(seed))
    np.testing.assert_array_equal(plain._stop_theta(state), 0.0)  # no integrator: zero


def test_svgd_moves_every_sample_but_the_stop(seed):
    """SCP-MPPI at the same wall: after the SVGD transport the last sample is still the stop
    (its rollout is the braked response from the measured state) and it is collision-free."""
    config = PlannerConfig(kind="scp_svgd").with_changes(cost={"goal_metric": "euclidean"})
    planner, state, result = _plan_at_the_close_wall(config, seed)
    stop_path = (planner._dynamics.origin(state.pos_ned_m, state.vel_ned_m_s)
                 + planner.rollout_matrix @ planner._stop_theta(state))
    np.testing.assert_allclose(result.samples_path_ned_m[-1], stop_path, atol=1e-12)
    assert np.all(CLOSE_WALL.distance(stop_path[1:]) > planner.cost_params.collision_distance_m)
    moved = result.samples_path_ned_m[:-1, -1] - stop_path[-1]
    assert np.abs(moved).max() > 0.1  # the others were sampled and transported


@pytest.mark.parametrize("value", [0.0, -0.1, 1.5, float("nan")])
def test_update_rate_must_be_in_zero_one(value):
    with pytest.raises(PlannerError, match=r"mppi\.update_rate"):
        PlannerConfig.from_dict({"mppi": {"update_rate": value}})


def test_switches_must_be_booleans():
    with pytest.raises(PlannerError, match=r"mppi\.brake_sample"):
        PlannerConfig.from_dict({"mppi": {"brake_sample": "yes"}})


def test_stop_sample_needs_a_second_sample():
    with pytest.raises(PlannerError, match=r"mppi\.num_samples must be >= 2"):
        PlannerConfig.from_dict({"mppi": {"num_samples": 1}})
    PlannerConfig.from_dict({"mppi": {"num_samples": 1, "brake_sample": False}})


def test_non_finite_samples_raise_a_planner_error_and_reset(rng):
    planner = make_planner(PlannerConfig(kind="scp_svgd"), rng)
    planner._mean[1, 0] = np.nan  # as if a step had blown up
    with pytest.raises(PlannerError, match="non-finite"):
        planner.plan(PlannerState(START, np.zeros(3)), GOAL, CylinderDistance(TREES))
    assert np.all(planner._mean == 0.0)


NEAR_TRUNK = CylinderDistance(np.array([[0.0, 0.8, 0.5]]))  # surface 0.3 m east of START


def test_retreat_sample_backs_away_from_the_nearest_obstacle(seed):
    """Inside the collision distance of a trunk to the east, hovering: the stop stays inside
    for the whole horizon, the retreat (sample K - 2) moves west and leaves it, and SVGD
    leaves it where it was put."""
    config = PlannerConfig(kind="scp_svgd").with_changes(
        mppi={"retreat_sample": True}, cost={"goal_metric": "euclidean"})
    planner = make_planner(config, np.random.default_rng(seed))
    state = PlannerState(START, np.zeros(3))
    result = planner.plan(state, GOAL, NEAR_TRUNK)
    collision_m = planner.cost_params.collision_distance_m
    d = NEAR_TRUNK.distance(result.samples_path_ned_m[:, 1:])  # (K, T)
    assert np.all(d[-1] <= collision_m)  # the stop never gets out
    retreat = result.samples_path_ned_m[-2]
    assert retreat[-1, 1] - START[1] < -1.0 and abs(retreat[-1, 0] - START[0]) < 0.1
    assert d[-2, -1] > collision_m and np.count_nonzero(d[-2] <= collision_m) < 40
    expected = (planner._dynamics.origin(state.pos_ned_m, state.vel_ned_m_s)
                + planner.rollout_matrix @ planner._retreat_theta(
                    state, NEAR_TRUNK, planner._stop_theta(state)))
    np.testing.assert_allclose(retreat, expected, atol=1e-9)


def test_retreat_sample_needs_the_stop_sample():
    with pytest.raises(PlannerError, match=r"mppi\.retreat_sample needs"):
        PlannerConfig.from_dict({"mppi": {"retreat_sample": True, "brake_sample": False}})
    with pytest.raises(PlannerError, match=r"mppi\.retreat_speed_m_s"):
        PlannerConfig.from_dict({"mppi": {"retreat_speed_m_s": 0.0}})
