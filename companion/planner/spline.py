"""Cubic-spline interpolation of M sparse control points as one precomputed T x M matrix.

A cubic spline over fixed knots is linear in the knot values, so ``controls = B @ points``
reproduces ``scipy.interpolate.CubicSpline(knot_times, points, bc_type=bc)(sample_times)``.
Knots are spread evenly over [0, (T-1) dt], the times at which the T controls start.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.interpolate import CubicSpline


def knot_times_s(num_points: int, horizon_steps: int, dt_s: float) -> np.ndarray:
    """Knot times (M,): evenly spread from the first to the last control's start time."""
    return np.linspace(0.0, (horizon_steps - 1) * dt_s, num_points)


def spline_matrix(knots_s: np.ndarray, times_s: np.ndarray, bc_type: str) -> np.ndarray:
    """B (len(times), M) with ``B @ y == CubicSpline(knots, y, bc_type)(times)`` for any y.

    Times outside the knot span are clamped to it (the spline holds its end value instead of
    extrapolating a cubic).
    """
    clamped = np.clip(times_s, knots_s[0], knots_s[-1])
    return _identity_spline(tuple(float(k) for k in knots_s), bc_type)(clamped)


@lru_cache(maxsize=16)
def _identity_spline(knots_s: tuple[float, ...], bc_type: str) -> CubicSpline:
    """The spline through the unit vectors, built once per knot set: the warm start's shift
    evaluates it every planner step, and building it costs ~20x evaluating it."""
    return CubicSpline(np.array(knots_s), np.eye(len(knots_s)), bc_type=bc_type, axis=0)
