# SPDX-License-Identifier: GPL-3.0-or-later
"""The smooth contour detector's constants, in one place for the NumPy code and the compiled twins.

Both paths import these names from here, so they cannot drift apart; this module imports nothing
from the package, so the twins import it without a cycle. After changing a value, touch the
``*_jit.py`` modules so the kernels recompile (``docs/design/smooth_contours.md`` §7).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "SIGMA", "KAPPA", "TAU", "W_MAX", "SQRT2", "TWO_PI", "NT_CURV", "LOG10_NFA_UNDERFLOW", "WINITZKI_A",
    "WRAP_MARGIN", "CLASS_E0", "CLASS_E1", "CLASS_E2", "CLASS_EDGES", "OPERATOR_CLASSES", "OPERATOR_MASK",
    "OPERATOR_PAIRS", "SEARCH_SAMPLES", "SEED_ROUNDS", "BINS", "SCAN_MIN_SLOPE",
]

SIGMA = 0.8 * math.sqrt(1.6 * 1.6 - 1.0)
"""Standard deviation of the Gaussian pre-filter, and the largest deviation of a point from its piece's model."""
KAPPA = 0.616793
"""Region 1 is shifted by κ·Q before the Mann–Whitney test (Q: quantisation step of the pixel values)."""
TAU = 1000.0 * 2.0 ** -52
"""Tolerance of the gradient comparisons (non-maximum suppression, chaining scores)."""
W_MAX = 2.0 * math.sqrt(2.0)
"""Widest lateral region (the largest operator width)."""
SQRT2 = math.sqrt(2.0)
TWO_PI = 2.0 * math.pi
NT_CURV = 4.6232
"""(4 + π²)/3 as the reference writes it: the number of curve models in the number of tests."""
LOG10_NFA_UNDERFLOW = -307.0
"""log10 of the tail probability where it underflows to 0."""
WINITZKI_A = 8.0 * (math.pi - 3.0) / (3.0 * math.pi * (4.0 - math.pi))
"""Constant of Winitzki's approximation of erf."""
WRAP_MARGIN = 32
"""Pixels of periodic padding on each side when ``wrap=True``."""

# lateral-distance classes: 0: (0, 1/2], 1: (1/2, √2], 2: (√2, 2], 3: (2, 2√2]
CLASS_E0, CLASS_E1, CLASS_E2 = 0.5, SQRT2, 2.0
CLASS_EDGES = (CLASS_E0, CLASS_E1, CLASS_E2)
# operators in the reference's order (w, g): (√2,0), (√2,1), (2,0), (2,1), (2√2,0), (2√2,1)
OPERATOR_CLASSES = ((0, 1), (1,), (0, 1, 2), (1, 2), (0, 1, 2, 3), (1, 2, 3))
OPERATOR_MASK = np.array([[c in cl for c in range(4)] for cl in OPERATOR_CLASSES], np.float64)
"""(6, 4): whether operator o uses lateral class c."""
OPERATOR_PAIRS = (OPERATOR_MASK[:, :, None] * OPERATOR_MASK[:, None, :]).reshape(6, 16).T.copy()
"""(16, 6): whether operator o counts the pairs of region-2 class i and region-1 class j (row 4·i + j)."""

SEARCH_SAMPLES = 17
"""Points a long piece is checked on while its end is searched (the result is then verified on all)."""
SEED_ROUNDS = 8
"""Rounds of the seeded end search, by start index residue (round 0 is the plain galloping search)."""
BINS = 16
"""Global value bins of the Mann–Whitney pre-test bound."""
SCAN_MIN_SLOPE = 1e-4
"""Smallest non-zero |λ| slope along a scan line for which a line piece's regions are solved as intervals."""
