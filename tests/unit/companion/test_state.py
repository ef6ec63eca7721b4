"""Vehicle state tracker: newest sample, freshness, pose interpolation for scan times."""

import math

import pytest

from companion.link.events import LandedStateChanged, LinkStatus, Odometry
from companion.state import VehicleStateTracker


def odom(t, north=0.0, yaw=0.0, alt=1.0, vn=0.0):
    return Odometry(t, [north, 0.0, -alt], [vn, 0.0, 0.0], yaw, "local_position_ned")


def test_freshness_before_and_after_first_sample():
    tr = VehicleStateTracker()
    assert tr.odometry_age_s(5.0) == math.inf and tr.heartbeat_age_s(5.0) == math.inf
    tr.update(odom(4.0))
    assert tr.odometry_age_s(5.0) == pytest.approx(1.0)


def test_out_of_order_sample_never_becomes_latest():
    tr = VehicleStateTracker()
    tr.update(odom(2.0, north=2.0))
    tr.update(odom(1.0, north=1.0))
    assert tr.odometry.time_s == 2.0
    assert tr.pose_at(1.5).pos_ned_m[0] == pytest.approx(1.5)


def test_pose_interpolation_wraps_yaw():
    tr = VehicleStateTracker()
    tr.update(odom(0.0, yaw=math.pi - 0.1))
    tr.update(odom(1.0, yaw=-math.pi + 0.1))
    p = tr.pose_at(0.5)
    assert abs(abs(p.yaw_rad) - math.pi) < 1e-9
    assert tr.pose_at(-3.0).yaw_rad == pytest.approx(math.pi - 0.1)
    assert tr.pose_at(9.0).yaw_rad == pytest.approx(-math.pi + 0.1)


def test_history_is_bounded():
    tr = VehicleStateTracker(history_s=1.0)
    for i in range(100):
        tr.update(odom(i * 0.1))
    assert tr.pose_at(0.0).time_s >= 8.9 - 1e-9
    assert tr.pose_at(0.0, max_gap_s=0.5) is None  # forgotten


def test_an_estimator_that_stopped_reporting_gives_no_pose():
    """A freeze repeats one sample (same time): a scan 1 s later would be placed where the
    vehicle was 1 s ago. Within the gap, the end sample as it is."""
    tr = VehicleStateTracker()
    for _ in range(3):
        tr.update(odom(5.0, north=3.0, vn=1.0))
    p = tr.pose_at(5.4, max_gap_s=0.5)
    assert p.time_s == 5.0 and p.pos_ned_m[0] == 3.0
    assert tr.pose_at(5.51, max_gap_s=0.5) is None
    assert tr.pose_at(4.49, max_gap_s=0.5) is None


def test_in_air_from_landed_state_or_altitude():
    tr = VehicleStateTracker()
    tr.update(odom(0.0, alt=2.0))
    assert not tr.in_air()  # not armed, no landed state
    tr.update(LandedStateChanged(0.1, "in_air"))
    assert tr.in_air()
    tr.update(LandedStateChanged(0.2, "on_ground"))
    assert not tr.in_air()


def test_link_status_and_unknown_events():
    tr = VehicleStateTracker()
    assert tr.update(LinkStatus(1.0, True, "heartbeat"))
    assert tr.link_connected
    assert not tr.update(object())
    with pytest.raises(ValueError, match="history_s"):
        VehicleStateTracker(history_s=0)
