# SPDX-License-Identifier: GPL-3.0-or-later
"""Smooth pieces of the contour detector (§2.8): line or circular-arc models of pieces (i, k) of a
chain, whether a piece fits, and the largest fitting end per start by galloping, bisection and the
seeded rounds of ``docs/design/smooth_contours.md`` §3."""

from __future__ import annotations

import numpy as np

from ... import jit
from ...parallel import default_threads, map_bands
from . import fits_jit
from .base import ragged
from .constants import SEARCH_SAMPLES, SEED_ROUNDS, SIGMA

__all__ = ["piece_models", "longest_fits"]


def piece_models(X, Y, gi, gk):
    """Line or arc model of pieces (gi, gk) on the global point arrays X, Y (§2.8).

    The middle point j = gi + (gk − gi) // 2 decides: a line when it lies within σ of the chord,
    else the circle through the three points.

    Parameters
    ----------
    X, Y : (M,) float64 ndarray
        The chains' points, concatenated.
    gi, gk : (P,) int64 ndarray
        First and last point of each piece.

    Returns
    -------
    dict of (P,) ndarray
        ``line`` (bool); the first point ``xi, yi``; the chord's unit direction ``ux, uy``, its left
        normal ``nx, ny`` and length ``chord``; the circle's centre ``cx, cy`` and radius ``R`` (meaningless
        for lines); the middle and last points ``xj, yj, xk, yk``. Pixels.
    """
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
    md = piece_models(X, Y, gi, gk)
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
        pos, row, off = ragged(a, lengths)
        xl, yl = X[pos], Y[pos]
        if is_line:
            dev = np.abs(p1[row] * (xl - o1[row]) + p2[row] * (yl - o2[row]))
        else:
            ex, ey = xl - p1[row], yl - p2[row]
            dev = np.abs(np.sqrt(ex * ex + ey * ey) - o1[row])
        out[sel] = np.maximum.reduceat(dev, off) <= SIGMA
    return out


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


def longest_fits(X, Y, starts, sizes, ends, l_min: int, compiled: bool = False) -> np.ndarray:
    """For every point taken as a piece's start, the largest end (same chain) whose piece fits (§2.8).

    Parameters
    ----------
    X, Y : (M,) float64 ndarray
        The chains' points, concatenated.
    starts, sizes : (C,) int64 ndarray
        First index and point count of each chain.
    ends : (M,) int64 ndarray
        For each point, the last index of its chain.
    l_min : int
        L_min of §2.7: the shortest index span tried.
    compiled : bool
        Run :func:`.fits_jit.longest_fits_range` on the shared threads (the same ends); a failure raises
        :class:`..jit.KernelFailure` (the detection falls back as a whole).

    Returns
    -------
    (M,) int64 ndarray
        The end, or −1 where no piece of at least ``l_min`` fits.
    """
    if compiled:
        return _compiled_longest_fits(X, Y, starts, sizes, ends, l_min)
    return _longest_fits(X, Y, starts, ends, l_min)


def _compiled_longest_fits(X, Y, starts, sizes, ends, l_min: int) -> np.ndarray:
    """:func:`_longest_fits` by the compiled kernel, in ranges of whole chains on the shared threads."""
    best = np.full(X.size, -1, np.int64)
    parts = min(default_threads(), max(1, sizes.size))
    # range boundaries at chain starts, about equal point counts
    cuts = np.searchsorted(np.cumsum(sizes), np.linspace(0, X.size, parts + 1)[1:-1])
    bounds = [0] + [int(starts[c]) for c in cuts if 0 < c < sizes.size] + [X.size]
    bounds = sorted(set(bounds))
    map_bands(lambda i: jit.call(fits_jit.longest_fits_range, X, Y, ends, l_min, bounds[i], bounds[i + 1], best),
              range(len(bounds) - 1))
    return best


def _longest_fits(X, Y, starts, ends, l_min):
    """For every global start index, the largest end k (same chain) whose piece fits, or −1.

    ``ends[g]`` is the last index of the chain of point g. Galloping then bisection,
    assuming fitting is monotone in k (``docs/design/smooth_contours.md`` §3); the search checks long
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
    res = starts_ok % SEED_ROUNDS
    for r in range(SEED_ROUNDS):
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
    lo = _search_ends(X, Y, lo_i, lo_i + l_min, np.full(lo_i.size, -1, np.int64), e, SEARCH_SAMPLES)
    # verify in full; where a sampled check was fooled, search again with full checks below it
    long_ = np.nonzero(lo - lo_i >= SEARCH_SAMPLES)[0]
    if long_.size:
        good = _fits(X, Y, lo_i[long_], lo[long_])
        redo = long_[~good]
        if redo.size:
            lo[redo] = _search_ends(X, Y, lo_i[redo], lo_i[redo] + l_min, lo[redo].copy(), e[redo], 0)
    return lo
