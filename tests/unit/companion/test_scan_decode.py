"""OBSTACLE_DISTANCE / DISTANCE_SENSOR decoding: conventions, special values, rejections."""

import math

import numpy as np
import pytest

from companion.perception import (
    ObstacleScan,
    ScanRejected,
    scan_from_distance_sensor,
    scan_from_obstacle_distance,
)

UNKNOWN = 65535


def _msg(**changes):
    fields = dict(
        time_s=1.5,
        distances_cm=[UNKNOWN] * 72,
        increment_deg=5,
        increment_f=0.0,
        angle_offset_deg=0.0,
        min_distance_cm=20,
        max_distance_cm=1200,
        frame=12,
    )
    fields.update(changes)
    return fields


def _deg(scan: ObstacleScan) -> np.ndarray:
    return np.rad2deg(scan.bearings_rad) % 360.0


def test_sector_angles_start_at_offset_clockwise_from_forward():
    scan = scan_from_obstacle_distance(**_msg())
    assert scan.frame == "body_frd"
    assert scan.bearings_rad.shape == (72,)
    # element i points along angle_offset + i * increment: 0, 5, 10, ... (no half-width shift)
    np.testing.assert_allclose(_deg(scan)[:4], [0.0, 5.0, 10.0, 15.0], atol=1e-9)
    np.testing.assert_allclose(_deg(scan)[71], 355.0, atol=1e-9)
    assert scan.time_s == 1.5
    assert scan.range_min_m == pytest.approx(0.2)
    assert scan.range_max_m == pytest.approx(12.0)


def test_angle_offset_and_increment_f_override():
    msg = _msg(increment_deg=9, increment_f=2.5, angle_offset_deg=-90)
    scan = scan_from_obstacle_distance(**msg)
    # increment_f (2.5) wins over increment (9); element 10 at -90 + 25 = -65 deg
    assert np.rad2deg(scan.bearings_rad[10]) == pytest.approx(-65.0)
    assert np.rad2deg(scan.bearings_rad[0]) == pytest.approx(-90.0)
    # 360 / 2.5 = 144 > 72: fine mode, all 72 elements used, spanning 180 deg
    assert scan.bearings_rad.shape == (72,)


def test_used_sectors_ceil_of_360_over_increment():
    assert scan_from_obstacle_distance(**_msg(increment_deg=10)).ranges_m.shape == (36,)
    assert scan_from_obstacle_distance(**_msg(increment_deg=7)).ranges_m.shape == (52,)  # 51.4
    assert scan_from_obstacle_distance(**_msg(increment_deg=1)).ranges_m.shape == (72,)


def test_entries_beyond_used_sectors_are_ignored():
    d = [UNKNOWN] * 72
    d[36] = 100  # beyond the 36 sectors of a 10-degree message
    scan = scan_from_obstacle_distance(**_msg(increment_deg=10, distances_cm=d))
    assert np.isnan(scan.ranges_m).all()


def test_special_values():
    d = [UNKNOWN] * 72
    d[0] = 500  # hit at 5 m
    d[1] = 1201  # max + 1: nothing there
    d[2] = UNKNOWN  # unknown
    d[3] = 10  # below min_distance: unknown
    d[4] = 0  # 0 below min_distance: unknown
    d[5] = 20  # exactly min: hit
    d[6] = 1200  # exactly max: hit
    d[7] = 1500  # above max, not the no-obstacle code: unknown
    r = scan_from_obstacle_distance(**_msg(distances_cm=d)).ranges_m
    assert r[0] == pytest.approx(5.0)
    assert r[1] == np.inf
    assert np.isnan(r[2]) and np.isnan(r[3]) and np.isnan(r[4]) and np.isnan(r[7])
    assert r[5] == pytest.approx(0.2)
    assert r[6] == pytest.approx(12.0)


def test_uint16_max_is_unknown_even_when_max_distance_allows_it():
    d = [UNKNOWN] * 72
    r = scan_from_obstacle_distance(**_msg(distances_cm=d, max_distance_cm=65535)).ranges_m
    assert np.isnan(r).all()
    r = scan_from_obstacle_distance(**_msg(distances_cm=d, max_distance_cm=65534)).ranges_m
    assert np.isnan(r).all()  # max + 1 == UINT16_MAX: unknown wins


@pytest.mark.parametrize(("frame", "name"), [(12, "body_frd"), (0, "north"), (1, "north")])
def test_frames(frame, name):
    assert scan_from_obstacle_distance(**_msg(frame=frame)).frame == name


def test_accepts_numpy_integer_distances():
    d = np.full(72, 300, dtype=np.uint16)
    scan = scan_from_obstacle_distance(**_msg(distances_cm=d))
    np.testing.assert_allclose(scan.ranges_m, 3.0)


@pytest.mark.parametrize(
    ("changes", "reason"),
    [
        (dict(increment_deg=0, increment_f=0.0), "increment_zero"),
        (dict(increment_f=math.nan), "increment_f"),
        (dict(increment_f=-1.0), "increment_f"),
        (dict(increment_f=math.inf), "increment_f"),
        (dict(increment_deg=256), "increment"),
        (dict(increment_deg=-1), "increment"),
        (dict(min_distance_cm=500, max_distance_cm=400), "min_above_max"),
        (dict(max_distance_cm=0, min_distance_cm=0), "max_distance_zero"),
        (dict(max_distance_cm=70000), "max_distance"),
        (dict(min_distance_cm=-5), "min_distance"),
        (dict(distances_cm=[100] * 73), "too_many_sectors"),
        (dict(distances_cm=[100] * 200), "too_many_sectors"),
        (dict(distances_cm=[100] * 71), "distances_length"),
        (dict(distances_cm=[]), "distances_length"),
        (dict(distances_cm=[[100] * 72]), "distances_length"),
        (dict(distances_cm=[100.5] * 72), "distance_value"),
        (dict(distances_cm=[-1] + [100] * 71), "distance_value"),
        (dict(distances_cm=[70000] + [100] * 71), "distance_value"),
        (dict(distances_cm=[None] * 72), "distance_value"),
        (dict(frame=8), "frame"),
        (dict(frame=7), "frame"),
        (dict(frame=True), "frame"),
        (dict(angle_offset_deg=math.nan), "angle_offset"),
        (dict(angle_offset_deg="x"), "angle_offset"),
        (dict(time_s=math.nan), "time_not_finite"),
    ],
)
def test_malformed_obstacle_distance_rejected_with_reason(changes, reason):
    with pytest.raises(ScanRejected) as info:
        scan_from_obstacle_distance(**_msg(**changes))
    assert info.value.reason == reason
    assert isinstance(info.value, ValueError)
    assert reason in str(info.value)


@pytest.mark.parametrize(
    ("orientation", "bearing_deg"),
    [(0, 0), (1, 45), (2, 90), (4, 180), (6, 270), (7, 315), (12, 180)],
)
def test_distance_sensor_orientations(orientation, bearing_deg):
    scan = scan_from_distance_sensor(2.0, 350, 10, 800, orientation)
    assert scan is not None and scan.frame == "body_frd"
    assert scan.ranges_m.tolist() == [pytest.approx(3.5)]
    diff_rad = scan.bearings_rad[0] - np.deg2rad(bearing_deg)
    assert math.sin(diff_rad) == pytest.approx(0.0, abs=1e-9) and math.cos(diff_rad) > 0
    assert scan.range_max_m == pytest.approx(8.0)


@pytest.mark.parametrize("orientation", [24, 25])
def test_distance_sensor_vertical_is_ignored(orientation):
    assert scan_from_distance_sensor(2.0, 350, 10, 800, orientation) is None


def test_distance_sensor_special_values():
    assert np.isnan(scan_from_distance_sensor(0.0, UNKNOWN, 10, 800, 0).ranges_m[0])
    assert np.isnan(scan_from_distance_sensor(0.0, 5, 10, 800, 0).ranges_m[0])
    assert scan_from_distance_sensor(0.0, 801, 10, 800, 0).ranges_m[0] == np.inf
    assert scan_from_distance_sensor(0.0, 800, 10, 800, 0).ranges_m[0] == pytest.approx(8.0)
    invalid = scan_from_distance_sensor(0.0, 300, 10, 800, 0, signal_quality=1)
    assert np.isnan(invalid.ranges_m[0])
    good = scan_from_distance_sensor(0.0, 300, 10, 800, 0, signal_quality=90)
    assert good.ranges_m[0] == pytest.approx(3.0)


@pytest.mark.parametrize(
    ("args", "reason"),
    [
        ((0.0, 300, 10, 800, 100), "orientation"),
        ((0.0, 300, 10, 800, 9), "orientation"),
        ((0.0, 300, 900, 800, 0), "min_above_max"),
        ((0.0, 300, 0, 0, 0), "max_distance_zero"),
        ((0.0, -3, 10, 800, 0), "distance_value"),
        ((math.inf, 300, 10, 800, 0), "time_not_finite"),
    ],
)
def test_distance_sensor_malformed(args, reason):
    with pytest.raises(ScanRejected) as info:
        scan_from_distance_sensor(*args)
    assert info.value.reason == reason


def test_obstacle_scan_validation_and_read_only():
    scan = ObstacleScan(0.0, [0.0, 1.0], [1.0, np.inf], "north", 0.1, 10.0)
    with pytest.raises(ValueError, match="read-only"):
        scan.ranges_m[0] = 3.0
    with pytest.raises(ScanRejected, match="shape"):
        ObstacleScan(0.0, [0.0, 1.0], [1.0], "north", 0.1, 10.0)
    with pytest.raises(ScanRejected, match="frame"):
        ObstacleScan(0.0, [0.0], [1.0], "body", 0.1, 10.0)
    with pytest.raises(ScanRejected, match="range_negative"):
        ObstacleScan(0.0, [0.0], [-1.0], "north", 0.1, 10.0)
    with pytest.raises(ScanRejected, match="range_limits"):
        ObstacleScan(0.0, [0.0], [1.0], "north", 5.0, 1.0)
    with pytest.raises(ScanRejected, match="bearing_not_finite"):
        ObstacleScan(0.0, [np.nan], [1.0], "north", 0.1, 10.0)
