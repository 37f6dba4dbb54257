# SPDX-License-Identifier: GPL-3.0-or-later
"""Unsupervised smooth contour detection (Grompone von Gioi & Randall, IPOL 2016). Uses no bpy.

The contour detector behind D(M, θ) of the MatMorpher paper (Gauthier et al. 2021, §4.1), written
from the published description summarised in ``docs/design/smooth_contours.md`` (the section
numbers in this package refer to it; its §3 lists how the implementation departs from the
reference program, §7 the compiled twins):

1. Gaussian pre-filter ``G = g_σ * I`` and the difference image ``D = I − G`` (§2.1);
   central-difference gradient of ``G`` (§2.2); edge points by non-maximum suppression with a
   one-axis sub-pixel correction, no gradient threshold (§2.3) — :mod:`.edges`.
2. Chaining in a 5×5 window with a greedy conflict pass (§2.4), corner simplification (§2.5),
   ordered chains (§2.6) — :mod:`.chaining`.
3. Line or circular-arc pieces of each chain (§2.8) — :mod:`.fits`; the walk over them —
   :mod:`.walk`; each piece's lateral regions compared by a one-sided Mann–Whitney U test on
   ``D``, region 1 shifted by κ·Q, accepted when NFA = (XY)^{3/2}·4.6232·L²·6·p < ε (§2.9–2.11)
   — :mod:`.regions`, :mod:`.nfa`.
4. Maximal runs of validated points become the curves (§2.12) — :mod:`.detect`.

The only parameter is ``Q``, the quantisation step of the pixel values.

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
