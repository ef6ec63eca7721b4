"""Hard limits applied to every outgoing setpoint, whatever the planner said."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LimitParams:
    """Speed and altitude clamps, geofence and the raw-scan clearance guard (metres, m/s)."""

    speed_max_m_s: float = 2.0
    vertical_speed_max_m_s: float = 1.0
    alt_min_m: float = 0.5
    alt_max_m: float = 10.0
    alt_gain_1_s: float = 1.0  # vertical speed per metre of altitude-limit violation
    geofence_radius_m: float = 100.0
    guard_clearance_m: float = 0.45  # raw scan hit closer than this: back away
    guard_release_m: float = 0.2  # hysteresis before handing back to the planner
    guard_speed_m_s: float = 0.4

    def __post_init__(self) -> None:
        for name in (
            "speed_max_m_s", "vertical_speed_max_m_s", "alt_max_m", "alt_gain_1_s",
            "geofence_radius_m", "guard_speed_m_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        for name in ("alt_min_m", "guard_clearance_m", "guard_release_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if self.alt_min_m >= self.alt_max_m:
            raise ValueError(
                f"alt_min_m ({self.alt_min_m}) must be below alt_max_m ({self.alt_max_m})"
            )


def clamp_velocity(
    vel_ned_m_s: np.ndarray, pos_ned_m: np.ndarray, lim: LimitParams
) -> np.ndarray:
    """Clamp horizontal and vertical speed; never climb above / sink below the altitude band.

    vel_ned_m_s: (3,), pos_ned_m: (3,) -> (3,). Non-finite input gives zero velocity.
    """
    vel = np.asarray(vel_ned_m_s, dtype=float).copy()
    if not np.all(np.isfinite(vel)):
        return np.zeros(3)
    horiz = float(np.hypot(vel[0], vel[1]))
    if horiz > lim.speed_max_m_s:
        vel[:2] *= lim.speed_max_m_s / horiz
    alt_m = -float(pos_ned_m[2])
    if alt_m >= lim.alt_max_m:
        # down is +z: allow only descending, and pull back inside the band
        vel[2] = max(vel[2], lim.alt_gain_1_s * (alt_m - lim.alt_max_m))
    elif alt_m <= lim.alt_min_m:
        vel[2] = min(vel[2], -lim.alt_gain_1_s * (lim.alt_min_m - alt_m))
    vel[2] = float(np.clip(vel[2], -lim.vertical_speed_max_m_s, lim.vertical_speed_max_m_s))
    return vel


def backaway_velocity(
    pos_ned_m: np.ndarray, nearest_hit_ne_m: np.ndarray | None, lim: LimitParams
) -> np.ndarray:
    """Horizontal velocity straight away from the nearest raw hit at guard speed; (3,).

    Zero when the hit is unknown or exactly at the vehicle (no direction to flee).
    """
    vel = np.zeros(3)
    if nearest_hit_ne_m is None:
        return vel
    away = np.asarray(pos_ned_m[:2], dtype=float) - np.asarray(nearest_hit_ne_m, dtype=float)
    norm = float(np.linalg.norm(away))
    if not math.isfinite(norm) or norm < 1e-6:
        return vel
    vel[:2] = away / norm * lim.guard_speed_m_s
    return clamp_velocity(vel, pos_ned_m, lim)
