"""The compiled grid transforms return what scipy and numpy return, on seeded inputs."""

import numpy as np
import pytest
from scipy import ndimage

from companion.planner.grids import (
    bilinear_coefficients,
    clearance_factor,
    fill_unreached,
    grid_dijkstra,
    nearest_site,
    point_distance_grid,
)
from tests.unit.planner import oracles


@pytest.mark.parametrize("seed", range(6))
def test_nearest_site_is_as_near_as_scipys(seed):
    rng = np.random.default_rng(seed)
    ni, nj = rng.integers(2, 80, size=2)
    site = rng.uniform(size=(ni, nj)) < rng.uniform(0.002, 0.2)
    site[rng.integers(ni), rng.integers(nj)] = True
    index = nearest_site(site)
    assert site.ravel()[index.ravel()].all()  # every node points at a site
    ii, jj = np.divmod(index, nj)
    got = np.hypot(ii - np.arange(ni)[:, None], jj - np.arange(nj)[None, :])
    want = ndimage.distance_transform_edt(~site)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_nearest_site_without_sites():
    assert (nearest_site(np.zeros((5, 7), dtype=bool)) == -1).all()


@pytest.mark.parametrize("seed", range(4))
def test_point_distance_grid_is_the_distance_to_the_nearest_cells_point(seed):
    rng = np.random.default_rng(seed)
    n = 60
    pts = rng.uniform(-5.0, n + 5.0, size=(200, 2))  # grid units, some outside the grid
    pts[:3] = np.nan
    got = point_distance_grid(pts, n)
    inside = np.all((np.rint(pts) >= 0) & (np.rint(pts) < n), axis=1)
    kept = pts[inside]
    nodes = np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), axis=-1)
    exact = np.linalg.norm(nodes[:, :, None, :] - kept[None, None], axis=-1).min(axis=-1)
    cell = np.zeros((n, n), dtype=bool)
    cell[tuple(np.rint(kept).astype(int).T)] = True
    nearest_cell = ndimage.distance_transform_edt(~cell)
    assert got.dtype == np.float32
    assert np.all(got >= exact - 1e-5)  # a distance to a real point
    # the point lies within half a cell of its cell's centre, that centre is a nearest one
    assert np.all(got <= nearest_cell + np.sqrt(0.5) + 1e-5)
    np.testing.assert_allclose(got[tuple(np.rint(kept).astype(int).T)],
                               np.linalg.norm(np.rint(kept) - kept, axis=1), atol=0.75)


@pytest.mark.parametrize("seed", range(4))
def test_point_distance_grid_takes_nearest_sites_cell(seed):
    """The fused pass 2 picks the same cell as nearest_site, so the field is bit for bit the
    one computed from its index array."""
    rng = np.random.default_rng(seed)
    n = 70
    pts = rng.uniform(-3.0, n + 3.0, size=(rng.integers(1, 400), 2))
    ij = np.rint(pts).astype(int)
    keep = np.all((ij >= 0) & (ij < n), axis=1)
    cell_point = np.zeros((n * n, 2))
    site = np.zeros((n, n), dtype=bool)
    for (i, j), p in zip(ij[keep], pts[keep], strict=True):  # the last point of a cell wins
        site[i, j] = True
        cell_point[i * n + j] = p
    index = nearest_site(site)
    nodes = np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), axis=-1)
    want = np.sqrt(((nodes - cell_point[index]) ** 2).sum(axis=-1)).astype(np.float32)
    np.testing.assert_array_equal(point_distance_grid(pts, n), want)


def test_point_distance_grid_without_points_inside():
    assert np.isinf(point_distance_grid(np.array([[-10.0, 3.0]]), 8)).all()
    assert np.isinf(point_distance_grid(np.zeros((0, 2)), 8)).all()


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_bilinear_coefficients_are_the_edge_padded_differences(rng, dtype):
    values = rng.uniform(size=(7, 5)).astype(dtype)
    padded = np.pad(values, ((0, 1), (0, 1)), mode="edge")
    v00, v10, v01, v11 = padded[:-1, :-1], padded[1:, :-1], padded[:-1, 1:], padded[1:, 1:]
    want = np.stack([v00, v10 - v00, v01 - v00, (v11 - v01) - (v10 - v00)], axis=-1)
    got = bilinear_coefficients(values)
    assert got.dtype == dtype
    np.testing.assert_allclose(got, want.reshape(-1, 4), rtol=1e-6)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("goal_inside", [True, False])
def test_grid_dijkstra_matches_scipy(seed, goal_inside):
    rng = np.random.default_rng(seed)
    n = 40
    free = rng.uniform(size=n * n) > 0.3
    factor = 1.0 + 4.0 * rng.uniform(size=n * n) ** 2
    if goal_inside:
        seeds = np.array([n * 20 + 20, n * 20 + 21, n * 21 + 20, n * 21 + 21])
        free[seeds] = True
    else:
        border = np.zeros((n, n), dtype=bool)
        border[[0, -1], :] = border[:, [0, -1]] = True
        seeds = np.flatnonzero(border.ravel() & free)
    seed_cells = rng.uniform(0.0, 3.0, size=len(seeds))
    got = grid_dijkstra(free, n, seeds, seed_cells, factor)
    want = oracles.dijkstra_csgraph(free, n, seeds, seed_cells, factor)
    np.testing.assert_array_equal(np.isinf(got), np.isinf(want))
    assert np.isinf(want).sum() > 0 and np.isfinite(want).sum() > n * n // 3
    np.testing.assert_allclose(got[np.isfinite(got)], want[np.isfinite(want)], rtol=1e-12)


def test_grid_dijkstra_takes_seeds_far_apart_in_cost_order():
    """Border seeds whose straight-line costs differ by more than the bucket ring."""
    n = 30
    free = np.ones(n * n, dtype=bool)
    factor = np.ones(n * n)
    seeds = np.array([0, n - 1, n * n - 1])
    seed_cells = np.array([500.0, 3.0, 90.0])
    got = grid_dijkstra(free, n, seeds, seed_cells, factor)
    want = oracles.dijkstra_csgraph(free, n, seeds, seed_cells, factor)
    np.testing.assert_allclose(got, want, rtol=1e-12)


def test_fill_unreached_adds_the_distance_to_the_nearest_reached_node(rng):
    values = rng.uniform(0.0, 50.0, size=(40, 30))
    values[rng.uniform(size=values.shape) < 0.6] = np.inf
    got = fill_unreached(values)
    reached = np.isfinite(values)
    np.testing.assert_array_equal(got[reached], values[reached])
    ri, rj = np.nonzero(reached)
    ui, uj = np.nonzero(~reached)
    dist = np.hypot(ui[:, None] - ri[None, :], uj[:, None] - rj[None, :])  # (U, R)
    nearest = np.isclose(dist, dist.min(axis=1, keepdims=True), rtol=0, atol=1e-12)
    candidates = values[ri, rj][None, :] + dist  # one nearest reached node's value + distance
    hit = np.isclose(got[ui, uj][:, None], candidates, rtol=0, atol=1e-9) & nearest
    assert hit.any(axis=1).all()
    assert np.isinf(fill_unreached(np.full((3, 3), np.inf))).all()


def test_clearance_factor_is_the_numpy_formula(rng):
    d = rng.uniform(0.0, 3.0, size=(20, 20))
    free, factor = clearance_factor(d, 0.7, 4.0, 0.5)
    near = np.clip(1.0 - (d - 0.7) / 0.5, 0.0, 1.0)
    np.testing.assert_array_equal(free, (d > 0.7).ravel())
    np.testing.assert_allclose(factor, (1.0 + 4.0 * near * near).ravel(), rtol=1e-15)
