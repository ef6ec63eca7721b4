"""The decoded obstacle scan every perception stage works on, and its rejection error."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

FRAME_BODY_FRD = "body_frd"
FRAME_NORTH = "north"
FRAMES = (FRAME_BODY_FRD, FRAME_NORTH)


class ScanRejected(ValueError):  # noqa: N818 (the name the link and experiments use)
    """A scan or scan message is malformed and must not be planned on.

    ``reason`` is a short stable key (e.g. ``"increment_zero"``) for counters and logs; the
    message says what was wrong with which field.
    """

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(f"{reason}: {message}")
        self.reason = reason


@dataclass(frozen=True, eq=False)
class ObstacleScan:
    """One 2D range scan around the vehicle.

    bearings_rad: (N,) radians, 0 = forward (``body_frd``) or north (``north``), positive
    clockwise seen from above. ranges_m: (N,) metres; finite = hit, ``np.inf`` = nothing
    within ``range_max_m``, ``np.nan`` = unknown (never planned on). time_s: monotonic seconds.
    The arrays are stored as read-only float64 copies; scans compare by identity.
    """

    time_s: float
    bearings_rad: np.ndarray
    ranges_m: np.ndarray
    frame: str
    range_min_m: float
    range_max_m: float

    def __post_init__(self) -> None:
        if not math.isfinite(self.time_s):
            raise ScanRejected("time_not_finite", f"time_s must be finite, got {self.time_s}")
        if self.frame not in FRAMES:
            raise ScanRejected("frame", f"frame must be one of {FRAMES}, got {self.frame!r}")
        if not (math.isfinite(self.range_min_m) and math.isfinite(self.range_max_m)):
            raise ScanRejected("range_limits", "range_min_m and range_max_m must be finite")
        if not 0.0 <= self.range_min_m <= self.range_max_m or self.range_max_m <= 0.0:
            raise ScanRejected(
                "range_limits",
                f"need 0 <= range_min_m <= range_max_m and range_max_m > 0, got "
                f"{self.range_min_m}, {self.range_max_m}",
            )
        bearings = np.array(self.bearings_rad, dtype=np.float64)
        ranges = np.array(self.ranges_m, dtype=np.float64)
        if bearings.ndim != 1 or ranges.shape != bearings.shape:
            raise ScanRejected(
                "shape",
                f"bearings_rad and ranges_m must be (N,) of one length, got "
                f"{bearings.shape} and {ranges.shape}",
            )
        if not np.all(np.isfinite(bearings)):
            raise ScanRejected("bearing_not_finite", "bearings_rad must all be finite")
        if np.any(ranges < 0.0):
            raise ScanRejected("range_negative", "ranges_m must not be negative")
        bearings.flags.writeable = False
        ranges.flags.writeable = False
        object.__setattr__(self, "bearings_rad", bearings)
        object.__setattr__(self, "ranges_m", ranges)

    @property
    def hits(self) -> np.ndarray:
        """(N,) bool: beams with a finite range (an obstacle was seen)."""
        return np.isfinite(self.ranges_m)
