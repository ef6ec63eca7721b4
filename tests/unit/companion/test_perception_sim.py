"""Perception against the simulator's LiDAR and OBSTACLE_DISTANCE encoder (the experiments'
path): conventions agree end to end, and the field matches the world's exact clearance."""

import math

import numpy as np
import pytest

from companion.perception import (
    ObstacleScan,
    Perception,
    PerceptionParams,
    ScanAssembler,
    scan_from_obstacle_distance,
    scan_to_points_ne,
)
from sim_bridge.mavlink.obstacle_distance import encode_obstacle_distance
from sim_bridge.physics.lidar import LidarParams, cast_scan

CYLINDERS = np.array([[4.0, 0.5, 0.4], [-3.0, 2.0, 0.3], [1.0, -5.0, 0.5], [6.0, 6.0, 0.35]])
POS = np.array([0.5, 0.2, -2.0])


def _surface_distance(pts_ne: np.ndarray) -> np.ndarray:
    """(P,) exact distance from each point to the nearest trunk surface."""
    d = np.hypot(
        pts_ne[:, None, 0] - CYLINDERS[None, :, 0], pts_ne[:, None, 1] - CYLINDERS[None, :, 1]
    )
    return (d - CYLINDERS[None, :, 2]).min(axis=1)


def _lidar(yaw_rad: float, beams: int = 360):
    return cast_scan(CYLINDERS, POS[:2], yaw_rad, LidarParams(beams=beams, range_max_m=12.0))


def _decode(msg: dict, time_s: float = 1.0) -> dict:
    return dict(
        time_s=time_s,
        distances_cm=msg["distances"],
        increment_deg=msg["increment"],
        increment_f=msg["increment_f"],
        angle_offset_deg=msg["angle_offset"],
        min_distance_cm=msg["min_distance"],
        max_distance_cm=msg["max_distance"],
        frame=msg["frame"],
    )


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, -135.0])
def test_direct_lidar_scan_points_lie_on_trunks(yaw_deg):
    yaw = math.radians(yaw_deg)
    lidar = _lidar(yaw)
    scan = ObstacleScan(
        0.0,
        lidar.bearings_frd_rad,
        lidar.ranges_m,
        "body_frd",
        lidar.range_min_m,
        lidar.range_max_m,
    )
    pts = scan_to_points_ne(scan, POS, yaw)
    assert len(pts) > 20
    assert np.abs(_surface_distance(pts)).max() < 1e-6


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, -135.0])
def test_coarse_obstacle_distance_round_trip(yaw_deg):
    yaw = math.radians(yaw_deg)
    (msg,) = encode_obstacle_distance(_lidar(yaw), sectors=72)
    (scan,) = ScanAssembler().add_scan(scan_from_obstacle_distance(**_decode(msg)))
    assert scan.ranges_m.shape == (72,)
    pts = scan_to_points_ne(scan, POS, yaw)
    ranges = np.hypot(*(pts - POS[:2]).T)
    # each element is the nearest beam in a 5-degree sector, drawn at the sector centre:
    # it is off the surface by at most the sector's half arc at that range (+ 1 cm rounding)
    bound = ranges * math.sin(math.radians(2.5)) + 0.011
    assert len(pts) >= 4
    assert np.all(np.abs(_surface_distance(pts)) <= bound)


def test_fine_obstacle_distance_assembles_one_revolution():
    yaw = math.radians(30.0)
    msgs = encode_obstacle_distance(_lidar(yaw, beams=720), sectors=72, fine=True)
    asm = ScanAssembler()
    out = [asm.add_scan(scan_from_obstacle_distance(**_decode(m))) for m in msgs]
    assert [len(o) for o in out] == [0] * (len(msgs) - 1) + [1]
    scan = out[-1][0]
    assert scan.ranges_m.shape == (288,)
    pts = scan_to_points_ne(scan, POS, yaw)
    ranges = np.hypot(*(pts - POS[:2]).T)
    bound = ranges * math.sin(math.radians(1.25 / 2)) + 0.011
    assert np.all(np.abs(_surface_distance(pts)) <= bound)


def test_fine_mode_with_unused_tail_assembles_one_revolution():
    msgs = encode_obstacle_distance(_lidar(0.0), sectors=36, fine=True)  # 2.5 deg, 90 deg each
    asm = ScanAssembler()
    out = [asm.add_scan(scan_from_obstacle_distance(**_decode(m))) for m in msgs]
    assert [len(o) for o in out] == [0, 0, 0, 1]
    scan = out[-1][0]
    assert scan.ranges_m.shape == (144,)
    deg = np.sort(np.rad2deg(scan.bearings_rad) % 360.0)
    np.testing.assert_allclose(deg, 2.5 * np.arange(144), atol=1e-9)


def test_field_from_daemon_path_matches_world_clearance():
    perception = Perception(PerceptionParams(shadow_depth_m=0.6))
    yaw = math.radians(20.0)
    msgs = encode_obstacle_distance(_lidar(yaw, beams=720), sectors=72, fine=True)
    asm = ScanAssembler()
    scans = [s for m in msgs for s in asm.add_scan(scan_from_obstacle_distance(**_decode(m)))]
    assert perception.add_scan(scans[0], POS, yaw)
    field = perception.field(POS[:2], now_s=1.0)
    # points on the way from the vehicle to the nearest trunk, 0.3 .. 1.5 m from its face
    c = CYLINDERS[0]
    u = (POS[:2] - c[:2]) / np.linalg.norm(POS[:2] - c[:2])
    pts_ne = c[:2] + (c[2] + np.linspace(0.3, 1.5, 7))[:, None] * u
    got = field.distance(np.column_stack([pts_ne, np.full(7, -2.0)]))
    assert np.abs(got - _surface_distance(pts_ne)).max() < 0.1
    assert perception.min_clearance_raw() == pytest.approx(
        np.linalg.norm(POS[:2] - c[:2]) - c[2], abs=0.02
    )


def test_same_scan_either_path_gives_same_points():
    yaw = math.radians(-60.0)
    lidar = _lidar(yaw, beams=72)  # beams exactly on sector centres
    direct = ObstacleScan(0.0, lidar.bearings_frd_rad, lidar.ranges_m, "body_frd", 0.15, 12.0)
    (msg,) = encode_obstacle_distance(lidar, sectors=72)
    decoded = scan_from_obstacle_distance(**_decode(msg, time_s=0.0))
    a = scan_to_points_ne(direct, POS, yaw)
    b = scan_to_points_ne(decoded, POS, yaw)
    np.testing.assert_allclose(a, b, atol=0.006)  # cm rounding
