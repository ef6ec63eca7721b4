"""Hard limits applied to every outgoing setpoint, whatever the planner said."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.config.fields import bounded, check_fields


@dataclass(frozen=True)
class LimitParams:
    """Speed and altitude clamps, geofence and the raw-scan clearance guard (metres, m/s)."""

    speed_max_m_s: float = bounded(
        2.0, lo=0.0, hi=20.0, lo_open=True, doc="hard clamp on horizontal setpoint speed"
    )
    vertical_speed_max_m_s: float = bounded(
        1.0, lo=0.0, hi=10.0, lo_open=True, doc="hard clamp on vertical setpoint speed"
    )
    alt_min_m: float = bounded(0.5, lo=0.0, hi=500.0, doc="lowest altitude above home")
    alt_max_m: float = bounded(
        10.0, lo=0.0, hi=500.0, lo_open=True, doc="highest altitude above home"
    )
    alt_gain_1_s: float = bounded(
        1.0, lo=0.0, hi=10.0, lo_open=True,
        doc="vertical speed per metre outside the altitude band, back into it",
    )
    geofence_radius_m: float = bounded(
        100.0, lo=0.0, hi=10000.0, lo_open=True,
        doc="horizontal distance from where the mission started: beyond it, hold",
    )
    guard_clearance_m: float = bounded(
        0.5, lo=0.0, hi=10.0, doc="raw scan hit closer than this: back away from it"
    )
    guard_release_m: float = bounded(
        0.2, lo=0.0, hi=10.0, doc="hysteresis beyond guard_clearance_m before the planner flies"
    )
    guard_speed_m_s: float = bounded(
        0.4, lo=0.0, hi=5.0, lo_open=True, doc="speed of backing away from a too-close hit"
    )
    approach_stop_m: float = bounded(
        0.7, lo=0.0, hi=10.0, doc="approach speed toward any raw hit reaches 0 at this distance"
    )
    approach_decel_m_s2: float = bounded(
        1.5, lo=0.0, hi=20.0, lo_open=True, doc="braking deceleration the approach limit assumes"
    )
    approach_reaction_s: float = bounded(
        0.4, lo=0.0, hi=5.0,
        doc="velocity lag + loop latency the approach limit assumes before braking starts",
    )
    approach_horizon_m: float = bounded(
        5.0, lo=0.0, hi=50.0, lo_open=True, doc="hits farther than this do not limit the approach"
    )

    def __post_init__(self) -> None:
        check_fields(self)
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
