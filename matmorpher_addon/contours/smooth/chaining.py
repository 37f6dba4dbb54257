# SPDX-License-Identifier: GPL-3.0-or-later
"""Chaining of the smooth contour detector's edge points (§2.4–2.6): links in a 5×5 window with the
greedy conflict pass, five-point corner simplification, ordered chains. Uses no bpy. How the greedy
pass is vectorised: ``docs/design/smooth_contours.md`` §3."""

from __future__ import annotations

import math

import numpy as np

from ... import jit
from . import chaining_jit
from .base import SmoothContourStats, ragged, stage_clock
from .constants import TAU

__all__ = ["chain_edge_points"]

_OFFSETS = [(dx, dy) for dx in range(-2, 3) for dy in range(-2, 3) if (dx, dy) != (0, 0)]


def chain_edge_points(shape, px, py, ix, iy, gx, gy, min_points: int, stats: SmoothContourStats,
                      compiled: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The ordered chains of §2.4–2.6 of the edge points of :func:`.edges.edge_points`.

    Parameters
    ----------
    shape : (int, int)
        (Y, X) of the image.
    px, py, ix, iy, gx, gy : (E,) ndarray
        The edge points in column-major order, as :func:`.edges.edge_points` returns them.
    min_points : int
        Chains with fewer points are dropped (L_min + 1; a cycle counts its repeated start).
    stats : SmoothContourStats
        Receives the links, corner removals, chains and chained points.
    compiled : bool
        Run the kernels of :mod:`.chaining_jit` (the same chains); a failure raises
        :class:`..jit.KernelFailure` (the detection falls back as a whole).

    Returns
    -------
    seq : (M,) int64 ndarray
        Edge-point indices of the kept chains, concatenated in chain order (a cycle repeats its start).
    sizes : (C,) int64 ndarray
        Points per kept chain.
    """
    Yn, Xn = shape
    raster = iy * Xn + ix
    if compiled:
        nxt, prv = jit.call(chaining_jit.chain_links, px, py, ix, iy, gx, gy, Xn, Yn)
        stats.links = int((nxt >= 0).sum())
        order = np.argsort(raster, kind="stable")
        stats.corner_removals = int(jit.call(chaining_jit.simplify_corners, nxt, prv, px, py, order))
        seq, sizes, n_chains, n_points = jit.call(chaining_jit.ordered_chains, nxt, prv, order, min_points)
        stats.chains, stats.chained_points = int(n_chains), int(n_points)
    else:
        nxt, prv = _chain(shape, px, py, ix, iy, gx, gy, stats)
        seq, sizes, stats.chains, stats.chained_points = _ordered_chains(nxt, prv, raster, min_points)
    return seq, sizes


def _chain(shape, px, py, ix, iy, gx, gy, stats: SmoothContourStats):
    """Successor/predecessor arrays (−1 = none) after §2.4 and §2.5."""
    Y, X = shape
    E = px.size
    nxt = np.full(E, -1, np.int64)
    prv = np.full(E, -1, np.int64)
    if E == 0:
        return nxt, prv
    _t0 = stage_clock()
    idx = np.full((Y + 4, X + 4), -1, np.int64)
    idx[iy + 2, ix + 2] = np.arange(E)
    tx, ty = gy, -gx
    no = len(_OFFSETS)
    W4 = X + 4
    base = (iy + 2) * W4 + (ix + 2)
    offs = np.array([dy * W4 + dx for dx, dy in _OFFSETS], np.int64)
    nb = idx.ravel()[base[:, None] + offs[None, :]]
    flat = np.nonzero(nb.ravel() >= 0)[0]
    e_ = flat // no
    f_ = nb.ravel()[flat]
    dxx = px[f_] - px[e_]
    dyy = py[f_] - py[e_]
    te = tx[e_] * dxx + ty[e_] * dyy
    tf = tx[f_] * dxx + ty[f_] * dyy
    good = np.nonzero(te * tf > 0.0)[0]
    e_, f_ = e_[good], f_[good]
    sgood = np.where(te[good] > 0.0, 1.0, -1.0) / np.sqrt(dxx[good] ** 2 + dyy[good] ** 2)
    del dxx, dyy, te, tf, flat, good
    stats.stage_s["ch_scores"] = stage_clock() - _t0
    # best forward (largest positive score) and backward (most negative) neighbour per point,
    # the first one in window order on exact ties, as an argmax over the 24 offsets would give
    fwd = np.full(E, -1, np.int64)
    bwd = np.full(E, -1, np.int64)
    fwd_s = np.zeros(E)
    bwd_s = np.zeros(E)
    for sign, best, best_s in ((1.0, fwd, fwd_s), (-1.0, bwd, bwd_s)):
        m = np.nonzero(sgood * sign > 0.0)[0]
        if m.size == 0:
            continue
        pe, pv = e_[m], sgood[m] * sign
        first = np.ones(m.size, bool)
        first[1:] = pe[1:] != pe[:-1]
        gs = np.nonzero(first)[0]
        gmax = np.maximum.reduceat(pv, gs)
        gid = np.cumsum(first) - 1
        hit = np.nonzero(pv == gmax[gid])[0]
        hf = np.ones(hit.size, bool)
        hf[1:] = gid[hit[1:]] != gid[hit[:-1]]
        w = hit[hf]  # the first maximum of each point's group (e_ is sorted, window order within it)
        best[pe[w]] = f_[m[w]]
        best_s[pe[w]] = pv[w]
    del e_, f_, sgood, nb

    # proposals as (src, dst, 1/|d|), processed at (e, 0) for forward, (e, 1) for backward
    fe = np.nonzero(fwd >= 0)[0]
    be = np.nonzero(bwd >= 0)[0]
    src = np.concatenate([fe, bwd[be]])
    dst = np.concatenate([fwd[fe], be])
    sc = np.concatenate([fwd_s[fe], bwd_s[be]])
    when = np.concatenate([fe * 2, be * 2 + 1])
    kind = np.concatenate([np.zeros(fe.size, np.int8), np.ones(be.size, np.int8)])
    # a link only competes with links sharing its source or its destination; a backward
    # proposal b -> e equal to b's forward proposal is the same link
    dup_b = fwd[bwd[be]] == be
    out_deg = (fwd >= 0).astype(np.int64) + np.bincount(bwd[be][~dup_b], minlength=E)
    in_deg = np.bincount(fwd[fe], minlength=E)
    in_deg[be[~dup_b]] += 1
    contested = (out_deg[src] > 1) | (in_deg[dst] > 1)
    free = np.nonzero(~contested)[0]
    nxt[src[free]] = dst[free]
    prv[dst[free]] = src[free]
    ev = np.nonzero(contested)[0]
    stats.contested_events = int(ev.size)
    if ev.size:
        _greedy_contested(nxt, prv, px, py, src[ev], dst[ev], kind[ev], sc[ev], when[ev], stats)
    stats.links = int((nxt >= 0).sum())
    stats.stage_s["ch_greedy"] = stage_clock() - _t0
    _simplify_corners(nxt, prv, px, py, iy * X + ix, stats)
    stats.stage_s["ch_corners"] = stage_clock() - _t0
    return nxt, prv


def _greedy_contested(nxt, prv, px, py, src, dst, kind, sc, when, stats, max_rounds: int = 512):
    """The greedy pass of §2.4 on the contested links, in place.

    Events of different clusters (connected components of the contested links)
    touch disjoint points, so they are processed in vectorised rounds, the r-th
    event of every cluster in round r; clusters with more than ``max_rounds``
    events are finished by a scalar loop. Within a cluster the order is the
    reference's: column-major point order, forward link before backward link.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    E = nxt.size
    g = coo_matrix((np.ones(src.size, np.int8), (src, dst)), shape=(E, E))
    _, lab = connected_components(g, directed=False)
    cl = lab[src]
    order = np.lexsort((when, cl))
    src, dst, kind, sc, cl = src[order], dst[order], kind[order], sc[order], cl[order]
    first = np.ones(src.size, bool)
    first[1:] = cl[1:] != cl[:-1]
    starts = np.nonzero(first)[0]
    sizes = np.diff(np.append(starts, src.size))
    rank = np.arange(src.size) - np.repeat(starts, sizes)
    big = np.repeat(sizes > max_rounds, sizes)
    stats.largest_cluster = int(sizes.max())
    small = np.nonzero(~big)[0]
    if small.size:
        rk = rank[small]
        o = np.argsort(rk, kind="stable")
        small = small[o]
        bounds = np.searchsorted(rk[o], np.arange(rk.max() + 2))
        for r in range(rk.max() + 1):
            idx = small[bounds[r]:bounds[r + 1]]
            s_, d_, k_, c_ = src[idx], dst[idx], kind[idx], sc[idx]
            fw = k_ == 0
            # forward: e = s_ proposes e -> f = d_ against f's predecessor a
            # backward: e = d_ proposes b = s_ -> e against b's successor a
            a = np.where(fw, prv[d_], nxt[s_])
            already = nxt[s_] == d_
            has_a = a >= 0
            aa = np.where(has_a, a, 0)
            ref = np.where(fw, d_, s_)
            dist = np.hypot(px[ref] - px[aa], py[ref] - py[aa])
            cond = ~has_a | (c_ - 1.0 / np.where(has_a, dist, 1.0) >= TAU)
            do = ~already & cond
            if not do.any():
                continue
            s_, d_, a, fw, has_a = s_[do], d_[do], a[do], fw[do], has_a[do]
            old_succ = nxt[s_]
            old_pred = prv[d_]
            # forward: cut e's old successor and a -> f; backward: cut b -> a and e's old predecessor
            m = fw & (old_succ >= 0)
            prv[old_succ[m]] = -1
            m = fw & has_a
            nxt[a[m]] = -1
            m = ~fw & has_a
            prv[a[m]] = -1
            m = ~fw & (old_pred >= 0)
            nxt[old_pred[m]] = -1
            nxt[s_] = d_
            prv[d_] = s_
    bigi = np.nonzero(big)[0]
    if bigi.size == 0:
        return
    nl = nxt.tolist()
    pl = prv.tolist()
    pxl = px.tolist()
    pyl = py.tolist()

    def relink(src_, dst_):
        """src_ → dst_, cutting src_'s old successor link and dst_'s old predecessor link."""
        old = nl[src_]
        if old >= 0:
            pl[old] = -1
        old = pl[dst_]
        if old >= 0:
            nl[old] = -1
        nl[src_] = dst_
        pl[dst_] = src_

    for s_, d_, k_, c_ in zip(src[bigi].tolist(), dst[bigi].tolist(), kind[bigi].tolist(), sc[bigi].tolist()):
        if nl[s_] == d_:
            continue
        # forward e = s_ → f = d_ against f's predecessor; backward b = s_ → e = d_ against b's successor:
        # the rival must be strictly farther from the shared point (f, resp. b)
        pivot = d_ if k_ == 0 else s_
        a = pl[d_] if k_ == 0 else nl[s_]
        if a >= 0:
            ddx = pxl[pivot] - pxl[a]
            ddy = pyl[pivot] - pyl[a]
            if not (c_ - 1.0 / math.sqrt(ddx * ddx + ddy * ddy) >= TAU):
                continue
        relink(s_, d_)
    nxt[:] = nl
    prv[:] = pl


def _angle(ax, ay, bx, by):
    """Unsigned angle in [0, π] between vectors a and b."""
    return np.arctan2(np.abs(ax * by - ay * bx), ax * bx + ay * by)


def _simplify_corners(nxt, prv, px, py, raster, stats):
    """§2.5 in raster order: i→j→k→l→m with |p(l) − p(j)| < 2 and A < min(B, C) becomes i→j→l→m."""
    def candidates(ks):
        ks = ks[ks >= 0]
        j = prv[ks]
        ok = j >= 0
        ks, j = ks[ok], j[ok]
        i = prv[j]
        l_ = nxt[ks]
        ok = (i >= 0) & (l_ >= 0)
        ks, j, i, l_ = ks[ok], j[ok], i[ok], l_[ok]
        m = nxt[l_]
        ok = m >= 0
        ks, j, i, l_, m = ks[ok], j[ok], i[ok], l_[ok], m[ok]
        ok = np.hypot(px[l_] - px[j], py[l_] - py[j]) < 2.0
        ks, j, i, l_, m = ks[ok], j[ok], i[ok], l_[ok], m[ok]
        ijx, ijy = px[j] - px[i], py[j] - py[i]
        A = _angle(ijx, ijy, px[m] - px[l_], py[m] - py[l_])
        B = _angle(ijx, ijy, px[ks] - px[j], py[ks] - py[j])
        C = _angle(px[l_] - px[ks], py[l_] - py[ks], px[m] - px[l_], py[m] - py[l_])
        return ks[A < np.minimum(B, C)]

    # The visited point is the middle one, k. A removal changes the windows of the points
    # up to two links away; those later in raster order are re-examined.
    import heapq
    first = candidates(np.arange(nxt.size))
    if first.size == 0:
        return
    heap = [(int(raster[k]), int(k)) for k in first]
    heapq.heapify(heap)
    done = -1
    removed = 0
    pxl, pyl = px, py

    def ang(ax, ay, bx, by):
        return math.atan2(abs(ax * by - ay * bx), ax * bx + ay * by)

    def is_corner(k):
        j = prv[k]
        if j < 0:
            return False
        i = prv[j]
        l_ = nxt[k]
        if i < 0 or l_ < 0:
            return False
        m = nxt[l_]
        if m < 0:
            return False
        if math.hypot(pxl[l_] - pxl[j], pyl[l_] - pyl[j]) >= 2.0:
            return False
        ijx, ijy = pxl[j] - pxl[i], pyl[j] - pyl[i]
        lmx, lmy = pxl[m] - pxl[l_], pyl[m] - pyl[l_]
        A = ang(ijx, ijy, lmx, lmy)
        B = ang(ijx, ijy, pxl[k] - pxl[j], pyl[k] - pyl[j])
        C = ang(pxl[l_] - pxl[k], pyl[l_] - pyl[k], lmx, lmy)
        return A < min(B, C)

    while heap:
        r, k = heapq.heappop(heap)
        if r <= done:
            continue
        done = r
        if not is_corner(k):
            continue
        j = prv[k]
        l_ = nxt[k]
        nxt[j] = l_
        prv[l_] = j
        nxt[k] = -1
        prv[k] = -1
        removed += 1
        near = [j, l_, prv[j], nxt[l_]]
        if near[2] >= 0:
            near.append(prv[near[2]])
        if near[3] >= 0:
            near.append(nxt[near[3]])
        for q in near:
            if q >= 0 and raster[q] > r:
                heapq.heappush(heap, (int(raster[q]), int(q)))
    stats.corner_removals = removed


def _ordered_chains(nxt, prv, raster, min_points: int):
    """§2.6: ordered chains with at least ``min_points`` points (a cycle counts its repeated start).

    Returns ``(seq, sizes, n_chains, n_points)``: the point indices of the kept chains
    concatenated in chain order (by the raster index of a chain's first point met),
    each chain from its head (a cycle from its first raster point, repeated at its
    end), the kept chains' sizes, and the number of chains and points before the cut.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    E = nxt.size
    empty = np.zeros(0, np.int64)
    nodes = np.nonzero((nxt >= 0) | (prv >= 0))[0]
    if nodes.size == 0:
        return empty, empty, 0, 0
    s = np.nonzero(nxt >= 0)[0]
    g = coo_matrix((np.ones(s.size, np.int8), (s, nxt[s])), shape=(E, E))
    n_lab, lab = connected_components(g, directed=False)
    comp = lab[nodes]
    # first raster point of each component, and its head (open chains)
    big = np.iinfo(np.int64).max
    first_r = np.full(n_lab, big, np.int64)
    np.minimum.at(first_r, comp, raster[nodes])
    raster_to_node = np.full(int(raster.max()) + 1, -1, np.int64)
    raster_to_node[raster[nodes]] = nodes
    start = np.full(n_lab, -1, np.int64)
    used = np.nonzero(first_r < big)[0]
    start[used] = raster_to_node[first_r[used]]
    heads = nodes[prv[nodes] < 0]
    cyclic = np.zeros(n_lab, bool)
    cyclic[used] = True
    cyclic[lab[heads]] = False
    start[lab[heads]] = heads
    # list ranking from the start, the cycles cut open before their start
    nx = nxt.copy()
    cs = start[cyclic]
    nx[prv[cs]] = -1
    pv = np.full(E, -1, np.int64)
    ok = np.nonzero(nx >= 0)[0]
    pv[nx[ok]] = ok
    rank = (pv >= 0).astype(np.int64)
    act = nodes[pv[nodes] >= 0]
    anc = pv.copy()
    while act.size:
        a = anc[act]
        rank[act] += rank[a]
        anc[act] = anc[a]
        act = act[anc[act] >= 0]
    # chain order: by first raster point
    comp_order = np.empty(n_lab, np.int64)
    comp_order[used[np.argsort(first_r[used], kind="stable")]] = np.arange(used.size)
    o = np.lexsort((rank[nodes], comp_order[comp]))
    seq = nodes[o]
    cid = comp_order[comp[o]]
    counts = np.bincount(cid, minlength=used.size)
    cyc_c = np.zeros(used.size, bool)
    cyc_c[comp_order[used]] = cyclic[used]
    sizes = counts + cyc_c
    n_chains, n_points = int(used.size), int(sizes.sum())
    keep = sizes >= min_points
    if not keep.any():
        return empty, empty, n_chains, n_points
    cstart = np.cumsum(counts) - counts
    ks, kc, kn = cstart[keep], counts[keep], sizes[keep]
    local_pos, row, _ = ragged(np.zeros(kn.size, np.int64), kn)
    out = seq[ks[row] + local_pos % kc[row]]
    return out, kn, n_chains, n_points
