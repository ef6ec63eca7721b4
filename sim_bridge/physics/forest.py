"""Seeded random forests that always leave a way through, plantation lattices whose only ways
through are gaps of a chosen width, and the free-path check itself.

A path check rasterises the plane, marks every cell whose centre is within
``radius + inflate_m`` of a trunk centre as blocked, and asks whether start and goal lie in
the same 4-connected free component (scipy.ndimage.label). With ``inflate_m = w / 2`` a
free path means a corridor about ``w`` wide exists (to within one grid cell).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from scipy import ndimage

from sim_bridge.physics.world import World, WorldError


def free_path_exists(
    world: World,
    inflate_m: float,
    resolution_m: float = 0.05,
    bounds_ne_m: tuple[float, float, float, float] | None = None,
) -> bool:
    """True if start and goal are joined by free space at least 2 * inflate_m wide.

    bounds_ne_m: (north_min, north_max, east_min, east_max) of the searched region; by default
    the box around start, goal and all trunks plus 2 m, so paths around the forest count.
    """
    if not (inflate_m >= 0.0 and resolution_m > 0.0):
        raise ValueError("inflate_m must be >= 0 and resolution_m > 0")
    cyl = world.cylinders
    if bounds_ne_m is None:
        pts = np.vstack([world.start[:2], world.goal[:2], cyl[:, :2]])  # (P, 2)
        lo = pts.min(axis=0) - 2.0 - inflate_m
        hi = pts.max(axis=0) + 2.0 + inflate_m
    else:
        lo = np.array([bounds_ne_m[0], bounds_ne_m[2]], dtype=float)
        hi = np.array([bounds_ne_m[1], bounds_ne_m[3]], dtype=float)
    n_cells = np.ceil((hi - lo) / resolution_m).astype(int) + 1  # (2,)
    north = lo[0] + np.arange(n_cells[0]) * resolution_m  # (GN,)
    east = lo[1] + np.arange(n_cells[1]) * resolution_m  # (GE,)
    blocked = np.zeros(n_cells, dtype=bool)  # (GN, GE)
    for cn, ce, r in cyl:
        reach = r + inflate_m
        i0, i1 = np.searchsorted(north, [cn - reach, cn + reach + resolution_m])
        j0, j1 = np.searchsorted(east, [ce - reach, ce + reach + resolution_m])
        dn = north[i0:i1, None] - cn
        de = east[None, j0:j1] - ce
        blocked[i0:i1, j0:j1] |= dn * dn + de * de <= reach * reach
    labels, _ = ndimage.label(~blocked)
    cells = []
    for p in (world.start, world.goal):
        idx = np.round((p[:2] - lo) / resolution_m).astype(int)
        if np.any(idx < 0) or np.any(idx >= n_cells):
            return False
        cells.append(labels[idx[0], idx[1]])
    return bool(cells[0] != 0 and cells[0] == cells[1])


@dataclass(frozen=True)
class ForestParams:
    """Random forest layout. ``count`` (if set) overrides ``density_per_100m2``.

    area_ne_m: (north_min, north_max, east_min, east_max) where trunk centres may fall.
    start_goal_clearance_m: minimum trunk-surface distance from start and goal (horizontal).
    min_gap_m: minimum surface-to-surface gap between trunks.
    path_width_m: a free corridor at least this wide must join start and goal.
    """

    density_per_100m2: float = 8.0
    count: int | None = None
    area_ne_m: tuple[float, float, float, float] = (-2.0, 20.0, -8.0, 8.0)
    start: tuple[float, float, float] = (0.0, 0.0, 1.5)
    goal: tuple[float, float, float] = (18.0, 0.0, 1.5)
    radius_m: float = 0.75
    start_goal_clearance_m: float = 1.5
    min_gap_m: float = 0.3
    path_width_m: float = 1.6
    max_attempts: int = 200

    def __post_init__(self) -> None:
        for name in ("density_per_100m2", "start_goal_clearance_m", "min_gap_m", "path_width_m"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        if not (math.isfinite(self.radius_m) and self.radius_m > 0.0):
            raise ValueError(f"radius_m must be finite and > 0, got {self.radius_m}")
        if self.count is not None and (not isinstance(self.count, int) or self.count < 0):
            raise ValueError(f"count must be an integer >= 0, got {self.count!r}")
        if not isinstance(self.max_attempts, int) or self.max_attempts < 1:
            raise ValueError(f"max_attempts must be an integer >= 1, got {self.max_attempts!r}")
        n0, n1, e0, e1 = self.area_ne_m
        if not all(map(math.isfinite, self.area_ne_m)) or n1 <= n0 or e1 <= e0:
            raise ValueError(f"area_ne_m must be (north_min, north_max, east_min, east_max) "
                             f"with max > min, got {self.area_ne_m}")
        for name in ("start", "goal"):
            p = getattr(self, name)
            if len(p) != 3 or not all(map(math.isfinite, p)):
                raise ValueError(f"{name} must be 3 finite numbers, got {p!r}")

    @property
    def tree_count(self) -> int:
        if self.count is not None:
            return self.count
        n0, n1, e0, e1 = self.area_ne_m
        return round(self.density_per_100m2 * (n1 - n0) * (e1 - e0) / 100.0)


def random_forest(seed: int, params: ForestParams | None = None, **overrides: Any) -> World:
    """A seeded random forest with a guaranteed corridor; same seed and params, same world.

    ``overrides`` are ForestParams fields (e.g. ``density_per_100m2=10``). Trunks are placed
    by dart throwing; a layout without a ``path_width_m`` corridor is discarded and the next
    one drawn from the same generator. WorldError if no layout is found (too dense).
    """
    unknown = set(overrides) - {f.name for f in fields(ForestParams)}
    if unknown:
        raise ValueError(f"unknown ForestParams field(s): {', '.join(sorted(unknown))}")
    p = replace(params if params is not None else ForestParams(), **overrides)
    rng = np.random.default_rng(seed)
    for _ in range(p.max_attempts):
        cyl = _place_trunks(p, rng)
        if cyl is None:
            continue
        world = World(f"random_{seed}", cyl, np.array(p.start), np.array(p.goal))
        if free_path_exists(world, p.path_width_m / 2.0):
            return world
    raise WorldError(
        f"random_forest(seed={seed}): no layout of {p.tree_count} trunks with a "
        f"{p.path_width_m} m corridor after {p.max_attempts} attempts; lower the density"
    )


def _place_trunks(p: ForestParams, rng: np.random.Generator) -> np.ndarray | None:
    """(count, 3) trunks by dart throwing, or None if the darts run out."""
    n0, n1, e0, e1 = p.area_ne_m
    keep_out = np.array([p.start[:2], p.goal[:2]])  # (2, 2)
    min_centre_gap = 2.0 * p.radius_m + p.min_gap_m
    min_keep_out = p.radius_m + p.start_goal_clearance_m
    centres = np.zeros((p.tree_count, 2))  # (count, 2), the first `placed` rows are used
    placed = 0
    for _ in range(30 * max(p.tree_count, 1)):
        if placed == p.tree_count:
            break
        c = np.round(rng.uniform((n0, e0), (n1, e1)), 3)  # mm, so saved YAML is exact
        if np.linalg.norm(keep_out - c, axis=1).min() < min_keep_out:
            continue
        if placed and np.linalg.norm(centres[:placed] - c, axis=1).min() < min_centre_gap:
            continue
        centres[placed] = c
        placed += 1
    if placed < p.tree_count:
        return None
    out = np.zeros((p.tree_count, 3))
    out[:, :2] = centres
    out[:, 2] = p.radius_m
    return out


@dataclass(frozen=True)
class LatticeParams:
    """A plantation: staggered rows of equal trunks whose only ways through are gaps.

    Trunk centres sit on a triangular lattice with rows along east, so every trunk is
    ``2 radius + gap + 2 jitter`` from its six neighbours and each centre is then moved by up
    to ``jitter_m`` in any direction: no surface-to-surface gap is below ``gap_m``, and the
    passages between neighbours (in a row and between rows) are the only ways from start to
    goal across the rows, which span ``half_width_m`` either side of the start-goal line.
    """

    gap_m: float = 1.26
    radius_m: float = 0.75
    jitter_m: float = 0.1
    rows_north_m: tuple[float, float] = (3.5, 14.5)  # first and last row at most
    # rows end 30 m to either side: beyond the 12 m LiDAR and the planner's 15 m grid, so no
    # detour round a row end is in sight (at 12 m every flight through 1.2 m gaps went round)
    half_width_m: float = 30.0
    start: tuple[float, float, float] = (0.0, 0.0, 1.5)
    goal: tuple[float, float, float] = (18.0, 0.0, 1.5)

    def __post_init__(self) -> None:
        for name in ("gap_m", "radius_m", "half_width_m"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        if not (isinstance(self.jitter_m, int | float) and 0.0 <= self.jitter_m < 1.0):
            raise ValueError(f"jitter_m must be in [0, 1), got {self.jitter_m!r}")
        lo, hi = self.rows_north_m
        if not (math.isfinite(lo) and math.isfinite(hi) and hi >= lo):
            raise ValueError(f"rows_north_m must be (first, last) with last >= first, "
                             f"got {self.rows_north_m}")


def lattice_forest(seed: int, params: LatticeParams | None = None, **overrides: Any) -> World:
    """A seeded plantation (``LatticeParams``); same seed and params, same world.

    Each row's phase is drawn from the seed, so seeds differ in where the gaps fall relative
    to the start-goal line, and the jitter moves every trunk."""
    unknown = set(overrides) - {f.name for f in fields(LatticeParams)}
    if unknown:
        raise ValueError(f"unknown LatticeParams field(s): {', '.join(sorted(unknown))}")
    p = replace(params if params is not None else LatticeParams(), **overrides)
    rng = np.random.default_rng(seed)
    spacing = 2.0 * p.radius_m + p.gap_m + 2.0 * p.jitter_m  # centre to centre, in a row
    row_step = spacing * math.sqrt(3.0) / 2.0  # between rows: the same centre distance
    lo, hi = p.rows_north_m
    rows = lo + row_step * np.arange(math.floor((hi - lo) / row_step) + 1)
    phase = rng.uniform(0.0, spacing)
    centres = []
    for i, north in enumerate(rows):
        offset = phase + (spacing / 2.0 if i % 2 else 0.0)
        east = offset + spacing * np.arange(-math.ceil(p.half_width_m / spacing) - 1,
                                            math.ceil(p.half_width_m / spacing) + 2)
        east = east[np.abs(east) <= p.half_width_m]
        centres.append(np.stack([np.full_like(east, north), east], axis=1))
    ne = np.vstack(centres)
    # each centre moves within a disc of jitter_m, less the mm rounding of the saved YAML
    reach = np.maximum(p.jitter_m - 0.001, 0.0) * np.sqrt(rng.uniform(size=len(ne)))
    angle = rng.uniform(0.0, 2.0 * np.pi, size=len(ne))
    ne = np.round(ne + reach[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1), 3)
    cyl = np.hstack([ne, np.full((len(ne), 1), p.radius_m)])
    name = f"lattice_g{p.gap_m:g}_s{seed}"
    return World(name, cyl, np.array(p.start, dtype=float), np.array(p.goal, dtype=float))
