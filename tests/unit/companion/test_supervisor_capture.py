"""Goal capture (companion.supervisor.capture): the zone, the clear line and the approach; the
altitude hold."""

import numpy as np
import pytest

from companion.supervisor.capture import (
    CaptureParams,
    capture_velocity,
    hold_altitude,
    in_capture_zone,
    segment_clearance_m,
)

GOAL = np.array([10.0, 0.0, -1.5])
P = CaptureParams()


def test_the_zone_is_horizontal_and_radius_zero_turns_it_off():
    assert in_capture_zone(np.array([8.1, 0.0, -1.5]), GOAL, P)
    assert in_capture_zone(np.array([8.1, 0.0, -4.5]), GOAL, P)  # 3 m above: still inside
    assert not in_capture_zone(np.array([7.9, 0.0, -1.5]), GOAL, P)
    assert in_capture_zone(np.array([7.9, 0.0, -1.5]), GOAL, P, extra_m=0.2)
    off = CaptureParams(capture_radius_m=0.0)
    assert not in_capture_zone(GOAL, GOAL, off)
    assert capture_velocity(GOAL + np.array([0.5, 0.0, 0.0]), GOAL, np.zeros((0, 2)), off) is None


def test_segment_clearance_by_hand():
    a, b = np.array([0.0, 0.0]), np.array([2.0, 0.0])
    pts = np.array([[1.0, 0.7], [3.0, 0.0], [-1.0, -1.0]])
    assert segment_clearance_m(a, b, pts) == pytest.approx(0.7)
    assert segment_clearance_m(a, b, pts[1:]) == pytest.approx(1.0)  # beyond the end
    assert segment_clearance_m(a, a, pts[2:]) == pytest.approx(np.sqrt(2.0))  # a point
    assert segment_clearance_m(a, b, np.zeros((0, 2))) == np.inf


def test_capture_flies_straight_at_the_goal_only_on_a_clear_line():
    pos = np.array([8.5, 0.0, -2.5])  # 1.5 m short, 1 m high
    vel = capture_velocity(pos, GOAL, np.array([[9.0, 2.0]]), P)
    assert vel is not None
    assert vel[0] == pytest.approx(1.0) and vel[1] == pytest.approx(0.0)  # capped at 1 m/s
    assert vel[2] == pytest.approx(1.0)  # down, P on the altitude error
    close = capture_velocity(pos + np.array([1.2, 0.0, 0.0]), GOAL, np.zeros((0, 2)), P)
    np.testing.assert_allclose(close[:2], [0.3, 0.0])  # gain 1 /s below the cap
    # a point 0.5 m beside the line: the planner keeps flying
    assert capture_velocity(pos, GOAL, np.array([[9.0, 0.5]]), P) is None
    assert capture_velocity(pos, GOAL + np.array([0.0, 0.0, np.nan]), np.zeros((0, 2)), P) is None
    with pytest.raises(ValueError):
        CaptureParams(capture_speed_m_s=0.0)


def test_altitude_hold_replaces_the_plans_vertical_speed_only():
    plan = np.array([1.2, -0.4, 0.02])
    # 0.9 m below the waypoint (down is +z): climb at 0.9 m/s; north / east as planned
    np.testing.assert_allclose(hold_altitude(plan, np.array([0.0, 0.0, -0.6]), GOAL, P),
                               [1.2, -0.4, -0.9])
    np.testing.assert_allclose(hold_altitude(plan, np.array([0.0, 0.0, -2.0]), GOAL, P),
                               [1.2, -0.4, 0.5])
    # off, or nothing to hold to: the plan's own
    off = CaptureParams(altitude_gain_1_s=0.0)
    for pos, goal, params in ((np.array([0.0, 0.0, -0.6]), GOAL, off), (None, GOAL, P),
                              (np.array([0.0, 0.0, np.nan]), GOAL, P),
                              (np.array([0.0, 0.0, -0.6]), None, P)):
        np.testing.assert_array_equal(hold_altitude(plan, pos, goal, params), plan)
    with pytest.raises(ValueError, match="altitude_gain_1_s"):
        CaptureParams(altitude_gain_1_s=-1.0)
