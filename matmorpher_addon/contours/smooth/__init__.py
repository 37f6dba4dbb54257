# SPDX-License-Identifier: GPL-3.0-or-later
"""Unsupervised smooth contour detection (Grompone von Gioi & Randall, IPOL 2016). Uses no bpy.

The contour detector behind D(M, θ) of the MatMorpher paper (§4.1), written from
the published description summarised in ``docs/design/smooth_contours.md`` (section
numbers below refer to it):

1. Gaussian pre-filter ``G = g_σ * I`` (σ = 0.8·√(1.6²−1), 9 taps) and the
   difference image ``D = I − G`` (§2.1); central-difference gradient of ``G`` (§2.2).
2. Canny-style non-maximum suppression on horizontal/vertical neighbours with
   Devernay's one-axis sub-pixel correction; no gradient threshold (§2.3).
3. Chaining of edge points in a 5×5 window, greedy conflict pass in column-major
   order (§2.4), five-point corner simplification in raster order (§2.5), ordered
   chains (§2.6).
4. A-contrario validation: each chain is split into line or circular-arc pieces
   (with the reference's "covered" skip heuristic, §2.8); the two lateral regions of
   a piece are compared with a one-sided Mann–Whitney U test on ``D``, region 1
   shifted by κ·Q (§2.9–2.10); the number of false alarms
   ``NFA = (XY)^{3/2}·4.6232·L²·6 · p`` with Winitzki's erf must be < 1 (§2.11).
5. Maximal runs of validated points become the output curves (§2.12).

The only parameter is ``Q``, the quantisation step of the pixel values.

Implementation notes (NumPy/SciPy, with compiled twins of the sequential parts; see
``SmoothContourStats`` for diagnostics):

- Greedy chaining: a link that shares neither its source nor its destination with
  another proposed link is final and set at once. The contested ones form small
  independent clusters; the r-th step of every cluster runs in vectorised round r,
  which is the reference's sequential order restricted to each cluster (clusters
  longer than 512 steps fall back to a scalar loop).
- Fitted pieces: for every start index ``i`` at once, the largest end ``k`` whose
  piece fits is found by galloping + bisection (long pieces checked on 17 evenly
  spread points while searching, the result verified on all of them), assuming
  that if ``(i, k)`` fits a line or an arc then so does every ``(i, k')`` with
  ``i + L_min ≤ k' < k``. The reference scans every ``k`` from the chain end down;
  the two differ where a longer piece fits after a shorter one failed, which only
  moves where a piece ends. The search runs in 8 rounds by index residue: round 0 as
  above, and in round r > 0 a start g is seeded with the end found for g − 1 (full
  checks of the seed and by 1, 2, 4… around it). Neither search finds the reference's
  largest fitting end everywhere (on a random sample of 1500 starts of
  wood_floor_040/height: plain galloping 82.1 %, seeded 82.3 %); against the plain
  galloping search the seeded one changes, on the 10 benchmark maps, at most
  2.2 % of the output points (none on 3 maps; wood_floor_040/height: 121092 →
  119721 points, 1784 only before, 413 only after, 1239 → 1234 curves;
  chainmail_004/albedo: 45014 → 44314 points, 852 only before, 152 only after).
- The per-chain walk over ``(i, k)`` (skip rules, covered/validated flags, §2.8) is
  scalar Python on byte arrays; the pieces it asks for are evaluated in batches
  across all chains. Lateral regions of line pieces are rasterised along rows
  (chord within 45° of the x axis) or columns: along a scan line t, λ = a·t + c is
  computed as the per-pixel formula would, so each (side, distance class) is an
  interval of t solved from (threshold − c)/a, the ends within 1e-6 of an integer
  decided by evaluating the predicate exactly on the neighbouring pixels; where a
  scan line crosses the strip in few pixels (|a| > 0.4) only the strip's ends are
  solved and the classes are taken per pixel. Arc pieces are rasterised row by row
  (exact intervals of the annulus, then the exact tests per pixel). The interval
  solution gives the per-pixel path's samples exactly (checked on 22 814 pieces of
  a real map and by the brute-force tests); region-1 samples carry pixel + N, so one
  gather gives both their κQ-shifted value and their pre-test bin. A binned upper bound
  of U (16 global value bins, same-bin pairs counted as wins) rejects most pieces
  without sorting; the rest get the exact U from one sort of packed integer keys
  (piece, value at 2⁻²⁰ resolution, region, lateral class), ties counted ½.
- Compiled path (the default where Numba is installed, see ``jit``): edge selection,
  chaining, the piece search and the walk with its tests run as the kernels of
  ``smooth_contours_jit``, which follow the NumPy code operation for operation
  (region membership decided per pixel with the same expressions the interval
  rasterisation reproduces): the same curves, 4–6× faster on 1K maps (median 0.29 s
  over the 10 benchmark maps against 1.3 s). Chains are independent, so the walks are
  shared out among the threads. ``compiled=False`` runs the NumPy code.

The package, one stage per module: ``constants`` (shared with the compiled kernels), ``base``
(result records, stage clock, progress), ``nfa`` (§2.7, §2.11 statistics), ``edges`` (§2.1–2.3),
``chaining`` (§2.4–2.6), ``fits`` (§2.8 models and end search), ``regions`` (§2.9–2.11 region
test), ``walk`` (§2.8 per-chain walk and its NumPy/compiled drivers), ``detect`` (entry points).

References
----------
R. Grompone von Gioi, G. Randall, "Unsupervised Smooth Contour Detection",
Image Processing On Line 6 (2016) 233–267, doi:10.5201/ipol.2016.175.
"""

from __future__ import annotations

from .base import SmoothContourResult, SmoothContourStats
from .constants import KAPPA, SIGMA
from .detect import detect_smooth_contours, detect_smooth_contours_ex
from .nfa import minimal_length

__all__ = [
    "SIGMA", "KAPPA", "detect_smooth_contours", "detect_smooth_contours_ex",
    "SmoothContourResult", "SmoothContourStats", "minimal_length",
]
