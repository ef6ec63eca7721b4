"""Compiled (numba) transforms over the planner's square grids, built once per plan:

- ``nearest_site``: the exact Euclidean nearest-site transform (Felzenszwalb & Huttenlocher,
  two separable passes), as ``scipy.ndimage.distance_transform_edt(..., return_indices=True)``
  computes it;
- ``point_distance_grid``: the scan field's node values, the exact distance to the sensed
  point in the nearest occupied cell (``ScanDistanceField.from_points``);
- ``fill_unreached``: the geodesic goal's value at nodes Dijkstra does not reach;
- ``clearance_factor``: the geodesic goal's free nodes and per-metre clearance price;
- ``bilinear_coefficients``: per cell, the four coefficients of its bilinear interpolant;
- ``grid_dijkstra``: the geodesic goal's cost-to-go over its 8-connected grid, with Dinitz's
  bucket queue (every step costs at least the bucket width, so a whole bucket is final at
  once: no heap, no log factor). ``tests/unit/planner/oracles.py`` builds the same graph for
  scipy's Dijkstra.

Each has a scipy or numpy oracle in ``tests/unit/planner/test_grids.py``. Compiled on first use
and cached on disk like ``kernels``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_SQRT2 = math.sqrt(2.0)
_NONE = -1  # no site in the grid


@njit(cache=True, nogil=True)
def _site_rows(site):
    """Pass 1 of the transform, along each row that holds a site: those rows (R,), and per
    column j and site row r the squared distance g[j, r] to the nearest site in that row and
    that site's column gcol[j, r] (stored per column, contiguous for pass 2)."""
    ni, nj = site.shape
    rows = np.empty(ni, dtype=np.int64)  # the rows that hold a site: the only parabolas
    R = 0
    for i in range(ni):
        for j in range(nj):
            if site[i, j]:
                rows[R] = i
                R += 1
                break
    g = np.empty((nj, R))
    gcol = np.empty((nj, R), dtype=np.int32)
    left = np.empty(nj, dtype=np.int32)
    for r in range(R):
        i = rows[r]
        last = _NONE
        for j in range(nj):
            if site[i, j]:
                last = j
            left[j] = last
        last = _NONE
        for j in range(nj - 1, -1, -1):
            if site[i, j]:
                last = j
            lj = left[j]
            if lj == _NONE or (last != _NONE and last - j < j - lj):
                g[j, r] = float((last - j) * (last - j))
                gcol[j, r] = last
            else:
                g[j, r] = float((j - lj) * (j - lj))
                gcol[j, r] = lj
    return rows[:R], g, gcol


@njit(cache=True, inline="always")
def _envelope(f, rows, v, z):
    """Pass 2 for one column: the lower envelope of the parabolas (i - rows[r])^2 + f[r] into
    v (its parabolas r, in order) and z (parabola v[k] is lowest over z[k] < i <= z[k+1]);
    returns how many parabolas it holds."""
    k = 0
    v[0] = 0
    z[0] = -np.inf
    z[1] = np.inf
    for r in range(1, rows.shape[0]):
        q = rows[r]
        fq = f[r] + q * q
        p = rows[v[k]]
        s = (fq - (f[v[k]] + p * p)) / (2.0 * (q - p))
        while s <= z[k]:  # z[0] = -inf ends it
            k -= 1
            p = rows[v[k]]
            s = (fq - (f[v[k]] + p * p)) / (2.0 * (q - p))
        k += 1
        v[k] = r
        z[k] = s
        z[k + 1] = np.inf
    return k + 1


@njit(cache=True, inline="always")
def _segment(z, k, n):
    """The nodes i (lo, hi + 1) of a column whose nearest parabola is the envelope's k-th:
    z[k] < i <= z[k + 1], within [0, n)."""
    lo = 0 if z[k] < 0.0 else int(z[k]) + 1
    hi = n - 1 if z[k + 1] >= n - 1 else math.floor(z[k + 1])
    return lo, hi + 1


@njit(cache=True, nogil=True)
def nearest_site(site):
    """Flat index (ni, nj) int32 of the nearest True node of ``site`` (ni, nj) by Euclidean
    distance in cells (ties go to one of the nearest), -1 everywhere when there is no site;
    returned as the transposed view of an (nj, ni) array: the second pass runs along the
    columns, stored contiguously."""
    ni, nj = site.shape
    index = np.full((nj, ni), _NONE, dtype=np.int32)
    rows, g, gcol = _site_rows(site)
    R = rows.shape[0]
    if R == 0:
        return index.T
    v = np.empty(R, dtype=np.int64)
    z = np.empty(R + 1)
    for j in range(nj):
        for k in range(_envelope(g[j], rows, v, z)):
            r = v[k]
            c = rows[r] * nj + gcol[j, r]
            lo, hi = _segment(z, k, ni)
            for i in range(lo, hi):
                index[j, i] = c
    return index.T


@njit(cache=True, nogil=True)
def point_distance_grid(points_g, n):
    """Node values (n, n) float32, in grid units, of the scan field: for each node the exact
    distance to the point in the nearest occupied cell (a cell holds the last point rounded
    into it). points_g (P, 2): sensed points in grid units (north, east); points outside the
    grid are dropped. With no point inside, every value is inf. The nearest cell is
    ``nearest_site``'s, the distance taken as its pass 2 finds it (no index array)."""
    site = np.zeros((n, n), dtype=np.bool_)
    pn = np.empty(n * n)  # read only at occupied cells
    pe = np.empty(n * n)
    for p in range(points_g.shape[0]):
        a, b = points_g[p, 0], points_g[p, 1]
        if not (math.isfinite(a) and math.isfinite(b)):
            continue
        i, j = int(np.rint(a)), int(np.rint(b))
        if i < 0 or i >= n or j < 0 or j >= n:
            continue
        site[i, j] = True
        pn[i * n + j] = a
        pe[i * n + j] = b
    values = np.empty((n, n), dtype=np.float32)
    rows, g, gcol = _site_rows(site)
    R = rows.shape[0]
    if R == 0:
        values[:] = np.inf
        return values
    v = np.empty(R, dtype=np.int64)
    z = np.empty(R + 1)
    for j in range(n):
        for k in range(_envelope(g[j], rows, v, z)):  # a run of nodes shares its point
            r = v[k]
            c = rows[r] * n + gcol[j, r]
            a, de = pn[c], j - pe[c]
            de2 = de * de
            lo, hi = _segment(z, k, n)
            for i in range(lo, hi):
                dn = i - a
                values[i, j] = math.sqrt(dn * dn + de2)
    return values


@njit(cache=True, nogil=True)
def fill_unreached(values):
    """``values`` (n, n) with each non-finite node replaced by the value of the nearest finite
    node plus the distance to it, in the same (cell) units; unchanged without finite nodes."""
    ni, nj = values.shape
    reached = np.empty((ni, nj), dtype=np.bool_)
    for i in range(ni):
        for j in range(nj):
            reached[i, j] = math.isfinite(values[i, j])
    index = nearest_site(reached)
    out = values.copy()
    for j in range(nj):  # index is stored column by column
        for i in range(ni):
            c = index[i, j]
            if not reached[i, j] and c != _NONE:
                ci, cj = c // nj, c % nj
                out[i, j] = values[ci, cj] + math.sqrt((ci - i) ** 2 + (cj - j) ** 2)
    return out


@njit(cache=True, nogil=True)
def clearance_factor(d, blocked, weight, width):
    """Per node of distances d (n, n) in m: free (n*n,) where d > blocked, and the per-metre
    cost factor (n*n,) 1 + weight near^2, near = 1 at ``blocked`` falling linearly to 0
    ``width`` further out (the geodesic goal's clearance price)."""
    flat = d.ravel()
    free = np.empty(flat.shape[0], dtype=np.bool_)
    factor = np.empty(flat.shape[0])
    for c in range(flat.shape[0]):
        free[c] = flat[c] > blocked
        near = min(max(1.0 - (flat[c] - blocked) / width, 0.0), 1.0)
        factor[c] = 1.0 + weight * near * near
    return free, factor


@njit(cache=True, nogil=True)
def bilinear_coefficients(values):
    """(nx * ny, 4) per cell (i, j): v00, v10 - v00, v01 - v00 and the cross term
    (v11 - v01) - (v10 - v00), the grid edge-padded by one node (the last row and column
    have cells too), in the dtype of ``values`` (nx, ny)."""
    nx, ny = values.shape
    coef = np.empty((nx * ny, 4), dtype=values.dtype)
    for i in range(nx):
        i1 = min(i + 1, nx - 1)
        for j in range(ny):
            j1 = min(j + 1, ny - 1)
            v00, v10, v01, v11 = values[i, j], values[i1, j], values[i, j1], values[i1, j1]
            c = coef[i * ny + j]
            c[0] = v00
            c[1] = v10 - v00
            c[2] = v01 - v00
            c[3] = (v11 - v01) - c[1]
    return coef


@njit(cache=True, inline="always")
def _push(head, nxt, item, count, bucket, node):
    """Prepend ``node`` to the list of ``bucket``; returns the next free entry."""
    item[count] = node
    nxt[count] = head[bucket]
    head[bucket] = count
    return count + 1


@njit(cache=True, nogil=True)
def grid_dijkstra(free, n, seeds, seed_cells, factor):
    """Path length in cells (n*n,) from a virtual source joined to ``seeds`` (with costs
    ``seed_cells``) through the free nodes of an n x n grid, 8-connected; a diagonal step is
    open only when both nodes it passes between are free; a step costs its length times the
    mean ``factor`` (> 0) of its two nodes. Unreached and blocked nodes: inf.

    Dinitz's bucket queue: with bucket width ``width`` at most the cheapest step, every label
    in the lowest non-empty bucket is final, so a bucket is scanned in any order; the buckets
    form a ring one longest step wide, the seeds enter it in order of cost."""
    cells = n * n
    fmin, fmax = np.inf, 0.0
    for c in range(cells):
        if free[c]:
            fmin = min(fmin, factor[c])
            fmax = max(fmax, factor[c])
    if not fmin < np.inf:
        return np.full(cells, np.inf)
    # the grid padded by one blocked node all round, so no neighbour needs a bounds check;
    # state: 0 blocked, 1 free, 2 final
    W = n + 2
    state = np.zeros(W * W, dtype=np.uint8)
    pfactor = np.zeros(W * W)
    for i in range(n):
        for j in range(n):
            if free[i * n + j]:
                state[(i + 1) * W + j + 1] = 1
                pfactor[(i + 1) * W + j + 1] = factor[i * n + j]
    dist = np.full(W * W, np.inf)
    width = fmin  # every step is at least 1 cell long
    ring = int(_SQRT2 * fmax / width) + 2
    head = np.full(ring, -1, dtype=np.int64)
    capacity = 8 * cells + seeds.shape[0]  # every node is pushed at most once per neighbour
    nxt = np.empty(capacity, dtype=np.int64)
    item = np.empty(capacity, dtype=np.int64)
    count = 0
    order = np.argsort(seed_cells)
    next_seed = 0
    live = 0  # entries in the ring
    bucket = 0
    axial = (1, -1, W, -W)
    diagonal = ((W + 1, W, 1), (W - 1, W, -1), (-W + 1, -W, 1), (-W - 1, -W, -1))
    while True:
        if live == 0:  # jump to the next seed
            while next_seed < order.shape[0] and not free[seeds[order[next_seed]]]:
                next_seed += 1
            if next_seed == order.shape[0]:
                break
            bucket = int(seed_cells[order[next_seed]] / width)
        while next_seed < order.shape[0]:  # seeds that start in this bucket
            s = order[next_seed]
            if int(seed_cells[s] / width) > bucket:
                break
            node = (seeds[s] // n + 1) * W + seeds[s] % n + 1
            next_seed += 1
            if state[node] == 1 and seed_cells[s] < dist[node]:
                dist[node] = seed_cells[s]
                count = _push(head, nxt, item, count, bucket % ring, node)
                live += 1
        slot = bucket % ring
        entry = head[slot]
        head[slot] = -1
        while entry >= 0:
            node = item[entry]
            entry = nxt[entry]
            live -= 1
            if state[node] == 2:
                continue
            state[node] = 2
            d = dist[node]
            f = pfactor[node]
            for off in axial:
                nb = node + off
                if state[nb] == 1:
                    nd = d + 0.5 * (f + pfactor[nb])
                    if nd < dist[nb]:
                        dist[nb] = nd
                        count = _push(head, nxt, item, count, int(nd / width) % ring, nb)
                        live += 1
            for off, side_a, side_b in diagonal:  # open only past two free nodes
                nb = node + off
                if state[nb] == 1 and state[node + side_a] != 0 and state[node + side_b] != 0:
                    nd = d + _SQRT2 * 0.5 * (f + pfactor[nb])
                    if nd < dist[nb]:
                        dist[nb] = nd
                        count = _push(head, nxt, item, count, int(nd / width) % ring, nb)
                        live += 1
        bucket += 1
    out = np.empty(cells)
    for i in range(n):
        for j in range(n):
            out[i * n + j] = dist[(i + 1) * W + j + 1]
    return out


def warm_up() -> None:
    """Compile (or load from the cache) every transform with the argument types the planner
    passes."""
    nearest_site(np.ones((2, 2), dtype=np.bool_))
    point_distance_grid(np.zeros((1, 2)), 2)
    fill_unreached(np.zeros((2, 2)))
    clearance_factor(np.zeros((2, 2)), 0.5, 1.0, 1.0)
    bilinear_coefficients(np.zeros((2, 2), dtype=np.float32))
    bilinear_coefficients(np.zeros((2, 2)))
    grid_dijkstra(np.ones(4, dtype=np.bool_), 2, np.zeros(1, dtype=np.int64), np.zeros(1),
                  np.ones(4))
