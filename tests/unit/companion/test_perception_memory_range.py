"""A beam with no return says nothing beyond the sensor's range: remembered points farther
than range_max_m stay (PointMemory directly, and through Perception.add_scan)."""

import math

import numpy as np

from companion.perception import ObstacleScan, Perception, PointMemory


def test_no_return_beam_clears_only_up_to_range_max():
    mem = PointMemory(memory_s=10.0, max_points=100, voxel_m=0.1)
    mem.add(np.array([[5.0, 0.0], [15.0, 0.0]]), time_s=0.0)
    gone = mem.forget_seen_through(np.zeros(2), np.array([0.0]), np.array([math.inf]), 0.3,
                                   range_max_m=10.0)
    assert gone == 1
    np.testing.assert_allclose(mem.points(1.0), [[15.0, 0.0]])


def test_no_return_beam_with_a_negative_margin_still_stops_at_range_max():
    mem = PointMemory(memory_s=10.0, max_points=100, voxel_m=0.1)
    mem.add(np.array([[10.2, 0.0]]), time_s=0.0)  # 0.2 m beyond the sensor's range
    assert mem.forget_seen_through(np.zeros(2), np.array([0.0]), np.array([math.inf]), -0.3,
                                   range_max_m=10.0) == 0
    # a beam that hit something at 10 m forgets it (an older copy of that surface)
    assert mem.forget_seen_through(np.zeros(2), np.array([0.0]), np.array([10.0]), -0.3,
                                   range_max_m=10.0) == 1


def test_perception_keeps_points_beyond_the_lidar_range():
    perception = Perception()
    bearings = np.radians(np.arange(0.0, 360.0, 5.0))  # (72,)
    hit = np.full(72, np.inf)
    hit[0] = 9.0  # a trunk 9 m ahead, within range
    assert perception.add_scan(ObstacleScan(0.0, bearings, hit, "body_frd", 0.2, 10.0),
                               np.array([0.0, 0.0, -1.5]), 0.0)
    far_before = perception.points(0.1)
    assert np.any(np.isclose(far_before[:, 0], 9.0, atol=0.3))
    # moved 5 m south: the trunk is now 14 m away, beyond range_max_m; every beam is "no return"
    assert perception.add_scan(ObstacleScan(0.5, bearings, np.full(72, np.inf), "body_frd",
                                            0.2, 10.0), np.array([-5.0, 0.0, -1.5]), 0.0)
    kept = perception.points(0.6)
    assert np.any(np.isclose(kept[:, 0], 9.0, atol=0.3))
