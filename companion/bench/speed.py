"""`scp-bench speed`: median wall time of one planner step, single thread.

Every planner runs warm-started steps from a fixed pose in a fixed forest, once against the
exact cylinders and once against a distance field built from a 360-beam scan (exact ray cast
from the same pose, computed here). The field is built once; the build time of the field the
daemon builds (the same hits plus their 0.6 m shadow) and of the default geodesic goal term are
reported on lines of their own, wall and thread CPU, and the performance targets (``TARGETS``)
are printed with PASS or MISS. Thread pools must be limited to one thread before numpy is
imported: the ``scp-bench`` entry point (companion/cli/bench.py) sets
OMP/OPENBLAS/MKL_NUM_THREADS=1.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from companion.planner import (
    CylinderDistance,
    ObstacleDistance,
    PlannerConfig,
    PlannerState,
    ScanDistanceField,
    make_planner,
)
from companion.planner.goal import GeodesicGoal

BEAMS = 360
RANGE_MAX_M = 12.0
SHADOW_DEPTH_M = 0.6  # companion.perception's default: the field the daemon builds each step
START_NED_M = np.array([0.0, 0.0, -2.0])
GOAL_NED_M = np.array([25.0, 0.0, -2.0])


def forest_cylinders(seed: int = 7, count: int = 40) -> np.ndarray:
    """A fixed forest (count, 3) [north_m, east_m, radius_m], clear within 2 m of the start."""
    rng = np.random.default_rng(seed)
    trees = []
    while len(trees) < count:
        north, east = rng.uniform(-5.0, 25.0), rng.uniform(-12.0, 12.0)
        if np.hypot(north, east) > 2.0:
            trees.append((north, east, rng.uniform(0.3, 0.6)))
    return np.array(trees)


def ray_cast_points_ne(
    cylinders: np.ndarray,
    pos_ne_m: np.ndarray,
    beams: int = BEAMS,
    range_max_m: float = RANGE_MAX_M,
    shadow_depth_m: float = 0.0,
    shadow_spacing_m: float = 0.1,
) -> np.ndarray:
    """Exact hit points (P, 2) of ``beams`` evenly spread horizontal rays against cylinders.

    With ``shadow_depth_m`` > 0 each hit also gets points every ``shadow_spacing_m`` behind
    it along its ray, up to that depth (as companion.perception marks the shadow solid).
    """
    angles = np.arange(beams) * (2 * np.pi / beams)
    ray = np.stack([np.cos(angles), np.sin(angles)], axis=1)  # (B, 2) north/east unit vectors
    rel = cylinders[None, :, :2] - pos_ne_m[None, None, :]  # (1, N, 2)
    along = np.einsum("bj,bnj->bn", ray, np.broadcast_to(rel, (beams, *rel.shape[1:])))
    perp2 = np.einsum("nj,nj->n", rel[0], rel[0])[None, :] - along * along
    half_chord2 = cylinders[None, :, 2] ** 2 - perp2
    hit = half_chord2 >= 0
    entry = np.where(hit, along - np.sqrt(np.maximum(half_chord2, 0.0)), np.inf)
    entry = np.where(entry >= 0, entry, np.inf)
    rng_m = entry.min(axis=1)  # (B,)
    seen = rng_m <= range_max_m
    depths = np.arange(0.0, shadow_depth_m + 1e-9, shadow_spacing_m)  # (S,), 0 = the hit
    ranges = (rng_m[seen, None] + depths[None, :]).reshape(-1)  # (P,)
    return pos_ne_m[None, :] + np.repeat(ray[seen], len(depths), axis=0) * ranges[:, None]


@dataclass(frozen=True)
class Case:
    """One row of the table."""

    label: str
    config: PlannerConfig


def cases() -> list[Case]:
    """The planners and settings the issue asks for."""
    base = PlannerConfig()
    rows = []
    for K in (50, 1000):
        rows.append(
            Case(f"MPPI K={K} T=150", base.with_changes(kind="mppi", mppi={"num_samples": K}))
        )
    for K in (50, 1000):
        rows.append(
            Case(f"SCP w/o SVGD K={K} M=4", base.with_changes(kind="scp", mppi={"num_samples": K}))
        )
    for gradient in ("numeric", "analytic"):
        for L in (1, 3, 5):
            rows.append(
                Case(
                    f"SCP-MPPI K=50 M=4 L={L} {gradient}",
                    base.with_changes(
                        kind="scp_svgd",
                        mppi={"num_samples": 50},
                        svgd={"iterations": L, "gradient": gradient},
                    ),
                )
            )
    rows.append(
        Case(
            "SCP-MPPI K=50 L=3 numeric, paper goal",  # the straight-line term: the geodesic's cost
            base.with_changes(kind="scp_svgd", cost={"goal_metric": "euclidean"}),
        )
    )
    return rows


def time_case(
    config: PlannerConfig, distances: ObstacleDistance, repeats: int
) -> tuple[list[float], list[float]]:
    """(wall s, thread CPU s) per warm-started plan() call, ``repeats`` calls after 3 warm-ups.

    On a shared machine the wall time includes waiting for a core; the thread CPU time does not.
    """
    planner = make_planner(config, np.random.default_rng(0))
    state = PlannerState(START_NED_M, np.zeros(3))
    wall, cpu = [], []
    for i in range(repeats + 3):
        t0, c0 = time.perf_counter(), time.thread_time()
        planner.plan(state, GOAL_NED_M, distances)
        t1, c1 = time.perf_counter(), time.thread_time()
        planner.shift(0.1)
        if i >= 3:
            wall.append(t1 - t0)
            cpu.append(c1 - c0)
    return wall, cpu


def run(repeats: int) -> dict:
    """All rows as a dict: field build time and, per case and obstacle model, median ms and Hz."""
    cylinders = forest_cylinders()
    points = ray_cast_points_ne(cylinders, START_NED_M[:2])
    shadowed = ray_cast_points_ne(cylinders, START_NED_M[:2], shadow_depth_m=SHADOW_DEPTH_M)
    field = ScanDistanceField.from_points(points, START_NED_M[:2])
    models = {"cylinders": CylinderDistance(cylinders), "scan_field": field}
    rows = []
    for case in cases():
        row = {"planner": case.label}
        for name, distances in models.items():
            wall, cpu = time_case(case.config, distances, repeats)
            med = float(np.median(wall))
            row[f"{name}_ms"] = round(med * 1e3, 3)
            row[f"{name}_hz"] = round(1.0 / med, 1)
            row[f"{name}_cpu_ms"] = round(float(np.median(cpu)) * 1e3, 3)
        rows.append(row)
    build_wall, build_cpu = _median_times(
        lambda: ScanDistanceField.from_points(shadowed, START_NED_M[:2]), max(repeats, 10))
    geo_wall, geo_cpu = _median_times(lambda: _geodesic_build(field), max(repeats, 10))
    result = {
        "repeats": repeats,
        "cylinders": len(cylinders),
        "scan_points": len(points),
        "shadowed_points": len(shadowed),
        "field_build_ms": round(build_wall * 1e3, 3),
        "field_build_cpu_ms": round(build_cpu * 1e3, 3),
        "geodesic_build_ms": round(geo_wall * 1e3, 3),
        "geodesic_build_cpu_ms": round(geo_cpu * 1e3, 3),
        "rows": rows,
        "load_average": [round(v, 2) for v in os.getloadavg()],
    }
    result["targets"] = targets(result)
    return result


def _geodesic_build(field: ScanDistanceField) -> GeodesicGoal:
    """The default planner's geodesic goal term at the start pose (once per plan() call)."""
    p = PlannerConfig().cost
    return GeodesicGoal.build(field, GOAL_NED_M, START_NED_M[:2], np.asarray(p.goal_weight),
                              p.collision_distance_m + p.goal_grid_margin_m,
                              p.goal_grid_half_width_m, p.goal_grid_resolution_m,
                              p.goal_grid_clearance_weight, p.goal_grid_clearance_width_m)


def _median_times(build, repeats: int) -> tuple[float, float]:
    """Median (wall s, thread CPU s) of ``repeats`` calls of build()."""
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.thread_time()
        build()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
    return float(np.median(wall)), float(np.median(cpu))


# (what, row label or result key, limit ms): the performance issue's targets, scan field
TARGETS = (
    ("SCP-MPPI K=50 L=3, numeric gradient", "SCP-MPPI K=50 M=4 L=3 numeric", 4.0),
    ("SCP-MPPI K=50 L=3, analytic gradient", "SCP-MPPI K=50 M=4 L=3 analytic", 1.5),
    ("distance field from a scan", "field_build_ms", 0.5),
    ("geodesic goal build", "geodesic_build_ms", 1.0),
)


def targets(result: dict) -> list[dict]:
    """Each target with the measured medians (wall and thread CPU ms), judged on the CPU time:
    on a shared machine the wall time also counts the waits for a core."""
    wall = {r["planner"]: r["scan_field_ms"] for r in result["rows"]}
    cpu = {r["planner"]: r["scan_field_cpu_ms"] for r in result["rows"]}
    out = []
    for what, key, limit_ms in TARGETS:
        got_wall = wall[key] if key in wall else result[key]
        got_cpu = cpu[key] if key in cpu else result[key.replace("_ms", "_cpu_ms")]
        out.append({"target": what, "limit_ms": limit_ms, "ms": got_wall, "cpu_ms": got_cpu,
                    "met": got_cpu <= limit_ms})
    return out


def format_table(result: dict) -> str:
    cols = ("cyl ms", "cyl Hz", "cyl cpu", "scan ms", "scan Hz", "scan cpu")
    head = f"{'planner':40s}" + "".join(f"{c:>9s}" for c in cols)
    lines = [
        f"median of {result['repeats']} steps, single thread; {result['cylinders']} cylinders; "
        f"scan field from {result['scan_points']} hits",
        f"field build with {SHADOW_DEPTH_M} m shadow ({result['shadowed_points']} points, "
        f"default grid): {result['field_build_ms']} ms wall, {result['field_build_cpu_ms']} ms cpu",
        f"geodesic goal build (default grid): {result['geodesic_build_ms']} ms wall, "
        f"{result['geodesic_build_cpu_ms']} ms cpu",
        head,
        "-" * len(head),
    ]
    for r in result["rows"]:
        lines.append(
            f"{r['planner']:40s}"
            + "".join(
                f"{r[f'{m}_ms']:9.2f}{r[f'{m}_hz']:9.1f}{r[f'{m}_cpu_ms']:9.2f}"
                for m in ("cylinders", "scan_field")
            )
        )
    lines.append("ms: median wall time per step; Hz = 1000 / ms; cpu: median thread CPU ms")
    lines.append(f"targets (scan field, median thread CPU ms; wall in brackets; load average "
                 f"{result.get('load_average', '?')}):")
    for t in result["targets"]:
        lines.append(f"  {'PASS' if t['met'] else 'MISS'}  {t['target']:40s} "
                     f"{t['cpu_ms']:8.2f} ({t['ms']:.2f}) <= {t['limit_ms']:g}")
    lines.append("MPPI K=1000 against pytorch-mppi on the identical problem: scp-bench peer")
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", type=Path, help="also write the table to this JSON file")
    parser.add_argument("--repeats", type=int, default=30, help="timed steps per row (>= 1)")


def main(args: argparse.Namespace) -> int:
    if args.repeats < 1:
        print(f"scp-bench speed: --repeats must be >= 1, got {args.repeats}")
        return 2
    result = run(args.repeats)
    print(format_table(result))
    if args.json is not None:
        try:
            args.json.write_text(json.dumps(result, indent=2) + "\n")
        except OSError as exc:
            print(f"scp-bench speed: cannot write {args.json}: {exc}")
            return 2
    return 0
