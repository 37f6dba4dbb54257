# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled kernels of the transport solve's per-point work (``transport_grid``). Uses no bpy.

Two steps of each outer iteration touch every (point, neighbour) pair in several
NumPy passes: refreshing the cached nearest-neighbour candidates (distances, a sort
per row, the exactness test of ``_NeighbourCache``) and the normalised data term
(weights, their sums, the weighted target means and the constant of the energy).
Fused into one loop per point with Numba they take a fraction of the time; on the
~46k + 49k benchmark that is ~0.1 s of ~1 s.

- ``refresh_candidates`` reproduces ``_NeighbourCache.forward``'s float32 arithmetic
  and its (distance, index) order exactly, so the neighbours are the same.
- ``data_term`` computes the weights of ``transport_grid._weights`` ("normalized") in
  float64 where NumPy uses float32 (weights need no more), so its sums differ from the
  NumPy path's in the 7th digit. The solve does not amplify that beyond its own noise:
  on the benchmark pair the two grids differ by 1.2e-3 UV on average (max 1.4e-2), the
  same as the NumPy path's own grid moves when its weights are scaled by 1 + 1e-7 (mean
  1.1e-3, max 1.5e-2), with the same registration (0.00245 vs 0.00247) and no folds.

- ``relax_colour`` is one vertex colour of the fold-free relaxation
  (``_constrained_relax``): the same steps per vertex, the 12 constraints of a vertex
  in registers instead of (12, n) temporaries (equal to the NumPy result to 1e-12; only
  the order of a few sums differs).

- ``bucket_points`` / ``knn_in_cells`` with k = 1: the exact nearest moved point of every target
  point (the reverse pairs and the final registration, ``neighbours.nearest_points``) by a
  grid of cells scanned in rings, instead of building a kd-tree of points that move every
  iteration: the same answers, 2–3× faster; the solve 1.32 → 1.14 s on the benchmark (A/B).
- ``knn_in_cells``: the k nearest targets of the points whose cached candidates fail the
  exactness test (``_NeighbourCache``), by the same ring search over the targets bucketed
  once per solve: the kd-tree's very neighbours and distances, ~2.5× faster. With both,
  the benchmark's solve went from 1.18 to 0.95 s (A/B in one process, load ≈ 2).

- ``scatter_point_products``: the data term's part of the normal matrix, Σ_i W_i A_iᵀA_i, added point
  by point into the fixed sparsity pattern (``system._Problem.matrix``), so no per-subset
  (cells·16 × points) matrix has to be built (45 ms for the benchmark's 46k points, three times a
  solve); the same matrix up to the order of its sums.

(The fold-free projection along the α path has its own kernel module, ``fold_free_jit``.)

Without Numba (or with ``MATMORPHER_NO_JIT=1``) the NumPy code runs.
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import available, kernel as _jit

__all__ = ["available", "refresh_candidates", "data_term", "relax_colour", "bucket_points", "knn_in_cells",
           "scatter_point_products"]


@_jit
def refresh_candidates(tx, ty, cand, X32, x0, radius, k, n_targets, d2_out, bad_out):
    """For each row i: distances (float32) from X32[i] to its candidates, the row sorted by
    (distance², index), and whether the cached candidates may miss one of its k nearest
    (``_NeighbourCache.forward``: never queried, or the k-th distance plus the shift from the
    query centre reaches the query radius). Sorts ``cand`` in place; returns the count of bad rows."""
    m, kc = cand.shape
    nbad = 0
    lim = np.float32(1.0 - 1e-5)
    for i in range(m):
        px = X32[i, 0]
        py = X32[i, 1]
        for c in range(kc):
            j = cand[i, c]
            dx = tx[j] - px
            dy = ty[j] - py
            d2_out[i, c] = dx * dx + dy * dy
        # insertion sort of (d², index): kc is ~16
        for c in range(1, kc):
            dv = d2_out[i, c]
            jv = cand[i, c]
            p = c - 1
            while p >= 0 and (d2_out[i, p] > dv or (d2_out[i, p] == dv and cand[i, p] > jv)):
                d2_out[i, p + 1] = d2_out[i, p]
                cand[i, p + 1] = cand[i, p]
                p -= 1
            d2_out[i, p + 1] = dv
            cand[i, p + 1] = jv
        sx = px - x0[i, 0]
        sy = py - x0[i, 1]
        shift = np.sqrt(sx * sx + sy * sy)
        r = radius[i]
        b = r < 0
        if not b and kc < n_targets:
            b = np.sqrt(d2_out[i, k - 1]) + shift > r * lim
        bad_out[i] = b
        nbad += b
    return nbad


@_jit
def data_term(d, j, Qx, Qy, Q2, kernel, s_exp, eps, confidence_scale, weight):
    """Normalised data term of the rows of neighbour distances ``d`` (n, k) and indices ``j``:
    per point the weight sum W, the weighted mean target (Cx, Cy), and Σ w·|q|² (the constant).

    w_ij = weight · conf_i · g_ij / Σ_j g_ij with g = exp(−d²/κ)·max(ε, d)^(s−2) and
    conf_i = min(1, (max(ε, d_i1)/σ)^(s−2))·exp(−d_i1²/κ) (``transport_grid._weights``)."""
    n, k = d.shape
    W = np.empty(n)
    Cx = np.empty(n)
    Cy = np.empty(n)
    const = 0.0
    half = 0.5 * (s_exp - 2.0)
    eps2 = eps * eps
    g = np.empty(k)
    for i in range(n):
        tot = 0.0
        d1 = d[i, 0]
        for c in range(k):
            dc = d[i, c]
            d2 = dc * dc
            gc = math.exp(-d2 / kernel + half * math.log(max(eps2, d2)))
            g[c] = gc
            tot += gc
            if dc < d1:
                d1 = dc
        if tot == 0.0:
            tot = 1.0
        conf = min(1.0, (max(eps, d1) / confidence_scale) ** (s_exp - 2.0)) * math.exp(-(d1 * d1) / kernel)
        f = weight * conf / tot
        ws = 0.0
        sx = 0.0
        sy = 0.0
        for c in range(k):
            w = g[c] * f
            q = j[i, c]
            ws += w
            sx += w * Qx[q]
            sy += w * Qy[q]
            const += w * Q2[q]
        W[i] = ws
        wsafe = ws if ws > 0 else 1.0
        Cx[i] = sx / wsafe
        Cy[i] = sy / wsafe
    return W, Cx, Cy, const


@_jit
def relax_colour(Xf, Yf, pad_of, nbr, dead, hx_ptr, hx_ind, hx_val, hy_ptr, hy_ind, hy_val, g0c, step, free,
                 i_c, i_n, i_p, floor, tiny, dxy):
    """One vertex colour of ``transport_grid._constrained_relax``, in place on the padded grids
    Xf, Yf ((N+2)² flat): the Gauss–Seidel step of every vertex of the colour from the same state
    (vertices of one colour are coupled through H, so all steps are computed first), then per
    vertex the fold-free fraction of its step and the slide along the constraint it met.
    ``pad_of[v]``: the flat index of vertex v in the padded grids."""
    nv = nbr.shape[1]
    for r in range(nv):  # H rows: x and y decouple
        sx = 0.0
        for a in range(hx_ptr[r], hx_ptr[r + 1]):
            c = hx_ind[a]
            sx += hx_val[a] * Xf[pad_of[c]]
        sy = 0.0
        for a in range(hy_ptr[r], hy_ptr[r + 1]):
            c = hy_ind[a]
            sy += hy_val[a] * Yf[pad_of[c]]
        dxy[r, 0] = (g0c[r, 0] - sx) * step[r, 0]
        dxy[r, 1] = (g0c[r, 1] - sy) * step[r, 1]
    bx = np.empty(12)
    by = np.empty(12)
    slack = np.empty(12)
    bd = np.empty(12)
    rr = np.empty(12)
    for r in range(nv):
        dx = dxy[r, 0]
        dy = dxy[r, 1]
        rmax = 0.0
        for c in range(12):
            ic = nbr[i_c[c], r]
            inn = nbr[i_n[c], r]
            ip = nbr[i_p[c], r]
            cx = Xf[ic]
            cy = Yf[ic]
            e1x = Xf[inn] - cx
            e1y = Yf[inn] - cy
            e2x = Xf[ip] - cx
            e2y = Yf[ip] - cy
            slack[c] = max(e1x * e2y - e1y * e2x - floor, 0.0) + dead[c, r]
            if c < 4:      # the vertex is the corner
                bx[c] = e2y - e1y
                by[c] = e1x - e2x
            elif c < 8:    # it is the previous vertex
                bx[c] = e1y
                by[c] = -e1x
            else:          # it is the next vertex
                bx[c] = -e2y
                by[c] = e2x
            bd[c] = bx[c] * dx + by[c] * dy
            rr[c] = max(bd[c], 0.0) / slack[c]
            if c == 0 or rr[c] > rmax:
                rmax = rr[c]
        f1 = 1.0 / max(rmax, 1.0)
        nx = 0.0
        ny = 0.0
        if rmax > 1.0:
            for c in range(12):
                if rr[c] >= rmax:
                    nx += bx[c]
                    ny += by[c]
        rx = (1.0 - f1) * dx
        ry = (1.0 - f1) * dy
        nn = nx * nx + ny * ny
        proj = (rx * nx + ry * ny) / (nn if nn > 0 else 1.0)
        rx = (rx - proj * nx) * free[r, 0]
        ry = (ry - proj * ny) * free[r, 1]
        m2 = 0.0
        for c in range(12):
            s2 = max(slack[c] - bd[c] * f1, tiny)
            v = max(bx[c] * rx + by[c] * ry, 0.0) / s2
            if c == 0 or v > m2:
                m2 = v
        f2 = 0.98 / max(m2, 1.0)
        me = nbr[4, r]
        Xf[me] += f1 * dx + f2 * rx
        Yf[me] += f1 * dy + f2 * ry


@_jit
def bucket_points(px, py, g, start, order):
    """Counting sort of the points into a g × g grid of cells over [0, 1]² (points outside go to the
    border cells): ``order[start[c]:start[c + 1]]`` are the points of cell c = cy·g + cx."""
    n = px.shape[0]
    cell = np.empty(n, np.int64)
    count = np.zeros(g * g + 1, np.int64)
    for i in range(n):
        cx = min(max(int(px[i] * g), 0), g - 1)
        cy = min(max(int(py[i] * g), 0), g - 1)
        cell[i] = cy * g + cx
        count[cell[i] + 1] += 1
    for c in range(g * g):
        count[c + 1] += count[c]
    for c in range(g * g + 1):
        start[c] = count[c]
    fill = count[:-1].copy()
    for i in range(n):
        order[fill[cell[i]]] = i
        fill[cell[i]] += 1


@_jit
def knn_in_cells(px, py, g, start, order, qx, qy, k, rows, out_d, out_i):
    """For each query ``rows[r]``: its k nearest points of ``bucket_points``' grid, nearest first (ties:
    lower index first), and their distances, into row r of ``out_d``/``out_i`` (k ≤ the number of
    points). Rings of cells are scanned outwards until the k-th distance is no more than the
    distance from the query to the nearest unscanned cell: after ring r, the nearest side of the
    scanned (2r + 1)² square of cells that has cells beyond it (a point bucketed into a border cell
    from outside the square is farther still). That is r·h plus the query's distance to that side of
    its own cell: about half a ring fewer on average than the bound r·h, the same answers."""
    h = 1.0 / g
    bd = np.empty(k, np.float64)
    bi = np.empty(k, np.int64)
    for r_ in range(rows.shape[0]):
        q = rows[r_]
        x, y = qx[q], qy[q]
        cx = min(max(int(x * g), 0), g - 1)
        cy = min(max(int(y * g), 0), g - 1)
        found = 0
        r = 0
        while True:
            for yy in range(cy - r, cy + r + 1):
                if yy < 0 or yy >= g:
                    continue
                step = 1 if (yy == cy - r or yy == cy + r) else 2 * r
                xx = cx - r
                while xx <= cx + r:
                    if 0 <= xx < g:
                        c = yy * g + xx
                        for s in range(start[c], start[c + 1]):
                            i = order[s]
                            dx = px[i] - x
                            dy = py[i] - y
                            d2 = dx * dx + dy * dy
                            if found == k and (d2 > bd[k - 1] or (d2 == bd[k - 1] and i > bi[k - 1])):
                                continue
                            # insert (d2, i) into the sorted list
                            pos = found if found < k else k - 1
                            while pos > 0 and (bd[pos - 1] > d2 or (bd[pos - 1] == d2 and bi[pos - 1] > i)):
                                if pos < k:
                                    bd[pos] = bd[pos - 1]
                                    bi[pos] = bi[pos - 1]
                                pos -= 1
                            bd[pos] = d2
                            bi[pos] = i
                            if found < k:
                                found += 1
                    xx += step
            if found == k:
                # distance to the unscanned cells; sides with no cells beyond them do not count
                # (1e-12: a product x·g rounded across a cell boundary)
                reach = np.inf
                if cx - r > 0:
                    reach = min(reach, x - (cx - r) * h)
                if cx + r + 1 < g:
                    reach = min(reach, (cx + r + 1) * h - x)
                if cy - r > 0:
                    reach = min(reach, y - (cy - r) * h)
                if cy + r + 1 < g:
                    reach = min(reach, (cy + r + 1) * h - y)
                reach -= 1e-12
                if reach == np.inf or (reach > 0 and bd[k - 1] <= reach * reach):
                    break
            r += 1
            if r > g:
                break
        for m in range(k):
            out_d[r_, m] = math.sqrt(bd[m])
            out_i[r_, m] = bi[m]


@_jit
def scatter_point_products(cell, ww, W, cell_slots, data):
    """Σ_i W_i A_iᵀA_i into the normal matrix's pattern data, in place: point i (in grid cell
    ``cell[i]``) adds W_i · w_a w_b (``ww[i]``, its 16 bilinear products) at the 16 slots of its cell
    (``cell_slots[cell[i]]``). One pass over the points instead of a (cells·16 × points) sparse
    product and a scatter (``system._Level``: building that matrix cost more than the products)."""
    for i in range(cell.shape[0]):
        c = cell[i]
        wi = W[i]
        for a in range(16):
            data[cell_slots[c, a]] += wi * ww[i, a]
