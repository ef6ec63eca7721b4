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
    alt_min_m: float = bounded(
        0.5, lo=0.0, hi=500.0,
        doc="lowest altitude above the autopilot's home (HOME_POSITION; the local origin "
        "until it is known)",
    )
    alt_max_m: float = bounded(
        10.0, lo=0.0, hi=500.0, lo_open=True, doc="highest altitude above the same home"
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
        0.35, lo=0.0, hi=10.0,
        doc="raw scan hit closer than this: back away from it (the last line: vehicle radius "
        "+ 5 cm, inside the planner's own collision distance so it does not fight the planner)",
    )
    guard_release_m: float = bounded(
        0.2, lo=0.0, hi=10.0, doc="hysteresis beyond guard_clearance_m before the planner flies"
    )
    guard_speed_m_s: float = bounded(
        0.4, lo=0.0, hi=5.0, lo_open=True, doc="speed of backing away from a too-close hit"
    )
    approach_stop_m: float = bounded(
        0.45, lo=0.0, hi=10.0, doc="approach speed toward any raw hit reaches 0 at this distance"
    )
    approach_decel_m_s2: float = bounded(
        1.5, lo=0.0, hi=20.0, lo_open=True, doc="braking deceleration the approach limit assumes"
    )
    approach_reaction_s: float = bounded(
        0.4, lo=0.0, hi=5.0,
        doc="velocity lag + loop latency the approach limit assumes before braking starts",
    )
    link_loss_coast_s: float = bounded(
        0.0, lo=0.0, hi=10.0,
        doc="if our stream stops, the autopilot flies the last setpoint at least this long "
        "before its own failsafe brakes; raised to the adapter's: the autopilot's timeout "
        "parameter as it answers it (PX4 COM_OF_LOSS_T, ArduPilot GUID_TIMEOUT) + 0.3 s lag, "
        "its firmware default (1 s, 3 s) until then",
    )
    link_loss_decel_m_s2: float = bounded(
        2.0, lo=0.0, hi=20.0, lo_open=True,
        doc="braking deceleration of the autopilot's own failsafe the coast limit assumes",
    )
    link_loss_margin_m: float = bounded(
        0.4, lo=0.0, hi=10.0,
        doc="vehicle radius + margin a setpoint flown blind through a link loss must keep",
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
    vel_ned_m_s: np.ndarray, pos_ned_m: np.ndarray, lim: LimitParams,
    home_ned_m: np.ndarray | None = None,
) -> np.ndarray:
    """Clamp horizontal and vertical speed; never climb above / sink below the altitude band.

    The band is altitude above home (home_ned_m (3,): the autopilot's HOME_POSITION), or
    above the local origin while home is unknown. vel_ned_m_s: (3,), pos_ned_m: (3,) -> (3,).
    Non-finite input gives zero velocity.
    """
    vel = np.asarray(vel_ned_m_s, dtype=float).copy()
    if not np.all(np.isfinite(vel)):
        return np.zeros(3)
    horiz = float(np.hypot(vel[0], vel[1]))
    if horiz > lim.speed_max_m_s:
        vel[:2] *= lim.speed_max_m_s / horiz
    alt_m = altitude_m(pos_ned_m, home_ned_m)
    if alt_m >= lim.alt_max_m:
        # down is +z: allow only descending, and pull back inside the band
        vel[2] = max(vel[2], lim.alt_gain_1_s * (alt_m - lim.alt_max_m))
    elif alt_m <= lim.alt_min_m:
        vel[2] = min(vel[2], -lim.alt_gain_1_s * (lim.alt_min_m - alt_m))
    vel[2] = float(np.clip(vel[2], -lim.vertical_speed_max_m_s, lim.vertical_speed_max_m_s))
    return vel


def altitude_m(pos_ned_m: np.ndarray, home_ned_m: np.ndarray | None = None) -> float:
    """Altitude above home (3,), or above the local origin when home is None."""
    home_z = 0.0 if home_ned_m is None else float(home_ned_m[2])
    return -(float(pos_ned_m[2]) - home_z)


def backaway_velocity(
    pos_ned_m: np.ndarray, nearest_hit_ne_m: np.ndarray | None, lim: LimitParams,
    home_ned_m: np.ndarray | None = None,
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
    return clamp_velocity(vel, pos_ned_m, lim, home_ned_m)


def stop_speed_m_s(
    free_m: np.ndarray, lim: LimitParams, reaction_s: float | None = None,
    decel_m_s2: float | None = None,
) -> np.ndarray:
    """Largest speed that stops within free_m: solves v * t_r + v^2 / (2 a) = free for v >= 0
    (t_r, a: approach_reaction_s, approach_decel_m_s2 unless given)."""
    a = lim.approach_decel_m_s2 if decel_m_s2 is None else decel_m_s2
    t_r = lim.approach_reaction_s if reaction_s is None else reaction_s
    free = np.maximum(np.asarray(free_m, dtype=float), 0.0)
    return -a * t_r + np.sqrt((a * t_r) ** 2 + 2.0 * a * free)


def coast_speed_m_s(free_m: np.ndarray, lim: LimitParams) -> np.ndarray:
    """Largest speed that, flown blind for link_loss_coast_s and then braked by the
    autopilot's failsafe, stops within free_m (a link loss right after this setpoint)."""
    return stop_speed_m_s(free_m, lim, lim.link_loss_coast_s, lim.link_loss_decel_m_s2)


def stop_distance_m(speed_m_s: float, lim: LimitParams) -> float:
    """Distance flown before standing still from speed_m_s (reaction, then braking)."""
    v = abs(float(speed_m_s))
    return v * lim.approach_reaction_s + v * v / (2.0 * lim.approach_decel_m_s2)


def approach_speed_m_s(distance_m: np.ndarray, lim: LimitParams) -> np.ndarray:
    """Largest speed toward a hit at distance_m that can still stop by approach_stop_m, and
    that stops short of link_loss_margin_m if the link is lost right now (coast_speed_m_s).

    Solves v * t_r + v^2 / (2 a) = d - d_stop for v >= 0 (0 when already inside d_stop).
    """
    d = np.asarray(distance_m, dtype=float)
    return np.minimum(stop_speed_m_s(d - lim.approach_stop_m, lim),
                      coast_speed_m_s(d - lim.link_loss_margin_m, lim))


def _contact_along_m(
    rel_ne_m: np.ndarray, dir_ne: np.ndarray, radius_m: float
) -> np.ndarray:
    """Distance along unit dir_ne (2,) at which a disc of radius_m first touches each point.

    rel_ne_m: (H, 2) points relative to the disc's centre -> (H,): inf for points the swept
    disc never touches (beside the path or behind it), 0 for points already inside the disc
    and ahead (moving away from a point inside the disc is allowed).
    """
    along = rel_ne_m @ dir_ne  # (H,)
    cross2 = np.maximum(np.einsum("ij,ij->i", rel_ne_m, rel_ne_m) - along**2, 0.0)  # (H,)
    inside = (np.einsum("ij,ij->i", rel_ne_m, rel_ne_m) < radius_m**2) & (along > 0.0)
    touch = (cross2 < radius_m**2) & (along > 0.0)
    contact = np.where(touch, along - np.sqrt(np.maximum(radius_m**2 - cross2, 0.0)), np.inf)
    return np.where(inside, 0.0, np.maximum(contact, 0.0))


def limit_sweep(
    vel_ned_m_s: np.ndarray, pos_ned_m: np.ndarray, hits_ne_m: np.ndarray | None,
    lim: LimitParams,
) -> np.ndarray:
    """Slow down (keeping the direction) so the vehicle's path, swept by a disc of
    guard_clearance_m, can stop before touching any raw hit, and, swept by a disc of
    link_loss_margin_m, can coast through a link loss without touching one.

    This covers what limit_approach cannot: sliding past a trunk whose nearest hits are
    beside the path, not ahead of it. vel_ned_m_s: (3,), hits_ne_m: (H, 2) -> (3,).
    """
    vel = np.asarray(vel_ned_m_s, dtype=float).copy()
    speed = float(np.hypot(vel[0], vel[1]))
    if hits_ne_m is None or len(hits_ne_m) == 0 or speed < 1e-9 or not math.isfinite(speed):
        return vel
    rel = np.asarray(hits_ne_m, dtype=float) - np.asarray(pos_ned_m[:2], dtype=float)  # (H, 2)
    u = vel[:2] / speed
    contact = float(np.min(_contact_along_m(rel, u, lim.guard_clearance_m)))
    coast = float(np.min(_contact_along_m(rel, u, lim.link_loss_margin_m)))
    allowed = min(float(stop_speed_m_s(contact, lim)), float(coast_speed_m_s(coast, lim)))
    if speed > allowed:
        vel[:2] *= allowed / speed
    return vel


def predicted_clearance_m(
    pos_ned_m: np.ndarray, vel_ned_m_s: np.ndarray | None, hits_ne_m: np.ndarray | None,
    lim: LimitParams,
) -> float:
    """Closest any raw hit comes to the vehicle while it brakes from its actual velocity.

    The vehicle lags its setpoints (velocity time constant, acceleration limit), so a safe
    setpoint does not make the motion already under way safe: this is the distance from the
    hits (H, 2) to the straight stopping path of stop_distance_m(speed). inf without hits.
    """
    if hits_ne_m is None or len(hits_ne_m) == 0 or vel_ned_m_s is None:
        return math.inf
    rel = np.asarray(hits_ne_m, dtype=float) - np.asarray(pos_ned_m[:2], dtype=float)  # (H, 2)
    speed = float(np.hypot(vel_ned_m_s[0], vel_ned_m_s[1]))
    dist = np.linalg.norm(rel, axis=1)  # (H,)
    if not math.isfinite(speed) or speed < 1e-9:
        return float(dist.min())
    u = np.asarray(vel_ned_m_s[:2], dtype=float) / speed
    along = np.clip(rel @ u, 0.0, stop_distance_m(speed, lim))  # (H,)
    return float(np.min(np.linalg.norm(rel - along[:, None] * u, axis=1)))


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
    # one hit at a time, each on the velocity the nearer ones left: plain floats, as a numpy
    # call per hit costs more than the arithmetic
    vn, ve = float(vel[0]), float(vel[1])
    for (rn, re), d, a in zip(rel[order].tolist(), dist[order].tolist(),
                              allowed[order].tolist(), strict=True):
        nn, ne = rn / d, re / d
        toward = vn * nn + ve * ne
        if toward > a:
            vn -= (toward - a) * nn
            ve -= (toward - a) * ne
    vel[0], vel[1] = vn, ve
    return vel
