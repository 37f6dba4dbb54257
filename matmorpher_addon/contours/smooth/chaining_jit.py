# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled twin of :mod:`.chaining`: links (§2.4), corner simplification (§2.5) and ordered chains
(§2.6), sequential as the reference describes them. Uses no bpy."""

from __future__ import annotations

import math

import numpy as np

from ... import jit
# the detector's constants, the same objects the NumPy code uses (Numba freezes them at compilation;
# see the cache note in constants)
from .constants import (
    TAU)

# chaining (§2.4–2.6), sequential as the reference describes it



@jit.kernel
def _relink(nxt, prv, src, dst):
    """Link src → dst, cutting src's old successor link and dst's old predecessor link."""
    old = nxt[src]
    if old >= 0:
        prv[old] = -1
    old = prv[dst]
    if old >= 0:
        nxt[old] = -1
    nxt[src] = dst
    prv[dst] = src


@jit.kernel
def chain_links(px, py, ix, iy, gx, gy, X, Y):
    """Successor/predecessor arrays after the greedy pass of §2.4 (``chaining._chain``
    without the corner step): best forward/backward neighbour in the 5×5 window (first one in
    window order on exact ties), then the conflicts resolved in column-major point order,
    which is the order of the edge points."""
    E = px.size
    nxt = np.full(E, -1, np.int64)
    prv = np.full(E, -1, np.int64)
    W4 = X + 4
    idx = np.full((Y + 4) * W4, -1, np.int64)
    for e in range(E):
        idx[(iy[e] + 2) * W4 + ix[e] + 2] = e
    fwd = np.full(E, -1, np.int64)
    bwd = np.full(E, -1, np.int64)
    fwd_s = np.zeros(E)
    bwd_s = np.zeros(E)
    for e in range(E):
        tx = gy[e]
        ty = -gx[e]
        base = (iy[e] + 2) * W4 + ix[e] + 2
        best_f = 0.0
        best_b = 0.0
        for dx in range(-2, 3):
            for dy in range(-2, 3):
                if dx == 0 and dy == 0:
                    continue
                f = idx[base + dy * W4 + dx]
                if f < 0:
                    continue
                dxx = px[f] - px[e]
                dyy = py[f] - py[e]
                te = tx * dxx + ty * dyy
                tf = gy[f] * dxx + (-gx[f]) * dyy
                if not te * tf > 0.0:
                    continue
                inv = 1.0 / math.sqrt(dxx * dxx + dyy * dyy)
                if te > 0.0:
                    if inv > best_f:
                        best_f = inv
                        fwd[e] = f
                else:
                    if inv > best_b:
                        best_b = inv
                        bwd[e] = f
        fwd_s[e] = best_f
        bwd_s[e] = best_b
    for e in range(E):
        # forward e → f against f's predecessor, then backward b → e against b's successor; a link
        # is taken when the rival is strictly farther (tolerance τ) from the shared point
        f = fwd[e]
        if f >= 0 and nxt[e] != f:
            a = prv[f]
            if a < 0 or fwd_s[e] - 1.0 / np.hypot(px[f] - px[a], py[f] - py[a]) >= TAU:
                _relink(nxt, prv, e, f)
        b = bwd[e]
        if b >= 0 and nxt[b] != e:
            a = nxt[b]
            if a < 0 or bwd_s[e] - 1.0 / np.hypot(px[b] - px[a], py[b] - py[a]) >= TAU:
                _relink(nxt, prv, b, e)
    return nxt, prv


@jit.kernel
def _ang(ax, ay, bx, by):
    return math.atan2(abs(ax * by - ay * bx), ax * bx + ay * by)


@jit.kernel
def simplify_corners(nxt, prv, px, py, raster_order):
    """§2.5 in place: points visited in raster order; i→j→k→l→m with |p(l) − p(j)| < 2 and
    A < min(B, C) becomes i→j→l→m. Returns the number of removed points."""
    removed = 0
    for r in range(raster_order.size):
        k = raster_order[r]
        j = prv[k]
        if j < 0:
            continue
        i = prv[j]
        l_ = nxt[k]
        if i < 0 or l_ < 0:
            continue
        m = nxt[l_]
        if m < 0:
            continue
        if not np.hypot(px[l_] - px[j], py[l_] - py[j]) < 2.0:
            continue
        ijx = px[j] - px[i]
        ijy = py[j] - py[i]
        lmx = px[m] - px[l_]
        lmy = py[m] - py[l_]
        A = _ang(ijx, ijy, lmx, lmy)
        B = _ang(ijx, ijy, px[k] - px[j], py[k] - py[j])
        C = _ang(px[l_] - px[k], py[l_] - py[k], lmx, lmy)
        if A < min(B, C):
            nxt[j] = l_
            prv[l_] = j
            nxt[k] = -1
            prv[k] = -1
            removed += 1
    return removed


@jit.kernel
def ordered_chains(nxt, prv, raster_order, min_points):
    """§2.6: the chains in the order their first raster point is met, each from its head (a cycle
    from that first point, repeated at its end); only those with ``min_points`` or more points.

    Returns (seq, sizes, n_chains, n_points) like ``chaining._ordered_chains``.
    """
    E = nxt.size
    seen = np.zeros(E, np.uint8)
    seq = np.empty(E + E // 2 + 1, np.int64)
    sizes = np.empty(E, np.int64)
    n_out = 0
    n_chains = 0
    n_kept = 0
    n_points = 0
    for r in range(raster_order.size):
        k = raster_order[r]
        if seen[k] or (nxt[k] < 0 and prv[k] < 0):
            continue
        start = k
        cyclic = False
        h = k
        while True:
            p = prv[h]
            if p < 0:
                start = h
                break
            if p == k:
                cyclic = True
                start = k
                break
            h = p
        pos = n_out
        q = start
        while True:
            seen[q] = 1
            if pos >= seq.size:  # cannot happen: every point is emitted once, plus one per cycle
                break
            seq[pos] = q
            pos += 1
            q = nxt[q]
            if q < 0 or q == start:
                break
        if cyclic:
            seq[pos] = start
            pos += 1
        size = pos - n_out
        n_chains += 1
        n_points += size
        if size >= min_points:
            sizes[n_kept] = size
            n_kept += 1
            n_out = pos
    return seq[:n_out].copy(), sizes[:n_kept].copy(), n_chains, n_points
