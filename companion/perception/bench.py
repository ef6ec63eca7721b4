"""Benchmark: one 360-beam scan -> points -> memory -> distance field; prints medians in ms.

Run: ``python -m companion.perception.bench [--repeats N]``. The scan is synthetic (seeded
random ranges, a tenth of the beams empty): the cost depends on the beam count, the shadow
depth and the grid size, not on where the trunks are.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from companion.perception.perception import Perception, PerceptionParams
from companion.perception.scan import ObstacleScan


def _scan(rng: np.random.Generator, time_s: float, beams: int = 360) -> ObstacleScan:
    ranges = rng.uniform(0.5, 12.0, beams)
    ranges[rng.random(beams) < 0.1] = np.inf
    bearings = np.arange(beams) * (2.0 * np.pi / beams)
    return ObstacleScan(time_s, bearings, ranges, "body_frd", 0.15, 12.0)


def run(params: PerceptionParams, repeats: int, seed: int = 0) -> dict[str, float]:
    """Median milliseconds of add_scan, field and both, over `repeats` scans at 10 Hz."""
    rng = np.random.default_rng(seed)
    perception = Perception(params)
    add_ms, field_ms = [], []
    for k in range(repeats):
        t_s = 0.1 * k
        pos = np.array([0.05 * k, 0.0, -2.0])
        scan = _scan(rng, t_s)
        t0 = time.perf_counter()
        perception.add_scan(scan, pos, 0.01 * k)
        t1 = time.perf_counter()
        perception.field(pos[:2], t_s)
        t2 = time.perf_counter()
        add_ms.append(1e3 * (t1 - t0))
        field_ms.append(1e3 * (t2 - t1))
    total = np.add(add_ms, field_ms)
    return {
        "add_scan_ms": float(np.median(add_ms)),
        "field_ms": float(np.median(field_ms)),
        "total_ms": float(np.median(total)),
        "points": float(perception.point_count),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=50)
    args = parser.parse_args()
    for half in (10.0, 15.0, 20.0):
        for shadow in (0.0, 0.6):
            params = PerceptionParams(grid_half_size_m=half, shadow_depth_m=shadow)
            r = run(params, args.repeats)
            print(
                f"beams=360 grid_half_size_m={half:4.1f} res={params.grid_resolution_m} "
                f"shadow_depth_m={shadow:.1f}: add_scan {r['add_scan_ms']:.2f} ms, "
                f"field {r['field_ms']:.2f} ms, total {r['total_ms']:.2f} ms (median of "
                f"{args.repeats}), remembered points {int(r['points'])}"
            )


if __name__ == "__main__":
    main()
