"""Plain numpy / scipy forms of what the compiled kernels and grid transforms
(companion/planner/kernels.py, grids.py) compute, kept as the oracle they are tested against."""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from companion.planner.cost import speed_cost_from_speed

_SQRT2 = float(np.sqrt(2.0))


def grid_edges(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """8-connected edges of an n x n node grid in CSR order.

    Returns (indptr (n*n+1,), dst (E,), length_cells (E,), src (E,), corners (E, 2)): corners
    are the two orthogonal neighbours a diagonal edge passes between (both = dst for a straight
    edge), so a diagonal is open only when both are free.
    """
    ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    src_l, dst_l, len_l, c1_l, c2_l = [], [], [], [], []
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di == 0 and dj == 0:
                continue
            ok = (ii + di >= 0) & (ii + di < n) & (jj + dj >= 0) & (jj + dj < n)
            si, sj = ii[ok], jj[ok]
            src = si * n + sj
            dst = (si + di) * n + (sj + dj)
            src_l.append(src)
            dst_l.append(dst)
            len_l.append(np.full(src.shape, _SQRT2 if di and dj else 1.0))
            c1_l.append((si + di) * n + sj if di and dj else dst)
            c2_l.append(si * n + (sj + dj) if di and dj else dst)
    src = np.concatenate(src_l)
    order = np.argsort(src, kind="stable")
    src = src[order]
    dst = np.concatenate(dst_l)[order]
    length = np.concatenate(len_l)[order]
    corners = np.stack([np.concatenate(c1_l)[order], np.concatenate(c2_l)[order]], axis=1)
    indptr = np.zeros(n * n + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=n * n), out=indptr[1:])
    return indptr, dst, length, src, corners


def dijkstra_csgraph(free: np.ndarray, n: int, seeds: np.ndarray, seed_cells: np.ndarray,
                     factor: np.ndarray) -> np.ndarray:
    """grids.grid_dijkstra with scipy's Dijkstra on the explicit graph, (n*n,)."""
    indptr, dst, length, src, corners = grid_edges(n)
    open_edge = free[src] & free[dst] & free[corners[:, 0]] & free[corners[:, 1]]
    data = np.where(open_edge, length * 0.5 * (factor[src] + factor[dst]), np.inf)
    grid = n * n
    graph = csr_matrix(
        (
            np.concatenate([data, seed_cells]),
            np.concatenate([dst, seeds]),
            np.concatenate([indptr, [indptr[-1] + len(seeds)]]),
        ),
        shape=(grid + 1, grid + 1),
    )
    dist = dijkstra(graph, directed=True, indices=grid)[:grid]
    dist[~free] = np.inf
    return dist


def fd_state_costs(pos: np.ndarray, ctrl: np.ndarray, hG: np.ndarray, hB: np.ndarray,
                   goal: np.ndarray, goal_q: np.ndarray, r: np.ndarray, speed_max_m_s: float,
                   w_v: float) -> np.ndarray:
    """kernels.fd_state_costs with numpy: (K, M, 3) for pos (K, T+1, 3), ctrl (K, T, 3),
    hG, hB (M, T): the quadratic terms in closed form, the speed term re-evaluated."""
    err = pos[:, 1:, :] - goal  # (K, T, 3)
    quadratic = goal_q * (2 * (hG @ err) + (hG * hG).sum(axis=1)[:, None]) + 0.5 * r * (
        2 * (hB @ ctrl) + (hB * hB).sum(axis=1)[:, None])
    speed2 = np.einsum("ktj,ktj->kt", ctrl, ctrl)  # (K, T)
    base = speed_cost_from_speed(np.sqrt(speed2), speed_max_m_s, w_v)  # (K,)
    # |u + b e_j|^2 = |u|^2 + b (2 u_j + b), for every (k, m, j, t)
    b = hB[None, :, None, :]  # (1, M, 1, T)
    moved2 = speed2[:, None, None, :] + b * (2 * ctrl.transpose(0, 2, 1)[:, None] + b)
    speed = speed_cost_from_speed(np.sqrt(moved2), speed_max_m_s, w_v) - base[:, None, None]
    return quadratic + speed


def svgd_direction(x: np.ndarray, grad_logp: np.ndarray) -> np.ndarray:
    """svgd.svgd_direction with numpy: phi (K, D) for particles x (K, D)."""
    K = x.shape[0]
    sigma = float(np.median(np.einsum("kd,kd->k", x, x))) / np.log(max(K, 2))
    sigma = sigma if sigma > 0 else 1.0
    sq = np.einsum("kd,kd->k", x, x)
    dist2 = np.maximum(sq[:, None] + sq[None, :] - 2.0 * x @ x.T, 0.0)  # (K, K)
    kern = np.exp(-dist2 / sigma)
    repulsion = (2.0 / sigma) * (kern.sum(axis=1)[:, None] * x - kern @ x)
    return (kern @ grad_logp + repulsion) / K
