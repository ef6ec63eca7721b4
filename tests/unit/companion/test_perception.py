"""Point memory, Perception and the field it builds (checked against exact cylinder distances)."""

import math

import numpy as np
import pytest

from companion.perception import (
    ObstacleScan,
    Perception,
    PerceptionParams,
    PointMemory,
    ScanRejected,
    min_clearance_raw,
    scan_from_distance_sensor,
)

CYL = np.array([5.0, 1.0, 0.5])  # north_m, east_m, radius_m


def _cast(pos_ne: np.ndarray, bearings_ned: np.ndarray, cyl: np.ndarray, rmax: float) -> np.ndarray:
    """Exact ray / circle ranges (inf on a miss or beyond rmax)."""
    d = np.stack([np.cos(bearings_ned), np.sin(bearings_ned)], axis=-1)  # (B, 2)
    m = cyl[:2] - pos_ne
    t_ca = d @ m
    perp2 = m @ m - t_ca**2
    t = t_ca - np.sqrt(np.maximum(cyl[2] ** 2 - perp2, 0.0))
    hit = (perp2 <= cyl[2] ** 2) & (t > 0) & (t <= rmax)
    return np.where(hit, t, np.inf)


def _cylinder_scan(pos_ne, yaw_rad, beams=360, time_s=0.0) -> ObstacleScan:
    bearings = np.arange(beams) * (2 * math.pi / beams)
    ranges = _cast(np.asarray(pos_ne, float), bearings + yaw_rad, CYL, 12.0)
    return ObstacleScan(time_s, bearings, ranges, "body_frd", 0.15, 12.0)


def _exact(pts_ne: np.ndarray) -> np.ndarray:
    return np.hypot(pts_ne[:, 0] - CYL[0], pts_ne[:, 1] - CYL[1]) - CYL[2]


def test_field_matches_exact_cylinder_distance_near_the_visible_face():
    perception = Perception(PerceptionParams(shadow_depth_m=0.6))
    yaw = 0.3
    assert perception.add_scan(_cylinder_scan([0.0, 0.0], yaw), np.zeros(3), yaw)
    field = perception.field(np.zeros(2), now_s=0.1)
    # query points between the vehicle and the trunk, 0.2 .. 2.0 m from the visible face
    to_vehicle = -CYL[:2] / np.linalg.norm(CYL[:2])
    angles = np.linspace(-0.5, 0.5, 11)
    rot = np.stack([np.cos(angles), -np.sin(angles), np.sin(angles), np.cos(angles)], -1)
    dirs = rot.reshape(-1, 2, 2) @ to_vehicle  # (11, 2) around the line of sight
    gaps = np.linspace(0.2, 2.0, 10)
    pts_ne = (CYL[:2] + (CYL[2] + gaps[:, None, None]) * dirs[None]).reshape(-1, 2)
    pts = np.column_stack([pts_ne, np.full(len(pts_ne), -2.0)])
    got = field.distance(pts)
    err = np.abs(got - _exact(pts_ne))
    assert err.max() < 0.12, err.max()
    d, g = field.distance_and_gradient(pts)
    np.testing.assert_allclose(d, got, atol=1e-6)
    # the gradient points away from the trunk (within ~40 degrees: a node's value comes from
    # one of the equally near occupied cells, whose points sit anywhere in their cell)
    away = (pts_ne - CYL[:2]) / np.linalg.norm(pts_ne - CYL[:2], axis=1)[:, None]
    assert np.all(np.sum(g[:, :2] * away, axis=1) > 0.75)


def test_shadow_makes_the_trunk_solid():
    centre = np.array([[CYL[0], CYL[1], -2.0]])
    scan = _cylinder_scan([0.0, 0.0], 0.0)
    shell = Perception(PerceptionParams(shadow_depth_m=0.0))
    shell.add_scan(scan, np.zeros(3), 0.0)
    solid = Perception(PerceptionParams(shadow_depth_m=0.8))
    solid.add_scan(scan, np.zeros(3), 0.0)
    # without a shadow the trunk's centre looks ~ radius away from any obstacle (free!)
    assert shell.field(np.zeros(2), 0.0).distance(centre)[0] > 0.4
    assert solid.field(np.zeros(2), 0.0).distance(centre)[0] < 0.1


def test_memory_forgets_after_memory_s_and_refreshes_seen_points():
    mem = PointMemory(memory_s=4.0, max_points=100, voxel_m=0.1)
    mem.add(np.array([[1.0, 1.0], [2.0, 2.0]]), time_s=0.0)
    assert mem.points(3.9).shape == (2, 2)
    mem.add(np.array([[1.01, 1.02]]), time_s=3.0)  # same cell seen again: newest wins
    pts = mem.points(4.5)
    np.testing.assert_allclose(pts, [[1.01, 1.02]])
    assert mem.points(7.5).shape == (0, 2)
    mem.add(np.empty((0, 2)), time_s=8.0)
    assert len(mem) == 0


def test_memory_cap_keeps_the_newest_points():
    mem = PointMemory(memory_s=10.0, max_points=10, voxel_m=0.1)
    for k in range(4):
        mem.add(np.column_stack([np.arange(5) + 0.05, np.full(5, k + 0.05)]), time_s=float(k))
    pts = mem.points(4.0)
    assert pts.shape == (10, 2)
    assert set(np.round(pts[:, 1] - 0.05).astype(int)) == {2, 3}


def test_memory_voxel_downsamples():
    mem = PointMemory(memory_s=10.0, max_points=1000, voxel_m=0.5)
    mem.add(np.random.default_rng(1).uniform(0.0, 1.0, (200, 2)), time_s=0.0)
    assert len(mem) == 4


def test_memory_rejects_bad_input():
    with pytest.raises(ValueError, match="memory_s"):
        PointMemory(0.0, 10, 0.1)
    with pytest.raises(ValueError, match="max_points"):
        PointMemory(1.0, 0, 0.1)
    mem = PointMemory(1.0, 10, 0.1)
    with pytest.raises(ValueError, match="finite"):
        mem.add(np.array([[np.nan, 0.0]]), 0.0)


def test_newer_scan_forgets_points_it_sees_through():
    mem = PointMemory(memory_s=10.0, max_points=100, voxel_m=0.1)
    mem.add(np.array([[3.0, 0.0], [0.0, 3.0]]), time_s=0.0)
    origin = np.zeros(2)
    # a beam ending just beyond the point (within the margin) keeps it; unknown keeps it
    assert mem.forget_seen_through(origin, np.array([0.0]), np.array([3.2]), 0.3) == 0
    assert mem.forget_seen_through(origin, np.array([0.0]), np.array([np.nan]), 0.3) == 0
    # a beam 2 degrees off passes 0.1 m from the point: too far to claim it saw through
    assert mem.forget_seen_through(origin, np.radians([2.0]), np.array([np.inf]), 0.3) == 0
    # the north beam sees far beyond (3, 0): forgotten; the east point is out of view: kept
    assert mem.forget_seen_through(origin, np.array([0.0, math.pi]), np.array([8.0, 8.0]), 0.3) == 1
    np.testing.assert_allclose(mem.points(1.0), [[0.0, 3.0]])


def test_negative_margin_forgets_older_copies_of_the_surface_a_beam_hits_now():
    mem = PointMemory(memory_s=10.0, max_points=100, voxel_m=0.1)
    mem.add(np.array([[3.0, 0.0], [0.0, 3.5]]), time_s=0.0)
    origin = np.zeros(2)
    # beams ending 0.2 m (north) and 0.5 m (east) short of the points: +0.3 keeps both; -0.3
    # forgets the north one (a drifted copy of the trunk hit at 2.8 m), the east one stays
    beams = np.array([0.0, 0.5 * math.pi]), np.array([2.8, 3.0])
    assert mem.forget_seen_through(origin, *beams, 0.3) == 0
    assert mem.forget_seen_through(origin, *beams, -0.3) == 1
    np.testing.assert_allclose(mem.points(1.0), [[0.0, 3.5]])


def test_narrow_sensor_remembers_obstacles_out_of_view():
    perception = Perception(PerceptionParams(memory_s=3.0, shadow_depth_m=0.0))
    ahead = scan_from_distance_sensor(0.0, 300, 10, 800, orientation=0)
    assert perception.add_scan(ahead, np.zeros(3), 0.0)  # obstacle 3 m north
    clear = scan_from_distance_sensor(1.0, 801, 10, 800, orientation=0)
    assert perception.add_scan(clear, np.zeros(3), math.pi / 2)  # turned east: nothing there
    obstacle = np.array([[3.0, 0.0, 0.0]])
    assert perception.field(np.zeros(2), 1.0).distance(obstacle)[0] < 0.05
    assert perception.field(np.zeros(2), 3.5).distance(obstacle)[0] > 100.0  # forgotten
    # looking north again with nothing there clears it at once
    perception.add_scan(scan_from_distance_sensor(1.5, 801, 10, 800, 0), np.zeros(3), 0.0)
    assert perception.field(np.zeros(2), 1.5).distance(obstacle)[0] > 100.0


def test_points_follow_the_vehicle_pose_across_scans():
    perception = Perception(PerceptionParams(shadow_depth_m=0.0))
    for k, north in enumerate([0.0, 1.0, 2.0]):
        scan = _cylinder_scan([north, 0.0], 0.0, time_s=0.1 * k)
        perception.add_scan(scan, np.array([north, 0.0, -2.0]), 0.0)
    pts = perception.points(0.2)
    assert np.abs(_exact(pts)).max() < 0.05  # every remembered hit is on the trunk surface


def test_rejections_are_counted_not_raised():
    perception = Perception()
    scan = ObstacleScan(1.0, [0.0], [2.0], "north", 0.1, 10.0)
    assert not perception.add_scan(scan, np.array([np.nan, 0.0, 0.0]), 0.0)
    assert not perception.add_scan(scan, np.zeros(3), math.nan)
    assert not perception.add_scan(scan, "north", None)
    assert perception.add_scan(scan, np.zeros(3), 0.0)
    older = ObstacleScan(0.5, [0.0], [2.0], "north", 0.1, 10.0)
    assert not perception.add_scan(older, np.zeros(3), 0.0)
    assert not perception.add_scan(None, np.zeros(3), 0.0)
    perception.note_rejected(ScanRejected("increment_zero", "increment and increment_f are 0"))
    assert perception.rejected_counts == {
        "pose": 3,
        "out_of_order": 1,
        "not_a_scan": 1,
        "increment_zero": 1,
    }
    assert perception.latest_scan is scan


def test_min_clearance_raw():
    assert min_clearance_raw(ObstacleScan(0, [0, 1, 2], [3.0, 1.2, np.inf], "north", 0, 5)) == 1.2
    assert min_clearance_raw(ObstacleScan(0, [0, 1], [np.inf, np.nan], "north", 0, 5)) == math.inf
    assert math.isnan(min_clearance_raw(ObstacleScan(0, [0, 1], [np.nan] * 2, "north", 0, 5)))
    perception = Perception()
    assert math.isnan(perception.min_clearance_raw())
    perception.add_scan(ObstacleScan(0, [0.0], [0.7], "north", 0, 5), np.zeros(3), 0.0)
    assert perception.min_clearance_raw() == pytest.approx(0.7)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        (dict(memory_s=0.0), "memory_s"),
        (dict(memory_s=math.nan), "memory_s"),
        (dict(max_points=0), "max_points"),
        (dict(max_points=2.5), "max_points"),
        (dict(grid_resolution_m=-0.1), "grid_resolution_m"),
        (dict(grid_half_size_m=0.05), "grid_resolution_m"),
        (dict(shadow_depth_m=-1.0), "shadow_depth_m"),
        (dict(see_through_margin_m=math.inf), "see_through_margin_m"),
    ],
)
def test_params_validation_names_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        PerceptionParams(**kwargs)
