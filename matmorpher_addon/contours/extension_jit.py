# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled twin of :mod:`.extension`: the edge tracker of the prolongations and of their null paths.
Uses no bpy.

Path by path, step by step, the same arithmetic as ``extension.track_edge`` (the samples of each
turn, their derivative across the path, the first turn of highest sum), with the bilinear samples of
:mod:`.sampling_jit`.
"""

from __future__ import annotations

import math

import numpy as np

from .. import jit
from .sampling_jit import bilinear_at

__all__ = ["track_edge_paths"]


@jit.kernel
def track_edge_paths(G, wrap, p0, d, side, c, steps, K, spacing, turns):
    """See ``extension.track_edge``: returns S (n, K) and the points (n, K, 2)."""
    n = p0.shape[0]
    S = np.zeros((n, K))
    pts = np.zeros((n, K, 2))
    for i in range(n):
        cx, cy = p0[i, 0], p0[i, 1]
        ang = math.atan2(d[i, 1], d[i, 0])
        acc = 0.0
        kk = 0
        for _ in range(steps):
            best = -np.inf
            bt = 0
            for t in range(turns.shape[0]):
                th = ang + turns[t]
                ux, uy = np.cos(th), np.sin(th)
                hx, hy = -0.5 * uy * side[i], 0.5 * ux * side[i]
                tot = 0.0
                for j in range(1, c + 1):
                    x = cx + (j * spacing) * ux
                    y = cy + (j * spacing) * uy
                    tot += bilinear_at(G, y + hy, x + hx, wrap) - bilinear_at(G, y - hy, x - hx, wrap)
                if tot > best or t == 0:
                    best = tot
                    bt = t
            th = ang + turns[bt]
            ux, uy = np.cos(th), np.sin(th)
            hx, hy = -0.5 * uy * side[i], 0.5 * ux * side[i]
            x = cx
            y = cy
            for j in range(1, c + 1):
                x = cx + (j * spacing) * ux
                y = cy + (j * spacing) * uy
                if kk < K:
                    acc += bilinear_at(G, y + hy, x + hx, wrap) - bilinear_at(G, y - hy, x - hx, wrap)
                    S[i, kk] = acc
                    pts[i, kk, 0] = x
                    pts[i, kk, 1] = y
                    kk += 1
            cx, cy = x, y
            ang = th
    return S, pts
