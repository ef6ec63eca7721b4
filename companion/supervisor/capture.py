"""Goal capture and altitude hold: the last metres to the goal flown straight, and the
vertical held on the waypoint's altitude, whatever the planner.

Within ``capture_radius_m`` (horizontal) of the goal, and while the straight segment from the
vehicle to the goal keeps ``capture_clearance_m`` from every sensed obstacle point (the
perception's points, shadows and memory included), the setpoint is a proportional approach
instead of the plan:

    v_ne = clip(capture_gain_1_s * (goal_ne - pos_ne), capture_speed_m_s)
    v_down = capture_gain_1_s * (goal_down - pos_down)    (the vertical clamp applies after)

There is nothing to avoid on that segment, so this measures no planner and judges none: it
only makes sure every planner can finish once it has brought the vehicle through the trees.
Without it vanilla MPPI (white noise on 150 controls, low-passed by the fitted PX4 loop) hovers
1-2 m from the goal and 1-3 m off its altitude, where the quadratic goal cost's pull is small
against lambda (docs/results.md, "Goal capture"). The daemon and ``scp-bench`` use the same
rule with the same ``CaptureParams``; the goal is still reached only inside the supervisor's
``arrive_radius_m`` (3D), the sim's goal sphere.

Everywhere else the plan's vertical speed is replaced by a proportional hold of the waypoint's
altitude (``altitude_gain_1_s``; the vertical clamp applies after): the 2D LiDAR's distances
do not depend on the altitude, and the plan's own climb is weak. Measured on the stand-in's
PX4 personality, SCP-MPPI at the defaults climbed 0.05-0.07 m/s toward a waypoint 0.9-1.2 m
above it (19-22 s to recover 1 m after a GPS-loss descent; 10 s of in-process planning from
0.6 m toward 1.5 m reached 1.28 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.config.fields import bounded, check_fields


@dataclass(frozen=True)
class CaptureParams:
    """The goal-capture rule (metres, seconds); capture_radius_m 0 turns it off."""

    capture_radius_m: float = bounded(
        2.0, lo=0.0, hi=100.0,
        doc="within this horizontal distance of the goal, and with the straight line to it "
        "clear by capture_clearance_m, fly straight to the goal instead of the plan (0 = off)",
    )
    capture_clearance_m: float = bounded(
        0.8, lo=0.0, hi=10.0,
        doc="the straight line to the goal keeps this far from every sensed point (vehicle "
        "radius 0.3 + the planner's 0.3 m of margins + 0.2)",
    )
    capture_speed_m_s: float = bounded(
        1.0, lo=0.0, hi=20.0, lo_open=True, doc="horizontal approach speed limit"
    )
    capture_gain_1_s: float = bounded(
        1.0, lo=0.0, hi=10.0, lo_open=True, doc="approach speed per metre still to go (each axis)"
    )
    altitude_gain_1_s: float = bounded(
        1.0, lo=0.0, hi=10.0,
        doc="outside the capture: vertical speed per metre of altitude error to the current "
        "waypoint, instead of the plan's own (0 = the plan's)",
    )

    def __post_init__(self) -> None:
        check_fields(self)


def in_capture_zone(pos_ned_m: np.ndarray, goal_ned_m: np.ndarray,
                    params: CaptureParams, extra_m: float = 0.0) -> bool:
    """Is the vehicle (pos_ned_m (3,)) within capture_radius_m (+ extra_m) of the goal (3,),
    horizontally? Always False with capture_radius_m 0 (off)."""
    if params.capture_radius_m <= 0.0:
        return False
    pos = np.asarray(pos_ned_m, dtype=float)
    goal = np.asarray(goal_ned_m, dtype=float)
    return bool(np.hypot(*(goal[:2] - pos[:2])) <= params.capture_radius_m + extra_m)


def segment_clearance_m(start_ne_m: np.ndarray, end_ne_m: np.ndarray,
                        points_ne_m: np.ndarray) -> float:
    """Smallest distance from the segment start -> end (2,) to any of points_ne_m (Q, 2);
    inf without points."""
    pts = np.asarray(points_ne_m, dtype=float).reshape(-1, 2)
    if pts.shape[0] == 0:
        return float("inf")
    a = np.asarray(start_ne_m, dtype=float)
    ab = np.asarray(end_ne_m, dtype=float) - a
    length2 = float(ab @ ab)
    rel = pts - a  # (Q, 2)
    t = np.zeros(pts.shape[0]) if length2 <= 0.0 else np.clip(rel @ ab / length2, 0.0, 1.0)
    return float(np.sqrt(np.min(np.sum((rel - t[:, None] * ab) ** 2, axis=1))))


def capture_velocity(pos_ned_m: np.ndarray, goal_ned_m: np.ndarray, points_ne_m: np.ndarray,
                     params: CaptureParams) -> np.ndarray | None:
    """The capture setpoint (3,) NED m/s, or None when the rule does not apply (outside the
    zone, or the straight line to the goal passes closer than capture_clearance_m to a point)."""
    if not in_capture_zone(pos_ned_m, goal_ned_m, params):
        return None
    pos = np.asarray(pos_ned_m, dtype=float)
    goal = np.asarray(goal_ned_m, dtype=float)
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(goal))):
        return None
    if segment_clearance_m(pos[:2], goal[:2], points_ne_m) < params.capture_clearance_m:
        return None
    vel = params.capture_gain_1_s * (goal - pos)
    horiz = float(np.hypot(vel[0], vel[1]))
    if horiz > params.capture_speed_m_s:
        vel[:2] *= params.capture_speed_m_s / horiz
    return vel


def hold_altitude(vel_ned_m_s: np.ndarray, pos_ned_m: np.ndarray | None,
                  goal_ned_m: np.ndarray | None, params: CaptureParams) -> np.ndarray:
    """vel_ned_m_s (3,) with its down speed altitude_gain_1_s * (goal_down - pos_down); as
    given when the gain is 0 or the position or the goal is unknown or not finite."""
    vel = np.array(vel_ned_m_s, dtype=float)
    if params.altitude_gain_1_s <= 0.0 or pos_ned_m is None or goal_ned_m is None:
        return vel
    error_m = float(goal_ned_m[2]) - float(pos_ned_m[2])
    if math.isfinite(error_m):
        vel[2] = params.altitude_gain_1_s * error_m
    return vel
