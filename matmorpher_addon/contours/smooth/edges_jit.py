# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled twin of :mod:`.edges`: gradient and edge points (§2.2–2.3). Uses no bpy."""

from __future__ import annotations

import math

import numpy as np

from ... import jit
# the detector's constants, the same objects the NumPy code uses (Numba freezes them at compilation;
# see the cache note in constants)
from .constants import (
    TAU)

# pre-filter (§2.1) and edge points (§2.2–2.3)


@jit.kernel
def _reflected(i, n):
    """The texel that index i reads with SciPy's ``mode="reflect"`` (d c b a | a b c d | d c b a)."""
    period = 2 * n
    i = i % period
    return period - 1 - i if i >= n else i


@jit.kernel
def prefilter(image, k):
    """``image`` correlated with the symmetric taps ``k`` along rows, then along columns, borders
    reflected: the values of ``scipy.ndimage.correlate1d`` (axis 1, then 0, ``mode="reflect"``) bit for
    bit, computed as SciPy computes a symmetric filter: the centre tap first, then each pair of
    texels at distance r, r − 1, …, 1 summed before it is weighted."""
    h, w = image.shape
    r = (k.size - 1) // 2
    c = k[r]
    tmp = np.empty((h, w))
    row = np.empty(w + 2 * r)
    for i in range(h):
        for j in range(-r, w + r):
            row[j + r] = image[i, _reflected(j, w)]
        line = tmp[i]
        for j in range(w):
            line[j] = row[j + r] * c
        for d in range(r, 0, -1):
            wk = k[r - d]
            for j in range(w):
                line[j] += (row[j + r - d] + row[j + r + d]) * wk
    out = np.empty((h, w))
    for i in range(h):
        line = out[i]
        centre = tmp[i]
        for j in range(w):
            line[j] = centre[j] * c
        for d in range(r, 0, -1):
            wk = k[r - d]
            above = tmp[_reflected(i - d, h)]
            below = tmp[_reflected(i + d, h)]
            for j in range(w):
                line[j] += (above[j] + below[j]) * wk
    return out


@jit.kernel
def edge_points(G):
    """Gradient of the blurred image ``G`` and the edge points of §2.3 in column-major order
    (``edges.edge_points`` after the blur): (px, py, ix, iy, gx, gy).

    Three passes: the gradient's norm (the only full-size float array), the axis of each edge point
    in row-major order (the cache-friendly one), then the points gathered column by column. The
    gradient's components are taken again from ``G`` where they are needed (the same subtraction as
    for the norm), rather than kept for every pixel.
    """
    Yn, Xn = G.shape
    m = np.empty((Yn, Xn))
    for y in range(Yn):
        for x in range(Xn):
            gxv = G[y, x + 1] - G[y, x - 1] if 0 < x < Xn - 1 else 0.0
            gyv = G[y + 1, x] - G[y - 1, x] if 0 < y < Yn - 1 else 0.0
            m[y, x] = math.sqrt(gxv * gxv + gyv * gyv)
    # pass 2: the axis of each edge point (1: along x, 2: along y)
    kind = np.zeros((Yn, Xn), np.uint8)
    count = 0
    for y in range(2, Yn - 2):
        for x in range(2, Xn - 2):
            c = m[y, x]
            left = m[y, x - 1]
            right = m[y, x + 1]
            up = m[y - 1, x]
            down = m[y + 1, x]
            H = (c - left >= TAU) and not (right - c >= TAU)
            V = (c - up >= TAU) and not (down - c >= TAU)
            if not (H or V):
                continue
            agx = abs(G[y, x + 1] - G[y, x - 1])
            agy = abs(G[y + 1, x] - G[y - 1, x])
            k = 0
            if H and V:
                k = 1 if min(left, right) < min(up, down) else 2
            elif H and agx >= agy:
                k = 1
            elif V and agy >= agx:
                k = 2
            if k:
                kind[y, x] = k
                count += 1
    # pass 3: the points, column-major (x outer, y inner)
    px = np.empty(count)
    py = np.empty(count)
    ix = np.empty(count, np.int64)
    iy = np.empty(count, np.int64)
    gx = np.empty(count)
    gy = np.empty(count)
    i = 0
    for x in range(2, Xn - 2):
        for y in range(2, Yn - 2):
            k = kind[y, x]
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
            gx[i] = G[y, x + 1] - G[y, x - 1]
            gy[i] = G[y + 1, x] - G[y - 1, x]
            i += 1
    return px, py, ix, iy, gx, gy
