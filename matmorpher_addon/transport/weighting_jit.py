# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled twin of :mod:`.weighting`: the normalised data term in one loop per point. Uses no bpy.

The weights are computed in float64 where the NumPy path uses float32, so the sums differ in
the 7th digit (the tests compare them to 2e-6, ``tests/engine/transport/test_weighting.py``).
The rule for twins: ``docs/design/compiled.md``.
"""

from __future__ import annotations

import math

import numpy as np

from .. import jit

__all__ = ["data_term"]


@jit.kernel
def data_term(d, j, Qx, Qy, Q2, kernel, s_exp, eps, confidence_scale, weight):
    """Normalised data term of the rows of neighbour distances ``d`` (n, k) and indices ``j``:
    per point the weight sum W, the weighted mean target (Cx, Cy), and Σ w·|q|² (the constant).

    w_ij = weight · conf_i · g_ij / Σ_j g_ij with g = exp(−d²/κ)·max(ε, d)^(s−2) and
    conf_i = min(1, (max(ε, d_i1)/σ)^(s−2))·exp(−d_i1²/κ) (``weighting.pair_weights``)."""
    n, k = d.shape
    W = np.empty(n)
    Cx = np.empty(n)
    Cy = np.empty(n)
    const = 0.0
    half = 0.5 * (s_exp - 2.0)
    eps2 = eps * eps
    g = np.empty(k)
    for i in range(n):
        tot = 0.0
        d1 = d[i, 0]
        for c in range(k):
            dc = d[i, c]
            d2 = dc * dc
            gc = math.exp(-d2 / kernel + half * math.log(max(eps2, d2)))
            g[c] = gc
            tot += gc
            if dc < d1:
                d1 = dc
        if tot == 0.0:
            tot = 1.0
        conf = min(1.0, (max(eps, d1) / confidence_scale) ** (s_exp - 2.0)) * math.exp(-(d1 * d1) / kernel)
        f = weight * conf / tot
        ws = 0.0
        sx = 0.0
        sy = 0.0
        for c in range(k):
            w = g[c] * f
            q = j[i, c]
            ws += w
            sx += w * Qx[q]
            sy += w * Qy[q]
            const += w * Q2[q]
        W[i] = ws
        wsafe = ws if ws > 0 else 1.0
        Cx[i] = sx / wsafe
        Cy[i] = sy / wsafe
    return W, Cx, Cy, const
