# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled twin of :mod:`.walk`: the walk of §2.8 over every chain, each piece it asks for tested
by :func:`.regions_jit.piece_verdict` (§2.9–2.11). Uses no bpy.

The walk follows ``walk._walk_chain`` step for step (the same covered/validated flags and skip
rules), so both paths validate the same points.
"""

from __future__ import annotations

import math

import numpy as np

from ... import jit
# the detector's constants, the same objects the NumPy code uses (Numba freezes them at compilation;
# see the cache note in constants)
from .constants import BINS, NT_CURV
from .regions_jit import OP_CLASSES, piece_box, piece_verdict

__all__ = ["validate"]


@jit.kernel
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
    opc = OP_CLASSES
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
                piece_box(X, Y, g, k, Hh, Ww, box)
                need = (box[1] - box[0] + 1) * (box[3] - box[2] + 1)  # no region holds more samples
                if need > buf_pix.size:
                    buf_pix = np.empty(2 * need, np.int64)
                    buf_cls = np.empty(2 * need, np.int64)
                    work = np.empty(2 * need, np.int64)
                ok = piece_verdict(X, Y, g, k, box, Dext, bins, vmin, scale, Hh, Ww, log_nt_base, opc, md, hist,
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
