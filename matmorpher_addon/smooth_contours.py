# SPDX-License-Identifier: GPL-3.0-or-later
"""Unsupervised smooth contour detection (Grompone von Gioi & Randall, IPOL 2016). Uses no bpy.

The contour detector behind D(M, θ) of the MatMorpher paper (§4.1), written from
the published description summarised in ``design/SMOOTH_CONTOURS.md`` (section
numbers below refer to it):

1. Gaussian pre-filter ``G = g_σ * I`` (σ = 0.8·√(1.6²−1), 9 taps) and the
   difference image ``D = I − G`` (§2.1); central-difference gradient of ``G`` (§2.2).
2. Canny-style non-maximum suppression on horizontal/vertical neighbours with
   Devernay's one-axis sub-pixel correction; no gradient threshold (§2.3).
3. Chaining of edge points in a 5×5 window, greedy conflict pass in column-major
   order (§2.4), five-point corner simplification in raster order (§2.5), ordered
   chains (§2.6).
4. A-contrario validation: each chain is split into line or circular-arc pieces
   (with the reference's "covered" skip heuristic, §2.8); the two lateral regions of
   a piece are compared with a one-sided Mann–Whitney U test on ``D``, region 1
   shifted by κ·Q (§2.9–2.10); the number of false alarms
   ``NFA = (XY)^{3/2}·4.6232·L²·6 · p`` with Winitzki's erf must be < 1 (§2.11).
5. Maximal runs of validated points become the output curves (§2.12).

The only parameter is ``Q``, the quantisation step of the pixel values.

Implementation notes (NumPy/SciPy, with compiled twins of the sequential parts; see
``SmoothContourStats`` for diagnostics):

- Greedy chaining: a link that shares neither its source nor its destination with
  another proposed link is final and set at once. The contested ones form small
  independent clusters; the r-th step of every cluster runs in vectorised round r,
  which is the reference's sequential order restricted to each cluster (clusters
  longer than 512 steps fall back to a scalar loop).
- Fitted pieces: for every start index ``i`` at once, the largest end ``k`` whose
  piece fits is found by galloping + bisection (long pieces checked on 17 evenly
  spread points while searching, the result verified on all of them), assuming
  that if ``(i, k)`` fits a line or an arc then so does every ``(i, k')`` with
  ``i + L_min ≤ k' < k``. The reference scans every ``k`` from the chain end down;
  the two differ where a longer piece fits after a shorter one failed, which only
  moves where a piece ends. The search runs in 8 rounds by index residue: round 0 as
  above, and in round r > 0 a start g is seeded with the end found for g − 1 (full
  checks of the seed and by 1, 2, 4… around it). Neither search finds the reference's
  largest fitting end everywhere (on a random sample of 1500 starts of
  wood_floor_040/height: plain galloping 82.1 %, seeded 82.3 %); against the plain
  galloping search the seeded one changes, on the 10 benchmark maps, at most
  2.2 % of the output points (none on 3 maps; wood_floor_040/height: 121092 →
  119721 points, 1784 only before, 413 only after, 1239 → 1234 curves;
  chainmail_004/albedo: 45014 → 44314 points, 852 only before, 152 only after).
- The per-chain walk over ``(i, k)`` (skip rules, covered/validated flags, §2.8) is
  scalar Python on byte arrays; the pieces it asks for are evaluated in batches
  across all chains. Lateral regions of line pieces are rasterised along rows
  (chord within 45° of the x axis) or columns: along a scan line t, λ = a·t + c is
  computed as the per-pixel formula would, so each (side, distance class) is an
  interval of t solved from (threshold − c)/a, the ends within 1e-6 of an integer
  decided by evaluating the predicate exactly on the neighbouring pixels; where a
  scan line crosses the strip in few pixels (|a| > 0.4) only the strip's ends are
  solved and the classes are taken per pixel. Arc pieces are rasterised row by row
  (exact intervals of the annulus, then the exact tests per pixel). The interval
  solution gives the per-pixel path's samples exactly (checked on 22 814 pieces of
  a real map and by the brute-force tests); region-1 samples carry pixel + N, so one
  gather gives both their κQ-shifted value and their pre-test bin. A binned upper bound
  of U (16 global value bins, same-bin pairs counted as wins) rejects most pieces
  without sorting; the rest get the exact U from one sort of packed integer keys
  (piece, value at 2⁻²⁰ resolution, region, lateral class), ties counted ½.
- Compiled path (the default where Numba is installed, see ``jit``): edge selection,
  chaining, the piece search and the walk with its tests run as the kernels of
  ``smooth_contours_jit``, which follow this module's code operation for operation
  (region membership decided per pixel with the same expressions the interval
  rasterisation reproduces): the same curves, 4–6× faster on 1K maps (median 0.29 s
  over the 10 benchmark maps against 1.3 s). Chains are independent, so the walks are
  shared out among the threads. ``compiled=False`` runs this module's NumPy code.

References
----------
R. Grompone von Gioi, G. Randall, "Unsupervised Smooth Contour Detection",
Image Processing On Line 6 (2016) 233–267, doi:10.5201/ipol.2016.175.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from . import jit as _jit
from . import smooth_contours_jit as _kernels
from .errors import Cancelled
from .parallel import default_threads, map_bands

__all__ = [
    "SIGMA", "KAPPA", "detect_smooth_contours", "detect_smooth_contours_ex",
    "SmoothContourResult", "SmoothContourStats", "minimal_length",
]

log = logging.getLogger(__name__)

SIGMA = 0.8 * math.sqrt(1.6 * 1.6 - 1.0)
KAPPA = 0.616793
TAU = 1000.0 * 2.0 ** -52
W_MAX = 2.0 * math.sqrt(2.0)
SQRT2 = math.sqrt(2.0)
NT_CURV = 4.6232  # (4 + π²)/3, the reference's literal
LOG10_NFA_UNDERFLOW = -307.0
_WINITZKI_A = 8.0 * (math.pi - 3.0) / (3.0 * math.pi * (4.0 - math.pi))
WRAP_MARGIN = 32
"""Pixels of periodic padding on each side when ``wrap=True``."""
_SPEC_DEPTH = 0
"""Speculative pieces per blocked chain and batch while many chains are blocked (measured: costs more than it
saves); with 16 or fewer chains left, 16 are guessed, since the fixed cost of a batch then dominates."""
_clock = time.process_time
"""Clock of the per-stage diagnostics (CPU time, meaningful on a shared machine); ``time_s`` is wall-clock."""

# lateral-distance classes: 0: (0, 1/2], 1: (1/2, √2], 2: (√2, 2], 3: (2, 2√2]
_CLASS_EDGES = (0.5, SQRT2, 2.0)
# operators in the reference's order (w, g): (√2,0), (√2,1), (2,0), (2,1), (2√2,0), (2√2,1)
_OPERATOR_CLASSES = ((0, 1), (1,), (0, 1, 2), (1, 2), (0, 1, 2, 3), (1, 2, 3))
_OPERATOR_MASK = np.array([[c in cl for c in range(4)] for cl in _OPERATOR_CLASSES], np.float64)
_OPERATOR_PAIRS = (_OPERATOR_MASK[:, :, None] * _OPERATOR_MASK[:, None, :]).reshape(6, 16).T.copy()
"""(16, 6): whether operator o counts the pairs of region-2 class i and region-1 class j (row 4·i + j)."""


@dataclass
class SmoothContourStats:
    """Diagnostics of one detection."""

    image_size: tuple[int, int] = (0, 0)
    """(X, Y) = (columns, rows) of the image the detector ran on (padded when wrapping)."""
    l_min: int = 0
    edge_points: int = 0
    links: int = 0
    contested_events: int = 0
    """greedy chaining steps that compete for a point (the rest of the links are set at once)."""
    largest_cluster: int = 0
    """most contested steps that depend on each other (vectorised rounds of the greedy pass)."""
    corner_removals: int = 0
    chains: int = 0
    chained_points: int = 0
    chains_long: int = 0
    """chains with at least L_min + 1 points (the only ones that can hold a piece)."""
    pieces_tested: int = 0
    """pieces that fitted a line or an arc and were tested (as the reference counts its regions)."""
    pieces_evaluated: int = 0
    """Mann–Whitney evaluations, speculative ones included."""
    pieces_accepted: int = 0
    pieces_pretest_rejected: int = 0
    """evaluated pieces rejected by the binned upper bound of U, without a sort."""
    region_samples: int = 0
    batches: int = 0
    compiled: bool = False
    """whether the detection ran in the compiled kernels (``smooth_contours_jit``) or in NumPy."""
    curves: int = 0
    points: int = 0
    time_s: float = 0.0
    """wall-clock seconds of the whole detection."""
    stage_s: dict[str, float] = field(default_factory=dict)
    """CPU seconds per stage: edges, chains (ch_* cumulative inside it), fits, validation (ev_* inside it)."""


@dataclass
class SmoothContourResult:
    curves: list[np.ndarray]
    """(n, 2) float64 arrays of (x = column, y = row), pixel centres at integers."""
    stats: SmoothContourStats


# --------------------------------------------------------------------------------------
# statistics


def _log10_p_upper(z: np.ndarray) -> np.ndarray:
    """log10 of 1 − Φ(z) with Winitzki's erf, as the reference computes it (-307 on underflow)."""
    z = np.asarray(z, dtype=np.float64)
    x = z / SQRT2
    x2 = x * x
    ax2 = _WINITZKI_A * x2
    with np.errstate(over="ignore", invalid="ignore"):
        e = np.exp(-x2 * (4.0 / math.pi + ax2) / (1.0 + ax2))
        erf = np.sign(x) * np.sqrt(1.0 - e)
        p = 0.5 * (1.0 - erf)
        out = np.where(p > 0.0, np.log10(np.where(p > 0.0, p, 1.0)), LOG10_NFA_UNDERFLOW)
    return out


def _mod2pi(x: np.ndarray) -> np.ndarray:
    """``np.mod(x, 2π)`` for x in [−2π, 2π] (differences of two atan2 angles), the same values
    (up to the sign of zero) at a tenth of the cost."""
    two_pi = 2.0 * math.pi
    return np.where(x < 0.0, x + two_pi, np.where(x >= two_pi, x - two_pi, x))


def _log10_nt(xy_size: float, length: np.ndarray) -> np.ndarray:
    return 1.5 * math.log10(xy_size) + math.log10(NT_CURV * 6.0) + 2.0 * np.log10(np.maximum(length, 1e-300))


def minimal_length(width: int, height: int) -> int:
    """L_min of §2.7: one more than the shortest length whose best possible piece is meaningful."""
    xy = float(width) * float(height)
    for L in range(1, 100000):
        n = L * W_MAX
        z = (n * n / 2.0) / math.sqrt(n * n * (2.0 * n + 1.0) / 12.0)
        if float(_log10_nt(xy, np.array(float(L)))) + float(_log10_p_upper(np.array(z))) < 0.0:
            return L + 1
    raise RuntimeError("no minimal length")  # pragma: no cover


# --------------------------------------------------------------------------------------
# §2.1–2.3: filtering, gradient, edge points


def _gaussian_kernel() -> np.ndarray:
    r = math.ceil(SIGMA * math.sqrt(2.0 * 3.0 * math.log(10.0)))
    t = np.arange(-r, r + 1, dtype=np.float64)
    k = np.exp(-t * t / (2.0 * SIGMA * SIGMA))
    return k / k.sum()


def _edge_points(image: np.ndarray, compiled: bool = False):
    """The difference image D and the edge points of §2.3 in column-major order:
    (D, px, py, ix, iy, gx, gy); ``compiled``: gradient and selection by the kernel (same values)."""
    Y, X = image.shape
    k = _gaussian_kernel()
    G = ndimage.correlate1d(image, k, axis=1, mode="reflect")
    G = ndimage.correlate1d(G, k, axis=0, mode="reflect")
    D = image - G
    if compiled and X >= 5 and Y >= 5:
        return (D,) + tuple(_jit.call(_kernels.edge_points, G))
    gx = np.zeros_like(G)
    gy = np.zeros_like(G)
    gx[:, 1:-1] = G[:, 2:] - G[:, :-2]
    gy[1:-1, :] = G[2:, :] - G[:-2, :]
    m = np.sqrt(gx * gx + gy * gy)
    if X < 5 or Y < 5:
        e = np.zeros(0, np.int64)
        return D, e.astype(float), e.astype(float), e, e, e.astype(float), e.astype(float)
    c = m[2:-2, 2:-2]
    left, right = m[2:-2, 1:-3], m[2:-2, 3:-1]
    up, down = m[1:-3, 2:-2], m[3:-1, 2:-2]
    H = (c - left >= TAU) & ~(right - c >= TAU)
    V = (c - up >= TAU) & ~(down - c >= TAU)
    agx = np.abs(gx[2:-2, 2:-2])
    agy = np.abs(gy[2:-2, 2:-2])
    both = H & V
    along_x_both = np.minimum(left, right) < np.minimum(up, down)
    use_x = (both & along_x_both) | (H & ~V & (agx >= agy))
    use_y = (both & ~along_x_both) | (V & ~H & (agy >= agx))
    edge = use_x | use_y
    # column-major order: x outer, y inner
    ex, ey = np.nonzero(edge.T)
    ux = use_x.T[ex, ey]
    cc = c.T[ex, ey]
    a = np.where(ux, left.T[ex, ey], up.T[ex, ey])
    b = np.where(ux, right.T[ex, ey], down.T[ex, ey])
    delta = (a - b) / (2.0 * (a - 2.0 * cc + b))
    ix = ex + 2
    iy = ey + 2
    px = ix + np.where(ux, delta, 0.0)
    py = iy + np.where(ux, 0.0, delta)
    return D, px, py, ix.astype(np.int64), iy.astype(np.int64), gx[iy, ix], gy[iy, ix]


# --------------------------------------------------------------------------------------
# §2.4–2.6: chaining


_OFFSETS = [(dx, dy) for dx in range(-2, 3) for dy in range(-2, 3) if (dx, dy) != (0, 0)]


def _chain(shape, px, py, ix, iy, gx, gy, stats: SmoothContourStats):
    """Successor/predecessor arrays (−1 = none) after §2.4 and §2.5."""
    Y, X = shape
    E = px.size
    nxt = np.full(E, -1, np.int64)
    prv = np.full(E, -1, np.int64)
    if E == 0:
        return nxt, prv
    _t0 = _clock()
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
    stats.stage_s["ch_scores"] = _clock() - _t0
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
    stats.stage_s["ch_greedy"] = _clock() - _t0
    _simplify_corners(nxt, prv, px, py, iy * X + ix, stats)
    stats.stage_s["ch_corners"] = _clock() - _t0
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
    local_pos, row, _ = _ragged(np.zeros(kn.size, np.int64), kn)
    out = seq[ks[row] + local_pos % kc[row]]
    return out, kn, n_chains, n_points


# --------------------------------------------------------------------------------------
# §2.8: smooth pieces


def _ragged(starts: np.ndarray, lengths: np.ndarray):
    """Flattened indices start..start+len-1 per row, the row of each element, and row offsets."""
    lengths = np.asarray(lengths, np.int64)
    total = int(lengths.sum())
    off = np.cumsum(lengths) - lengths
    row = np.repeat(np.arange(starts.size), lengths)
    pos = np.arange(total)
    pos += (starts - off)[row]
    return pos, row, off


def _models(X, Y, gi, gk):
    """Line or arc model of pieces (gi, gk) on the global point arrays X, Y (§2.8 steps 2–3)."""
    gj = gi + (gk - gi) // 2
    xi, yi, xj, yj, xk, yk = X[gi], Y[gi], X[gj], Y[gj], X[gk], Y[gk]
    dx, dy = xk - xi, yk - yi
    chord = np.hypot(dx, dy)
    cs = np.where(chord > 0, chord, 1.0)
    ux, uy = dx / cs, dy / cs
    nx_, ny_ = -uy, ux
    line = np.abs(nx_ * (xj - xi) + ny_ * (yj - yi)) < SIGMA
    # circle through the three points
    bx, by = xj - xi, yj - yi
    cx_, cy_ = xk - xi, yk - yi
    d = 2.0 * (bx * cy_ - by * cx_)
    ds = np.where(line | (d == 0.0), 1.0, d)
    b2 = bx * bx + by * by
    c2 = cx_ * cx_ + cy_ * cy_
    ccx = xi + (cy_ * b2 - by * c2) / ds
    ccy = yi + (bx * c2 - cx_ * b2) / ds
    R = np.hypot(xi - ccx, yi - ccy)
    return dict(line=line, xi=xi, yi=yi, ux=ux, uy=uy, nx=nx_, ny=ny_, chord=chord,
                cx=ccx, cy=ccy, R=R, xj=xj, yj=yj, xk=xk, yk=yk)


def _fits(X, Y, gi, gk, samples: int = 0):
    """Whether every point of each piece lies within σ of its model (§2.8).

    With ``samples`` > 0, pieces longer than that are checked on ``samples`` evenly
    spread points only (a necessary condition, used to search; verified in full later).
    """
    out = np.zeros(gi.size, bool)
    if gi.size == 0:
        return out
    md = _models(X, Y, gi, gk)
    ok_chord = md["chord"] > 0
    for is_line in (True, False):
        sel = np.nonzero((md["line"] == is_line) & ok_chord)[0]
        if sel.size == 0:
            continue
        a, k = gi[sel], gk[sel]
        if is_line:
            p1, p2, o1, o2 = md["nx"][sel], md["ny"][sel], md["xi"][sel], md["yi"][sel]
        else:
            p1, p2, o1 = md["cx"][sel], md["cy"][sel], md["R"][sel]
        if samples and int((k - a).max()) >= samples:
            t = np.linspace(0.0, 1.0, samples)
            pos = a[:, None] + np.rint(t[None, :] * (k - a)[:, None]).astype(np.int64)
            xl, yl = X[pos], Y[pos]
            if is_line:
                dev = np.abs(p1[:, None] * (xl - o1[:, None]) + p2[:, None] * (yl - o2[:, None]))
            else:
                ex, ey = xl - p1[:, None], yl - p2[:, None]
                dev = np.abs(np.sqrt(ex * ex + ey * ey) - o1[:, None])
            out[sel] = dev.max(axis=1) <= SIGMA
            continue
        lengths = k - a + 1
        pos, row, off = _ragged(a, lengths)
        xl, yl = X[pos], Y[pos]
        if is_line:
            dev = np.abs(p1[row] * (xl - o1[row]) + p2[row] * (yl - o2[row]))
        else:
            ex, ey = xl - p1[row], yl - p2[row]
            dev = np.abs(np.sqrt(ex * ex + ey * ey) - o1[row])
        out[sel] = np.maximum.reduceat(dev, off) <= SIGMA
    return out


_SEARCH_SAMPLES = 17


def _search_ends(X, Y, lo_i, lo, hi, e, samples):
    """Gallop from ``lo`` (fits) towards the chain end ``e``, then bisect; ``hi`` = −1 if no known failure."""
    act = np.nonzero(hi < 0)[0]
    span = lo - lo_i
    while act.size:
        span[act] = np.minimum((span[act] * 3 + 1) // 2, e[act] - lo_i[act])
        k = lo_i[act] + span[act]
        grow = k > lo[act]
        act = act[grow]
        k = k[grow]
        if act.size == 0:
            break
        f = _fits(X, Y, lo_i[act], k, samples)
        lo[act[f]] = k[f]
        hi[act[~f]] = k[~f]
        act = act[f]
    act = np.nonzero(hi > lo + 1)[0]
    while act.size:
        mid = (lo[act] + hi[act]) // 2
        f = _fits(X, Y, lo_i[act], mid, samples)
        lo[act[f]] = mid[f]
        hi[act[~f]] = mid[~f]
        act = act[hi[act] > lo[act] + 1]
    return lo


def _longest_fits(X, Y, starts, ends, l_min):
    """For every global start index, the largest end k (same chain) whose piece fits, or −1.

    ``ends[g]`` is the last index of the chain of point g. Galloping then bisection,
    assuming fitting is monotone in k (see the module notes); the search checks long
    pieces on a few points, and the result is verified on all of them.
    """
    n = X.size
    best = np.full(n, -1, np.int64)
    cand = np.nonzero(np.arange(n) + l_min <= ends)[0]
    if cand.size == 0:
        return best
    ok = _fits(X, Y, cand, cand + l_min)
    starts_ok = cand[ok]
    # Rounds by index residue: round r > 0 seeds start g with the end found for g − 1 in
    # round r − 1 (neighbouring starts mostly share their end: a few full checks instead of a
    # long search); round 0 and the starts without a usable seed use the galloping search.
    res = starts_ok % _SEED_ROUNDS
    for r in range(_SEED_ROUNDS):
        gi = starts_ok[res == r]
        if gi.size == 0:
            continue
        e = ends[gi]
        if r:
            seed = best[gi - 1]
            good = seed >= gi + l_min
            sg = np.nonzero(good)[0]
            if sg.size:
                best[gi[sg]] = _seeded_ends(X, Y, gi[sg], seed[sg], e[sg], l_min)
            gi, e = gi[~good], e[~good]
            if gi.size == 0:
                continue
        best[gi] = _galloping_ends(X, Y, gi, e, l_min)
    return best


_SEED_ROUNDS = 8


def _seeded_ends(X, Y, gi, seed, e, l_min):
    """Largest fitting end from a guess ``seed`` (full checks): test it, gallop by 1, 2, 4… up
    (it fits) or down (it does not, the end gi + l_min being known to fit), then bisect."""
    f = _fits(X, Y, gi, seed)
    lo = np.where(f, seed, gi + l_min)
    hi = np.where(f, -1, seed)
    step = np.ones(gi.size, np.int64)
    act = np.nonzero(f & (seed < e))[0]
    while act.size:  # upward
        k = np.minimum(lo[act] + step[act], e[act])
        ff = _fits(X, Y, gi[act], k)
        lo[act[ff]] = k[ff]
        hi[act[~ff]] = k[~ff]
        step[act] *= 2
        act = act[ff & (k < e[act])]
    step[:] = 1
    act = np.nonzero(~f & (hi - 1 > lo))[0]
    while act.size:  # downward
        k = hi[act] - step[act]
        inside = k > lo[act]
        act, k = act[inside], k[inside]
        if act.size == 0:
            break
        ff = _fits(X, Y, gi[act], k)
        lo[act[ff]] = k[ff]
        hi[act[~ff]] = k[~ff]
        step[act] *= 2
        act = act[~ff]
    act = np.nonzero(hi > lo + 1)[0]
    while act.size:
        mid = (lo[act] + hi[act]) // 2
        ff = _fits(X, Y, gi[act], mid)
        lo[act[ff]] = mid[ff]
        hi[act[~ff]] = mid[~ff]
        act = act[hi[act] > lo[act] + 1]
    return lo


def _galloping_ends(X, Y, lo_i, e, l_min):
    """Largest fitting end by galloping from lo_i + l_min with sampled checks, verified in full."""
    lo = _search_ends(X, Y, lo_i, lo_i + l_min, np.full(lo_i.size, -1, np.int64), e, _SEARCH_SAMPLES)
    # verify in full; where a sampled check was fooled, search again with full checks below it
    long_ = np.nonzero(lo - lo_i >= _SEARCH_SAMPLES)[0]
    if long_.size:
        good = _fits(X, Y, lo_i[long_], lo[long_])
        redo = long_[~good]
        if redo.size:
            lo[redo] = _search_ends(X, Y, lo_i[redo], lo_i[redo] + l_min, lo[redo].copy(), e[redo], 0)
    return lo


# --------------------------------------------------------------------------------------
# §2.9–2.11: lateral regions and the Mann–Whitney test, batched


class _RegionTester:
    """Lateral regions and Mann–Whitney tests (§2.9–2.11) of pieces (gi, gk) of the point arrays X, Y, in batches."""

    _VAL_BITS = 31
    _VAL_SCALE = float(2 ** 20)
    _BINS = 16

    def __init__(self, D: np.ndarray, X: np.ndarray, Y: np.ndarray, q: float, xy_size: float,
                 stats: SmoothContourStats):
        self.D = D
        self.Dflat = D.ravel()
        self.Hh, self.Ww = D.shape
        self.X, self.Y = X, Y
        self.shift = KAPPA * q
        self.N = D.size
        self.Dext = np.concatenate([self.Dflat, self.Dflat + self.shift])
        """D, then D + κQ (the region-1 values): samples index it by pixel + N·(region 1)."""
        self.xy_size = xy_size
        self.stats = stats
        dmin = float(D.min()) if D.size else 0.0
        self.vmin = dmin
        span = float(D.max()) - dmin + self.shift + 1.0 if D.size else 1.0
        # values are packed as integers at a resolution of span / 2^31 or finer
        self.scale = min(self._VAL_SCALE, (2 ** self._VAL_BITS - 2) / span)
        # global value bins for the pre-test (any monotone binning gives an upper bound of U)
        flat = self.Dflat
        stride = max(1, flat.size // 100_000)
        sample = np.concatenate([flat[::stride], flat[::stride] + self.shift]) if flat.size else np.zeros(1)
        edges = np.unique(np.quantile(sample, np.linspace(0.0, 1.0, self._BINS + 1)[1:-1]))
        # bins[q]: bin of D(q) (region 2); bins[N + q]: bin of D(q) + κQ (region 1)
        # (counting the edges <= v by comparisons: much faster than searchsorted on 10^6 unsorted values)
        self.bins = np.zeros(2 * flat.size, np.uint8)
        b2, b1 = self.bins[:flat.size], self.bins[flat.size:]
        shifted = flat + self.shift
        for e in edges.tolist():
            b2 += flat >= e
            b1 += shifted >= e

    def _tick(self, name: str) -> None:
        t = _clock()
        self.stats.stage_s[name] = self.stats.stage_s.get(name, 0.0) + t - self._t0
        self._t0 = t

    def evaluate(self, gi: np.ndarray, gk: np.ndarray, details: bool = False):
        """Accept flags of pieces (gi, gk); with ``details``, also U, n1, n2, log10 NFA per operator."""
        P = gi.size
        if P == 0:
            return np.zeros(0, bool)
        self.stats.batches += 1
        self.stats.pieces_evaluated += P
        self._t0 = _clock()
        X, Y = self.X, self.Y
        md = _models(X, Y, gi, gk)
        lengths = gk - gi + 1
        # bounding box of the piece's points, truncated as the reference does
        pos, _, off = _ragged(gi, gk - gi + 1)
        xs, ys = X[pos], Y[pos]
        x0 = np.floor(np.minimum.reduceat(xs, off)).astype(np.int64) - 3
        x1 = np.floor(np.maximum.reduceat(xs, off)).astype(np.int64) + 2
        y0 = np.floor(np.minimum.reduceat(ys, off)).astype(np.int64) - 3
        y1 = np.floor(np.maximum.reduceat(ys, off)).astype(np.int64) + 2
        del pos, xs, ys
        x0 = np.clip(x0, 0, self.Ww - 1)
        x1 = np.clip(x1, 0, self.Ww - 1)
        y0 = np.clip(y0, 0, self.Hh - 1)
        y1 = np.clip(y1, 0, self.Hh - 1)
        self._tick('ev_box')
        line = md["line"]
        two_pi = 2.0 * math.pi
        a_i = np.arctan2(md["yi"] - md["cy"], md["xi"] - md["cx"])
        a_j = np.arctan2(md["yj"] - md["cy"], md["xj"] - md["cx"])
        a_k = np.arctan2(md["yk"] - md["cy"], md["xk"] - md["cx"])
        before = np.mod(a_j - a_i, two_pi) < np.mod(a_k - a_i, two_pi)
        s = np.where(before, 1.0, -1.0)
        alpha0 = np.where(before, a_i, a_k)
        delta_ang = np.where(before, np.mod(a_k - a_i, two_pi), np.mod(a_i - a_k, two_pi))
        L = np.where(line, md["chord"], md["R"] * delta_ang)

        rows, vals = [], []
        # lines: exact class intervals per scan line (no per-pixel tests); degenerate ones per pixel below
        fast = line & self._scan_ok(md)
        if fast.any():
            self._line_scan(np.nonzero(fast)[0], md, x0, x1, y0, y1, rows, vals)
        self._tick('ev_lines')
        for is_line in (True, False):
            sel_p = np.nonzero((line == is_line) & ~fast)[0]
            if sel_p.size == 0:
                continue
            bh = y1[sel_p] - y0[sel_p] + 1
            pos, rr, _ = _ragged(y0[sel_p], bh)
            p_ = sel_p[rr]
            yv = pos.astype(np.float64)
            bx0 = x0[p_].astype(np.float64)
            bx1 = x1[p_].astype(np.float64)
            if is_line:
                dyv = yv - md["yi"][p_]
                xi = md["xi"][p_]
                lo, hi = bx0, bx1
                for a_, b_, l_, h_ in ((md["nx"][p_], md["ny"][p_] * dyv, -W_MAX, W_MAX),
                                       (md["ux"][p_], md["uy"][p_] * dyv, 0.0, md["chord"][p_])):
                    big = np.abs(a_) > 1e-12
                    sa = np.where(big, a_, 1.0)
                    t1 = xi + (l_ - b_) / sa
                    t2 = xi + (h_ - b_) / sa
                    inside = (b_ >= l_ - 1e-9) & (b_ <= h_ + 1e-9)
                    lo = np.maximum(lo, np.where(big, np.minimum(t1, t2), np.where(inside, -np.inf, np.inf)))
                    hi = np.minimum(hi, np.where(big, np.maximum(t1, t2), np.where(inside, np.inf, -np.inf)))
                segs = [(lo, hi)]
            else:
                dy = yv - md["cy"][p_]
                R = md["R"][p_]
                cxv = md["cx"][p_]
                a2 = (R + W_MAX) ** 2 - dy * dy
                b2 = np.where(R > W_MAX, (R - W_MAX) ** 2 - dy * dy, -1.0)
                aa = np.sqrt(np.maximum(a2, 0.0))
                bb = np.sqrt(np.maximum(b2, 0.0))
                ok = a2 >= 0.0
                hole = b2 > 0.0
                lo1 = np.where(ok, np.maximum(bx0, cxv - aa), np.inf)
                hi1 = np.where(ok, np.minimum(bx1, np.where(hole, cxv - bb, cxv + aa)), -np.inf)
                lo2 = np.where(ok & hole, np.maximum(bx0, cxv + bb), np.inf)
                hi2 = np.where(ok & hole, np.minimum(bx1, cxv + aa), -np.inf)
                segs = [(lo1, hi1), (lo2, hi2)]
            prev_end = None
            for lo, hi in segs:
                xs = np.ceil(np.nan_to_num(lo, posinf=1e18, neginf=-1e18) - 1e-7).astype(np.int64)
                xe = np.floor(np.nan_to_num(hi, posinf=1e18, neginf=-1e18) + 1e-7).astype(np.int64)
                if prev_end is not None:
                    xs = np.maximum(xs, prev_end + 1)
                prev_end = xe
                cnt = np.maximum(xe - xs + 1, 0)
                nz = np.nonzero(cnt)[0]  # rows with pixels
                cnt, xs, pr, yr = cnt[nz], xs[nz], p_[nz], pos[nz]
                qx, rid, _ = _ragged(xs, cnt)  # rid: the row of each pixel (gathers beat repeats)
                qxf = qx.astype(np.float64)
                if is_line:
                    nxr, uxr = md["nx"][pr], md["ux"][pr]
                    dyr = yr - md["yi"][pr]
                    cl_ = md["ny"][pr] * dyr - nxr * md["xi"][pr]
                    cm_ = md["uy"][pr] * dyr - uxr * md["xi"][pr] - 0.5 * md["chord"][pr]
                    lam = nxr[rid] * qxf + cl_[rid]
                    mu = uxr[rid] * qxf + cm_[rid]
                    dd = np.abs(lam)
                    keep = (np.abs(mu) <= (0.5 * L[pr])[rid]) & (dd <= W_MAX)
                    side1 = lam < 0.0
                else:
                    fx = qxf - md["cx"][pr][rid]
                    fy = (yr - md["cy"][pr])[rid]
                    rho = np.sqrt(fx * fx + fy * fy) - md["R"][pr][rid]
                    ang = _mod2pi(np.arctan2(fy, fx) - alpha0[pr][rid])
                    dd = np.abs(rho)
                    keep = (ang <= delta_ang[pr][rid]) & (dd <= W_MAX)
                    side1 = s[pr][rid] * rho > 0.0
                keep &= dd > 0.0
                k_ = np.nonzero(keep)[0]
                d_ = dd[k_]
                sd_ = side1[k_]
                rk = rid[k_]
                # code = (piece * 2 + region-2 flag) * 64 + lateral class * 16
                cls_ = (d_ > _CLASS_EDGES[0]).astype(np.int64) + (d_ > _CLASS_EDGES[1]) + (d_ > _CLASS_EDGES[2])
                rows.append((pr[rk] * 2 + ~sd_) * 64 + (cls_ << 4))
                vals.append((yr * self.Ww)[rk] + qx[k_] + sd_ * self.N)
        self._tick('ev_regions')
        code = np.concatenate(rows)  # (piece * 2 + region-2 flag) * 64 + class * 16 (low 4 bits: pre-test bin)
        if code.size == 0:
            none = np.zeros((P, 6))
            empty = {"U": none, "n1": none, "n2": none, "log_nfa": np.full((P, 6), np.inf), "L": L, "line": line}
            return (np.zeros(P, bool), empty) if details else np.zeros(P, bool)
        pix = np.concatenate(vals)  # pixel index, + N for region 1 (values shifted by κQ)
        self.stats.region_samples += int(pix.size)
        if not details:
            # Pre-test: counting same-bin pairs as wins bounds U from above, so a piece whose
            # bound is not meaningful is rejected without sorting its values.
            nb = self._BINS
            hist = np.bincount(code + self.bins[pix], minlength=P * 8 * nb)
            hist = hist.reshape(P, 2, 4, nb).astype(np.float64)
            u_up = np.matmul(hist[:, 1], np.cumsum(hist[:, 0], axis=-1).transpose(0, 2, 1))  # (P, c2, c1)
            maybe, _ = self._decide(u_up, hist[:, 0].sum(-1), hist[:, 1].sum(-1), L, False)
            self._tick('ev_pretest')
            self.stats.pieces_pretest_rejected += int(P - maybe.sum())
            if not maybe.any():
                return np.zeros(P, bool)
            if not maybe.all():
                sub = np.nonzero(maybe)[0]
                newid = np.cumsum(maybe) - 1
                k_ = np.nonzero(maybe[code >> 7])[0]
                c_ = code[k_]
                acc_sub = self._exact(newid[c_ >> 7], (c_ >> 6) & 1, (c_ >> 4) & 3, pix[k_], sub.size, L[sub],
                                      line[sub], False)
                out = np.zeros(P, bool)
                out[sub] = acc_sub
                return out
        return self._exact(code >> 7, (code >> 6) & 1, (code >> 4) & 3, pix, P, L, line, details)

    # scan-line thresholds of λ in order along the scan (for an increasing λ), and strictness:
    # region 1 class c is −t_{c+1} ≤ λ < −t_c, region 2 class c is t_c < λ ≤ t_{c+1}
    _LAM_T = np.array([-W_MAX, -2.0, -SQRT2, -0.5, 0.0, 0.0, 0.5, SQRT2, 2.0, W_MAX])
    _LAM_STRICT = np.array([False] * 5 + [True] * 5)
    _SEG_CLASS = np.array([3, 2, 1, 0, 0, 1, 2, 3], np.int64)  # segments 0-3 and 5-8 (4: λ == 0, dropped)
    _SCAN_MIN_SLOPE = 1e-4
    _SCAN_MAX_SLOPE = 0.4
    """Beyond this |λ| slope along the scan lines (chords over ~24° from the scan axis) a scan line crosses
    the strip in under ~14 pixels: only the strip's ends are solved per line and the classes per pixel."""

    @classmethod
    def _scan_ok(cls, md):
        """Line pieces whose λ is constant along the scan lines or varies enough for the interval solution."""
        rowscan = np.abs(md["ux"]) >= np.abs(md["uy"])
        a = np.where(rowscan, md["nx"], md["ny"])
        aa = np.abs(a)
        return (md["chord"] > 0) & ((a == 0.0) | (aa >= cls._SCAN_MIN_SLOPE))

    def _line_scan(self, sel, md, x0, x1, y0, y1, rows, vals):
        """Region samples of line pieces ``sel`` from exact per-scan-line intervals.

        A chord within 45° of the x axis is scanned by rows, the others by columns. Along
        a scan line t, λ = a·t + c and μ = a_μ·t + c_μ are computed as the per-pixel code
        would (monotone in t in floating point), so each class of §2.9 is an interval of
        t whose ends follow from (threshold − c)/a; ends within 1e-6 of an integer are
        decided by evaluating the predicate exactly on the neighbouring pixels.
        """
        W = self.Ww
        rowscan = np.abs(md["ux"][sel]) >= np.abs(md["uy"][sel])
        for rs in (True, False):
            ps = sel[rowscan == rs]
            if ps.size == 0:
                continue
            if rs:
                l0, l1, t0, t1 = y0[ps], y1[ps], x0[ps], x1[ps]
            else:
                l0, l1, t0, t1 = x0[ps], x1[ps], y0[ps], y1[ps]
            pos, rr, _ = _ragged(l0, l1 - l0 + 1)  # scan lines
            p_ = ps[rr]
            lv = pos.astype(np.float64)
            xi, yi = md["xi"][p_], md["yi"][p_]
            nx_, ny_, ux_, uy_ = md["nx"][p_], md["ny"][p_], md["ux"][p_], md["uy"][p_]
            h = 0.5 * md["chord"][p_]
            if rs:  # the per-pixel formulas: λ = nx·x + (ny·(y − yi) − nx·xi), μ likewise with u, − chord/2
                a, c = nx_, ny_ * (lv - yi) - nx_ * xi
                am, cm = ux_, uy_ * (lv - yi) - ux_ * xi - h
            else:
                a, c = ny_, nx_ * (lv - xi) - ny_ * yi
                am, cm = uy_, ux_ * (lv - xi) - uy_ * yi - h
            tlo = t0[rr]
            thi = t1[rr] + 1
            # μ: from the first t with sgn·(μ + sgn·h) ≥ 0 to the first with sgn·(μ − sgn·h) > 0
            sm = np.where(am >= 0.0, 1.0, -1.0)
            mthr = np.stack([-sm * h, sm * h], axis=1)
            mb = self._breaks(am, cm, sm, mthr, np.array([False, True]), tlo, thi)
            sg = np.where(a >= 0.0, 1.0, -1.0)
            steep = np.abs(a) > self._SCAN_MAX_SLOPE
            if steep.any():  # short crossings: only the strip's ends per line, classes per pixel
                self._steep_scan(rs, steep, a, c, sg, mb, tlo, thi, pos, p_, rows, vals)
                keep = ~steep
                if not keep.any():
                    continue
                a, c, sg, mb, tlo, thi, pos, p_ = (v[keep] for v in (a, c, sg, mb, tlo, thi, pos, p_))
            lb = self._breaks(a, c, sg, sg[:, None] * self._LAM_T[None, :], self._LAM_STRICT, tlo, thi)
            lb = np.maximum(lb, mb[:, :1])
            lb = np.minimum(lb, mb[:, 1:])
            st = np.concatenate([lb[:, 0:4], lb[:, 5:9]], axis=1)
            en = np.concatenate([lb[:, 1:5], lb[:, 6:10]], axis=1)
            cnt = (en - st).ravel()
            nz = np.nonzero(cnt > 0)[0]
            if nz.size == 0:
                continue
            cnt = cnt[nz]
            line_i, seg = nz // 8, nz % 8
            reg2 = (seg >= 4) == (sg[line_i] > 0)
            code_seg = (p_[line_i] * 2 + reg2) * 64 + (self._SEG_CLASS[seg] << 4)
            off = np.cumsum(cnt) - cnt
            sid = np.repeat(np.arange(nz.size), cnt)  # one repeat; the rest are cheaper gathers
            pix = np.arange(int(cnt.sum()), dtype=np.int64)
            if rs:
                pix += (pos[line_i] * W + st.ravel()[nz] - off + ~reg2 * self.N)[sid]
            else:
                pix -= off[sid]
                pix *= W
                pix += (pos[line_i] + st.ravel()[nz] * W + ~reg2 * self.N)[sid]
            rows.append(code_seg[sid])
            vals.append(pix)

    def _steep_scan(self, rs, steep, a, c, sg, mb, tlo, thi, pos, p_, rows, vals):
        """Scan lines that cross the strip in few pixels: exact strip ends, then λ and its class per pixel
        (the per-pixel formula along the scan line)."""
        i = np.nonzero(steep)[0]
        a, c, sg, mb, tlo, thi, pos, p_ = a[i], c[i], sg[i], mb[i], tlo[i], thi[i], pos[i], p_[i]
        lb = self._breaks(a, c, sg, sg[:, None] * np.array([-W_MAX, W_MAX])[None, :], np.array([False, True]),
                          tlo, thi)
        st = np.maximum(lb[:, 0], mb[:, 0])
        cnt = np.minimum(lb[:, 1], mb[:, 1]) - st
        nz = np.nonzero(cnt > 0)[0]
        if nz.size == 0:
            return
        cnt = cnt[nz]
        off = np.cumsum(cnt) - cnt
        sid = np.repeat(np.arange(nz.size), cnt)
        t = np.arange(int(cnt.sum()), dtype=np.int64)
        t += (st[nz] - off)[sid]
        lam = a[nz][sid] * t.astype(np.float64) + c[nz][sid]
        d = np.abs(lam)
        if not d.all():  # a pixel on the curve belongs to neither region
            k = np.nonzero(d)[0]
            sid, t, lam, d = sid[k], t[k], lam[k], d[k]
        reg1 = lam < 0.0
        cls_ = (d > _CLASS_EDGES[0]).astype(np.int64) + (d > _CLASS_EDGES[1]) + (d > _CLASS_EDGES[2])
        rows.append((p_[nz][sid] * 2 + ~reg1) * 64 + (cls_ << 4))
        W = self.Ww
        if rs:
            vals.append((pos[nz] * W)[sid] + t + reg1 * self.N)
        else:
            vals.append(pos[nz][sid] + t * W + reg1 * self.N)

    @staticmethod
    def _breaks(a, c, sg, thr, strict, tlo, thi):
        """For each scan line and threshold, the first t in [tlo, thi) where sg·(a·t + c − thr) ≥ 0 (> 0 if
        strict) holds, else thi; the predicate is monotone in t (sg = sign of a, or +1 when a = 0)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            ts = (thr - c[:, None]) / a[:, None]
            # first t >= ts; for a strict predicate that is ceil(ts) too unless ts is an integer,
            # and ends within 1e-6 of an integer are decided exactly below
            t = np.ceil(ts)
            near = np.abs((t - ts) - 0.5) > 0.5 - 1e-6
        zero = a == 0.0
        if zero.any():
            cz = c[zero, None]
            ok = np.where(strict[None, :], cz > thr[zero], cz >= thr[zero])
            t[zero] = np.where(ok, -np.inf, np.inf)
            near[zero] = False
        t = np.minimum(np.maximum(t, tlo[:, None]), thi[:, None])
        out = t.astype(np.int64)
        if near.any():
            li, ji = np.nonzero(near)
            aa, cc, ss, th, sj = a[li], c[li], sg[li], thr[li, ji], strict[ji]

            def pred(tt):
                v = ss * (aa * tt.astype(np.float64) + cc - th)
                return np.where(sj, v > 0.0, v >= 0.0)

            r = np.rint(ts[li, ji])
            r = np.clip(np.nan_to_num(r), tlo[li] - 1, thi[li] + 1).astype(np.int64)
            # the true end is within one of the rounded guess: first true among r − 1, r, r + 1
            res = np.where(pred(r - 1), r - 1, np.where(pred(r), r, r + 1))
            out[li, ji] = np.clip(res, tlo[li], thi[li])
        return out

    def _exact(self, row, r2i, cls, pix, P, L, line, details):
        """Mann–Whitney U of each piece from one packed-integer sort."""
        vals = self.Dext[pix]
        # pack (piece, value, region-2 flag, class) into one sortable integer
        qv = np.floor((vals - self.vmin) * self.scale).astype(np.int64)
        key = (row << (self._VAL_BITS + 3)) | (qv << 3) | (r2i << 2) | cls
        self._tick('ev_key')
        key.sort()
        self._tick('ev_sort')
        n = key.size
        row_s = key >> (self._VAL_BITS + 3)
        low = key & 7  # region-2 flag << 2 | class
        counts = np.bincount(row_s * 8 + low, minlength=8 * P).reshape(P, 2, 4).astype(np.float64)
        n1 = counts[:, 0, :]
        n2 = counts[:, 1, :]
        low8 = low.astype(np.int8)
        is2 = low8 >= 4
        i2 = np.nonzero(is2)[0]
        pstart = np.searchsorted(row_s, np.arange(P), side="left")
        ps = np.minimum(pstart, n - 1)
        row2 = row_s[i2]
        bidx = row2 * 4 + (low8[i2] - 4)
        grp = key >> 3
        prev = np.maximum(i2 - 1, 0)
        cross_tie = (grp[i2] == grp[prev]) & (i2 > 0) & ~is2[prev]
        gfirst = None
        if cross_tie.any():
            newg = np.ones(n, bool)
            newg[1:] = grp[1:] != grp[:-1]
            gfirst = np.maximum.accumulate(np.where(newg, np.arange(n), 0))[i2]
        U = np.empty((P, 4, 4))
        for c in range(4):
            m = low8 == c
            cum = np.cumsum(m, dtype=np.int32)
            base = cum[ps] - m[ps]
            base[pstart >= n] = cum[-1]
            # region 1 sorts before region 2 at equal values: cum[i2] counts region-1 values <= v
            w = cum[i2] - base[row2]
            if gfirst is not None:  # half of the ties: (#< + #<=) / 2
                lt = cum[gfirst] - m[gfirst] - base[row2]
                w = 0.5 * (w + lt)
            U[:, :, c] = np.bincount(bidx, weights=w, minlength=4 * P).reshape(P, 4)
        self._tick('ev_U')
        accepted, detail = self._decide(U, n1, n2, L, details)
        if details:
            detail["L"] = L
            detail["line"] = line
            return accepted, detail
        return accepted

    def _decide(self, U, n1, n2, L, details):
        """Accept flags from U[p, c2, c1] and the class counts n1[p, c], n2[p, c] (§2.11), all operators at once."""
        M = _OPERATOR_MASK
        N1 = n1 @ M.T
        N2 = n2 @ M.T
        u = U.reshape(U.shape[0], 16) @ _OPERATOR_PAIRS  # integer or half-integer sums: exact in any order
        valid = (N1 > 0) & (N2 > 0)
        sd = np.sqrt(np.where(valid, N1 * N2 * (N1 + N2 + 1.0) / 12.0, 1.0))
        z = (u - 0.5 * N1 * N2) / sd
        lnfa = np.where(valid, _log10_nt(self.xy_size, L)[:, None] + _log10_p_upper(z), np.inf)
        accepted = (lnfa < 0.0).any(axis=1)
        detail = {"U": u, "n1": N1, "n2": N2, "log_nfa": lnfa} if details else {}
        return accepted, detail


# --------------------------------------------------------------------------------------
# the per-chain walk of §2.8


def _walk(start: int, n: int, K: list, same_end: bool, covered: bytearray, validated: bytearray, l_min: int,
          ones: bytes):
    """Generator over the pieces (global indices) one chain tests, in the order of §2.8; receives verdicts.

    ``K[g]`` is the largest end whose piece from ``g`` fits (−1: none); every end from
    ``g + l_min`` to ``K[g]`` is taken to fit (see the module notes).
    """
    end = start + n - 1
    for g in range(start, end + 1 - l_min):
        kg = K[g]
        if kg < 0:
            continue
        cov_i = covered[g]
        k = kg
        lo = g + l_min
        while k >= lo:
            if cov_i:  # skip rule: both ends covered; jump to the largest uncovered end
                k = covered.rfind(b"\0", lo, k + 1)
                if k < 0:
                    break
            if same_end and g == start and k == end:  # a complete cycle is never one piece
                k -= 1
                continue
            if k - 2 > g + 3:
                covered[g + 3:k - 2] = ones[:k - 5 - g]
            ok = yield (g, k)
            if ok:
                covered[g:k + 1] = ones[:k + 1 - g]
                validated[g:k + 1] = ones[:k + 1 - g]
                break
            k -= 1



# --------------------------------------------------------------------------------------
# public entry points


def _validate_numpy(tester, X, Y, K, starts, sizes, l_min: int, stats: SmoothContourStats, progress=None):
    """The walks of §2.8 over all chains, their pieces evaluated in batches across chains (NumPy path).

    Returns the validated flag of every point.
    """
    covered = bytearray(X.size)
    validated = bytearray(X.size)
    ones = b"\x01" * (X.size + 1)
    Kl = K.tolist()
    cache: dict[tuple[int, int], bool] = {}
    blocked: dict[int, tuple[int, int]] = {}
    gens = {}
    has_piece = np.zeros(sizes.size, bool)
    np.logical_or.at(has_piece, np.repeat(np.arange(sizes.size), sizes), K >= 0)
    for c in np.nonzero(has_piece)[0].tolist():
        st, n = int(starts[c]), int(sizes[c])
        same = bool(X[st] == X[st + n - 1] and Y[st] == Y[st + n - 1])
        g = _walk(st, n, Kl, same, covered, validated, l_min, ones)
        try:
            blocked[c] = next(g)
            gens[c] = g
        except StopIteration:
            pass
    n_walks = max(len(blocked), 1)
    n_tested = n_accepted = 0
    while blocked:
        _report(progress, 0.35 + 0.6 * (1.0 - len(blocked) / n_walks), "contours: validating pieces")
        # with few chains left, the fixed cost of a batch dominates: guess their next pieces
        spec_depth = _SPEC_DEPTH if len(blocked) > 16 else 16
        if not spec_depth:
            # Every blocked request is new and is asked once (a walk never repeats a piece),
            # so the verdicts go straight back to the walks, without the cache.
            items = list(blocked.items())
            n = len(items)
            res = tester.evaluate(np.fromiter((r[0] for _, r in items), np.int64, n),
                                  np.fromiter((r[1] for _, r in items), np.int64, n)).tolist()
            n_tested += n
            n_accepted += sum(res)
            for (c, _), verdict in zip(items, res):
                try:
                    blocked[c] = gens[c].send(verdict)
                except StopIteration:
                    del blocked[c]
                    del gens[c]
            continue
        else:
            need = []
            for c, (a, b) in blocked.items():
                need.append((a, b))
                # speculation: the next pieces on the reject path, and on the accept path
                end = int(starts[c] + sizes[c] - 1)
                for d in range(1, spec_depth + 1):
                    if b - d >= a + l_min:
                        need.append((a, b - d))
                nx_ = 0
                for ii in range(a + 1, min(end, b) + 1):
                    kk = Kl[ii]
                    if kk > b:
                        need.append((ii, kk))
                        nx_ += 1
                        if nx_ >= spec_depth:
                            break
            need = [p for p in dict.fromkeys(need) if p not in cache]
        if need:
            arr = np.array(need, np.int64)
            res = tester.evaluate(arr[:, 0], arr[:, 1]).tolist()
            cache.update(zip(need, res))
        get = cache.get
        for c, req in list(blocked.items()):
            send = gens[c].send
            try:
                verdict = get(req)
                while verdict is not None:
                    n_tested += 1
                    n_accepted += verdict
                    req = send(verdict)
                    verdict = get(req)
                blocked[c] = req
            except StopIteration:
                del blocked[c]
                del gens[c]
    stats.pieces_tested += n_tested
    stats.pieces_accepted += n_accepted
    return np.frombuffer(bytes(validated), np.uint8).astype(bool)


def _thread_split(costs: np.ndarray, parts: int) -> list[np.ndarray]:
    """Chain indices for ``parts`` workers, balanced by cost (largest first to the least loaded)."""
    order = np.argsort(-costs, kind="stable")
    loads = [0.0] * parts
    groups: list[list[int]] = [[] for _ in range(parts)]
    for c, w in zip(order.tolist(), costs[order].tolist()):
        j = loads.index(min(loads))
        groups[j].append(c)
        loads[j] += w
    return [np.sort(np.asarray(g, np.int64)) for g in groups if g]


def _compiled_fits(X, Y, starts, sizes, ends, l_min: int) -> np.ndarray:
    """``_longest_fits`` by the compiled kernel, in ranges of whole chains on the shared threads."""
    best = np.full(X.size, -1, np.int64)
    parts = min(default_threads(), max(1, sizes.size))
    # range boundaries at chain starts, about equal point counts
    cuts = np.searchsorted(np.cumsum(sizes), np.linspace(0, X.size, parts + 1)[1:-1])
    bounds = [0] + [int(starts[c]) for c in cuts if 0 < c < sizes.size] + [X.size]
    bounds = sorted(set(bounds))
    map_bands(lambda i: _jit.call(_kernels.longest_fits_range, X, Y, ends, l_min, bounds[i], bounds[i + 1], best),
              range(len(bounds) - 1))
    return best


def _compiled_validation(tester, X, Y, K, starts, sizes, l_min: int, shape, xy_size: float):
    """The walks of §2.8 with the tests of §2.9–2.11 by the compiled kernel; chains are independent, so
    they are shared out among the threads (the kernels release the GIL). Returns (validated, counters)."""
    n = np.arange(X.size)
    cost = np.add.reduceat(np.maximum(K - n - l_min + 1, 0), starts) if starts.size else np.zeros(0)
    groups = _thread_split(cost.astype(np.float64), min(default_threads(), max(1, starts.size)))

    def run(i):
        counters = np.zeros(4, np.int64)
        sel = groups[i]
        val = _jit.call(_kernels.validate, X, Y, starts[sel], sizes[sel], K, tester.Dext, tester.bins,
                        tester.vmin, tester.scale, shape[0], shape[1], xy_size, l_min, counters)
        return val, counters

    out = map_bands(run, range(len(groups)))
    val = np.zeros(X.size, bool)
    counters = np.zeros(4, np.int64)
    for v, c in out:
        val |= v.astype(bool)
        counters += c
    return val, counters


def _detect(image: np.ndarray, q: float, xy_size: float, l_min: int, stats: SmoothContourStats, progress=None,
            use_jit: bool = True):
    t0 = _clock()
    Yn, Xn = image.shape
    stats.image_size = (Xn, Yn)
    jit = use_jit and _jit.available()
    stats.compiled = jit
    if jit and not _kernels.loaded():
        _report(progress, 0.02, "contours: loading the compiled kernels (the first run compiles them, ~20 s)")
    D, px, py, ix, iy, gx, gy = _edge_points(image, jit)
    stats.edge_points = int(px.size)
    t1 = _clock()
    _report(progress, 0.1, "contours: chaining edge points")
    raster = iy * Xn + ix
    if jit:
        call = _jit.call
        nxt, prv = call(_kernels.chain_links, px, py, ix, iy, gx, gy, Xn, Yn)
        stats.links = int((nxt >= 0).sum())
        order = np.argsort(raster, kind="stable")
        stats.corner_removals = int(call(_kernels.simplify_corners, nxt, prv, px, py, order))
        seq, sizes, n_chains, n_points = call(_kernels.ordered_chains, nxt, prv, order, l_min + 1)
        stats.chains, stats.chained_points = int(n_chains), int(n_points)
    else:
        nxt, prv = _chain(image.shape, px, py, ix, iy, gx, gy, stats)
        seq, sizes, stats.chains, stats.chained_points = _ordered_chains(nxt, prv, raster, l_min + 1)
    t2 = _clock()
    stats.chains_long = int(sizes.size)
    if sizes.size == 0:
        stats.stage_s.update({"edges": t1 - t0, "chains": t2 - t1, "validation": 0.0})
        return []
    X = px[seq]
    Y = py[seq]
    starts = np.cumsum(sizes) - sizes
    ends = np.repeat(starts + sizes - 1, sizes)
    _report(progress, 0.25, "contours: fitting smooth pieces")
    K = _compiled_fits(X, Y, starts, sizes, ends, l_min) if jit else _longest_fits(X, Y, starts, ends, l_min)
    t3 = _clock()
    _report(progress, 0.35, "contours: validating pieces")
    tester = _RegionTester(D, X, Y, q, xy_size, stats)
    if jit:
        val, counters = _compiled_validation(tester, X, Y, K, starts, sizes, l_min, D.shape, xy_size)
        stats.region_samples += int(counters[0])
        stats.pieces_pretest_rejected += int(counters[1])
        stats.pieces_evaluated += int(counters[2])
        stats.pieces_tested += int(counters[2])
        stats.pieces_accepted += int(counters[3])
    else:
        val = _validate_numpy(tester, X, Y, K, starts, sizes, l_min, stats, progress)
    t4 = _clock()

    # §2.12: maximal runs of validated points, never across chains
    first = np.zeros(X.size, bool)
    first[starts] = True
    last = np.zeros(X.size, bool)
    last[starts + sizes - 1] = True
    run_a = np.nonzero(val & (first | ~np.roll(val, 1)))[0]
    run_b = np.nonzero(val & (last | ~np.roll(val, -1)))[0] + 1
    xy = np.stack([X, Y], axis=1)
    curves = [xy[a:b].copy() for a, b in zip(run_a.tolist(), run_b.tolist())]
    stats.stage_s.update({"edges": t1 - t0, "chains": t2 - t1, "fits": t3 - t2, "validation": t4 - t3})
    return curves


def _report(progress, fraction: float, message: str) -> None:
    if progress is not None and progress(fraction, message) is False:
        raise Cancelled("contour detection cancelled")


def detect_smooth_contours_ex(image, *, Q: float = 2.0, wrap: bool = False, progress=None,
                              compiled: bool = True, eps: float = 1.0) -> SmoothContourResult:
    """Like :func:`detect_smooth_contours`, returning diagnostics too.

    ``progress(fraction, message) -> bool | None`` is called between stages and
    batches; returning False raises :class:`~.errors.Cancelled`. ``compiled=False``
    forces the NumPy path even where the compiled kernels are available (both give
    the same curves; ``stats.compiled`` tells which ran).

    ``eps``: the NFA threshold ε (accept a piece if NFA < ε; the method's ε = 1). The
    expected number of false pieces on noise is ≤ ε, so several detections that share
    a budget of 1 (the scales of :mod:`.multiscale_contours`) each run with a part of it.
    """
    t0 = time.perf_counter()
    img = np.asarray(image, dtype=np.float64)
    if img.ndim != 2:
        raise ValueError(f"image must be 2-D (H, W), got shape {img.shape}")
    if not np.all(np.isfinite(img)):
        raise ValueError("image holds NaN or Inf values")
    if Q < 0:
        raise ValueError(f"Q must be >= 0, got {Q}")
    if not 0.0 < eps <= 1.0:
        raise ValueError(f"eps must be in (0, 1], got {eps}")
    Yn, Xn = img.shape
    stats = SmoothContourStats()
    l_min = minimal_length(Xn, Yn)
    stats.l_min = l_min
    xy_size = float(Xn) * float(Yn)
    # NFA = NT·p < ε  ⟺  (NT/ε)·p < 1, and NT grows as xy_size^1.5: testing against ε is testing
    # with xy_size·ε^(-2/3) (the only use of xy_size below is NT), so the kernels keep their threshold.
    xy_tests = xy_size * eps ** (-2.0 / 3.0)
    if Xn < 5 or Yn < 5:
        stats.time_s = time.perf_counter() - t0
        return SmoothContourResult([], stats)

    def run(source):
        try:
            return _detect(source, Q, xy_tests, l_min, stats, progress, compiled)
        except _jit.KernelFailure as exc:
            # a broken Numba install (or a compiler bug) must not stop the detection: same curves, slower
            _jit.fall_back(log, "smooth contours", exc)
            fresh = SmoothContourStats(l_min=stats.l_min)
            stats.__dict__.update(fresh.__dict__)
            return _detect(source, Q, xy_tests, l_min, stats, progress, False)

    if not wrap:
        curves = run(img)
    else:
        M = WRAP_MARGIN
        padded = np.pad(img, M, mode="wrap")
        raw = run(padded)
        curves = []
        for c in raw:
            x = c[:, 0] - M
            y = c[:, 1] - M
            inside = (x >= -0.5) & (x < Xn - 0.5) & (y >= -0.5) & (y < Yn - 0.5)
            if not inside.any():
                continue
            edges = np.diff(np.concatenate([[0], inside.astype(np.int8), [0]]))
            for a, b in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]):
                if b - a >= 2:
                    curves.append(np.stack([x[a:b], y[a:b]], axis=1))
    stats.curves = len(curves)
    stats.points = int(sum(c.shape[0] for c in curves))
    stats.time_s = time.perf_counter() - t0
    log.debug("smooth contours: %s", stats)
    return SmoothContourResult(curves, stats)


def detect_smooth_contours(image, *, Q: float = 2.0, wrap: bool = False) -> list[np.ndarray]:
    """Detect smooth contours in a grey-level image (IPOL 2016 method, see the module docstring).

    Parameters
    ----------
    image : (H, W) array
        Grey levels, e.g. 0–255 for an 8-bit image.
    Q : float
        Quantisation step of the pixel values (2 by default; 1 for clean 8-bit images,
        the real step for float images, 0 for none).
    wrap : bool
        The image is tileable: filter with wrap-around borders (periodic padding by
        ``WRAP_MARGIN`` pixels), so the borders give no false contours; curves are cut
        where they leave the image and every point lies in [−½, W−½) × [−½, H−½).

    Returns
    -------
    list of (n, 2) float64 arrays
        Ordered sub-pixel points (x = column, y = row, pixel centres at integers). A
        closed curve repeats its first point last. The brighter side is on the right
        when walking along a curve with y pointing down.
    """
    return detect_smooth_contours_ex(image, Q=Q, wrap=wrap).curves
