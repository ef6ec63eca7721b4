"""Decode OBSTACLE_DISTANCE (330) and DISTANCE_SENSOR (132) fields into ObstacleScan.

Pure functions on plain fields (no pymavlink import), so the link's message pump and the
in-process experiments decode exactly the same way. Every malformed message raises
ScanRejected with a stable ``reason`` key.

OBSTACLE_DISTANCE conventions (checked against ArduPilot ``AP_Proximity_MAV.cpp`` and PX4
``mavlink_receiver.cpp`` / ``CollisionPrevention.cpp``):

- width: ``increment_f`` (deg) when non-zero, else ``increment`` (deg, uint8); both as in
  PX4 (``increment_f > 0`` wins) and ArduPilot (``!is_zero(increment_f)`` wins).
- element ``i`` points along ``angle_offset + i * increment`` degrees, clockwise from forward
  (body FRD) or from north. This direction is the beam of that element: ArduPilot names it
  ``mid_angle`` and pushes it as the obstacle's bearing, PX4 maps its own bins onto message
  index ``ceil((angle - angle_offset) / increment)``, i.e. also without a half-width shift.
- used elements: ``ceil(360 / increment)`` capped at 72; later entries are ignored. (ArduPilot
  rounds ``360 / increment`` to nearest instead; the two differ only for increments that do not
  divide 360, where ceil keeps one more, partly overlapping, element.) Increments under 5 deg
  are the fine mode: one message then spans 72 * increment and several messages with
  different ``angle_offset`` make one revolution (see ScanAssembler).
- values (cm): ``UINT16_MAX`` = unknown -> nan; ``max_distance + 1`` = no obstacle -> inf;
  ``min_distance <= v <= max_distance`` = hit; below ``min_distance`` (including 0 when
  ``min_distance > 0``) or any other value above ``max_distance`` -> unknown (nan). ArduPilot
  drops all of these likewise; unknown is never planned on.
- frame: ``MAV_FRAME_BODY_FRD`` (12) -> "body_frd"; ``MAV_FRAME_GLOBAL`` (0) and
  ``MAV_FRAME_LOCAL_NED`` (1) -> "north" (PX4 treats both as north-aligned); any other frame is
  rejected (PX4 logs "unsupported frame"; ArduPilot ignores the field and assumes body).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from companion.angles import wrap_angle_rad
from companion.perception.scan import FRAME_BODY_FRD, FRAME_NORTH, ObstacleScan, ScanRejected

UINT16_MAX = 65535
DISTANCES_LEN = 72
MAV_FRAME_GLOBAL = 0
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_FRD = 12
_FRAMES = {
    MAV_FRAME_GLOBAL: FRAME_NORTH,
    MAV_FRAME_LOCAL_NED: FRAME_NORTH,
    MAV_FRAME_BODY_FRD: FRAME_BODY_FRD,
}

# DISTANCE_SENSOR orientation (MAV_SENSOR_ORIENTATION) -> beam bearing in body FRD, degrees
# clockwise from forward. 0..7 are ROTATION_NONE, YAW_45 ... YAW_315 (ArduPilot: bearing =
# orientation * 45; PX4: 2 = right-facing, 6 = left-facing). 12 (PITCH_180) is PX4's
# backward-facing code. (The MAVLink field text "left-facing: ROTATION_YAW_90" contradicts
# both autopilots and the NED sign convention; we follow the autopilots.)
_SENSOR_BEARING_DEG = {k: 45.0 * k for k in range(8)} | {12: 180.0}
MAV_SENSOR_ROTATION_PITCH_90 = 24
MAV_SENSOR_ROTATION_PITCH_270 = 25
_VERTICAL_ORIENTATIONS = (MAV_SENSOR_ROTATION_PITCH_90, MAV_SENSOR_ROTATION_PITCH_270)
SIGNAL_QUALITY_INVALID = 1


def _check_uint(name: str, value: object, max_value: int, reason: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ScanRejected(reason, f"{name} must be an integer, got {value!r}")
    if not 0 <= int(value) <= max_value:
        raise ScanRejected(reason, f"{name} must be in [0, {max_value}], got {value}")
    return int(value)


def _check_time(time_s: float) -> float:
    if not isinstance(time_s, int | float | np.floating) or not math.isfinite(time_s):
        raise ScanRejected("time_not_finite", f"time_s must be a finite number, got {time_s!r}")
    return float(time_s)


def _check_limits(min_distance_cm: object, max_distance_cm: object) -> tuple[int, int]:
    min_cm = _check_uint("min_distance", min_distance_cm, UINT16_MAX, "min_distance")
    max_cm = _check_uint("max_distance", max_distance_cm, UINT16_MAX, "max_distance")
    if max_cm == 0:
        raise ScanRejected("max_distance_zero", "max_distance is 0: the sensor range is unknown")
    if min_cm > max_cm:
        raise ScanRejected("min_above_max", f"min_distance {min_cm} cm > max_distance {max_cm} cm")
    return min_cm, max_cm


def obstacle_distance_increment_deg(increment_deg: object, increment_f: object) -> float:
    """The element width in degrees: increment_f when non-zero, else increment."""
    inc_int = _check_uint("increment", increment_deg, 255, "increment")
    try:
        inc_f = float(increment_f)
    except (TypeError, ValueError):
        raise ScanRejected(
            "increment_f", f"increment_f must be a number, got {increment_f!r}"
        ) from None
    if not math.isfinite(inc_f) or inc_f < 0.0:
        raise ScanRejected("increment_f", f"increment_f must be finite and >= 0, got {inc_f}")
    if inc_f > 0.0:
        return inc_f
    if inc_int == 0:
        raise ScanRejected("increment_zero", "increment and increment_f are both 0")
    return float(inc_int)


def scan_from_obstacle_distance(
    time_s: float,
    distances_cm: Sequence[int],
    increment_deg: int,
    increment_f: float,
    angle_offset_deg: float,
    min_distance_cm: int,
    max_distance_cm: int,
    frame: int,
) -> ObstacleScan:
    """Decode one OBSTACLE_DISTANCE message (fields as sent) into an ObstacleScan.

    distances_cm: 72 values (cm). The scan holds the used elements only, see the module notes.
    Raises ScanRejected for a malformed message.
    """
    time_s = _check_time(time_s)
    if isinstance(frame, bool) or not isinstance(frame, int | np.integer) or frame not in _FRAMES:
        raise ScanRejected(
            "frame", f"frame {frame!r} unsupported (use 12 BODY_FRD, 0 GLOBAL or 1 LOCAL_NED)"
        )
    try:
        raw = np.asarray(distances_cm)
    except (TypeError, ValueError):
        raise ScanRejected("distances_length", "distances is not a sequence of integers") from None
    if raw.ndim != 1:
        raise ScanRejected("distances_length", f"distances must be 1-D, got shape {raw.shape}")
    if raw.shape[0] > DISTANCES_LEN:
        raise ScanRejected(
            "too_many_sectors", f"{raw.shape[0]} distances; OBSTACLE_DISTANCE carries 72"
        )
    if raw.shape[0] < DISTANCES_LEN:
        raise ScanRejected(
            "distances_length", f"{raw.shape[0]} distances; OBSTACLE_DISTANCE carries 72"
        )
    if raw.dtype.kind not in "iu":
        raise ScanRejected("distance_value", f"distances must be integers, got {raw.dtype}")
    if raw.min() < 0 or raw.max() > UINT16_MAX:
        raise ScanRejected("distance_value", "distances must be in [0, 65535] cm")
    increment = obstacle_distance_increment_deg(increment_deg, increment_f)
    try:
        offset = float(angle_offset_deg)
    except (TypeError, ValueError):
        raise ScanRejected(
            "angle_offset", f"angle_offset must be a number: {angle_offset_deg!r}"
        ) from None
    if not math.isfinite(offset):
        raise ScanRejected("angle_offset", f"angle_offset must be finite, got {offset}")
    min_cm, max_cm = _check_limits(min_distance_cm, max_distance_cm)

    n_used = min(DISTANCES_LEN, math.ceil(360.0 / increment - 1e-9))
    values = raw[:n_used].astype(np.int64)  # (N,)
    ranges_m = values / 100.0
    ranges_m[(values < min_cm) | (values > max_cm)] = np.nan
    ranges_m[values == max_cm + 1] = np.inf
    ranges_m[values == UINT16_MAX] = np.nan
    bearings_rad = wrap_angle_rad(np.deg2rad(offset + increment * np.arange(n_used)))
    return ObstacleScan(
        time_s=time_s,
        bearings_rad=bearings_rad,
        ranges_m=ranges_m,
        frame=_FRAMES[int(frame)],
        range_min_m=min_cm / 100.0,
        range_max_m=max_cm / 100.0,
    )


def scan_from_distance_sensor(
    time_s: float,
    current_distance_cm: int,
    min_distance_cm: int,
    max_distance_cm: int,
    orientation: int,
    signal_quality: int = 0,
) -> ObstacleScan | None:
    """Decode one DISTANCE_SENSOR message into a one-beam body-FRD scan.

    Returns None for up/down-facing sensors (orientation 24 / 25), which the 2D field ignores.
    Range: ``UINT16_MAX``, below ``min_distance`` or ``signal_quality == 1`` (invalid) ->
    unknown (nan); above ``max_distance`` -> nothing in range (inf, as PX4 reads readings at or
    beyond max range); else a hit. covariance, fov and quaternion are not used (a custom
    orientation, 100, is rejected).
    """
    time_s = _check_time(time_s)
    orient = _check_uint("orientation", orientation, 255, "orientation")
    if orient in _VERTICAL_ORIENTATIONS:
        return None
    if orient not in _SENSOR_BEARING_DEG:
        raise ScanRejected(
            "orientation",
            f"orientation {orient} unsupported (0..7 yaw steps of 45 deg, 12 back, 24/25 ignored)",
        )
    current = _check_uint("current_distance", current_distance_cm, UINT16_MAX, "distance_value")
    quality = _check_uint("signal_quality", signal_quality, 100, "signal_quality")
    min_cm, max_cm = _check_limits(min_distance_cm, max_distance_cm)
    if current == UINT16_MAX or current < min_cm or quality == SIGNAL_QUALITY_INVALID:
        range_m = np.nan
    elif current > max_cm:
        range_m = np.inf
    else:
        range_m = current / 100.0
    return ObstacleScan(
        time_s=time_s,
        bearings_rad=wrap_angle_rad(np.array([np.deg2rad(_SENSOR_BEARING_DEG[orient])])),
        ranges_m=np.array([range_m]),
        frame=FRAME_BODY_FRD,
        range_min_m=min_cm / 100.0,
        range_max_m=max_cm / 100.0,
    )
