# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled twin of :mod:`.curve_arrays`: the filters along concatenated curves (moving average and
local quadratic fit). Uses no bpy.

The same filters as the NumPy code, curve by curve: the moving average from cumulative sums that
restart at each curve; the quadratic fit from the window's moments about each sample, carried along
the curve (see :func:`segment_quadratic_2d`), and Cramer's rule.
"""

from __future__ import annotations

import numpy as np

from .. import jit

__all__ = ["segment_mean_2d", "segment_quadratic_2d"]


@jit.kernel
def segment_mean_2d(v, starts, ends, half):
    """Moving average over ±half samples within each curve.

    Parameters
    ----------
    v : (M, D) float64 ndarray
    starts, ends : (M,) int64 ndarray
        Each sample's curve: first index and one past the last.
    half : int

    Returns
    -------
    (M, D) float64 ndarray
    """
    m, dim = v.shape
    out = np.empty((m, dim))
    cs = np.zeros((m + 1, dim))
    i = 0
    while i < m:
        a, b = starts[i], ends[i]
        for k in range(a, b):
            for d in range(dim):
                cs[k + 1 - a, d] = cs[k - a, d] + v[k, d]
        for k in range(a, b):
            lo = max(a, k - half) - a
            hi = min(b, k + half + 1) - a
            for d in range(dim):
                out[k, d] = (cs[hi, d] - cs[lo, d]) / (hi - lo)
        i = b
    return out


@jit.kernel
def _window_moments(v, wt, lo, hi, c, M, V):
    """Sums over samples lo..hi-1 of wt·t^p (p ≤ 4) into M and of wt·t^p·v (p ≤ 2) into V, t = j − c;
    returns the sum of wt² and the number of samples of positive weight."""
    dim = v.shape[1]
    for p in range(5):
        M[p] = 0.0
    for p in range(3):
        for d in range(dim):
            V[p, d] = 0.0
    ww = 0.0
    nz = 0
    for j in range(lo, hi):
        _add(v, wt, j, float(j - c), 1.0, M, V)
        ww += wt[j] * wt[j]
        nz += wt[j] > 0.0
    return ww, nz


@jit.kernel
def _add(v, wt, j, t, sign, M, V):
    """Add (sign 1) or remove (sign −1) sample j at offset t from the moments."""
    x = sign * wt[j]
    tp = 1.0
    for p in range(5):
        M[p] += x * tp
        if p < 3:
            for d in range(v.shape[1]):
                V[p, d] += x * tp * v[j, d]
        tp *= t


@jit.kernel
def _shift(M, V, tmp):
    """Moments about c + 1 from those about c (t → t − 1, binomial expansion)."""
    for p in range(5):
        tmp[p] = M[p]
    M[1] = tmp[1] - tmp[0]
    M[2] = tmp[2] - 2.0 * tmp[1] + tmp[0]
    M[3] = tmp[3] - 3.0 * tmp[2] + 3.0 * tmp[1] - tmp[0]
    M[4] = tmp[4] - 4.0 * tmp[3] + 6.0 * tmp[2] - 4.0 * tmp[1] + tmp[0]
    for d in range(V.shape[1]):
        v0, v1, v2 = V[0, d], V[1, d], V[2, d]
        V[1, d] = v1 - v0
        V[2, d] = v2 - 2.0 * v1 + v0


@jit.kernel
def segment_quadratic_2d(v, starts, ends, half, wt, weighted, restart):
    """Local quadratic fit in the sample index over ±half samples within each curve, weighted by
    ``wt``, evaluated at each sample (see ``curve_arrays.segment_quadratic``); ``v``, ``starts``,
    ``ends`` and ``half`` as for :func:`segment_mean_2d`, and the (M, D) fits returned.

    The window's moments about the sample are carried from one sample to the next (shifted by one,
    the sample that leaves removed, the one that enters added) and summed afresh every ``restart``
    samples, so they are as accurate as direct sums whatever the curve's length. ``wt`` (M,) holds
    the non-negative weights (all 1 when not ``weighted``); ``weighted`` says whether the effective-
    sample test counts them (Kish's count) or the window's length.
    """
    m, dim = v.shape
    out = v.copy()
    M = np.zeros(5)
    V = np.zeros((3, dim))
    tmp = np.zeros(5)
    i = 0
    while i < m:
        a, b = starts[i], ends[i]
        lo = a
        hi = a
        ww = 0.0
        nz = 0
        for k in range(a, b):
            nlo = max(a, k - half)
            nhi = min(b, k + half + 1)
            if (k - a) % restart == 0:
                ww, nz = _window_moments(v, wt, nlo, nhi, k, M, V)
            else:
                _shift(M, V, tmp)
                for j in range(lo, nlo):
                    _add(v, wt, j, float(j - k), -1.0, M, V)
                    ww -= wt[j] * wt[j]
                    nz -= wt[j] > 0.0
                for j in range(hi, nhi):
                    _add(v, wt, j, float(j - k), 1.0, M, V)
                    ww += wt[j] * wt[j]
                    nz += wt[j] > 0.0
            lo, hi = nlo, nhi
            c0 = M[2] * M[4] - M[3] * M[3]
            c1 = M[2] * M[3] - M[1] * M[4]
            c2 = M[1] * M[3] - M[2] * M[2]
            det = M[0] * c0 + M[1] * c1 + M[2] * c2
            if weighted:
                n_eff = M[0] * M[0] / max(ww, 1e-300)
            else:
                n_eff = float(hi - lo)
            if nz >= 5 and n_eff >= 5 and abs(det) > 1e-9 * max(abs(M[0] * c0), 1e-300):
                for d in range(dim):
                    out[k, d] = (c0 * V[0, d] + c1 * V[1, d] + c2 * V[2, d]) / det
        i = b
    return out
