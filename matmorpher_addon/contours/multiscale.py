# SPDX-License-Identifier: GPL-3.0-or-later
"""Multi-scale smooth contours: the detector on an image and on its averages by 2 and 4, merged. Uses no bpy.

Each scale is an a-contrario detection of its own (:mod:`.smooth`) on the images of
:mod:`.scale_pyramid`; the NFA budget ε = 1 is shared among the scales (factor 1 keeps
``FINE_SHARE``). The curves of a coarse scale are mapped back to the fine grid, relocated
on the full-size image (:mod:`.relocation`), cut at tight bends and prolonged at their ends
(:mod:`.extension`), and kept where no finer scale found them (:mod:`.coverage`). The
method and its measured choices: ``docs/design/smooth_contours.md`` §6.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..progress import Progress, check, sub_range
from .coverage import (COVER_PER_FACTOR, COVER_SPACING, MIN_RUN_PX, PRE_COVER, PRE_MARGIN, RUN_PER_FACTOR, Cover,
                       merge_coarse_curves, uncovered_runs)
from .curve_arrays import resample_many
from .extension import EXTEND_SHARE, extend_ends, split_at_bends
from .relocation import REFINE_SPACING, FineGradient, relocate
from .scale_pyramid import scale_images, to_fine_grid
from .smooth import detect_smooth_contours_ex

__all__ = ["SCALES", "MIN_SIDE", "FINE_SHARE", "ScaleReport", "MultiscaleResult", "multiscale_contours"]

SCALES = (1, 2, 4)
"""Downsampling factors of the scales, finest first."""
MIN_SIDE = 48
"""A coarse scale runs only if its image keeps at least this many pixels on its short side."""
FINE_SHARE = 0.9
"""Share of the NFA budget ε = 1 that the factor-1 detection keeps (the coarser scales share the rest)."""


@dataclass
class ScaleReport:
    """What one scale found."""

    factor: int
    """downsampling factor (1: the detection image itself)."""
    image_size: tuple[int, int]
    """(W, H) of the image the detector ran on at this scale."""
    q: float
    """the Q it ran with."""
    eps: float
    """its share of the NFA budget."""
    detected_curves: int = 0
    """curves the detector validated at this scale."""
    curves: int = 0
    """curves kept after the merge (coarse curves covered by finer ones are dropped)."""
    points: int = 0
    """points kept (for coarse scales: of the kept pieces, on the fine grid, resampled 1 px apart)."""
    time_s: float = 0.0
    """wall-clock seconds of this scale."""


@dataclass
class MultiscaleResult:
    """The merged curves of all scales and what each scale found."""

    curves: list[np.ndarray]
    """(n, 2) polylines (x = column, y = row) on the pixel grid of the input image, finest scale first
    (coarse curves resampled 1 px apart, like the detector's points)."""
    scale_of_curve: list[int]
    """downsampling factor that found each curve."""
    scales: list[ScaleReport] = field(default_factory=list)
    """what each scale found, finest first."""
    time_s: float = 0.0
    """wall-clock seconds of the whole detection."""
    raw_points: int = 0
    """points output by the detector at all scales, before the merge."""


def multiscale_contours(img: np.ndarray, *, Q: float = 2.0, step: float = 0.0, wrap: bool = True,
                        scales: tuple[int, ...] = SCALES, cover_px: float = 1.0,
                        progress: Progress | None = None) -> MultiscaleResult:
    """Smooth contours of a 0–255 greyscale image at several scales, merged without duplicates.

    Parameters
    ----------
    img : (H, W) float ndarray
        Grey levels, 0–255.
    Q : float
        Quantisation parameter of the detector, 8-bit levels.
    step : float
        The image's real quantisation step in 0–255 units (0: continuous); scale f runs with
        ``Q · max(1, step / f)`` (see :mod:`.extraction`).
    wrap : bool
        Tileable image (periodic filtering, periodic distances in the merge).
    scales : tuple of int
        Downsampling factors, 1 first; ``(1,)`` is the single-scale detector. A scale whose short side
        would be under ``MIN_SIDE`` px is skipped.
    cover_px : float
        A coarse point within this distance (fine px) of a kept point is a duplicate.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.

    Returns
    -------
    MultiscaleResult
        The curves in the fine image's pixels (x = column, y = row), the scale of each, what
        each scale found and kept (``ScaleReport``), the detector's raw point count, the time.

    Raises
    ------
    Cancelled
        When ``progress`` returns False.
    """
    t0 = time.perf_counter()
    img = np.asarray(img, np.float64)
    h, w = img.shape
    factors = [int(f) for f in scales if int(f) == 1 or min(h, w) // int(f) >= MIN_SIDE]
    if not factors or factors[0] != 1:
        factors = [1] + [f for f in factors if f != 1]
    rest = 1.0 - FINE_SHARE
    eps_of = {f: (1.0 if len(factors) == 1 else (FINE_SHARE if f == 1 else rest / (len(factors) - 1)))
              for f in factors}
    cover = Cover((h, w), wrap, cover_px)
    images, med1 = scale_images(img, factors, wrap=wrap)
    grad = FineGradient(img, wrap, median=med1)
    out: list[np.ndarray] = []
    scale_of: list[int] = []
    reports: list[ScaleReport] = []
    raw = 0
    weights = np.array([1.0 / (f * f) for f in factors])
    done = 0.0
    for f, wgt in zip(factors, weights / weights.sum()):
        t = time.perf_counter()
        g = images[f]
        q = Q * max(1.0, step / f)
        sub = sub_range(progress, done, done + wgt, f"1/{f} scale" if f > 1 else None)
        eps = eps_of[f]
        # a coarse scale's ε is shared by its detection and its curves' prolongations (extend_ends)
        res = detect_smooth_contours_ex(g, Q=q, wrap=wrap, progress=sub,
                                        eps=eps if f == 1 else (1 - EXTEND_SHARE) * eps,
                                        seam_points=f > 1)
        raw += res.stats.points
        rep = ScaleReport(factor=f, image_size=(g.shape[1], g.shape[0]), q=q, eps=eps,
                          detected_curves=len(res.curves))
        if f > 1 and not res.curves:
            kept = []
        elif f == 1:
            kept = [c for c in res.curves]
            for c in kept:  # the detector's points are ≤ 1.2 px apart: a point between two is within 0.6 px
                cover.add(c)
            rep.points = int(sum(c.shape[0] for c in kept))
        else:
            # relocated every REFINE_SPACING px (the filters along the curve span several px anyway), then
            # resampled finer for the coverage test
            P, sizes = resample_many([to_fine_grid(c, (h, w), g.shape) for c in res.curves], REFINE_SPACING)
            if f in PRE_COVER:
                P, sizes = uncovered_runs(P, sizes, cover, PRE_COVER[f], max(MIN_RUN_PX, RUN_PER_FACTOR * f),
                                           REFINE_SPACING, int(round(PRE_MARGIN * f / REFINE_SPACING)))
            P = relocate(P, sizes, grad, f, spacing=REFINE_SPACING)
            if EXTEND_SHARE > 0:
                P, sizes = split_at_bends(P, sizes, f)
                P, sizes = extend_ends(P, sizes, grad, f, EXTEND_SHARE * eps, cover=cover,
                                       within=max(cover_px, COVER_PER_FACTOR * f))
            if REFINE_SPACING != COVER_SPACING:
                bounds = np.concatenate([[0], np.cumsum(sizes)])
                P, sizes = resample_many([P[a:b] for a, b in zip(bounds[:-1], bounds[1:])], COVER_SPACING)
            kept = merge_coarse_curves(P, sizes, cover, min_run_px=max(MIN_RUN_PX, RUN_PER_FACTOR * f),
                                       within=max(cover_px, COVER_PER_FACTOR * f))
            # out at the detector's own density (points ≈ 1 px apart), not the coverage test's 0.5 px
            P, sizes = resample_many(kept, 1.0)
            bounds = np.concatenate([[0], np.cumsum(sizes)])
            kept = [P[a:b] for a, b in zip(bounds[:-1], bounds[1:])]
            rep.points = int(P.shape[0])
        rep.curves = len(kept)
        rep.time_s = time.perf_counter() - t
        reports.append(rep)
        out.extend(kept)
        scale_of.extend([f] * len(kept))
        done += wgt
        check(progress, done, "contours: scales merged", job="contour detection")
    return MultiscaleResult(curves=out, scale_of_curve=scale_of, scales=reports, time_s=time.perf_counter() - t0,
                            raw_points=raw)
