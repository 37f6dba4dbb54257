# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled kernels of the smooth contour detector: edge points, chaining, piece search and validation (§2.2–2.11).

Why a compiler here: the validation of ``smooth_contours`` is a sequential walk over
each chain (which piece is tested next depends on the verdict of the previous one),
and each test samples the piece's lateral regions pixel by pixel. Vectorised NumPy
batches the walks across chains, but on textures with long smooth low-contrast
chains (wood grain, brushed metal: ~200k pieces per 1024² map) it still spends
15–20 ns per region sample and ~5 µs of Python per piece, 3–5 s per map. The same
loops compiled with Numba (a well-kept, BSD-licensed JIT on LLVM with wheels for
every platform Blender runs on) take a small fraction of that.

The kernels mirror the NumPy code of the ``smooth_contours`` package operation for operation, so
both give the same curves (checked by ``tests/engine/contours/test_smooth_contours.py`` on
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

Modules: :mod:`.edges` (edge points), :mod:`.chains` (chaining), :mod:`.fits` (piece models and
searches), :mod:`.regions` (the region test and the chain walk); the names below are the
package's interface (the NumPy modules call them through it).
"""

from __future__ import annotations

from ...jit import available
# the detector's constants, the same objects the NumPy code uses (re-exported: the tests check that
# no kernel module defines its own copy)
from .constants import (  # noqa: F401
    BINS, CLASS_E0, CLASS_E1, CLASS_E2, LOG10_NFA_UNDERFLOW, NT_CURV, OPERATOR_MASK, SCAN_MIN_SLOPE,
    SEARCH_SAMPLES, SEED_ROUNDS, SIGMA, SQRT2, TAU, TWO_PI, W_MAX, WINITZKI_A)
from .chaining_jit import chain_links, ordered_chains, simplify_corners
from .edges_jit import edge_points
from .fits_jit import longest_fits, longest_fits_range
from .regions_jit import _OP_CLASSES, ANGLE_MARGIN, test_pieces, validate  # noqa: F401

__all__ = ["loaded", "longest_fits", "longest_fits_range", "validate", "test_pieces", "edge_points",
           "chain_links", "simplify_corners", "ordered_chains"]


def loaded() -> bool:
    """Whether the kernels are already compiled or loaded in this process (the first call of a
    process loads them from the on-disk cache, or compiles them: ~20 s once per installation)."""
    return available() and bool(getattr(edge_points, "signatures", ()))
