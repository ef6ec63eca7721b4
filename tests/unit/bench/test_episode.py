"""One closed-loop flight in a tiny world: deterministic, with sane metrics."""

import numpy as np
import pytest

from companion.bench.episode import EpisodeParams, Method, episode_seeds, run_episode
from sim_bridge.physics.vehicles import BY_NAME as VEHICLES
from sim_bridge.physics.world import World

TINY = World("tiny", np.array([[5.0, 0.3, 0.75], [9.0, -1.5, 0.75]]),
             np.array([0.0, 0.0, 1.5]), np.array([12.0, 0.0, 1.5]))
SCP = Method("scp_mppi_k50", "SCP-MPPI (K = 50)",
             {"kind": "scp_svgd", "mppi": {"num_samples": 50}})


def test_episode_reaches_the_goal_and_is_deterministic(seed):
    a = run_episode(TINY, SCP, trial=0, seed=seed, keep_snapshot=True)
    b = run_episode(TINY, SCP, trial=0, seed=seed)
    assert a.success and a.failure == ""
    # Sane metrics: the path is at least the straight line, speed within the vehicle's reach,
    # no contact, positive planner timing, one plan per control period.
    straight_m = float(np.linalg.norm(TINY.goal_ned_m - TINY.start_ned_m))
    assert straight_m - 0.5 <= a.path_length_m < 2.0 * straight_m
    assert 0.1 < a.avg_speed_m_s <= 5.0
    assert a.avg_speed_m_s == pytest.approx(a.path_length_m / a.flight_time_s)
    assert a.min_clearance_m > 0.0
    assert a.rms_jerk_m_s3 >= 0.0 and np.isfinite(a.rms_jerk_m_s3)
    assert a.planner_ms_median > 0.0
    period_s = EpisodeParams().control_period_s
    assert a.planner_steps == pytest.approx(a.flight_time_s / period_s, abs=1.0)
    assert a.final_dist_to_goal_m <= 0.5
    # Determinism: everything but wall time is identical.
    for key in ("success", "failure", "flight_time_s", "path_length_m", "min_clearance_m",
                "rms_jerk_m_s3", "planner_steps"):
        assert a.row()[key] == b.row()[key], key
    np.testing.assert_array_equal(a.path_ne_m, b.path_ne_m)
    assert a.snapshot is not None and b.snapshot is None
    assert a.snapshot.samples_path_ned_m.shape[0] == 50


def test_a_goal_behind_a_wall_is_stuck_not_a_success(seed):
    wall = np.array([[6.0, e, 0.75] for e in np.arange(-30.0, 30.1, 1.5)])
    world = World("wall", wall, np.array([0.0, 0.0, 1.5]), np.array([12.0, 0.0, 1.5]))
    params = EpisodeParams(timeout_s=30.0, stuck_window_s=5.0)
    r = run_episode(world, SCP, trial=0, seed=seed, params=params)
    assert not r.success
    assert r.failure in ("stuck", "timeout", "collision")
    assert r.failure != "timeout" or r.flight_time_s >= 30.0


def test_trials_get_different_seeds_and_bad_params_are_rejected():
    assert episode_seeds(0, 0)[0] != episode_seeds(0, 1)[0]
    assert episode_seeds(3, 2)[0] == episode_seeds(3, 2)[0]
    with pytest.raises(ValueError, match="sim_rate_hz"):
        EpisodeParams(control_rate_hz=10.0, sim_rate_hz=25.0)
    with pytest.raises(ValueError, match="timeout_s"):
        EpisodeParams(timeout_s=-1.0)


def test_goal_capture_finishes_the_flight_and_can_be_turned_off(seed):
    from companion.supervisor.capture import CaptureParams

    on = run_episode(TINY, SCP, trial=0, seed=seed)
    assert on.success and 0.0 < on.captured_s < on.flight_time_s
    off = run_episode(TINY, SCP, trial=0, seed=seed,
                      params=EpisodeParams(capture=CaptureParams(capture_radius_m=0.0)))
    assert off.captured_s == 0.0 and off.row()["captured_s"] == 0.0


def test_the_hard_clamp_follows_the_methods_limits(seed):
    # The planner asks for up to 3 m/s; the method's limits clamp every setpoint to 0.8 m/s,
    # without limits the supervisor's default 2 m/s clamp lets it fly faster.
    planner = {"kind": "scp_svgd", "mppi": {"num_samples": 20}, "cost": {"speed_max_m_s": 3.0}}

    def top_speed(r):  # fastest 0.1 s of the track (the vehicle overshoots a setpoint a little)
        return float(np.max(np.linalg.norm(np.diff(r.path_ne_m, axis=0), axis=1))) / 0.1

    drift = VEHICLES["px4"].drift_m_s  # the fitted drift's size (0.23 m/s) moves it as well

    slow = run_episode(TINY, Method("slow", "slow", planner, limits={"speed_max_m_s": 0.8}),
                       trial=0, seed=seed)
    fast = run_episode(TINY, Method("fast", "fast", planner), trial=0, seed=seed)
    assert slow.success and fast.success
    assert slow.avg_speed_m_s <= 0.8 and top_speed(slow) <= 0.8 * 1.15 + drift
    assert top_speed(fast) > 1.5 and fast.flight_time_s < slow.flight_time_s
