# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled twin of :mod:`.regions`: the lateral regions of one piece, the pre-test and the exact
Mann–Whitney test (§2.9–2.11), per pixel with the NumPy code's expressions. Uses no bpy."""

from __future__ import annotations

import math

import numpy as np

from ... import jit
# the detector's constants, the same objects the NumPy code uses (Numba freezes them at compilation;
# see the cache note in constants)
from .constants import (
    BINS, CLASS_E0, CLASS_E1, CLASS_E2, LOG10_NFA_UNDERFLOW, NT_CURV, OPERATOR_MASK, SCAN_MIN_SLOPE, SQRT2,
    TWO_PI, W_MAX, WINITZKI_A)
from .fits_jit import piece_model

ANGLE_MARGIN = 1e-9
"""sine of the angle within which the arc sector test falls back to atan2 (rounding is ~1e-15)."""


# lateral regions, pre-test and Mann–Whitney test (§2.9–2.11)


@jit.kernel
def value_tables(flat, shift, edges, Dext, bins):
    """Fill the tester's tables in one pass over the image (``RegionTester``'s NumPy code builds the same).

    ``Dext[q] = D(q)`` and ``Dext[N + q] = D(q) + κQ``; ``bins`` holds the pre-test's bin of each:
    how many of the sorted ``edges`` are ≤ the value.
    """
    n = flat.size
    m = edges.size
    for i in range(n):
        v = flat[i]
        s = v + shift
        Dext[i] = v
        Dext[n + i] = s
        b2 = 0
        b1 = 0
        for j in range(m):
            b2 += v >= edges[j]
            b1 += s >= edges[j]
        bins[i] = b2
        bins[n + i] = b1


@jit.kernel
def _npmod(a, b):
    """np.mod for floats (numpy's divmod remainder)."""
    m = np.fmod(a, b)
    if m != 0.0:
        if (b < 0) != (m < 0):
            m += b
    else:
        m = math.copysign(0.0, b)
    return m


@jit.kernel
def _mod2pi(x):
    if x < 0.0:
        return x + TWO_PI
    if x >= TWO_PI:
        return x - TWO_PI
    return x


@jit.kernel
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
OP_CLASSES = OPERATOR_MASK.astype(np.int64)


@jit.kernel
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


@jit.kernel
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


@jit.kernel
def _classify(d):
    return int(d > CLASS_E0) + int(d > CLASS_E1) + int(d > CLASS_E2)



@jit.kernel
def _line_sample(lam, q, N, bins, hist, buf_pix, buf_cls, nbuf, collect):
    """Pixel q at lateral offset λ from a line piece: a sample of its side's class when 0 < |λ| ≤ w_max
    (a pixel on the line belongs to neither region); returns the new sample count."""
    d = abs(lam)
    if d > W_MAX or d == 0.0:
        return nbuf
    return _add_sample(q, lam < 0.0, _classify(d), N, bins, hist, buf_pix, buf_cls, nbuf, collect)


@jit.kernel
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


@jit.kernel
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


@jit.kernel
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


@jit.kernel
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


@jit.kernel
def piece_box(X, Y, gi, gk, Hh, Ww, box):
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


@jit.kernel
def piece_verdict(X, Y, gi, gk, box, Dext, bins, vmin, scale, Hh, Ww, log_nt_base, opc, md, hist, buf_pix,
                buf_cls, work, U, n1, n2, counters):
    """The verdict of piece (gi, gk) (``_RegionTester.evaluate`` without details); the sample buffers
    hold at least the box's pixel count."""
    piece_model(X, Y, gi, gk, md)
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


@jit.kernel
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
        piece_box(X, Y, gi[i], gk[i], Hh, Ww, box)
        need = (box[1] - box[0] + 1) * (box[3] - box[2] + 1)
        buf_pix = np.empty(need, np.int64)
        buf_cls = np.empty(need, np.int64)
        work = np.empty(need, np.int64)
        out[i] = piece_verdict(X, Y, gi[i], gk[i], box, Dext, bins, vmin, scale, Hh, Ww, log_nt_base, OP_CLASSES,
                             md, hist, buf_pix, buf_cls, work, U, n1, n2, counters)
    return out
