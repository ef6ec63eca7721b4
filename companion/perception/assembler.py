"""Merge the OBSTACLE_DISTANCE messages of one revolution (fine mode) into one scan.

A sensor finer than 5 degrees sends one revolution as several messages, each 72 elements
with its own ``angle_offset``, normally with one ``time_usec`` (or close times). The rule:

- a message joins the pending revolution when its time is within ``window_s`` of the
  revolution's first message, it has the same frame and range limits, and its arc
  ``[angle_offset, angle_offset + used * increment)`` does not overlap the arcs already there;
- otherwise the pending revolution is finished as it is (partial) and the message starts a
  new one;
- a revolution whose arcs cover the full 360 degrees is finished at once (so a coarse
  72 x 5 degree message comes straight out, with no added latency);
- a sensor with a narrower field of view never covers 360 degrees: its revolution comes out
  when the next one starts (one revolution of latency), or on ``flush()``.

The merged scan's time is its earliest message's time (age is never underestimated); its
beams are sorted by bearing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from companion.perception.decode import obstacle_distance_increment_deg, scan_from_obstacle_distance
from companion.perception.scan import ObstacleScan

_BINS_PER_DEG = 10
_BINS = 360 * _BINS_PER_DEG


def _arc_bins(angle_offset_deg: float, span_deg: float) -> np.ndarray:
    """(B,) indices of the 0.1-degree bins an arc covers, B = span in bins (rounded)."""
    start = math.floor(angle_offset_deg * _BINS_PER_DEG + 0.5)
    count = min(_BINS, round(span_deg * _BINS_PER_DEG))
    return (start + np.arange(count)) % _BINS


class ScanAssembler:
    """Collects OBSTACLE_DISTANCE messages and yields whole revolutions."""

    def __init__(self, window_s: float = 0.1) -> None:
        if not (math.isfinite(window_s) and window_s >= 0.0):
            raise ValueError(f"window_s must be finite and >= 0, got {window_s}")
        self._window_s = float(window_s)
        self._parts: list[ObstacleScan] = []
        self._covered = np.zeros(_BINS, dtype=bool)

    def add(
        self,
        time_s: float,
        distances_cm: Sequence[int],
        increment_deg: int,
        increment_f: float,
        angle_offset_deg: float,
        min_distance_cm: int,
        max_distance_cm: int,
        frame: int,
    ) -> list[ObstacleScan]:
        """Decode one message (ScanRejected if malformed) and return the finished scans.

        The list is empty (revolution still pending), or holds one scan, or two when a partial
        revolution was cut off by a message that itself covers 360 degrees (oldest first).
        A rejected message leaves the pending revolution untouched.
        """
        scan = scan_from_obstacle_distance(
            time_s,
            distances_cm,
            increment_deg,
            increment_f,
            angle_offset_deg,
            min_distance_cm,
            max_distance_cm,
            frame,
        )
        increment = obstacle_distance_increment_deg(increment_deg, increment_f)
        bins = _arc_bins(float(angle_offset_deg), scan.ranges_m.shape[0] * increment)
        finished: list[ObstacleScan] = []
        if self._parts and not self._joins(scan, bins):
            finished.extend(self.flush())
        self._parts.append(scan)
        self._covered[bins] = True
        if self._covered.all():
            finished.extend(self.flush())
        return finished

    def _joins(self, scan: ObstacleScan, bins: np.ndarray) -> bool:
        first = self._parts[0]
        return (
            abs(scan.time_s - first.time_s) <= self._window_s
            and scan.frame == first.frame
            and scan.range_min_m == first.range_min_m
            and scan.range_max_m == first.range_max_m
            and not self._covered[bins].any()
        )

    def flush(self) -> list[ObstacleScan]:
        """Finish the pending revolution as it is: [] if none, else [scan]."""
        if not self._parts:
            return []
        parts = self._parts
        self._parts = []
        self._covered[:] = False
        if len(parts) == 1:
            return [parts[0]]
        bearings = np.concatenate([p.bearings_rad for p in parts])
        ranges = np.concatenate([p.ranges_m for p in parts])
        order = np.argsort(bearings, kind="stable")
        return [
            ObstacleScan(
                time_s=min(p.time_s for p in parts),
                bearings_rad=bearings[order],
                ranges_m=ranges[order],
                frame=parts[0].frame,
                range_min_m=parts[0].range_min_m,
                range_max_m=parts[0].range_max_m,
            )
        ]
