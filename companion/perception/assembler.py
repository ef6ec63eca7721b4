"""Merge the OBSTACLE_DISTANCE messages of one revolution (fine mode) into one scan.

A sensor finer than 5 degrees sends one revolution as several messages, each of 72 elements
with its own ``angle_offset``, normally with one ``time_usec`` (or close times). Element ``j``
covers ``[b_j - w/2, b_j + w/2)`` around its beam ``b_j`` (w = element width, taken from
the beam spacing); a message's arc is its elements up to the last one that is not unknown
(the unused tail of a fine-mode message is ``UINT16_MAX``). The rule:

- a message whose used elements span 360 degrees is a whole revolution and comes out at once
  (a coarse 72 x 5 degree message adds no latency);
- otherwise it joins the pending revolution when its time is within ``window_s`` of the
  revolution's first message, it has the same frame and range limits, and at most half of
  its arc overlaps the arcs already there (a repeated angle is the next revolution; a small
  overlap is the last element of an increment that does not divide 360); else the pending
  revolution is finished as it is (partial) and the message starts a new one;
- a revolution whose arcs cover 360 degrees is finished at once (arcs are tracked on
  0.1-degree bins; a seam may be off by 2 bins, from float32 angle fields);
- a sensor with a narrower field of view never covers 360 degrees: its revolution comes out
  when the next one starts (one revolution of latency), or on ``flush()``.

The merged scan's time is its earliest message's time (age is never underestimated); its
beams are the parts' elements up to each part's last known one, sorted by bearing.
"""

from __future__ import annotations

import math

import numpy as np

from companion.perception.scan import ObstacleScan

_BINS_PER_DEG = 10
_BINS = 360 * _BINS_PER_DEG
_TWO_PI = 2.0 * math.pi
# float32 angle fields put seams between messages off by ~1e-6 deg, which can move one bin
# across a seam: an overlap or a gap of up to this many bins per seam is not a real one.
_SEAM_BINS = 2


def _width_rad(scan: ObstacleScan) -> float:
    """Element width: the (wrapped) median spacing of consecutive beams, 0 for one beam."""
    if scan.bearings_rad.shape[0] < 2:
        return 0.0
    return float(np.median(np.diff(scan.bearings_rad) % _TWO_PI))


def _arc_bins(scan: ObstacleScan) -> np.ndarray:
    """Indices of the 0.1-degree bins the scan's elements cover (up to the last known one).

    A bin belongs to the element whose ``[lo, hi)`` holds the bin's centre. Edges are rounded
    to 1e-6 degree first, so two neighbouring elements (of one message or two) that share an
    edge up to float error claim exactly complementary bins.
    """
    known = np.flatnonzero(~np.isnan(scan.ranges_m))
    if known.size == 0:
        return np.empty(0, dtype=np.int64)
    bearings_deg = np.rad2deg(scan.bearings_rad[: known[-1] + 1])  # (J,)
    half_deg = 0.5 * math.degrees(_width_rad(scan))
    lo = np.round((bearings_deg - half_deg) % 360.0, 6) % 360.0  # (J,)
    if half_deg == 0.0:  # a single beam: the bin it points into
        return np.floor(lo * _BINS_PER_DEG).astype(np.int64) % _BINS
    hi = np.round((bearings_deg + half_deg) % 360.0, 6) % 360.0  # (J,)
    hi = np.where(hi <= lo, hi + 360.0, hi)
    first = np.ceil(lo * _BINS_PER_DEG - 0.5).astype(np.int64)  # (J,)
    count = np.ceil(hi * _BINS_PER_DEG - 0.5).astype(np.int64) - first  # (J,)
    offsets = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    return (np.repeat(first, count) + offsets) % _BINS


class ScanAssembler:
    """Collects OBSTACLE_DISTANCE scans and yields whole revolutions."""

    def __init__(self, window_s: float = 0.1) -> None:
        if not (math.isfinite(window_s) and window_s >= 0.0):
            raise ValueError(f"window_s must be finite and >= 0, got {window_s}")
        self._window_s = float(window_s)
        self._parts: list[ObstacleScan] = []
        self._covered = np.zeros(_BINS, dtype=bool)

    def add_scan(self, scan: ObstacleScan) -> list[ObstacleScan]:
        """Add one decoded message's scan; return the finished revolutions, oldest first.

        The list is empty (revolution still pending), or holds one scan, or two when a partial
        revolution was cut off by a message that is itself complete.
        """
        n = scan.bearings_rad.shape[0]
        if n * _width_rad(scan) >= _TWO_PI - 1e-6:
            return [*self.flush(), scan]
        bins = _arc_bins(scan)
        finished: list[ObstacleScan] = []
        if self._parts and not self._joins(scan, bins):
            finished.extend(self.flush())
        self._parts.append(scan)
        self._covered[bins] = True
        if _BINS - np.count_nonzero(self._covered) <= _SEAM_BINS * len(self._parts):
            finished.extend(self.flush())
        return finished

    def _joins(self, scan: ObstacleScan, bins: np.ndarray) -> bool:
        first = self._parts[0]
        return (
            abs(scan.time_s - first.time_s) <= self._window_s
            and scan.frame == first.frame
            and scan.range_min_m == first.range_min_m
            and scan.range_max_m == first.range_max_m
            and np.count_nonzero(self._covered[bins]) <= max(_SEAM_BINS, bins.shape[0] // 2)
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
        known = [p.ranges_m.shape[0] - np.argmax(~np.isnan(p.ranges_m[::-1])) for p in parts]
        bearings = np.concatenate([p.bearings_rad[:k] for p, k in zip(parts, known, strict=True)])
        ranges = np.concatenate([p.ranges_m[:k] for p, k in zip(parts, known, strict=True)])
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
