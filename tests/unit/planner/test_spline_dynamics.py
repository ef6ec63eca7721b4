"""The spline matrix reproduces scipy's CubicSpline; the dynamics match their closed forms."""

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from companion.planner.dynamics import PointMassDynamics
from companion.planner.params import DynamicsParams
from companion.planner.spline import knot_times_s, spline_matrix


@pytest.mark.parametrize("bc", ["not-a-knot", "natural", "clamped"])
@pytest.mark.parametrize("M", [2, 3, 4, 7])
def test_spline_matrix_matches_cubic_spline_and_hits_knots(bc, M, rng):
    knots = knot_times_s(M, 150, 0.05)
    times = np.arange(150) * 0.05
    B = spline_matrix(knots, times, bc)
    y = rng.normal(size=(M, 3))
    np.testing.assert_allclose(B @ y, CubicSpline(knots, y, bc_type=bc)(times), atol=1e-12)
    np.testing.assert_allclose(spline_matrix(knots, knots, bc) @ y, y, atol=1e-12)


def test_velocity_model_is_euler_integration(rng):
    dyn = PointMassDynamics(DynamicsParams(model="velocity", horizon_steps=20, dt_s=0.1))
    ctrl = rng.normal(size=(5, 20, 3))
    pos0 = np.array([1.0, 2.0, -3.0])
    pos = dyn.rollout(dyn.origin(pos0, np.array([9.0, 9.0, 9.0])), ctrl)
    expected = np.concatenate([np.tile(pos0, (5, 1, 1)), pos0 + np.cumsum(ctrl * 0.1, axis=1)], 1)
    np.testing.assert_allclose(pos, expected)
    np.testing.assert_allclose(dyn.control_matrix @ ctrl + pos0, pos)


def test_acceleration_model_matches_time_loop(rng):
    params = DynamicsParams(model="acceleration", horizon_steps=30, dt_s=0.05, tau_s=0.3)
    dyn = PointMassDynamics(params)
    ctrl = rng.normal(size=(30, 3))
    pos0, vel0 = np.array([0.0, 1.0, -2.0]), np.array([1.0, -0.5, 0.2])
    a = 1 - np.exp(-0.05 / 0.3)
    x, v, xs = pos0.copy(), vel0.copy(), [pos0.copy()]
    for u in ctrl:
        v = (1 - a) * v + a * u
        x = x + v * 0.05
        xs.append(x.copy())
    np.testing.assert_allclose(dyn.rollout(dyn.origin(pos0, vel0), ctrl), np.array(xs))
