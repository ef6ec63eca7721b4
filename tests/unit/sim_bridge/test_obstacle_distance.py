"""encode_obstacle_distance: sector convention (centre at angle_offset + j*increment), min
reduction, special values, fine mode, and agreement with ArduPilot's decoding rule."""

import numpy as np
import pytest

from sim_bridge.mavlink.obstacle_distance import UINT16_MAX, encode_obstacle_distance
from sim_bridge.physics.lidar import LidarParams, LidarScan, cast_scan


def _scan(bearings_deg, ranges_m, rmin=0.15, rmax=12.0):
    return LidarScan(np.radians(np.asarray(bearings_deg, float)), np.asarray(ranges_m, float),
                     rmin, rmax)


def test_coarse_fields_and_nothing_in_range():
    scan = _scan(np.arange(360), np.full(360, np.inf))
    (msg,) = encode_obstacle_distance(scan)
    assert msg["increment"] == 5 and msg["increment_f"] == 0.0 and msg["angle_offset"] == 0.0
    assert msg["frame"] == 12 and msg["min_distance"] == 15 and msg["max_distance"] == 1200
    assert msg["distances"] == [1201] * 72


def test_sector_is_centred_on_its_angle_and_half_open():
    ranges = np.full(360, np.inf)
    bearings = np.arange(360.0)
    ranges[358] = 3.0   # -2 deg: inside sector 0 [-2.5, 2.5)
    ranges[2] = 4.0     # +2 deg: sector 0 too -> min is 3.0
    ranges[90] = 5.0    # right: sector 18 (centre 90)
    (msg,) = encode_obstacle_distance(_scan(bearings, ranges))
    d = msg["distances"]
    assert d[0] == 300 and d[18] == 500
    assert d[1] == 1201 and d[71] == 1201
    # a beam exactly on a sector boundary (2.5 deg) belongs to the sector that starts there
    (msg2,) = encode_obstacle_distance(_scan([2.5, 180.0], [2.0, np.inf]))
    assert msg2["distances"][1] == 200 and msg2["distances"][0] == UINT16_MAX


def test_unknown_and_clamping():
    bearings = np.arange(360.0)
    ranges = np.full(360, np.inf)
    ranges[0:3] = np.nan
    ranges[358:360] = np.nan          # sector 0 all unknown
    ranges[5:10] = [np.nan, np.nan, 0.1, np.nan, np.nan]  # below range_min -> clamped to min
    ranges[10] = np.nan               # sector 2 mixes nan and inf -> nothing there
    (msg,) = encode_obstacle_distance(_scan(bearings, ranges))
    assert msg["distances"][0] == UINT16_MAX
    assert msg["distances"][1] == 15
    assert msg["distances"][2] == 1201


def test_fewer_sectors_pad_with_unknown_and_non_integer_increment():
    scan = _scan(np.arange(360.0), np.full(360, 7.0))
    (m36,) = encode_obstacle_distance(scan, sectors=36)
    assert m36["increment"] == 10 and m36["distances"][:36] == [700] * 36
    assert m36["distances"][36:] == [UINT16_MAX] * 36
    (m7,) = encode_obstacle_distance(scan, sectors=7)
    assert m7["increment"] == 0 and m7["increment_f"] == pytest.approx(360 / 7)


def test_fine_mode_four_quarters():
    bearings = np.arange(0, 360, 0.25)
    ranges = np.full(bearings.shape, np.inf)
    ranges[np.isclose(bearings, 91.25)] = 2.0
    msgs = encode_obstacle_distance(_scan(bearings, ranges), fine=True)
    assert [m["angle_offset"] for m in msgs] == [0.0, 90.0, 180.0, 270.0]
    assert all(m["increment_f"] == 1.25 and m["increment"] == 0 for m in msgs)
    # 91.25 deg = offset 90 + 1 * 1.25 -> element 1 of the second message
    assert msgs[1]["distances"][1] == 200
    assert sum(v == 200 for m in msgs for v in m["distances"]) == 1


def test_matches_ardupilot_decoding_of_a_cast_scan(rng):
    # ArduPilot AP_Proximity_MAV: mid_angle = j * increment + angle_offset, distance in cm.
    cyl = np.array([[5.0, 0.0, 0.75], [0.0, -3.0, 0.5]])  # ahead (north) and left (west)
    scan = cast_scan(cyl, np.zeros(2), 0.0, LidarParams(), rng)
    for fine in (False, True):
        best = {}
        for m in encode_obstacle_distance(scan, fine=fine):
            inc = m["increment_f"] or m["increment"]
            for j, v in enumerate(m["distances"][: min(round(360 / inc), 72)]):
                if m["min_distance"] <= v <= m["max_distance"]:
                    best[(j * inc + m["angle_offset"]) % 360] = v / 100
        nearest = min(best, key=best.get)
        assert nearest == pytest.approx(270.0, abs=1.3)
        assert best[nearest] == pytest.approx(2.5, abs=0.01)
        assert best[0.0] == pytest.approx(4.25, abs=0.01)
        assert not any(80 <= a <= 100 for a in best)  # nothing to the right
