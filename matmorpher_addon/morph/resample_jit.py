# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled twin of :mod:`.resample` (docs/design/compiled.md): the sharp fetch and its dering bounds
for packed nine-channel banks. Uses no bpy.

:func:`sample9` is the twin of ``resample._sample_numpy`` and :func:`bounds9` of
``resample._bounds_numpy``; they compute the same sums and codes (float32 against float64
sums: within 5e-7 of each other; the bound codes agree exactly). The loops have literal bounds
(taps per axis, and ``resample.CHANNELS`` = 9 channels written out), so LLVM keeps the nine
sums and ranges in registers and vectorises over the channels.
"""

from __future__ import annotations

import math

import numpy as np

from .. import jit

__all__ = ["sample9", "bounds9"]

@jit.kernel
def sample9(data, H, W, u, v, wrap, lanczos, a, dering, codes, offset, scale, out):  # pragma: no cover - compiled
    """Sample a nine-channel bank ``data`` ((H·W·9,) float32) at the UVs ``u``, ``v`` ((n,) float32) with
    Lanczos-3 (``lanczos``) or Keys' cubic of parameter ``a``, into ``out`` (9, n) float32; with
    ``dering``, clamped to the ``FetchBounds`` ``codes``, ``offset``, ``scale`` (``resample._sample_numpy``)."""
    # one function with the taps' loop and the nine channels written out: LLVM keeps the nine
    # sums in registers (an accumulator array, or the taps in a called kernel, would go through
    # memory)
    n = u.shape[0]
    k = 6 if lanczos else 4
    wx = np.empty(6, np.float32)
    wy = np.empty(6, np.float32)
    cols = np.empty(6, np.int64)
    rows = np.empty(6, np.int64)
    centre = k // 2 - 1
    for s in range(n):
        x = u[s] * W - 0.5
        y = (1.0 - v[s]) * H - 0.5
        x0 = math.floor(x)
        y0 = math.floor(y)
        if lanczos:
            _lanczos3_weights(x - x0, wx)
            _lanczos3_weights(y - y0, wy)
        else:
            _keys_weights(x - x0, a, wx)
            _keys_weights(y - y0, a, wy)
        _indices(int(x0) - centre, int(y0) - centre, W, H, wrap, cols, rows, k)
        a0 = a1 = a2 = a3 = a4 = a5 = a6 = a7 = a8 = np.float32(0.0)
        for j in range(k):
            for i in range(k):
                wt = wy[j] * wx[i]
                b = (rows[j] + cols[i]) * 9
                a0 += wt * data[b]
                a1 += wt * data[b + 1]
                a2 += wt * data[b + 2]
                a3 += wt * data[b + 3]
                a4 += wt * data[b + 4]
                a5 += wt * data[b + 5]
                a6 += wt * data[b + 6]
                a7 += wt * data[b + 7]
                a8 += wt * data[b + 8]
        out[0, s] = a0
        out[1, s] = a1
        out[2, s] = a2
        out[3, s] = a3
        out[4, s] = a4
        out[5, s] = a5
        out[6, s] = a6
        out[7, s] = a7
        out[8, s] = a8
        if dering:
            # clamp to the range of the taps: FetchBounds at the floor texel (x₀, y₀) (rows[centre],
            # cols[centre]), 2 bytes per channel, instead of the min and max of the taps
            t = (rows[centre] + cols[centre]) * 18
            for c in range(9):
                lo = offset[c] + scale[c] * np.float32(codes[t + c])
                hi = offset[c] + scale[c] * np.float32(codes[t + 9 + c])
                out[c, s] = min(max(out[c, s], lo), hi)


@jit.kernel
def bounds9(data, H, W, k, wrap, offset, inv, guard, ridge, margin, r0, r1, codes):  # pragma: no cover - compiled
    """The ``FetchBounds`` codes ((H·W·18,) uint8, written for rows r0 … r1 − 1) of a nine-channel bank
    ``data`` ((H·W·9,) float32) for k taps per axis (``resample._bounds_numpy``, same codes)."""
    # separable: the min and max over the k columns of each input row (a ring of the k rows a
    # window needs, each row computed once), then over the k rows; then outward-rounded codes.
    # Scalar accumulators and one store per value (not min/max into the ring arrays tap by tap).
    # Rows r0 … r1 − 1 of the output (bands on the engine's threads).
    off = k // 2 - 1
    hlo = np.empty((k, W * 9), np.float32)
    hhi = np.empty((k, W * 9), np.float32)
    held = np.full(k, -(2 ** 62), np.int64)  # the (unwrapped) input row each ring slot holds
    order = np.empty(k, np.int64)
    cols = np.empty((W, k), np.int64)  # the k columns of each window, wrapped or clamped, × 9
    for x in range(W):
        for i in range(k):
            xc = x - off + i
            cols[x, i] = (xc % W if wrap else min(max(xc, 0), W - 1)) * 9
    near = np.empty((W, 4), np.int64)  # columns x − 1 … x + 2 × 9 (the ridge test's, for any k)
    for x in range(W):
        for i in range(4):
            xc = x - 1 + i
            near[x, i] = (xc % W if wrap else min(max(xc, 0), W - 1)) * 9
    rb = np.empty(4, np.int64)  # rows r − 1 … r + 2 × W × 9
    for r in range(r0, r1):
        for j in range(k):
            ur = r - off + j
            slot = ur % k
            if held[slot] == ur:
                continue
            held[slot] = ur
            yr = ur % H if wrap else min(max(ur, 0), H - 1)
            base = yr * W * 9
            for x in range(W):
                for c in range(9):
                    q = data[base + cols[x, 0] + c]
                    lo = q
                    hi = q
                    for i in range(1, k):
                        q = data[base + cols[x, i] + c]
                        lo = min(lo, q)
                        hi = max(hi, q)
                    hlo[slot, x * 9 + c] = lo
                    hhi[slot, x * 9 + c] = hi
        for j in range(k):  # the ring's slots in window order (no modulo in the loops below)
            order[j] = (r - off + j) % k
        t0 = r * W * 18
        for j in range(4):
            yr = r - 1 + j
            rb[j] = (yr % H if wrap else min(max(yr, 0), H - 1)) * W * 9
        for x in range(W):
            for c in range(9):
                lo = hlo[order[0], x * 9 + c]
                hi = hhi[order[0], x * 9 + c]
                for j in range(1, k):
                    lo = min(lo, hlo[order[j], x * 9 + c])
                    hi = max(hi, hhi[order[j], x * 9 + c])
                if ridge > 0.0:  # the NumPy twin is resample._ridge_excess
                    up = 0.0
                    dn = 0.0
                    for axis in range(2):
                        rise = np.inf
                        sink = np.inf
                        for m in range(1, 3):  # the two core rows (axis 0) or columns (axis 1)
                            if axis == 0:
                                b = rb[m] + c
                                p0 = data[b + near[x, 0]]
                                p1 = data[b + near[x, 1]]
                                p2 = data[b + near[x, 2]]
                                p3 = data[b + near[x, 3]]
                            else:
                                b = near[x, m] + c
                                p0 = data[rb[0] + b]
                                p1 = data[rb[1] + b]
                                p2 = data[rb[2] + b]
                                p3 = data[rb[3] + b]
                            rise = min(rise, min(p1, p2) - max(p0, p3))
                            sink = min(sink, min(p0, p3) - max(p1, p2))
                        up = max(up, rise)
                        dn = max(dn, sink)
                    lo = lo - ridge * dn
                    hi = hi + ridge * up
                xl = (lo - offset[c]) * inv[c]
                xh = (hi - offset[c]) * inv[c]
                qlo = math.floor(xl - guard)
                qhi = math.ceil(xh + guard)
                if xl > margin - 0.5:  # at the channel's extreme: its code (see resample._quantise)
                    qlo = max(qlo, margin)
                if xh < 255 - margin + 0.5:
                    qhi = min(qhi, 255 - margin)
                codes[t0 + x * 18 + c] = min(max(qlo, 0.0), 255.0)
                codes[t0 + x * 18 + 9 + c] = min(max(qhi, 0.0), 255.0)


@jit.kernel
def _keys_weights(t, a, w):  # pragma: no cover - compiled (the NumPy twin is resample.weights)
    # Keys' cubic convolution kernel at the distances 1 + t, t, 1 − t, 2 − t
    d = 1.0 + t
    w[0] = a * (((d - 5.0) * d + 8.0) * d - 4.0)
    w[1] = ((a + 2.0) * t - (a + 3.0)) * t * t + 1.0
    d = 1.0 - t
    w[2] = ((a + 2.0) * d - (a + 3.0)) * d * d + 1.0
    d = 2.0 - t
    w[3] = a * (((d - 5.0) * d + 8.0) * d - 4.0)


@jit.kernel
def _lanczos3_weights(t, w):  # pragma: no cover - compiled (the NumPy twin is resample.weights)
    # sinc(d)·sinc(d/3) at d_j = t + 2 − j: with θ = π t / 3 the six angles π d_j / 3 are
    # θ + (2 − j) π/3, so one sin and one cos give all of them (sin π d_j = ±sin 3θ);
    # twelve sin calls per sample would cost about as much as the 36 taps
    if t < 1e-6:
        for j in range(6):
            w[j] = 0.0
        w[2] = 1.0
        return
    th = math.pi * t / 3.0
    sn, cs = math.sin(th), math.cos(th)
    s3 = sn * (3.0 - 4.0 * sn * sn)  # sin 3θ = sin π t
    total = 0.0
    for j in range(6):
        k = 2 - j
        ang = k * (math.pi / 3.0)
        sk = sn * math.cos(ang) + cs * math.sin(ang)  # sin(θ + kπ/3) = sin(π d_j / 3)
        sin_pd = s3 if (abs(k) % 2 == 0) else -s3  # sin(π t + kπ)
        d = t + k
        wj = 3.0 * sin_pd * sk / (math.pi * math.pi * d * d)
        w[j] = wj
        total += wj
    for j in range(6):
        w[j] /= total


@jit.kernel
def _indices(cx0, cy0, W, H, wrap, cols, rows, k):  # pragma: no cover - compiled
    # one integer modulo per axis, then steps with a compare: a modulo per tap (eight or
    # twelve 64-bit divisions per sample) cost as much as the filter's arithmetic
    if wrap:
        cx = cx0 % W
        cy = cy0 % H
        for j in range(k):
            cols[j] = cx
            rows[j] = cy * W
            cx += 1
            if cx == W:
                cx = 0
            cy += 1
            if cy == H:
                cy = 0
    else:
        for j in range(k):
            cols[j] = min(max(cx0 + j, 0), W - 1)
            rows[j] = min(max(cy0 + j, 0), H - 1) * W
