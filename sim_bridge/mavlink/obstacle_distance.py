"""LidarScan -> MAVLink OBSTACLE_DISTANCE (330) field dicts: the one encoder the bridge and the
experiments share, so the planner sees exactly the daemon's scan.

Sector-angle convention (what ArduPilot's AP_Proximity_MAV and PX4's ObstacleDistance decode):
element ``j`` of ``distances`` is the reading at the CENTRE angle
``angle_offset + j * increment`` degrees, body FRD (0 = forward, clockwise positive);
ArduPilot calls it ``mid_angle = j * increment + angle_offset`` and reads
``min(360 / increment, 72)`` elements. Here sector ``j`` covers the half-open interval
``[centre - increment/2, centre + increment/2)`` and holds the minimum over the beams in it.

Values (centimetres): a finite hit -> ``round(range * 100)`` clamped to
``[min_distance, max_distance]``; no finite hit but at least one beam saw nothing in range
(``inf``) -> ``max_distance + 1`` ("nothing there"); every beam unknown (``nan``), or no beam
in the sector at all -> ``UINT16_MAX`` ("unknown"). Unused array slots are ``UINT16_MAX``.

Coarse mode: one message, ``sectors`` elements of ``360 / sectors`` degrees, ``angle_offset``
0 (``increment`` carries the width when it is a whole number of degrees, else ``increment_f``).
Fine mode: ``FINE_MESSAGES`` (4) messages of ``sectors`` elements each, ``increment_f =
360 / (4 * sectors)`` degrees, ``angle_offset`` 0, 90, 180, 270: each message covers a quarter
revolution, the whole set one revolution at four times the resolution.
"""

from __future__ import annotations

import math

import numpy as np

from sim_bridge.physics.lidar import LidarScan

UINT16_MAX = 65535
DISTANCES_LEN = 72  # fixed array length of OBSTACLE_DISTANCE.distances
FINE_MESSAGES = 4
MAV_FRAME_BODY_FRD = 12
MAV_DISTANCE_SENSOR_LASER = 0


def _sector_values_cm(
    bearings_deg: np.ndarray, ranges_m: np.ndarray, centres_deg: np.ndarray, width_deg: float,
    min_cm: int, max_cm: int,
) -> list[int]:
    """Min-reduce beams into sectors centred on centres_deg (S,); bearings/ranges (B,)."""
    # Offset of each beam from each sector start, wrapped to [0, 360): (S, B)
    rel = np.mod(bearings_deg[None, :] - (centres_deg[:, None] - width_deg / 2.0), 360.0)
    member = rel < width_deg  # (S, B)
    finite = np.isfinite(ranges_m)  # (B,)
    nothing = np.isposinf(ranges_m)  # (B,)
    hit_m = np.where(member & finite[None, :], ranges_m[None, :], np.inf).min(axis=1)  # (S,)
    any_nothing = (member & nothing[None, :]).any(axis=1)  # (S,)
    out: list[int] = []
    for h, free in zip(hit_m, any_nothing, strict=True):
        if math.isfinite(h):
            out.append(int(min(max(round(h * 100.0), min_cm), max_cm)))
        elif free:
            out.append(max_cm + 1)
        else:
            out.append(UINT16_MAX)
    return out


def encode_obstacle_distance(
    scan: LidarScan, sectors: int = DISTANCES_LEN, fine: bool = False
) -> list[dict]:
    """Encode one revolution as OBSTACLE_DISTANCE field dicts (see the module docstring).

    Each dict has distances (list of 72 int cm), increment (int deg), increment_f (float deg),
    angle_offset (float deg), min_distance, max_distance (int cm), frame (12, body FRD) and
    sensor_type (0, laser). time_usec is the sender's to fill.
    """
    if isinstance(sectors, bool) or not isinstance(sectors, int) or not (
        1 <= sectors <= DISTANCES_LEN
    ):
        raise ValueError(f"sectors must be an integer in [1, {DISTANCES_LEN}], got {sectors!r}")
    min_cm = round(scan.range_min_m * 100.0)
    max_cm = round(scan.range_max_m * 100.0)
    if max_cm + 1 >= UINT16_MAX:
        raise ValueError(f"range_max_m {scan.range_max_m} does not fit OBSTACLE_DISTANCE")
    bearings_deg = np.mod(np.degrees(scan.bearings_frd_rad), 360.0)  # (B,)
    ranges_m = scan.ranges_m  # (B,)
    n_msgs = FINE_MESSAGES if fine else 1
    width_deg = 360.0 / (n_msgs * sectors)
    messages: list[dict] = []
    for k in range(n_msgs):
        offset_deg = k * sectors * width_deg
        centres = offset_deg + width_deg * np.arange(sectors)  # (sectors,)
        values = _sector_values_cm(bearings_deg, ranges_m, centres, width_deg, min_cm, max_cm)
        whole = (not fine) and float(width_deg).is_integer()
        messages.append({
            "distances": values + [UINT16_MAX] * (DISTANCES_LEN - sectors),
            "increment": int(width_deg) if whole else 0,
            "increment_f": 0.0 if whole else float(width_deg),
            "angle_offset": float(offset_deg),
            "min_distance": int(min_cm),
            "max_distance": int(max_cm),
            "frame": MAV_FRAME_BODY_FRD,
            "sensor_type": MAV_DISTANCE_SENSOR_LASER,
        })
    return messages
