# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled twin of :mod:`.fits`: piece models and the longest fitting pieces (§2.8). Uses no bpy."""

from __future__ import annotations

import math

import numpy as np

from ... import jit
# the detector's constants, the same objects the NumPy code uses (Numba freezes them at compilation;
# see the cache note in constants)
from .constants import (
    SEARCH_SAMPLES, SEED_ROUNDS, SIGMA)

# models and fits (§2.8)


@jit.kernel
def piece_model(X, Y, gi, gk, out):
    """Line/arc model of piece (gi, gk) into ``out`` (see ``fits.piece_models``):
    [line, xi, yi, ux, uy, nx, ny, chord, cx, cy, R, xj, yj, xk, yk]."""
    gj = gi + (gk - gi) // 2
    xi = X[gi]
    yi = Y[gi]
    xj = X[gj]
    yj = Y[gj]
    xk = X[gk]
    yk = Y[gk]
    dx = xk - xi
    dy = yk - yi
    chord = np.hypot(dx, dy)
    cs = chord if chord > 0 else 1.0
    ux = dx / cs
    uy = dy / cs
    nx = -uy
    ny = ux
    line = abs(nx * (xj - xi) + ny * (yj - yi)) < SIGMA
    bx = xj - xi
    by = yj - yi
    cx_ = xk - xi
    cy_ = yk - yi
    d = 2.0 * (bx * cy_ - by * cx_)
    ds = 1.0 if (line or d == 0.0) else d
    b2 = bx * bx + by * by
    c2 = cx_ * cx_ + cy_ * cy_
    ccx = xi + (cy_ * b2 - by * c2) / ds
    ccy = yi + (bx * c2 - cx_ * b2) / ds
    R = np.hypot(xi - ccx, yi - ccy)
    out[0] = 1.0 if line else 0.0
    out[1] = xi
    out[2] = yi
    out[3] = ux
    out[4] = uy
    out[5] = nx
    out[6] = ny
    out[7] = chord
    out[8] = ccx
    out[9] = ccy
    out[10] = R
    out[11] = xj
    out[12] = yj
    out[13] = xk
    out[14] = yk


@jit.kernel
def _rint(x):
    """Round half to even (np.rint)."""
    r = math.floor(x)
    f = x - r
    if f > 0.5 or (f == 0.5 and (r % 2.0) != 0.0):
        r += 1.0
    return r


@jit.kernel
def _deviation(X, Y, p, line, md):
    """Distance of point p to the piece's model: |ν·(p − p_i)| for a line, ||p − c| − R| for an arc."""
    if line:
        return abs(md[5] * (X[p] - md[1]) + md[6] * (Y[p] - md[2]))
    ex = X[p] - md[8]
    ey = Y[p] - md[9]
    return abs(math.sqrt(ex * ex + ey * ey) - md[10])


@jit.kernel
def _fits(X, Y, a, k, samples, md):
    """Whether every point of piece (a, k) lies within σ of its model; ``samples`` > 0 checks
    pieces spanning at least that many on ``samples`` evenly spread points only."""
    piece_model(X, Y, a, k, md)
    if not md[7] > 0:
        return False
    line = md[0] != 0.0
    span = k - a
    if samples > 0 and span >= samples:
        for s in range(samples):
            t = s / (samples - 1.0) if s < samples - 1 else 1.0
            if not _deviation(X, Y, a + int(_rint(t * span)), line, md) <= SIGMA:
                return False
        return True
    for p in range(a, k + 1):
        if not _deviation(X, Y, p, line, md) <= SIGMA:
            return False
    return True


@jit.kernel
def _search_end(X, Y, g, lo, hi, e, samples, md):
    """``fits._search_ends`` for one start: gallop from ``lo`` (fits), then bisect."""
    if hi < 0:
        span = lo - g
        while True:
            span = min((span * 3 + 1) // 2, e - g)
            k = g + span
            if not k > lo:
                break
            if _fits(X, Y, g, k, samples, md):
                lo = k
            else:
                hi = k
                break
    while hi > lo + 1:
        mid = (lo + hi) // 2
        if _fits(X, Y, g, mid, samples, md):
            lo = mid
        else:
            hi = mid
    return lo


@jit.kernel
def _galloping_end(X, Y, g, e, l_min, md):
    lo = _search_end(X, Y, g, g + l_min, -1, e, SEARCH_SAMPLES, md)
    if lo - g >= SEARCH_SAMPLES:
        if not _fits(X, Y, g, lo, 0, md):
            lo = _search_end(X, Y, g, g + l_min, lo, e, 0, md)
    return lo


@jit.kernel
def _seeded_end(X, Y, g, seed, e, l_min, md):
    f = _fits(X, Y, g, seed, 0, md)
    lo = seed if f else g + l_min
    hi = -1 if f else seed
    if f and seed < e:  # upward by 1, 2, 4, …
        step = 1
        while True:
            k = min(lo + step, e)
            ff = _fits(X, Y, g, k, 0, md)
            if ff:
                lo = k
            else:
                hi = k
            step *= 2
            if not (ff and k < e):
                break
    if (not f) and hi - 1 > lo:  # downward by 1, 2, 4, …
        step = 1
        while True:
            k = hi - step
            if not k > lo:
                break
            ff = _fits(X, Y, g, k, 0, md)
            if ff:
                lo = k
            else:
                hi = k
            step *= 2
            if ff:
                break
    while hi > lo + 1:
        mid = (lo + hi) // 2
        if _fits(X, Y, g, mid, 0, md):
            lo = mid
        else:
            hi = mid
    return lo


@jit.kernel
def longest_fits_range(X, Y, ends, l_min, lo, hi, best):
    """``longest_fits`` for the starts lo <= g < hi into ``best`` (−1 elsewhere untouched); ranges that
    begin at a chain start are independent (a start's seed is the end found for the start before it
    in its own chain), so ranges can run on several threads."""
    md = np.empty(15)
    for g in range(lo, hi):
        e = ends[g]
        if g + l_min > e:
            continue
        if not _fits(X, Y, g, g + l_min, 0, md):
            continue
        if g % SEED_ROUNDS != 0 and g > 0:
            seed = best[g - 1]
            if seed >= g + l_min:
                best[g] = _seeded_end(X, Y, g, seed, e, l_min, md)
                continue
        best[g] = _galloping_end(X, Y, g, e, l_min, md)


@jit.kernel
def longest_fits(X, Y, ends, l_min):
    """For every global start index, the largest end (same chain) whose piece fits, or −1
    (``fits._longest_fits``, the starts in ascending order)."""
    best = np.full(X.size, -1, np.int64)
    longest_fits_range(X, Y, ends, l_min, 0, X.size, best)
    return best
