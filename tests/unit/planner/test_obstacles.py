"""Distances: exact cylinders, the scan field against exact distances, gradients vs differences."""

import numpy as np
import pytest

from companion.bench.speed import ray_cast_points_ne
from companion.errors import PlannerError
from companion.planner import CylinderDistance, ScanDistanceField
from companion.planner.obstacles import FAR_DISTANCE_M

CYL = np.array([[3.0, 0.0, 0.5], [-2.0, 4.0, 0.8]])


def _central(fn, pts, h=1e-4):
    grad = np.zeros_like(pts)
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        grad[:, j] = (fn(pts + e) - fn(pts - e)) / (2 * h)
    return grad


def test_cylinder_distance_exact_and_ignores_down():
    dist = CylinderDistance(CYL)
    pts = np.array([[0.0, 0.0, -2.0], [3.0, 2.0, 5.0], [-2.0, 4.0, 0.0]])
    np.testing.assert_allclose(dist.distance(pts), [2.5, 1.5, -0.8])
    np.testing.assert_allclose(dist.distance(pts.reshape(3, 1, 3)), [[2.5], [1.5], [-0.8]])


def test_cylinder_gradient_matches_central_differences(rng):
    dist = CylinderDistance(CYL)
    pts = rng.uniform(-6, 6, size=(50, 3))
    _, grad = dist.distance_and_gradient(pts)
    np.testing.assert_allclose(grad, _central(dist.distance, pts), atol=1e-6)


def _scan_field():
    points = ray_cast_points_ne(CYL, np.zeros(2), beams=720, range_max_m=12.0)
    return ScanDistanceField.from_points(points, np.zeros(2), half_width_m=10.0), points


def test_scan_field_matches_distance_to_points(rng):
    field, points = _scan_field()
    pts = np.concatenate([rng.uniform(-8, 8, size=(500, 2)), np.zeros((500, 1))], axis=1)
    exact = np.min(np.linalg.norm(pts[:, None, :2] - points[None], axis=2), axis=1)
    # bilinear interpolation of a cone: error below half a cell except right at a point
    assert np.median(np.abs(field.distance(pts) - exact)) < 0.01
    assert np.max(np.abs(field.distance(pts) - exact)) < 0.1


def test_scan_field_gradient_matches_central_differences(rng):
    field, _ = _scan_field()
    pts = np.concatenate([rng.uniform(-15, 15, size=(300, 2)), np.zeros((300, 1))], axis=1)
    _, grad = field.distance_and_gradient(pts)
    numeric = _central(field.distance, pts, h=1e-5)
    # away from cell edges (where the interpolant has kinks) the two agree closely
    agree = np.all(np.abs(grad - numeric) < 1e-3, axis=1)
    assert agree.mean() > 0.97
    assert np.all(grad[:, 2] == 0)


def test_scan_field_outside_grid_is_continuous_and_far():
    field, _ = _scan_field()
    inside = field.distance(np.array([[9.99, 0.0, 0.0]]))
    outside = field.distance(np.array([[10.01, 0.0, 0.0], [30.0, 0.0, 0.0]]))
    assert abs(outside[0] - inside[0]) < 0.05
    assert outside[1] > outside[0] + 19.0


def test_empty_scan_is_far_everywhere():
    field = ScanDistanceField.from_points(np.zeros((0, 2)), np.array([5.0, 5.0]))
    d, grad = field.distance_and_gradient(np.array([[5.0, 5.0, 0.0], [0.0, 0.0, -1.0]]))
    assert np.all(d >= FAR_DISTANCE_M - 1e-3)
    np.testing.assert_allclose(grad, 0.0)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"points_ne_m": np.zeros((3, 3)), "center_ne_m": np.zeros(2)}, "points_ne_m"),
        ({"points_ne_m": np.zeros((3, 2)), "center_ne_m": [np.nan, 0.0]}, "center_ne_m"),
        (
            {"points_ne_m": np.zeros((3, 2)), "center_ne_m": np.zeros(2), "resolution_m": 0},
            "resolution_m",
        ),
    ],
)
def test_bad_field_input_names_parameter(kwargs, name):
    with pytest.raises(PlannerError, match=name):
        ScanDistanceField.from_points(**kwargs)


def test_bad_cylinders_and_query_shape():
    with pytest.raises(ValueError, match="cylinders"):
        CylinderDistance(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="pts_ned_m"):
        CylinderDistance(CYL).distance(np.zeros((4, 2)))
