"""Flight metrics on hand-made data with known answers."""

import math

import numpy as np
import pytest

from companion.bench import metrics


def test_path_length_of_a_right_angle():
    pos = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [3.0, 4.0, 0.0]])
    assert metrics.path_length_m(pos) == pytest.approx(7.0)
    assert metrics.path_length_m(pos[:1]) == 0.0


def test_clearance_is_surface_distance_minus_body_radius():
    cyl = np.array([[0.0, 0.0, 1.0], [10.0, 0.0, 0.5]])
    pos = np.array([[0.0, 3.0], [10.0, 1.0], [0.5, 0.0]])
    np.testing.assert_allclose(metrics.clearance_m(pos, cyl), [2.0, 0.5, -0.5])
    assert metrics.min_clearance_m(pos[:2], cyl, vehicle_radius_m=0.3) == pytest.approx(0.2)
    assert metrics.min_clearance_m(pos, np.zeros((0, 3))) == math.inf


def test_jerk_of_a_cubic_velocity_and_of_a_constant():
    dt = 0.01
    t = np.arange(0.0, 2.0, dt)
    # v = t^3 / 6 along north: jerk = d2v/dt2 = t, RMS over the interior ~ sqrt(mean(t^2)).
    vel = np.stack([t**3 / 6.0, np.zeros_like(t), np.zeros_like(t)], axis=1)
    expected = math.sqrt(np.mean(t[1:-1] ** 2))
    assert metrics.rms_jerk_m_s3(vel, dt) == pytest.approx(expected, rel=1e-3)
    assert metrics.rms_jerk_m_s3(np.ones((50, 3)), dt) == pytest.approx(0.0, abs=1e-9)
    # A ramp of constant acceleration has no jerk either.
    ramp = np.stack([2.0 * t, -t, 0.0 * t], axis=1)
    assert metrics.rms_jerk_m_s3(ramp, dt) == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(ValueError, match="dt_s"):
        metrics.rms_jerk_m_s3(vel, 0.0)


def test_average_speed():
    assert metrics.average_speed_m_s(10.0, 4.0) == 2.5
    assert metrics.average_speed_m_s(0.0, 0.0) == 0.0


def test_progress_monitor_flags_a_stall_but_not_steady_progress():
    mon = metrics.ProgressMonitor(window_s=5.0, progress_m=0.5)
    # Steady approach at 0.2 m/s: 0.5 m every 2.5 s, never stuck.
    assert not any(mon.update(0.1 * i, 20.0 - 0.02 * i) for i in range(300))
    stalled = metrics.ProgressMonitor(window_s=5.0, progress_m=0.5)
    flags = [stalled.update(0.1 * i, 10.0 + 0.1 * math.sin(i)) for i in range(100)]
    assert not flags[0] and flags[-1]
    assert flags.index(True) == 50
    with pytest.raises(ValueError, match="window_s"):
        metrics.ProgressMonitor(0.0, 1.0)


def test_mean_and_median_skip_non_finite():
    assert metrics.mean_or_nan([1.0, math.nan, 3.0]) == 2.0
    assert metrics.median_or_nan([5.0, math.inf, 1.0, 3.0]) == 3.0
    assert math.isnan(metrics.mean_or_nan([]))
