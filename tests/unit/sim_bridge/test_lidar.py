"""Ray casting against hand-computed cases, sensor limits, noise and dropout statistics."""

import math

import numpy as np
import pytest

from sim_bridge.physics.lidar import LidarParams, cast_scan, ray_ranges
from sim_bridge.physics.world import load_world

P = LidarParams()


def scan(cyl, pos=(0.0, 0.0), yaw=0.0, params=P, rng=None):
    return cast_scan(np.array(cyl, dtype=float), np.array(pos), yaw, params, rng)


def test_default_beams_and_bearings():
    s = scan([])
    assert s.bearings_frd_rad.shape == (360,)
    assert s.bearings_frd_rad[90] == pytest.approx(math.pi / 2)
    assert np.all(np.isinf(s.ranges_m))
    assert (s.range_min_m, s.range_max_m) == (0.15, 12.0)


def test_single_cylinder_ahead_at_known_range():
    s = scan([[5.0, 0.0, 0.75]])
    assert s.ranges_m[0] == pytest.approx(4.25)
    # beam 1 (1 deg right): closed form t = m.d - sqrt(r^2 - perp^2)
    b = math.radians(1.0)
    t = 5 * math.cos(b) - math.sqrt(0.75**2 - (5 * math.sin(b)) ** 2)
    assert s.ranges_m[1] == pytest.approx(t)
    assert np.isinf(s.ranges_m[180])


def test_occlusion_nearest_hit_wins_in_any_order():
    for cyl in ([[5.0, 0.0, 0.75], [10.0, 0.0, 0.75]], [[10.0, 0.0, 0.75], [5.0, 0.0, 0.75]]):
        assert scan(cyl).ranges_m[0] == pytest.approx(4.25)


def test_tangent_ray_hits_and_near_miss_misses():
    assert scan([[5.0, 1.0, 1.0]]).ranges_m[0] == pytest.approx(5.0)
    assert np.isinf(scan([[5.0, 1.001, 1.0]]).ranges_m[0])


def test_oblique_hit_and_miss():
    s = scan([[5.0, 5.0, 1.0]])
    assert s.ranges_m[45] == pytest.approx(math.sqrt(50.0) - 1.0)
    assert np.isinf(s.ranges_m[0]) and np.isinf(s.ranges_m[90])


def test_out_of_range_and_just_in_range():
    assert np.all(np.isinf(scan([[20.0, 0.0, 0.75]]).ranges_m))
    assert scan([[12.5, 0.0, 0.75]]).ranges_m[0] == pytest.approx(11.75)
    assert np.isinf(scan([[12.8, 0.0, 0.75]]).ranges_m[0])  # surface at 12.05 > 12


def test_cylinder_behind_is_seen_only_by_the_rear_beam():
    s = scan([[-5.0, 0.0, 0.75]])
    assert np.isinf(s.ranges_m[0])
    assert s.ranges_m[180] == pytest.approx(4.25)


def test_yaw_rotates_bearings_clockwise():
    # a trunk due north seen by a vehicle facing east (yaw +90 deg) is on its left: 270 deg FRD
    s = scan([[5.0, 0.0, 0.75]], yaw=math.pi / 2)
    assert s.ranges_m[270] == pytest.approx(4.25)
    assert np.isinf(s.ranges_m[0])
    # and a trunk due east is straight ahead
    assert scan([[0.0, 5.0, 0.75]], yaw=math.pi / 2).ranges_m[0] == pytest.approx(4.25)
    # with yaw 0, a trunk due east is on the right: 90 deg FRD
    assert scan([[0.0, 5.0, 0.75]]).ranges_m[90] == pytest.approx(4.25)


def test_below_min_range_is_unknown_and_inside_is_blind():
    s = scan([[0.85, 0.0, 0.75]])  # surface 0.10 m ahead < 0.15 m
    assert np.isnan(s.ranges_m[0])
    assert np.all(np.isnan(scan([[0.2, 0.0, 0.75]]).ranges_m))


def test_matches_ray_marching_in_a_forest():
    """Independent check: march each ray along the world's surface distance (sphere tracing)."""
    w = load_world("forest_c")
    pos, yaw = np.array([1.0, 0.5]), 0.3
    s = scan(w.cylinders, pos, yaw)
    for i in range(0, 360, 7):
        theta = yaw + s.bearings_frd_rad[i]
        d = np.array([math.cos(theta), math.sin(theta)])
        t = 0.0
        while t <= 12.0:
            c = float(w.clearance_m(pos + t * d))
            if c < 1e-9:
                break
            t += c
        expected = t if t <= 12.0 else math.inf
        assert s.ranges_m[i] == pytest.approx(expected, abs=1e-6), i


def test_culling_does_not_change_results(rng):
    w = load_world("forest_b")
    for pos in rng.uniform([-1, -6], [17, 6], size=(20, 2)):
        if w.clearance_m(pos) <= 0.0:
            continue
        s = scan(w.cylinders, pos, 1.0)
        full = ray_ranges(w.cylinders, pos, s.bearings_frd_rad + 1.0)
        full[full > 12.0] = np.inf
        full[full < 0.15] = np.nan
        np.testing.assert_array_equal(s.ranges_m, full)


def test_noise_statistics(seed):
    params = LidarParams(noise_std_m=0.05)
    cyl = [[8.0, 0.0, 4.0]]  # a wide trunk: ~60 beams hit
    exact = scan(cyl).ranges_m
    hit = np.isfinite(exact)
    rng = np.random.default_rng(seed)
    resid = np.concatenate([scan(cyl, params=params, rng=rng).ranges_m[hit] - exact[hit]
                            for _ in range(40)])
    assert resid.size > 2000
    assert abs(resid.mean()) < 0.005
    assert resid.std() == pytest.approx(0.05, rel=0.05)
    assert np.all(np.isinf(scan(cyl, params=params, rng=rng).ranges_m[~hit]))


def test_dropout_statistics_and_determinism(seed):
    params = LidarParams(dropout_prob=0.25)
    rng = np.random.default_rng(seed)
    share = np.mean([np.isnan(scan([], params=params, rng=rng).ranges_m) for _ in range(20)])
    assert share == pytest.approx(0.25, abs=0.02)
    a = scan([[5, 0, 0.75]], params=LidarParams(noise_std_m=0.1, dropout_prob=0.1),
             rng=np.random.default_rng(seed))
    b = scan([[5, 0, 0.75]], params=LidarParams(noise_std_m=0.1, dropout_prob=0.1),
             rng=np.random.default_rng(seed))
    np.testing.assert_array_equal(a.ranges_m, b.ranges_m)


def test_configurable_beam_count():
    s = scan([[0.0, 5.0, 0.75]], params=LidarParams(beams=72))
    assert s.ranges_m.shape == (72,)
    assert s.ranges_m[18] == pytest.approx(4.25)  # 18 * 5 deg = 90 deg, right


@pytest.mark.parametrize(
    "kwargs",
    [{"beams": 0}, {"beams": 1.5}, {"range_min_m": -1.0}, {"range_max_m": 0.1},
     {"noise_std_m": -0.1}, {"dropout_prob": 1.5}, {"range_max_m": math.nan}],
)
def test_bad_params_raise_value_error(kwargs):
    with pytest.raises(ValueError):
        LidarParams(**kwargs)


def test_bad_inputs_raise_value_error():
    with pytest.raises(ValueError, match="rng"):
        scan([], params=LidarParams(noise_std_m=0.1))
    with pytest.raises(ValueError, match="pos_ne_m"):
        scan([], pos=(math.nan, 0.0))
    with pytest.raises(ValueError, match="yaw"):
        scan([], yaw=math.inf)
