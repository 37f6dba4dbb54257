# SPDX-License-Identifier: GPL-3.0-or-later
"""Multi-scale smooth contours: the detector on an image and on its averages by 2 and 4, merged. Uses no bpy.

Each scale is an a-contrario detection of its own (:mod:`.smooth`) on the images of
:mod:`.scale_pyramid`; the NFA budget ε = 1 is shared among the scales (factor 1 keeps
``FINE_SHARE``). The curves of a coarse scale are mapped back to the fine grid, relocated
on the full-size image (:mod:`.relocation`), cut at tight bends and prolonged at their ends
(:mod:`.extension`), and kept where no finer scale found them (:mod:`.coverage`). The
coarse images, their detections and the placement of the curves that need nothing finer run on a
second core beside the fine detection (same curves as one after the other). The method and its
measured choices: ``docs/design/smooth_contours.md`` §6.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import numpy as np

from ..parallel import default_threads, on_worker_thread, worker_pool
from ..progress import Progress, check, sub_range
from .coverage import (COVER_PER_FACTOR, COVER_SPACING, MIN_RUN_PX, PRE_COVER, PRE_MARGIN, RUN_PER_FACTOR, Cover,
                       merge_coarse_curves, uncovered_runs)
from .curve_arrays import resample_many, split_curves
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

    def detect(image, f, sub):
        # a coarse scale's ε is shared by its detection and its curves' prolongations (extend_ends)
        return detect_smooth_contours_ex(image, Q=Q * max(1.0, step / f), wrap=wrap, progress=sub,
                                         eps=eps_of[f] if f == 1 else (1 - EXTEND_SHARE) * eps_of[f],
                                         seam_points=f > 1)

    def coarse_work(sub):
        return _coarse_work(img, factors[1:], wrap, detect, sub)

    weights = np.array([1.0 / (f * f) for f in factors])
    weights /= weights.sum()
    coarse = _Beside(coarse_work if len(factors) > 1 else None)
    try:
        t = time.perf_counter()
        fine = detect(img, 1, sub_range(progress, 0.0, weights[0]))
        for c in fine.curves:  # the detector's points are ≤ 1.2 px apart: a point between two is within 0.6 px
            cover.add(c)
        reports = [ScaleReport(factor=1, image_size=(w, h), q=Q * max(1.0, step), eps=eps_of[1],
                               detected_curves=len(fine.curves), curves=len(fine.curves),
                               points=int(sum(c.shape[0] for c in fine.curves)), time_s=time.perf_counter() - t)]
        out, scale_of, raw = list(fine.curves), [1] * len(fine.curves), fine.stats.points
        check(progress, weights[0], "contours: scales merged", job="contour detection")
        if len(factors) > 1:
            work = coarse.result(sub_range(progress, weights[0], 1.0, "coarse scales"))
            for f in factors[1:]:
                t = time.perf_counter()
                res = work.found[f]
                placed = work.placed.get(f)
                if placed is None and res.curves:
                    placed = _placed_on_fine(res.curves, f, work.images[f].shape, (h, w), work.grad, cover)
                kept = _merged(placed, f, cover, work.grad, eps_of[f], cover_px) if placed is not None else []
                raw += res.stats.points
                reports.append(ScaleReport(factor=f, image_size=(work.images[f].shape[1], work.images[f].shape[0]),
                                           q=Q * max(1.0, step / f), eps=eps_of[f], detected_curves=len(res.curves),
                                           curves=len(kept), points=int(sum(c.shape[0] for c in kept)),
                                           time_s=work.seconds[f] + time.perf_counter() - t))
                out.extend(kept)
                scale_of.extend([f] * len(kept))
            check(progress, 1.0, "contours: scales merged", job="contour detection")
    finally:
        coarse.close()
    return MultiscaleResult(curves=out, scale_of_curve=scale_of, scales=reports, time_s=time.perf_counter() - t0,
                            raw_points=raw)


@dataclass
class _CoarseWork:
    """What the coarse scales need of the fine image and found in theirs."""

    images: dict
    """factor → the image its detector ran on."""
    grad: FineGradient
    """the fine image's median and its Gaussians, for the relocation."""
    found: dict
    """factor → the detector's result."""
    placed: dict
    """factor → its curves placed on the fine image, (P, sizes), for the scales that need no finer one's
    curves to be placed (not in ``PRE_COVER``) and found some."""
    seconds: dict
    """factor → seconds its detection and placement took."""


def _coarse_work(img: np.ndarray, factors: list[int], wrap: bool, detect, progress) -> _CoarseWork:
    """The coarse images, their detections, and the placement on the fine image of every scale whose
    placement does not depend on the finer scales' curves (none of this reads the fine scale's result)."""
    images, med1 = scale_images(img, [1] + factors, wrap=wrap)
    grad = FineGradient(img, wrap, median=med1)
    work = _CoarseWork(images, grad, {}, {}, {})
    for i, f in enumerate(factors):
        t = time.perf_counter()
        res = work.found[f] = detect(images[f], f, sub_range(progress, i / len(factors), (i + 1) / len(factors),
                                                             f"1/{f} scale"))
        if res.curves and f not in PRE_COVER:
            work.placed[f] = _placed_on_fine(res.curves, f, images[f].shape, img.shape, grad, None)
        elif res.curves:  # its relocation's first Gaussian, ready when the finer curves are
            grad.smoothed(0.5 * f)
        work.seconds[f] = time.perf_counter() - t
    return work


def _placed_on_fine(curves, f: int, coarse_shape, fine_shape, grad: FineGradient, cover: Cover | None):
    """One coarse scale's curves on the fine grid, relocated on the fine image and cut at tight bends,
    as (P, sizes); at a ``PRE_COVER`` scale only the runs away from what ``cover`` holds."""
    # relocated every REFINE_SPACING px (the filters along the curve span several px anyway), then
    # resampled finer for the coverage test
    P, sizes = resample_many([to_fine_grid(c, fine_shape, coarse_shape) for c in curves], REFINE_SPACING)
    if f in PRE_COVER:
        P, sizes = uncovered_runs(P, sizes, cover, PRE_COVER[f], max(MIN_RUN_PX, RUN_PER_FACTOR * f),
                                  REFINE_SPACING, int(round(PRE_MARGIN * f / REFINE_SPACING)))
    P = relocate(P, sizes, grad, f, spacing=REFINE_SPACING)
    if EXTEND_SHARE > 0:
        P, sizes = split_at_bends(P, sizes, f)
    return P, sizes


def _merged(placed, f: int, cover: Cover, grad: FineGradient, eps: float, cover_px: float) -> list[np.ndarray]:
    """The placed curves of one coarse scale prolonged at their ends, and of them the runs no finer scale
    found (added to ``cover``), points ≈ 1 px apart."""
    P, sizes = placed
    if EXTEND_SHARE > 0:
        P, sizes = extend_ends(P, sizes, grad, f, EXTEND_SHARE * eps, cover=cover,
                               within=max(cover_px, COVER_PER_FACTOR * f))
    if REFINE_SPACING != COVER_SPACING:
        P, sizes = resample_many(split_curves(P, sizes), COVER_SPACING)
    kept = merge_coarse_curves(P, sizes, cover, min_run_px=max(MIN_RUN_PX, RUN_PER_FACTOR * f),
                               within=max(cover_px, COVER_PER_FACTOR * f))
    # out at the detector's own density (points ≈ 1 px apart), not the coverage test's 0.5 px
    return split_curves(*resample_many(kept, 1.0))


class _Beside:
    """Work that needs nothing of the fine scale's detection, run beside it on a second core.

    When the engine has two threads (:func:`..parallel.default_threads`) and this is not already one
    of its worker threads, ``job`` starts at once on a thread of its own (its progress callback only
    says whether the caller stopped); otherwise it runs when :meth:`result` is asked for, with the
    caller's progress, as a plain loop would. Either way it computes the same.

    Parameters
    ----------
    job : callable or None
        ``job(progress) -> result``; None: nothing to do.
    """

    def __init__(self, job):
        self.job = job
        self.stop = threading.Event()
        self.executor = None
        self.future = None
        if job is not None and default_threads() > 1 and not on_worker_thread():
            self.executor = worker_pool(1, "matmorpher-scales")
            self.future = self.executor.submit(job, self._still_wanted)

    def _still_wanted(self, fraction, message=""):
        return not self.stop.is_set()  # False (a cancel) once the caller stopped: its cancel, or an error

    def result(self, progress):
        """The job's result (waits for its thread; without one, runs it with ``progress``)."""
        if self.future is None:
            return self.job(progress)
        return self.future.result()

    def close(self) -> None:
        """Stop the thread's work (if the caller stopped early) and wait for it to end."""
        if self.executor is not None:
            self.stop.set()
            self.executor.shutdown(wait=True)
            self.executor = None
