# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled kernels of the smooth contour detector's piece search and validation (§2.8–2.11).

Why a compiler here: the validation of ``smooth_contours`` is a sequential walk over
each chain (which piece is tested next depends on the verdict of the previous one),
and each test samples the piece's lateral regions pixel by pixel. Vectorised NumPy
batches the walks across chains, but on textures with long smooth low-contrast
chains (wood grain, brushed metal: ~200k pieces per 1024² map) it still spends
15–20 ns per region sample and ~5 µs of Python per piece, 3–5 s per map. The same
loops compiled with Numba (a well-kept, BSD-licensed JIT on LLVM with wheels for
every platform Blender runs on) take a small fraction of that.

The kernels mirror the NumPy code of the ``smooth_contours`` package operation for operation, so
both give the same curves (checked by ``tests/engine/test_smooth_contours.py`` on
synthetic images and on real maps):

- ``longest_fits``: for each start, the largest fitting end by the same galloping /
  seeded searches (``fits._longest_fits``, ``_seeded_ends``, ``_galloping_ends``); each
  start's search only reads its own chain and the end found for the start before it,
  so running the starts in ascending order reproduces the NumPy rounds exactly.
- ``validate``: the per-chain walk of ``walk._walk`` with the same covered/validated
  flags, and for each piece the lateral regions, the binned pre-test bound and the
  exact Mann–Whitney U of ``regions._RegionTester.evaluate``. Region membership is decided
  per pixel with the same floating-point expressions as the NumPy code (λ along the
  scan line for line pieces, ρ and the angle about the centre for arcs); the NumPy
  code's interval rasterisation gives exactly these per-pixel decisions.

Numba is optional (see ``jit``): without it the detector uses the NumPy path.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import available, kernel as _jit
# the detector's constants, the same objects the NumPy code uses (Numba freezes them at compilation;
# see the cache note in smooth_contours.constants)
from .smooth_contours.constants import (
    BINS, CLASS_E0, CLASS_E1, CLASS_E2, LOG10_NFA_UNDERFLOW, NT_CURV, OPERATOR_MASK, SCAN_MIN_SLOPE,
    SEARCH_SAMPLES, SEED_ROUNDS, SIGMA, SQRT2, TAU, TWO_PI, W_MAX, WINITZKI_A)

__all__ = ["loaded", "longest_fits", "longest_fits_range", "validate", "test_pieces", "edge_points",
           "chain_links", "simplify_corners", "ordered_chains"]


def loaded() -> bool:
    """Whether the kernels are already compiled or loaded in this process (the first call of a
    process loads them from the on-disk cache, or compiles them: ~20 s once per installation)."""
    return available() and bool(getattr(edge_points, "signatures", ()))


ANGLE_MARGIN = 1e-9
"""sine of the angle within which the arc sector test falls back to atan2 (rounding is ~1e-15)."""


# --------------------------------------------------------------------------------------
# models and fits (§2.8)


@_jit
def _model(X, Y, gi, gk, out):
    """Line/arc model of piece (gi, gk) into ``out`` (see ``smooth_contours.fits._models``):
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


@_jit
def _rint(x):
    """Round half to even (np.rint)."""
    r = math.floor(x)
    f = x - r
    if f > 0.5 or (f == 0.5 and (r % 2.0) != 0.0):
        r += 1.0
    return r


@_jit
def _deviation(X, Y, p, line, md):
    """Distance of point p to the piece's model: |ν·(p − p_i)| for a line, ||p − c| − R| for an arc."""
    if line:
        return abs(md[5] * (X[p] - md[1]) + md[6] * (Y[p] - md[2]))
    ex = X[p] - md[8]
    ey = Y[p] - md[9]
    return abs(math.sqrt(ex * ex + ey * ey) - md[10])


@_jit
def _fits(X, Y, a, k, samples, md):
    """Whether every point of piece (a, k) lies within σ of its model; ``samples`` > 0 checks
    pieces spanning at least that many on ``samples`` evenly spread points only."""
    _model(X, Y, a, k, md)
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


@_jit
def _search_end(X, Y, g, lo, hi, e, samples, md):
    """``smooth_contours.fits._search_ends`` for one start: gallop from ``lo`` (fits), then bisect."""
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


@_jit
def _galloping_end(X, Y, g, e, l_min, md):
    lo = _search_end(X, Y, g, g + l_min, -1, e, SEARCH_SAMPLES, md)
    if lo - g >= SEARCH_SAMPLES:
        if not _fits(X, Y, g, lo, 0, md):
            lo = _search_end(X, Y, g, g + l_min, lo, e, 0, md)
    return lo


@_jit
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


@_jit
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


@_jit
def longest_fits(X, Y, ends, l_min):
    """For every global start index, the largest end (same chain) whose piece fits, or −1
    (``smooth_contours.fits._longest_fits``, the starts in ascending order)."""
    best = np.full(X.size, -1, np.int64)
    longest_fits_range(X, Y, ends, l_min, 0, X.size, best)
    return best


# --------------------------------------------------------------------------------------
# lateral regions, pre-test and Mann–Whitney test (§2.9–2.11)


@_jit
def _npmod(a, b):
    """np.mod for floats (numpy's divmod remainder)."""
    m = np.fmod(a, b)
    if m != 0.0:
        if (b < 0) != (m < 0):
            m += b
    else:
        m = math.copysign(0.0, b)
    return m


@_jit
def _mod2pi(x):
    if x < 0.0:
        return x + TWO_PI
    if x >= TWO_PI:
        return x - TWO_PI
    return x


@_jit
def _log10_p_upper(z):
    x = z / SQRT2
    x2 = x * x
    ax2 = WINITZKI_A * x2
    e = math.exp(-x2 * (4.0 / math.pi + ax2) / (1.0 + ax2))
    sgn = 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)
    erf = sgn * math.sqrt(1.0 - e)
    p = 0.5 * (1.0 - erf)
    if p > 0.0:
        return math.log10(p)
    return LOG10_NFA_UNDERFLOW


# operators (w, g) in the reference's order: the lateral classes each uses
_OP_CLASSES = OPERATOR_MASK.astype(np.int64)


@_jit
def _decide(U, n1, n2, log_nt, opc):
    """Whether any operator's NFA is < 1, from U[c2, c1] and the class counts (``_decide``)."""
    for o in range(6):
        N1 = 0.0
        N2 = 0.0
        for c in range(4):
            if opc[o, c]:
                N1 += n1[c]
                N2 += n2[c]
        if not (N1 > 0 and N2 > 0):
            continue
        u = 0.0
        for i in range(4):
            if opc[o, i]:
                for j in range(4):
                    if opc[o, j]:
                        u += U[i, j]
        sd = math.sqrt(N1 * N2 * (N1 + N2 + 1.0) / 12.0)
        z = (u - 0.5 * N1 * N2) / sd
        if log_nt + _log10_p_upper(z) < 0.0:
            return True
    return False


@_jit
def _add_sample(q, reg1, cls, N, bins, hist, buf_pix, buf_cls, nbuf, collect):
    """Record one region sample: with ``collect``, into the sample buffers of the exact test, else into
    the pre-test histogram hist[(region-2 flag · 4 + class) · BINS + bin] (branch-free on the side)."""
    r1 = np.int64(reg1)
    qq = q + N * r1  # region 1 reads D + κQ and its bin at pixel + N
    c = cls + 4 * (1 - r1)
    if collect:
        buf_pix[nbuf] = qq
        buf_cls[nbuf] = c
    else:
        hist[c * BINS + bins[qq]] += 1
    return nbuf + 1


@_jit
def _classify(d):
    return int(d > CLASS_E0) + int(d > CLASS_E1) + int(d > CLASS_E2)



@_jit
def _line_sample(lam, q, N, bins, hist, buf_pix, buf_cls, nbuf, collect):
    """Pixel q at lateral offset λ from a line piece: a sample of its side's class when 0 < |λ| ≤ w_max
    (a pixel on the line belongs to neither region); returns the new sample count."""
    d = abs(lam)
    if d > W_MAX or d == 0.0:
        return nbuf
    return _add_sample(q, lam < 0.0, _classify(d), N, bins, hist, buf_pix, buf_cls, nbuf, collect)


@_jit
def _candidates(a, inv_a, c, bound, lo, hi):
    """Narrow the scan range [lo, hi] to where |a·t + c| ≤ bound may hold (``inv_a`` = 1/a), with a
    pixel of slack on each side: the exact per-pixel tests decide, this only skips pixels that cannot pass."""
    if a == 0.0:
        return lo, hi
    r1 = (-bound - c) * inv_a
    r2 = (bound - c) * inv_a
    if r1 > r2:
        r1, r2 = r2, r1
    r1 = min(max(r1, -1e9), 1e9)
    r2 = min(max(r2, -1e9), 1e9)
    return max(lo, int(math.floor(r1)) - 1), min(hi, int(math.ceil(r2)) + 1)


@_jit
def _line_regions(md, x0, x1, y0, y1, W, N, bins, hist, buf_pix, buf_cls, collect):
    """Samples of a line piece: per scan line, the per-pixel λ and μ of the NumPy code."""
    xi, yi, ux, uy, nx, ny, chord = md[1], md[2], md[3], md[4], md[5], md[6], md[7]
    h = 0.5 * chord
    rowscan = abs(ux) >= abs(uy)
    a_rows = nx if rowscan else ny
    fast = chord > 0 and (a_rows == 0.0 or abs(a_rows) >= SCAN_MIN_SLOPE)
    nbuf = 0
    # reciprocals of the slopes along the scan (rows: nx, ux; columns: ny, uy) for the candidate ranges
    sa = nx if rowscan else ny
    sm = ux if rowscan else uy
    inv_a = 1.0 / sa if sa != 0.0 else 0.0
    inv_am = 1.0 / sm if sm != 0.0 else 0.0
    if fast and not rowscan:  # columns: t = y along the scan line x
        for xl in range(x0, x1 + 1):
            lv = float(xl)
            a = ny
            c = nx * (lv - xi) - ny * yi
            am = uy
            cm = ux * (lv - xi) - uy * yi - h
            lo, hi = _candidates(a, inv_a, c, W_MAX, y0, y1)
            lo, hi = _candidates(am, inv_am, cm, h, lo, hi)
            for t in range(lo, hi + 1):
                tf = float(t)
                mu = am * tf + cm
                if not (mu + h >= 0.0 and mu - h <= 0.0):
                    continue
                nbuf = _line_sample(a * tf + c, t * W + xl, N, bins, hist, buf_pix, buf_cls, nbuf, collect)
        return nbuf
    # rows (fast row scans and the per-pixel path of degenerate lines use the same expressions)
    for yl in range(y0, y1 + 1):
        lv = float(yl)
        c = ny * (lv - yi) - nx * xi
        cm = uy * (lv - yi) - ux * xi - h
        if fast:
            xs, xe = _candidates(nx, inv_a, c, W_MAX, x0, x1)
            xs, xe = _candidates(ux, inv_am, cm, h, xs, xe)
        else:
            # the candidate interval of the NumPy per-pixel path (then the exact tests)
            lo = float(x0)
            hi = float(x1)
            dyv = lv - yi
            for which in range(2):
                if which == 0:
                    a_, b_, l_, h_ = nx, ny * dyv, -W_MAX, W_MAX
                else:
                    a_, b_, l_, h_ = ux, uy * dyv, 0.0, chord
                if abs(a_) > 1e-12:
                    t1 = xi + (l_ - b_) / a_
                    t2 = xi + (h_ - b_) / a_
                    lo = max(lo, min(t1, t2))
                    hi = min(hi, max(t1, t2))
                else:
                    inside = (b_ >= l_ - 1e-9) and (b_ <= h_ + 1e-9)
                    if not inside:
                        lo = math.inf
                        hi = -math.inf
            lo = 1e18 if lo == math.inf else (-1e18 if lo == -math.inf else lo)
            hi = 1e18 if hi == math.inf else (-1e18 if hi == -math.inf else hi)
            xs = int(math.ceil(lo - 1e-7))
            xe = int(math.floor(hi + 1e-7))
        for t in range(xs, xe + 1):
            tf = float(t)
            mu = ux * tf + cm
            if fast:
                if not (mu + h >= 0.0 and mu - h <= 0.0):
                    continue
            elif not abs(mu) <= h:
                continue
            nbuf = _line_sample(nx * tf + c, yl * W + t, N, bins, hist, buf_pix, buf_cls, nbuf, collect)
    return nbuf


@_jit
def _arc_regions(md, s, alpha0, delta_ang, x0, x1, y0, y1, W, N, bins, hist, buf_pix, buf_cls, collect):
    """Samples of an arc piece: per row, the annulus intervals of the NumPy code, then the exact tests."""
    R, cx, cy = md[10], md[8], md[9]
    bx0 = float(x0)
    bx1 = float(x1)
    nbuf = 0
    # The sector test ang <= Δ without atan2: the signs of the cross products with the directions
    # of the arc's ends decide it wherever the pixel's direction is farther than ANGLE_MARGIN (in
    # sine) from both; atan2 (and the exact expression of the NumPy code) decides the rest.
    u0x, u0y = math.cos(alpha0), math.sin(alpha0)
    u1x, u1y = math.cos(alpha0 + delta_ang), math.sin(alpha0 + delta_ang)
    narrow = delta_ang <= math.pi
    for yl in range(y0, y1 + 1):
        dy = float(yl) - cy
        a2 = (R + W_MAX) ** 2 - dy * dy
        b2 = (R - W_MAX) ** 2 - dy * dy if R > W_MAX else -1.0
        aa = math.sqrt(max(a2, 0.0))
        bb = math.sqrt(max(b2, 0.0))
        if not a2 >= 0.0:
            continue
        hole = b2 > 0.0
        prev_end = 0
        for seg in range(2):
            if seg == 0:
                lo = max(bx0, cx - aa)
                hi = min(bx1, cx - bb if hole else cx + aa)
            else:
                if not hole:
                    break
                lo = max(bx0, cx + bb)
                hi = min(bx1, cx + aa)
            xs = int(math.ceil(lo - 1e-7))
            xe = int(math.floor(hi + 1e-7))
            if seg == 1:
                xs = max(xs, prev_end + 1)
            prev_end = xe
            for t in range(xs, xe + 1):
                fx = float(t) - cx
                fy = dy
                rho = math.sqrt(fx * fx + fy * fy) - R
                dd = abs(rho)
                if not dd <= W_MAX or not dd > 0.0:
                    continue
                r_ = rho + R  # |f|
                m_ = ANGLE_MARGIN * r_
                c0 = u0x * fy - u0y * fx  # cross(u0, f): > 0 counter-clockwise of the start
                c1 = fx * u1y - fy * u1x  # cross(f, u1): > 0 clockwise of the end
                if r_ > 1e-6 and abs(c0) > m_ and abs(c1) > m_:
                    inside = (c0 > 0.0 and c1 > 0.0) if narrow else (c0 > 0.0 or c1 > 0.0)
                else:
                    inside = _mod2pi(math.atan2(fy, fx) - alpha0) <= delta_ang
                if not inside:
                    continue
                nbuf = _add_sample(yl * W + t, s * rho > 0.0, _classify(dd), N, bins, hist, buf_pix, buf_cls,
                                   nbuf, collect)
    return nbuf


@_jit
def _exact_u(Dext, vmin, scale, buf_pix, buf_cls, nbuf, U, n1, n2, work):
    """Mann–Whitney U[c2, c1] of the samples (values quantised as the NumPy path's sort keys),
    ties counted ½, and the per-class counts."""
    for i in range(nbuf):
        qv = np.int64(math.floor((Dext[buf_pix[i]] - vmin) * scale))
        work[i] = (qv << 3) | buf_cls[i]  # region-2 classes are 4..7: they sort after region 1 at a tie
    w = np.sort(work[:nbuf])
    U[:, :] = 0.0
    n1[:] = 0.0
    n2[:] = 0.0
    below = np.zeros(4)  # region-1 counts per class with a smaller value
    i = 0
    while i < nbuf:
        v = w[i] >> 3
        j = i
        tie1 = np.zeros(4)
        while j < nbuf and (w[j] >> 3) == v:
            c = w[j] & 7
            if c < 4:
                tie1[c] += 1.0
            j += 1
        for m in range(i, j):
            c = w[m] & 7
            if c >= 4:
                c2 = c - 4
                n2[c2] += 1.0
                for c1 in range(4):
                    U[c2, c1] += below[c1] + 0.5 * tie1[c1]
        for c1 in range(4):
            below[c1] += tie1[c1]
            n1[c1] += tie1[c1]
        i = j


@_jit
def _box(X, Y, gi, gk, Hh, Ww, box):
    """Bounding box of the piece's points, truncated as the reference does: [x0, x1, y0, y1]."""
    mnx = X[gi]
    mxx = X[gi]
    mny = Y[gi]
    mxy = Y[gi]
    for p in range(gi + 1, gk + 1):
        mnx = min(mnx, X[p])
        mxx = max(mxx, X[p])
        mny = min(mny, Y[p])
        mxy = max(mxy, Y[p])
    box[0] = min(max(int(math.floor(mnx)) - 3, 0), Ww - 1)
    box[1] = min(max(int(math.floor(mxx)) + 2, 0), Ww - 1)
    box[2] = min(max(int(math.floor(mny)) - 3, 0), Hh - 1)
    box[3] = min(max(int(math.floor(mxy)) + 2, 0), Hh - 1)


@_jit
def _test_piece(X, Y, gi, gk, box, Dext, bins, vmin, scale, Hh, Ww, log_nt_base, opc, md, hist, buf_pix,
                buf_cls, work, U, n1, n2, counters):
    """The verdict of piece (gi, gk) (``_RegionTester.evaluate`` without details); the sample buffers
    hold at least the box's pixel count."""
    _model(X, Y, gi, gk, md)
    x0, x1, y0, y1 = box[0], box[1], box[2], box[3]
    line = md[0] != 0.0
    N = Hh * Ww
    hist[:] = 0
    s, alpha0, delta_ang = 1.0, 0.0, 0.0
    if line:
        L = md[7]
        nbuf = _line_regions(md, x0, x1, y0, y1, Ww, N, bins, hist, buf_pix, buf_cls, False)
    else:
        cx, cy = md[8], md[9]
        a_i = math.atan2(md[2] - cy, md[1] - cx)
        a_j = math.atan2(md[12] - cy, md[11] - cx)
        a_k = math.atan2(md[14] - cy, md[13] - cx)
        before = _npmod(a_j - a_i, TWO_PI) < _npmod(a_k - a_i, TWO_PI)
        s = 1.0 if before else -1.0
        alpha0 = a_i if before else a_k
        delta_ang = _npmod(a_k - a_i, TWO_PI) if before else _npmod(a_i - a_k, TWO_PI)
        L = md[10] * delta_ang
        nbuf = _arc_regions(md, s, alpha0, delta_ang, x0, x1, y0, y1, Ww, N, bins, hist, buf_pix, buf_cls,
                             False)
    counters[0] += nbuf
    if nbuf == 0:
        return False
    log_nt = log_nt_base + 2.0 * math.log10(max(L, 1e-300))
    # pre-test: counting same-bin pairs as wins bounds U from above
    for c2 in range(4):
        for c1 in range(4):
            acc = 0.0
            cum = 0.0
            for b in range(BINS):
                cum += hist[c1 * BINS + b]
                acc += hist[(4 + c2) * BINS + b] * cum
            U[c2, c1] = acc
    for c in range(4):
        s1 = 0.0
        s2 = 0.0
        for b in range(BINS):
            s1 += hist[c * BINS + b]
            s2 += hist[(4 + c) * BINS + b]
        n1[c] = s1
        n2[c] = s2
    if not _decide(U, n1, n2, log_nt, opc):
        counters[1] += 1
        return False
    # the pre-test could not reject it: the same samples again, into the buffers of the exact test
    if line:
        _line_regions(md, x0, x1, y0, y1, Ww, N, bins, hist, buf_pix, buf_cls, True)
    else:
        _arc_regions(md, s, alpha0, delta_ang, x0, x1, y0, y1, Ww, N, bins, hist, buf_pix, buf_cls, True)
    _exact_u(Dext, vmin, scale, buf_pix, buf_cls, nbuf, U, n1, n2, work)
    return _decide(U, n1, n2, log_nt, opc)


@_jit
def validate(X, Y, starts, sizes, K, Dext, bins, vmin, scale, Hh, Ww, xy_size, l_min, counters):
    """The walk of §2.8 over every chain with the tests of §2.9–2.11; returns the validated flags.

    ``counters`` (int64[4]) receives: region samples, pre-test rejections, pieces tested, accepted.
    """
    n = X.size
    covered = np.zeros(n, np.uint8)
    validated = np.zeros(n, np.uint8)
    md = np.empty(15)
    box = np.empty(4, np.int64)
    hist = np.zeros(8 * BINS, np.int64)
    cap = 1 << 16
    buf_pix = np.empty(cap, np.int64)
    buf_cls = np.empty(cap, np.int64)
    work = np.empty(cap, np.int64)
    U = np.zeros((4, 4))
    n1 = np.zeros(4)
    n2 = np.zeros(4)
    opc = _OP_CLASSES
    log_nt_base = 1.5 * math.log10(xy_size) + math.log10(NT_CURV * 6.0)
    for ch in range(starts.size):
        start = starts[ch]
        size = sizes[ch]
        end = start + size - 1
        same_end = X[start] == X[end] and Y[start] == Y[end]
        for g in range(start, end + 1 - l_min):
            kg = K[g]
            if kg < 0:
                continue
            cov_i = covered[g] != 0
            k = kg
            lo = g + l_min
            while k >= lo:
                if cov_i:  # skip rule: both ends covered; jump to the largest uncovered end
                    while k >= lo and covered[k] != 0:
                        k -= 1
                    if k < lo:
                        break
                if same_end and g == start and k == end:  # a complete cycle is never one piece
                    k -= 1
                    continue
                for p in range(g + 3, k - 2):
                    covered[p] = 1
                _box(X, Y, g, k, Hh, Ww, box)
                need = (box[1] - box[0] + 1) * (box[3] - box[2] + 1)  # no region holds more samples
                if need > buf_pix.size:
                    buf_pix = np.empty(2 * need, np.int64)
                    buf_cls = np.empty(2 * need, np.int64)
                    work = np.empty(2 * need, np.int64)
                ok = _test_piece(X, Y, g, k, box, Dext, bins, vmin, scale, Hh, Ww, log_nt_base, opc, md, hist,
                                 buf_pix, buf_cls, work, U, n1, n2, counters)
                counters[2] += 1
                if ok:
                    counters[3] += 1
                    for p in range(g, k + 1):
                        covered[p] = 1
                        validated[p] = 1
                    break
                k -= 1
    return validated


@_jit
def test_pieces(X, Y, gi, gk, Dext, bins, vmin, scale, Hh, Ww, xy_size, counters):
    """Verdicts of the given pieces, independently of any walk (for cross-checks with the NumPy path)."""
    out = np.zeros(gi.size, np.bool_)
    md = np.empty(15)
    box = np.empty(4, np.int64)
    hist = np.zeros(8 * BINS, np.int64)
    U = np.zeros((4, 4))
    n1 = np.zeros(4)
    n2 = np.zeros(4)
    log_nt_base = 1.5 * math.log10(xy_size) + math.log10(NT_CURV * 6.0)
    for i in range(gi.size):
        _box(X, Y, gi[i], gk[i], Hh, Ww, box)
        need = (box[1] - box[0] + 1) * (box[3] - box[2] + 1)
        buf_pix = np.empty(need, np.int64)
        buf_cls = np.empty(need, np.int64)
        work = np.empty(need, np.int64)
        out[i] = _test_piece(X, Y, gi[i], gk[i], box, Dext, bins, vmin, scale, Hh, Ww, log_nt_base, _OP_CLASSES,
                             md, hist, buf_pix, buf_cls, work, U, n1, n2, counters)
    return out


# --------------------------------------------------------------------------------------
# chaining (§2.4–2.6), sequential as the reference describes it



@_jit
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


@_jit
def chain_links(px, py, ix, iy, gx, gy, X, Y):
    """Successor/predecessor arrays after the greedy pass of §2.4 (``smooth_contours.chaining._chain``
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


@_jit
def _ang(ax, ay, bx, by):
    return math.atan2(abs(ax * by - ay * bx), ax * bx + ay * by)


@_jit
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


@_jit
def ordered_chains(nxt, prv, raster_order, min_points):
    """§2.6: the chains in the order their first raster point is met, each from its head (a cycle
    from that first point, repeated at its end); only those with ``min_points`` or more points.

    Returns (seq, sizes, n_chains, n_points) like ``smooth_contours.chaining._ordered_chains``.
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


# --------------------------------------------------------------------------------------
# edge points (§2.2–2.3)


@_jit
def edge_points(G):
    """Gradient of the blurred image ``G`` and the edge points of §2.3 in column-major order
    (``smooth_contours.edges._edge_points`` after the blur): (px, py, ix, iy, gx, gy)."""
    Yn, Xn = G.shape
    gxa = np.zeros((Yn, Xn))
    gya = np.zeros((Yn, Xn))
    m = np.zeros((Yn, Xn))
    for y in range(Yn):
        for x in range(Xn):
            gxv = G[y, x + 1] - G[y, x - 1] if 0 < x < Xn - 1 else 0.0
            gyv = G[y + 1, x] - G[y - 1, x] if 0 < y < Yn - 1 else 0.0
            gxa[y, x] = gxv
            gya[y, x] = gyv
            m[y, x] = math.sqrt(gxv * gxv + gyv * gyv)
    # pass 1: the axis of each edge point (1: along x, 2: along y), column-major
    kind = np.zeros((Xn, Yn), np.uint8)
    count = 0
    for x in range(2, Xn - 2):
        for y in range(2, Yn - 2):
            c = m[y, x]
            left = m[y, x - 1]
            right = m[y, x + 1]
            up = m[y - 1, x]
            down = m[y + 1, x]
            H = (c - left >= TAU) and not (right - c >= TAU)
            V = (c - up >= TAU) and not (down - c >= TAU)
            agx = abs(gxa[y, x])
            agy = abs(gya[y, x])
            k = 0
            if H and V:
                k = 1 if min(left, right) < min(up, down) else 2
            elif H and agx >= agy:
                k = 1
            elif V and agy >= agx:
                k = 2
            if k:
                kind[x, y] = k
                count += 1
    px = np.empty(count)
    py = np.empty(count)
    ix = np.empty(count, np.int64)
    iy = np.empty(count, np.int64)
    gx = np.empty(count)
    gy = np.empty(count)
    i = 0
    for x in range(2, Xn - 2):
        for y in range(2, Yn - 2):
            k = kind[x, y]
            if k == 0:
                continue
            cc = m[y, x]
            if k == 1:
                a = m[y, x - 1]
                b = m[y, x + 1]
            else:
                a = m[y - 1, x]
                b = m[y + 1, x]
            delta = (a - b) / (2.0 * (a - 2.0 * cc + b))
            px[i] = x + delta if k == 1 else x + 0.0
            py[i] = y + 0.0 if k == 1 else y + delta
            ix[i] = x
            iy[i] = y
            gx[i] = gxa[y, x]
            gy[i] = gya[y, x]
            i += 1
    return px, py, ix, iy, gx, gy
