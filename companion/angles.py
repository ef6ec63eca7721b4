"""Angle helpers shared by the link, state tracking and perception (radians)."""

from __future__ import annotations

import numpy as np


def wrap_angle_rad(angle_rad: float | np.ndarray) -> float | np.ndarray:
    """Angle(s) wrapped into [-pi, pi); a float for a float, an array for an array."""
    wrapped = (np.asarray(angle_rad, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi
    return float(wrapped) if wrapped.ndim == 0 else wrapped
