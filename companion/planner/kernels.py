"""Compiled (numba) kernels for the planner's hot loops, each the fused form of numpy code
that stays in the planner as the general path and the tests' oracle:

- ``fd_state_costs``: the goal's quadratic, control and speed terms' part of that gradient,
  every state and control moved;
- ``field_on_grid``: the scan field sampled at the geodesic goal's nodes;
- ``batch_costs``: a batch's distances (scan field or exact cylinders) and whole cost
  (``TrajectoryCost.score``);
- ``analytic_gradient``: SCP's analytic gradient through the spline and the rollout;
- ``fd_ne_costs``: the distance-dependent part of SCP's forward-difference gradient
  (``ScpSvgdPlanner._numeric_gradient``): every state moved north or east by h G[m], looked up
  in the scan field and the geodesic grid, and summed per sample, without (K, M, T)
  temporaries.

The transforms that build the grids once per plan are in ``grids``.

Lookups are the bilinear cell formulas of ``ScanDistanceField`` and ``GeodesicGoal``: the
same coefficients, the same clamp to the grid plus the distance from it, float64 arithmetic.
Sums run in sample order, so results agree with numpy's pairwise sums to rounding (~1e-12
relative), not bit for bit. Compiled on first use and cached on disk (``NUMBA_CACHE_DIR``;
the systemd unit points it at its ``CacheDirectory``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from companion.planner import grids
from companion.planner.obstacles import FAR_DISTANCE_M
from companion.planner.svgd import svgd_direction

NO_GEODESIC = np.zeros((0, 4))  # the geodesic coefficients to pass for "no geodesic term"
NO_FIELD = np.zeros((0, 4), dtype=np.float32)  # the field coefficients to pass for cylinders
NO_CYLINDERS = np.zeros((0, 3))


@njit(cache=True, inline="always")
def _bilinear(coef, stride, top_i, top_j, last_i, last_j, origin_n, origin_e, inv_res, res,
              north, east):
    """One bilinear lookup: (value, d/dnorth, d/deast, inside) at a point, with the clamp to
    the grid and the distance from it added outside (then the slopes are not used).

    coef (cells, 4) of a grid with ``stride`` columns; the clamp keeps grid coordinates in
    [0, top]; cells are indexed up to ``last`` (ScanDistanceField pads its last row and column:
    last = top; GeodesicGoal does not: last = top - 1)."""
    gn = (north - origin_n) * inv_res
    ge = (east - origin_e) * inv_res
    cn = min(max(gn, 0.0), top_i)
    ce = min(max(ge, 0.0), top_j)
    i = min(int(cn), last_i)
    j = min(int(ce), last_j)
    fn = cn - i
    fe = ce - j
    c = coef[i * stride + j]
    c0, c1, c2, c3 = np.float64(c[0]), np.float64(c[1]), np.float64(c[2]), np.float64(c[3])
    v = ((c3 * fn + c2) * fe + c0) + c1 * fn
    on = gn - cn
    oe = ge - ce
    if on != 0.0 or oe != 0.0:
        v += math.sqrt(on * on + oe * oe) * res
    inside = gn >= 0.0 and ge >= 0.0 and gn < top_i and ge < top_j  # slopes hold nearby
    return v, fn, fe, (c1 + c3 * fe) * inv_res, (c2 + c3 * fn) * inv_res, inside


@njit(cache=True, inline="always")
def _soft_margin(d, collision_d, margin, weight):
    """One step of cost.soft_margin_cost."""
    if margin <= 0.0 or d >= collision_d + margin:
        return 0.0
    depth = min((collision_d + margin - d) / margin, 1.0)
    return weight * depth * depth


@njit(cache=True, inline="always")
def _soft_margin_slope(d, collision_d, margin, weight):
    """d/dd of ``_soft_margin`` (0 below the collision distance, where it is capped)."""
    if margin <= 0.0 or d >= collision_d + margin or d <= collision_d:
        return 0.0
    return -2.0 * weight * (collision_d + margin - d) / (margin * margin)


@njit(cache=True, inline="always")
def _obstacle_term(d, w_d, min_d, collision_d, collision_cost, soft_margin, soft_weight):
    """One step of TrajectoryCost.obstacle_part: w_d / max(d, min_d) + collision + soft
    margin."""
    s = w_d / max(d, min_d) + _soft_margin(d, collision_d, soft_margin, soft_weight)
    if d <= collision_d:
        s += collision_cost
    return s


@njit(cache=True, inline="always")
def _speed_term(speed, speed_max, w_v):
    """One step of cost.speed_cost_from_speed: C(u) = 1 + w_v (|u| - u_max) above u_max."""
    return 1.0 + w_v * (speed - speed_max) if speed > speed_max else 0.0


CHUNK_STEPS = 32  # states per bounding box when culling cylinders (fastest of 8-75 measured)


@njit(cache=True, inline="always")
def _cylinder_candidates(north, east, cylinders, cand, margin=0.0):
    """The cylinders that can be nearest to some point of north, east (C,) or within
    ``margin`` of one: those whose distance from the (so grown) bounding box is at most the
    smallest farthest-corner distance (an upper bound of every such point's nearest
    distance). Their indices go to cand[:m]; m."""
    lo_n, hi_n = north.min() - margin, north.max() + margin
    lo_e, hi_e = east.min() - margin, east.max() + margin
    bound = np.inf
    for c in range(cylinders.shape[0]):
        fn = max(abs(cylinders[c, 0] - lo_n), abs(cylinders[c, 0] - hi_n))
        fe = max(abs(cylinders[c, 1] - lo_e), abs(cylinders[c, 1] - hi_e))
        bound = min(bound, math.sqrt(fn * fn + fe * fe) - cylinders[c, 2])
    m = 0
    for c in range(cylinders.shape[0]):
        gn = max(lo_n - cylinders[c, 0], 0.0, cylinders[c, 0] - hi_n)
        ge = max(lo_e - cylinders[c, 1], 0.0, cylinders[c, 1] - hi_e)
        if math.sqrt(gn * gn + ge * ge) - cylinders[c, 2] <= bound:
            cand[m] = c
            m += 1
    return m


@njit(cache=True, inline="always")
def _nearest_cylinder(north, east, cylinders, cand, m):
    """Surface distance (m, negative inside) to the nearest of cylinders[cand[:m]] (N, 3)
    [north, east, radius], as CylinderDistance; FAR_DISTANCE_M when there are none."""
    if cylinders.shape[0] == 0:
        return FAR_DISTANCE_M
    best = np.inf
    for i in range(m):
        c = cand[i]
        dn = north - cylinders[c, 0]
        de = east - cylinders[c, 1]
        best = min(best, math.sqrt(dn * dn + de * de) - cylinders[c, 2])
    return best


@njit(cache=True, nogil=True)
def field_on_grid(fcoef, f_shape, f_grid, origin_n, origin_e, step, n):
    """The scan field's distance (n, n) at the nodes origin + (i, j) * step (m) of another
    grid (the geodesic goal's), as ``ScanDistanceField.distance_ne``."""
    ny = f_shape[1]
    f_ti, f_tj = f_shape[0] - 1.0, f_shape[1] - 1.0
    f_li, f_lj = f_shape[0] - 1, f_shape[1] - 1
    f_on, f_oe, f_inv, f_res = f_grid[0], f_grid[1], f_grid[2], f_grid[3]
    d = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            d[i, j] = _bilinear(fcoef, ny, f_ti, f_tj, f_li, f_lj, f_on, f_oe, f_inv, f_res,
                                origin_n + i * step, origin_e + j * step)[0]
    return d


@njit(cache=True, nogil=True)
def batch_costs(pos, ctrl, fcoef, f_shape, f_grid, cylinders, cost_terms, gcoef, g_grid, q_h,
                goal, q, r, speed_terms):
    """Distances d (K, T) at the predicted states and the whole cost S (K,) of a batch:
    TrajectoryCost.distances and from_parts in one pass (``TrajectoryCost.score``).

    pos (K, T+1, 3), ctrl (K, T, 3); the distance comes from the scan field (fcoef (nx*ny, 4)
    float32, f_shape, f_grid as ``fd_ne_costs``) or, with an empty fcoef, from ``cylinders``
    (N, 3), exactly, among the few that can be nearest to each CHUNK_STEPS states;
    cost_terms (w_d, min_d, collision_d, collision_cost, soft_margin, soft_weight); with a
    geodesic grid (gcoef, g_grid as ``fd_ne_costs``) the goal term is Q_h geo^2 + q[2] dz^2,
    else sum_j q_j dx_j^2; goal (3,), q (3,), r (3,) the diagonals of Q and R; speed_terms
    (u_max, w_v)."""
    K, T = ctrl.shape[0], ctrl.shape[1]
    field = fcoef.shape[0] > 0
    ny = f_shape[1]
    f_ti, f_tj = f_shape[0] - 1.0, f_shape[1] - 1.0
    f_li, f_lj = f_shape[0] - 1, f_shape[1] - 1
    f_on, f_oe, f_inv, f_res = f_grid[0], f_grid[1], f_grid[2], f_grid[3]
    w_d, min_d, col_d, col_c = cost_terms[0], cost_terms[1], cost_terms[2], cost_terms[3]
    soft_m, soft_w = cost_terms[4], cost_terms[5]
    geo = gcoef.shape[0] > 0
    gn_ = int(g_grid[0]) if geo else 2
    g_top = gn_ - 1.0
    g_on, g_oe, g_inv, g_res = g_grid[1], g_grid[2], g_grid[3], g_grid[4]
    qn, qe = (0.0, 0.0) if geo else (q[0], q[1])
    qd = q[2]
    rn, re, rd = 0.5 * r[0], 0.5 * r[1], 0.5 * r[2]
    u_max, w_v = speed_terms[0], speed_terms[1]
    d = np.empty((K, T))
    S = np.empty(K)
    cand = np.empty(cylinders.shape[0], dtype=np.int64)
    m = 0
    for k in range(K):
        acc = 0.0
        for t0 in range(0, T, CHUNK_STEPS):
            t1 = min(t0 + CHUNK_STEPS, T)
            if not field:
                m = _cylinder_candidates(pos[k, t0 + 1:t1 + 1, 0], pos[k, t0 + 1:t1 + 1, 1],
                                         cylinders, cand)
            for t in range(t0, t1):
                n0, e0, z0 = pos[k, t + 1, 0], pos[k, t + 1, 1], pos[k, t + 1, 2]
                if field:
                    dk = _bilinear(fcoef, ny, f_ti, f_tj, f_li, f_lj, f_on, f_oe, f_inv, f_res,
                                   n0, e0)[0]
                else:
                    dk = _nearest_cylinder(n0, e0, cylinders, cand, m)
                d[k, t] = dk
                acc += _obstacle_term(dk, w_d, min_d, col_d, col_c, soft_m, soft_w)
                if geo:
                    g = _bilinear(gcoef, gn_, g_top, g_top, gn_ - 2, gn_ - 2, g_on, g_oe, g_inv,
                                  g_res, n0, e0)[0]
                    acc += q_h * g * g
                dn, de, dz = n0 - goal[0], e0 - goal[1], z0 - goal[2]
                acc += qn * dn * dn + qe * de * de + qd * dz * dz
                u0, u1, u2 = ctrl[k, t, 0], ctrl[k, t, 1], ctrl[k, t, 2]
                acc += rn * u0 * u0 + re * u1 * u1 + rd * u2 * u2
                acc += _speed_term(math.sqrt(u0 * u0 + u1 * u1 + u2 * u2), u_max, w_v)
        S[k] = acc
    return d, S


@njit(cache=True, inline="always")
def _value_and_slope(coef, stride, top_i, top_j, last_i, last_j, origin_n, origin_e, inv_res,
                     res, north, east):
    """(value, d/dnorth, d/deast) of a bilinear grid as ``distance_and_gradient`` and
    ``GeodesicGoal.geodesic_and_gradient_ne`` give them: outside the grid, each coordinate
    that was clamped takes its share of the direction away from the grid."""
    v, _, _, sn, se, _ = _bilinear(coef, stride, top_i, top_j, last_i, last_j, origin_n,
                                   origin_e, inv_res, res, north, east)
    gn = (north - origin_n) * inv_res
    ge = (east - origin_e) * inv_res
    on = gn - min(max(gn, 0.0), top_i)
    oe = ge - min(max(ge, 0.0), top_j)
    if on != 0.0 or oe != 0.0:
        out = max(math.sqrt(on * on + oe * oe), 1e-12)
        if on != 0.0:
            sn = on / out
        if oe != 0.0:
            se = oe / out
    return v, sn, se


@njit(cache=True, inline="always")
def _nearest_cylinder_slope(north, east, cylinders, cand, m):
    """(distance, d/dnorth, d/deast) to the nearest of cylinders[cand[:m]], as
    CylinderDistance.distance_and_gradient (FAR_DISTANCE_M and no slope with none)."""
    if cylinders.shape[0] == 0:
        return FAR_DISTANCE_M, 0.0, 0.0
    best, bn, be = np.inf, 0.0, 0.0
    for i in range(m):
        c = cand[i]
        dn = north - cylinders[c, 0]
        de = east - cylinders[c, 1]
        centre = math.sqrt(dn * dn + de * de)
        if centre - cylinders[c, 2] < best:
            best, bn, be = centre - cylinders[c, 2], dn, de
    norm = max(math.sqrt(bn * bn + be * be), 1e-12)
    return best, bn / norm, be / norm


@njit(cache=True, nogil=True)
def analytic_gradient(pos, ctrl, fcoef, f_shape, f_grid, cylinders, cost_terms, gcoef, g_grid,
                      q_h, goal, q, r, speed_terms, collision_slope, GT, BT):
    """dS/dtheta (K, M, 3) = G' dS/dpos + B' dS/dctrl in one pass: ``TrajectoryCost.gradient``
    and the chain rule of ``ScpSvgdPlanner._analytic_gradient``. Arguments as
    ``batch_costs``; collision_slope: the gradient's collision ramp (cost.CostGradient);
    GT = G[1:].T and BT = B.T, (M, T)."""
    K, T = ctrl.shape[0], ctrl.shape[1]
    M = GT.shape[0]
    field = fcoef.shape[0] > 0
    ny = f_shape[1]
    f_ti, f_tj = f_shape[0] - 1.0, f_shape[1] - 1.0
    f_li, f_lj = f_shape[0] - 1, f_shape[1] - 1
    f_on, f_oe, f_inv, f_res = f_grid[0], f_grid[1], f_grid[2], f_grid[3]
    w_d, min_d, col_d = cost_terms[0], cost_terms[1], cost_terms[2]
    soft_m, soft_w = cost_terms[4], cost_terms[5]
    geo = gcoef.shape[0] > 0
    gn_ = int(g_grid[0]) if geo else 2
    g_top = gn_ - 1.0
    g_on, g_oe, g_inv, g_res = g_grid[1], g_grid[2], g_grid[3], g_grid[4]
    u_max, w_v = speed_terms[0], speed_terms[1]
    out = np.zeros((K, M, 3))
    cand = np.empty(cylinders.shape[0], dtype=np.int64)
    m_c = 0
    for k in range(K):
        for t0 in range(0, T, CHUNK_STEPS):
            t1 = min(t0 + CHUNK_STEPS, T)
            if not field:
                m_c = _cylinder_candidates(pos[k, t0 + 1:t1 + 1, 0], pos[k, t0 + 1:t1 + 1, 1],
                                           cylinders, cand)
            for t in range(t0, t1):
                n0, e0, z0 = pos[k, t + 1, 0], pos[k, t + 1, 1], pos[k, t + 1, 2]
                if field:
                    dk, sn, se = _value_and_slope(fcoef, ny, f_ti, f_tj, f_li, f_lj, f_on, f_oe,
                                                  f_inv, f_res, n0, e0)
                else:
                    dk, sn, se = _nearest_cylinder_slope(n0, e0, cylinders, cand, m_c)
                barrier = -w_d / (dk * dk) if dk > min_d else 0.0
                if dk <= col_d:
                    barrier -= collision_slope
                barrier += _soft_margin_slope(dk, col_d, soft_m, soft_w)
                p0, p1 = barrier * sn, barrier * se
                if geo:
                    g, gsn, gse = _value_and_slope(gcoef, gn_, g_top, g_top, gn_ - 2, gn_ - 2,
                                                   g_on, g_oe, g_inv, g_res, n0, e0)
                    p0 += 2.0 * q_h * g * gsn
                    p1 += 2.0 * q_h * g * gse
                else:
                    p0 += 2.0 * q[0] * (n0 - goal[0])
                    p1 += 2.0 * q[1] * (e0 - goal[1])
                p2 = 2.0 * q[2] * (z0 - goal[2])
                u0, u1, u2 = ctrl[k, t, 0], ctrl[k, t, 1], ctrl[k, t, 2]
                c0, c1, c2 = u0 * r[0], u1 * r[1], u2 * r[2]
                speed = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
                if speed > u_max:
                    s = w_v / max(speed, 1e-12)
                    c0 += s * u0
                    c1 += s * u1
                    c2 += s * u2
                for m in range(M):
                    a, b = GT[m, t], BT[m, t]
                    out[k, m, 0] += a * p0 + b * c0
                    out[k, m, 1] += a * p1 + b * c1
                    out[k, m, 2] += a * p2 + b * c2
    return out


@njit(cache=True, nogil=True)
def _fd_ne_cylinders(north, east, hG, cylinders, cost_terms, gcoef, g_grid, q_h):
    """fd_ne_costs on exact cylinders: one scalar pass, every move looked up (among the
    cylinders that can be nearest to a chunk of states and their moves)."""
    K, T = north.shape
    M = hG.shape[0]
    w_d, min_d, col_d, col_c = cost_terms[0], cost_terms[1], cost_terms[2], cost_terms[3]
    soft_m, soft_w = cost_terms[4], cost_terms[5]
    geo = gcoef.shape[0] > 0
    gn_ = int(g_grid[0]) if geo else 2
    g_top = gn_ - 1.0
    g_on, g_oe, g_inv, g_res = g_grid[1], g_grid[2], g_grid[3], g_grid[4]
    reach = np.abs(hG).max() if hG.size else 0.0  # the farthest any move goes
    cand = np.empty(cylinders.shape[0], dtype=np.int64)
    out = np.zeros((K, M, 2))
    acc = np.zeros((M, 2))
    for k in range(K):
        acc[:] = 0.0
        for t0 in range(0, T, CHUNK_STEPS):
            t1 = min(t0 + CHUNK_STEPS, T)
            m_c = _cylinder_candidates(north[k, t0:t1], east[k, t0:t1], cylinders, cand, reach)
            for t in range(t0, t1):
                n0, e0 = north[k, t], east[k, t]
                d = _nearest_cylinder(n0, e0, cylinders, cand, m_c)
                base = _obstacle_term(d, w_d, min_d, col_d, col_c, soft_m, soft_w)
                g = gfn = gfe = gsn = gse = 0.0
                g_inside = False
                if geo:
                    g, gfn, gfe, gsn, gse, g_inside = _bilinear(gcoef, gn_, g_top, g_top,
                                                                gn_ - 2, gn_ - 2, g_on, g_oe,
                                                                g_inv, g_res, n0, e0)
                    base += q_h * g * g
                for m in range(M):
                    move = hG[m, t]
                    d1 = _nearest_cylinder(n0 + move, e0, cylinders, cand, m_c)
                    s_n = _obstacle_term(d1, w_d, min_d, col_d, col_c, soft_m, soft_w)
                    d1 = _nearest_cylinder(n0, e0 + move, cylinders, cand, m_c)
                    s_e = _obstacle_term(d1, w_d, min_d, col_d, col_c, soft_m, soft_w)
                    if geo:
                        if g_inside and 0.0 < gfn + move * g_inv < 1.0:
                            g1 = g + move * gsn
                        else:
                            g1 = _bilinear(gcoef, gn_, g_top, g_top, gn_ - 2, gn_ - 2, g_on,
                                           g_oe, g_inv, g_res, n0 + move, e0)[0]
                        s_n += q_h * g1 * g1
                        if g_inside and 0.0 < gfe + move * g_inv < 1.0:
                            g1 = g + move * gse
                        else:
                            g1 = _bilinear(gcoef, gn_, g_top, g_top, gn_ - 2, gn_ - 2, g_on,
                                           g_oe, g_inv, g_res, n0, e0 + move)[0]
                        s_e += q_h * g1 * g1
                    acc[m, 0] += s_n - base
                    acc[m, 1] += s_e - base
        out[k] = acc
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def fd_ne_costs(north, east, hG, fcoef, f_shape, f_grid, cylinders, cost_terms, gcoef, g_grid,
                q_h):
    """Change of the distance terms (and, with a geodesic grid, of Q_h sum_t geo^2) when
    every state of sample k moves by hG[m] north (axis 0) or east (axis 1): (K, M, 2).

    north, east (K, T): predicted states pos[:, 1:]; hG (M, T); fcoef (nx*ny, 4) float32,
    f_shape (nx, ny), f_grid (origin_n, origin_e, inv_res, res), or an empty fcoef and the
    exact ``cylinders`` (N, 3) as ``batch_costs``; cost_terms as ``batch_costs``; gcoef
    (n*n, 4) with g_grid (n, origin_n, origin_e, inv_res, res), or an empty gcoef for no
    geodesic term. On the field, a move that stays inside its cell changes a bilinear value
    by move x slope (exactly, up to rounding); one that leaves it is looked up.

    Per sample: the lookups at the states first; then every move's change as if it stayed in
    its cells, in a branch-free loop over t that the compiler vectorises (error_model
    "numpy": no zero-division check in it; min_d > 0 and soft_margin > 0 where it divides);
    then the moves that leave a cell recomputed with lookups;
    then the sums over t in order, so the result is that of one scalar pass bit for bit.
    """
    if fcoef.shape[0] == 0:
        return _fd_ne_cylinders(north, east, hG, cylinders, cost_terms, gcoef, g_grid, q_h)
    K, T = north.shape
    M = hG.shape[0]
    ny = f_shape[1]
    f_ti, f_tj = f_shape[0] - 1.0, f_shape[1] - 1.0
    f_li, f_lj = f_shape[0] - 1, f_shape[1] - 1
    f_on, f_oe, f_inv, f_res = f_grid[0], f_grid[1], f_grid[2], f_grid[3]
    w_d, min_d, col_d, col_c = cost_terms[0], cost_terms[1], cost_terms[2], cost_terms[3]
    soft_m, soft_w = cost_terms[4], cost_terms[5]
    soft_top = col_d + soft_m
    geo = gcoef.shape[0] > 0
    gn_ = int(g_grid[0]) if geo else 2
    g_top = gn_ - 1.0
    g_on, g_oe, g_inv, g_res = g_grid[1], g_grid[2], g_grid[3], g_grid[4]
    # per state t: [d, d's slope north, east, geo, geo's slope north, east, base cost] and
    # the cell fractions (-inf where no move may stay: outside the grid)
    val = np.zeros((7, T))
    frac = np.full((4, T), -np.inf)  # field north, east; geodesic north, east
    term = np.empty((M, 2, T))  # the change per move
    stays = np.empty((M, 2, T), dtype=np.bool_)
    out = np.zeros((K, M, 2))
    for k in range(K):
        for t in range(T):
            n0, e0 = north[k, t], east[k, t]
            d, fn, fe, sn, se, inside = _bilinear(fcoef, ny, f_ti, f_tj, f_li, f_lj, f_on,
                                                  f_oe, f_inv, f_res, n0, e0)
            val[0, t], val[1, t], val[2, t] = d, sn, se
            frac[0, t], frac[1, t] = (fn, fe) if inside else (-np.inf, -np.inf)
            base = _obstacle_term(d, w_d, min_d, col_d, col_c, soft_m, soft_w)
            if geo:
                g, gfn, gfe, gsn, gse, g_inside = _bilinear(gcoef, gn_, g_top, g_top, gn_ - 2,
                                                            gn_ - 2, g_on, g_oe, g_inv, g_res,
                                                            n0, e0)
                base += q_h * g * g
                val[3, t], val[4, t], val[5, t] = g, gsn, gse
                frac[2, t], frac[3, t] = (gfn, gfe) if g_inside else (-np.inf, -np.inf)
            val[6, t] = base
        for m in range(M):
            for a in range(2):
                for t in range(T):  # branch-free: _obstacle_term's arithmetic as selects
                    move = hG[m, t]
                    x = frac[a, t] + move * f_inv
                    d1 = val[0, t] + move * val[1 + a, t]
                    s = w_d / max(d1, min_d)
                    if soft_m > 0.0:
                        depth = min((soft_top - d1) / soft_m, 1.0)
                        s += soft_w * depth * depth if d1 < soft_top else 0.0
                    s += col_c if d1 <= col_d else 0.0
                    stay = (x > 0.0) & (x < 1.0)
                    if geo:
                        y = frac[2 + a, t] + move * g_inv
                        g1 = val[3, t] + move * val[4 + a, t]
                        s += q_h * g1 * g1
                        stay &= (y > 0.0) & (y < 1.0)
                    term[m, a, t] = s - val[6, t]
                    stays[m, a, t] = stay
        for m in range(M):
            for a in range(2):
                for t in range(T):
                    if stays[m, a, t]:
                        continue
                    move = hG[m, t]
                    n1 = north[k, t] + (move if a == 0 else 0.0)
                    e1 = east[k, t] + (move if a == 1 else 0.0)
                    if 0.0 < frac[a, t] + move * f_inv < 1.0:
                        d1 = val[0, t] + move * val[1 + a, t]
                    else:
                        d1 = _bilinear(fcoef, ny, f_ti, f_tj, f_li, f_lj, f_on, f_oe, f_inv,
                                       f_res, n1, e1)[0]
                    s = _obstacle_term(d1, w_d, min_d, col_d, col_c, soft_m, soft_w)
                    if geo:
                        if 0.0 < frac[2 + a, t] + move * g_inv < 1.0:
                            g1 = val[3, t] + move * val[4 + a, t]
                        else:
                            g1 = _bilinear(gcoef, gn_, g_top, g_top, gn_ - 2, gn_ - 2, g_on,
                                           g_oe, g_inv, g_res, n1, e1)[0]
                        s += q_h * g1 * g1
                    term[m, a, t] = s - val[6, t]
        for t in range(T):  # the sums in t order, as one scalar pass adds them
            for m in range(M):
                out[k, m, 0] += term[m, 0, t]
                out[k, m, 1] += term[m, 1, t]
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def fd_state_costs(pos, ctrl, hG, hB, goal, goal_q, r, speed_max, w_v):
    """Change of the goal's quadratic part sum_t sum_j goal_q_j (x_tj - goal_j)^2, the control
    term and the speed term sum_t C(u_t) when control point m moves by h along axis j, i.e.
    every x_t by hG[m, t] e_j and every u_t by hB[m, t] e_j: (K, M, 3). pos (K, T+1, 3) m,
    ctrl (K, T, 3) m/s, hG, hB (M, T); goal_q: the goal weights the lookups do not cover
    (q, or only its down part with the geodesic goal); r: the control weights.

    Per sample: every move's change in a branch-free loop over t (vectorised; the speed term
    as a select: _speed_term's value), then the sums in t order, as one scalar pass adds
    them."""
    K, T, _ = ctrl.shape
    M = hB.shape[0]
    half_r = 0.5 * r
    err = np.empty((3, T))  # x_t - goal per axis
    u = np.empty((3, T))
    sq = np.empty(T)  # |u_t|^2
    base = np.empty(T)
    term = np.empty((M, 3, T))
    out = np.zeros((K, M, 3))
    for k in range(K):
        for t in range(T):
            for j in range(3):
                err[j, t] = pos[k, t + 1, j] - goal[j]
                u[j, t] = ctrl[k, t, j]
            sq[t] = u[0, t] * u[0, t] + u[1, t] * u[1, t] + u[2, t] * u[2, t]
            base[t] = _speed_term(math.sqrt(sq[t]), speed_max, w_v)
        for m in range(M):
            for j in range(3):
                q_j, r_j = goal_q[j], half_r[j]
                for t in range(T):
                    g = hG[m, t]
                    b = hB[m, t]
                    # (e + g)^2 - e^2 = g (2 e + g); |u + b e_j|^2 = |u|^2 + b (2 u_j + b)
                    speed = math.sqrt(sq[t] + b * (2.0 * u[j, t] + b))
                    term[m, j, t] = (q_j * g * (2.0 * err[j, t] + g)
                                     + r_j * b * (2.0 * u[j, t] + b)
                                     + (1.0 + w_v * (speed - speed_max) if speed > speed_max
                                        else 0.0)
                                     - base[t])
        for t in range(T):
            for m in range(M):
                for j in range(3):
                    out[k, m, j] += term[m, j, t]
    return out


def warm_up() -> None:
    """Compile (or load from the cache) every kernel and grid transform with the argument
    types the planner passes, so that the first plan does not pay for it."""
    grids.warm_up()
    svgd_direction(np.zeros((2, 3)), np.zeros((2, 3)))
    field_on_grid(np.zeros((4, 4), dtype=np.float32), np.array([2, 2], dtype=np.int64),
                  np.array([0.0, 0.0, 1.0, 1.0]), 0.0, 0.0, 1.0, 2)
    pts = np.zeros((1, 2))
    fcoef = np.zeros((4, 4), dtype=np.float32)
    fd_ne_costs(pts, pts, np.zeros((1, 2)), fcoef, np.array([2, 2], dtype=np.int64),
                np.array([0.0, 0.0, 1.0, 1.0]), NO_CYLINDERS, np.ones(6), np.zeros((4, 4)),
                np.array([2.0, 0.0, 0.0, 1.0, 1.0]), 1.0)
    batch_costs(np.zeros((1, 2, 3)), np.zeros((1, 1, 3)), fcoef, np.array([2, 2], dtype=np.int64),
                np.array([0.0, 0.0, 1.0, 1.0]), NO_CYLINDERS, np.ones(6), np.zeros((4, 4)),
                np.array([2.0, 0.0, 0.0, 1.0, 1.0]), 1.0, np.zeros(3), np.ones(3), np.ones(3),
                np.ones(2))
    analytic_gradient(np.zeros((1, 2, 3)), np.zeros((1, 1, 3)), fcoef,
                      np.array([2, 2], dtype=np.int64), np.array([0.0, 0.0, 1.0, 1.0]),
                      NO_CYLINDERS, np.ones(6), np.zeros((4, 4)),
                      np.array([2.0, 0.0, 0.0, 1.0, 1.0]), 1.0, np.zeros(3), np.ones(3),
                      np.ones(3), np.ones(2), 1.0, np.zeros((1, 1)), np.zeros((1, 1)))
    fd_state_costs(np.zeros((1, 3, 3)), np.zeros((1, 2, 3)), np.zeros((1, 2)), np.zeros((1, 2)),
                   np.zeros(3), np.ones(3), np.ones(3), 1.0, 1.0)
