"""Scan -> north/east points: yaw rotation, body vs north frame, shadow behind each hit."""

import math

import numpy as np
import pytest

from companion.perception import ObstacleScan, scan_from_obstacle_distance, scan_to_points_ne

POS = np.array([10.0, 20.0, -5.0])


def _one_hit_message(element: int, distance_cm: int, frame: int) -> dict:
    d = [65535] * 72
    d[element] = distance_cm
    return dict(
        time_s=0.0,
        distances_cm=d,
        increment_deg=5,
        increment_f=0.0,
        angle_offset_deg=0.0,
        min_distance_cm=20,
        max_distance_cm=1200,
        frame=frame,
    )


@pytest.mark.parametrize(
    ("frame", "yaw_deg", "expected_ne"),
    [
        (12, 0.0, (10.0, 25.0)),  # body: right of a north-facing vehicle is east
        (12, 90.0, (5.0, 20.0)),  # body: right of an east-facing vehicle is south
        (12, -90.0, (15.0, 20.0)),  # body: right of a west-facing vehicle is north
        (0, 0.0, (10.0, 25.0)),  # north-aligned: bearing 90 is east whatever the yaw
        (0, 90.0, (10.0, 25.0)),
        (1, 90.0, (10.0, 25.0)),
    ],
)
def test_known_obstacle_lands_at_known_ned_point(frame, yaw_deg, expected_ne):
    scan = scan_from_obstacle_distance(**_one_hit_message(18, 500, frame))  # 18 * 5 = 90 deg
    pts = scan_to_points_ne(scan, POS, math.radians(yaw_deg))
    np.testing.assert_allclose(pts, [expected_ne], atol=1e-9)


def test_forward_beam_at_yaw_30_deg():
    scan = scan_from_obstacle_distance(**_one_hit_message(0, 200, 12))
    pts = scan_to_points_ne(scan, POS, math.radians(30.0))
    np.testing.assert_allclose(
        pts, [[10.0 + 2.0 * math.cos(math.pi / 6), 20.0 + 2.0 * math.sin(math.pi / 6)]], atol=1e-9
    )


def test_no_points_from_inf_or_nan():
    scan = ObstacleScan(0.0, [0.0, 1.0, 2.0], [np.inf, np.nan, 3.0], "north", 0.1, 10.0)
    pts = scan_to_points_ne(scan, POS, 0.0)
    assert pts.shape == (1, 2)
    empty = ObstacleScan(0.0, [0.0], [np.inf], "north", 0.1, 10.0)
    assert scan_to_points_ne(empty, POS, 0.0).shape == (0, 2)


def test_shadow_points_lie_behind_the_hit_along_the_ray():
    scan = ObstacleScan(0.0, [0.0, math.pi / 2], [4.0, 2.0], "north", 0.1, 10.0)
    pts = scan_to_points_ne(scan, POS, 0.0, shadow_depth_m=0.6, shadow_spacing_m=0.1)
    assert pts.shape == (2 * 7, 2)  # hit + 6 shadow points per hit
    north_beam = pts[np.isclose(pts[:, 1], 20.0)]
    np.testing.assert_allclose(np.sort(north_beam[:, 0]), 14.0 + 0.1 * np.arange(7), atol=1e-9)
    east_beam = pts[np.isclose(pts[:, 0], 10.0)]
    np.testing.assert_allclose(np.sort(east_beam[:, 1]), 22.0 + 0.1 * np.arange(7), atol=1e-9)


@pytest.mark.parametrize(
    ("pos", "yaw", "kwargs"),
    [
        ([np.nan, 0.0, 0.0], 0.0, {}),
        ([0.0, 0.0], 0.0, {}),
        ([0.0, 0.0, 0.0], math.inf, {}),
        ([0.0, 0.0, 0.0], 0.0, {"shadow_depth_m": -1.0}),
        ([0.0, 0.0, 0.0], 0.0, {"shadow_spacing_m": 0.0}),
    ],
)
def test_bad_pose_or_shadow_rejected(pos, yaw, kwargs):
    scan = ObstacleScan(0.0, [0.0], [3.0], "north", 0.1, 10.0)
    with pytest.raises(ValueError):
        scan_to_points_ne(scan, np.array(pos), yaw, **kwargs)
