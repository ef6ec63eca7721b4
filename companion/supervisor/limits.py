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
    guard_clearance_m: float = 0.5  # raw scan hit closer than this: back away
    guard_release_m: float = 0.2  # hysteresis before handing back to the planner
    guard_speed_m_s: float = 0.4
    approach_stop_m: float = 0.7  # approach speed toward any raw hit reaches 0 here
    approach_decel_m_s2: float = 1.5  # braking the approach limit assumes
    approach_reaction_s: float = 0.4  # velocity lag + loop latency the approach limit assumes
    approach_horizon_m: float = 5.0  # hits farther than this do not limit the approach

    def __post_init__(self) -> None:
        for name in (
            "speed_max_m_s", "vertical_speed_max_m_s", "alt_max_m", "alt_gain_1_s",
            "geofence_radius_m", "guard_speed_m_s", "approach_decel_m_s2", "approach_horizon_m",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        for name in ("alt_min_m", "guard_clearance_m", "guard_release_m", "approach_stop_m",
                     "approach_reaction_s"):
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


def approach_speed_m_s(distance_m: np.ndarray, lim: LimitParams) -> np.ndarray:
    """Largest speed toward a hit at distance_m that can still stop by approach_stop_m.

    Solves v * t_r + v^2 / (2 a) = d - d_stop for v >= 0 (0 when already inside d_stop).
    """
    a, t_r = lim.approach_decel_m_s2, lim.approach_reaction_s
    free = np.maximum(np.asarray(distance_m, dtype=float) - lim.approach_stop_m, 0.0)
    return -a * t_r + np.sqrt((a * t_r) ** 2 + 2.0 * a * free)


def limit_approach(
    vel_ned_m_s: np.ndarray, pos_ned_m: np.ndarray, hits_ne_m: np.ndarray | None,
    lim: LimitParams,
) -> np.ndarray:
    """Remove the part of the velocity toward raw scan hits that could not stop in time.

    vel_ned_m_s: (3,), pos_ned_m: (3,), hits_ne_m: (H, 2) -> (3,). Hits are taken nearest
    first; the tangential part of the velocity is kept, so the vehicle can still slide past.
    """
    vel = np.asarray(vel_ned_m_s, dtype=float).copy()
    if hits_ne_m is None or len(hits_ne_m) == 0:
        return vel
    rel = np.asarray(hits_ne_m, dtype=float) - np.asarray(pos_ned_m[:2], dtype=float)  # (H, 2)
    dist = np.linalg.norm(rel, axis=1)  # (H,)
    near = (dist < lim.approach_horizon_m) & (dist > 1e-6)
    if not near.any():
        return vel
    rel, dist = rel[near], dist[near]
    order = np.argsort(dist)
    allowed = approach_speed_m_s(dist, lim)  # (H,)
    for i in order:
        n = rel[i] / dist[i]
        toward = float(vel[:2] @ n)
        if toward > allowed[i]:
            vel[:2] -= (toward - allowed[i]) * n
    return vel
