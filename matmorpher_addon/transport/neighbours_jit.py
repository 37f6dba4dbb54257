# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled twin of :mod:`.neighbours`: the kNN candidate refresh and the ring search over
points bucketed into cells. Uses no bpy.

Both give the NumPy path's (and the kd-tree's) very neighbours and distances; the tests compare
them (``tests/engine/transport/test_neighbours.py``). The rule for twins: ``docs/design/compiled.md``.
"""

from __future__ import annotations

import math

import numpy as np

from .. import jit

__all__ = ["refresh_candidates", "bucket_points", "knn_in_cells"]


@jit.kernel
def refresh_candidates(tx, ty, cand, X32, x0, radius, k, n_targets, d2_out, bad_out):
    """For each row i: distances (float32) from X32[i] to its candidates, the row sorted by
    (distance², index), and whether the cached candidates may miss one of its k nearest
    (``NeighbourCache.forward``: never queried, or the k-th distance plus the shift from the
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


@jit.kernel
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


@jit.kernel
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
