# SPDX-License-Identifier: GPL-3.0-or-later
"""Entry points of the smooth contour detector: the stages in order (edges §2.1–2.3, chains §2.4–2.6,
fits §2.8, validation §2.8–2.11, §2.12's maximal runs), the compiled/NumPy choice with its fallback,
and the wrap-around padding.

The compiled kernels are used for a whole detection or not at all: each stage runs its twin through
``jit.call``, and a :class:`..jit.KernelFailure` in any of them makes :func:`detect_smooth_contours_ex`
call ``jit.fall_back`` and run the detection again on the NumPy path (the stats are reset, so they
describe one run).
"""

from __future__ import annotations

import logging
import time

import numpy as np

from ... import jit
from .base import SmoothContourResult, SmoothContourStats, check_progress, stage_clock
from .chaining import chain_edge_points
from .constants import WRAP_MARGIN
from .edges import edge_points, kernels_loaded
from .fits import longest_fits
from .nfa import minimal_length
from .regions import RegionTester
from .walk import validate_chains

__all__ = ["detect_smooth_contours", "detect_smooth_contours_ex"]

log = logging.getLogger(__package__)  # the package's logger: matmorpher...contours.smooth


def _detect(image: np.ndarray, q: float, xy_size: float, l_min: int, stats: SmoothContourStats, progress=None,
            use_jit: bool = True):
    """The stages on one (padded) image; returns the curves (list of (n, 2) float64, x = column, y = row).

    ``xy_size`` is the X·Y of the number of tests (already scaled for ε); ``use_jit`` False forces NumPy.
    """
    t0 = stage_clock()
    Yn, Xn = image.shape
    stats.image_size = (Xn, Yn)
    compiled = use_jit and jit.available()
    stats.compiled = compiled
    if compiled and not kernels_loaded():
        check_progress(progress, 0.02, "contours: loading the compiled kernels (the first run compiles them, ~20 s)")
    D, px, py, ix, iy, gx, gy = edge_points(image, compiled)
    stats.edge_points = int(px.size)
    t1 = stage_clock()
    check_progress(progress, 0.1, "contours: chaining edge points")
    seq, sizes = chain_edge_points(image.shape, px, py, ix, iy, gx, gy, l_min + 1, stats, compiled)
    t2 = stage_clock()
    stats.chains_long = int(sizes.size)
    if sizes.size == 0:
        stats.stage_s.update({"edges": t1 - t0, "chains": t2 - t1, "validation": 0.0})
        return []
    X = px[seq]
    Y = py[seq]
    starts = np.cumsum(sizes) - sizes
    ends = np.repeat(starts + sizes - 1, sizes)
    check_progress(progress, 0.25, "contours: fitting smooth pieces")
    K = longest_fits(X, Y, starts, sizes, ends, l_min, compiled)
    t3 = stage_clock()
    check_progress(progress, 0.35, "contours: validating pieces")
    tester = RegionTester(D, X, Y, q, xy_size, stats, compiled)
    val = validate_chains(tester, X, Y, K, starts, sizes, l_min, stats, progress, compiled)
    t4 = stage_clock()

    # §2.12: maximal runs of validated points, never across chains
    first = np.zeros(X.size, bool)
    first[starts] = True
    last = np.zeros(X.size, bool)
    last[starts + sizes - 1] = True
    run_a = np.nonzero(val & (first | ~np.roll(val, 1)))[0]
    run_b = np.nonzero(val & (last | ~np.roll(val, -1)))[0] + 1
    xy = np.stack([X, Y], axis=1)
    curves = [xy[a:b].copy() for a, b in zip(run_a.tolist(), run_b.tolist())]
    stats.stage_s.update({"edges": t1 - t0, "chains": t2 - t1, "fits": t3 - t2, "validation": t4 - t3})
    return curves


def _border_crossing(inside, outside, Xn: int, Yn: int) -> np.ndarray:
    """The point where the segment from ``inside`` (in the tile [−0.5, X − 0.5) × [−0.5, Y − 0.5)) to
    ``outside`` leaves the tile, nudged inside it."""
    p = np.asarray(inside, np.float64)
    d = np.asarray(outside, np.float64) - p
    t = 1.0
    for k, hi in ((0, Xn - 0.5), (1, Yn - 0.5)):
        if d[k] > 0:
            t = min(t, (hi - p[k]) / d[k])
        elif d[k] < 0:
            t = min(t, (-0.5 - p[k]) / d[k])
    q = p + max(0.0, t) * d
    return np.array([np.clip(q[0], -0.5, np.nextafter(Xn - 0.5, -1.0)),
                     np.clip(q[1], -0.5, np.nextafter(Yn - 0.5, -1.0))])


def detect_smooth_contours_ex(image, *, Q: float = 2.0, wrap: bool = False, progress=None,
                              compiled: bool = True, eps: float = 1.0, seam_points: bool = False
                              ) -> SmoothContourResult:
    """Like :func:`detect_smooth_contours`, returning diagnostics too.

    Parameters
    ----------
    image, Q, wrap
        As for :func:`detect_smooth_contours`.
    progress : callable ``(fraction, message) -> bool | None``, optional
        Called between stages and batches; returning False raises
        :class:`~.errors.Cancelled`.
    compiled : bool
        False forces the NumPy path even where the compiled kernels are available
        (both give the same curves; ``stats.compiled`` tells which ran).
    eps : float
        The NFA threshold ε (accept a piece if NFA < ε; the method's ε = 1). The
        expected number of false pieces on noise is ≤ ε, so several detections that
        share a budget of 1 (the scales of :mod:`..multiscale`) each run with a
        part of it.
    seam_points : bool
        With ``wrap``: a curve cut at the tile's border also gets the point where it
        crosses the border (interpolated between its last point inside and its first
        outside). Without it the two pieces of a curve through the seam stop up to one
        point spacing short of it on each side: on a coarse scale's image that is up to
        f fine pixels of edge lost at each seam (:mod:`..multiscale` asks for it
        on its coarse scales).

    Returns
    -------
    SmoothContourResult
        ``curves`` as :func:`detect_smooth_contours` returns them, and ``stats``
        (:class:`SmoothContourStats`: counts per stage, CPU time per stage, wall time).

    Raises
    ------
    ValueError
        ``image`` not 2-D or not finite, ``Q`` < 0, ``eps`` outside (0, 1].
    Cancelled
        When ``progress`` returns False.
    """
    t0 = time.perf_counter()
    img = np.asarray(image, dtype=np.float64)
    if img.ndim != 2:
        raise ValueError(f"image must be 2-D (H, W), got shape {img.shape}")
    if not np.all(np.isfinite(img)):
        raise ValueError("image holds NaN or Inf values")
    if Q < 0:
        raise ValueError(f"Q must be >= 0, got {Q}")
    if not 0.0 < eps <= 1.0:
        raise ValueError(f"eps must be in (0, 1], got {eps}")
    Yn, Xn = img.shape
    stats = SmoothContourStats()
    l_min = minimal_length(Xn, Yn)
    stats.l_min = l_min
    xy_size = float(Xn) * float(Yn)
    # NFA = NT·p < ε  ⟺  (NT/ε)·p < 1, and NT grows as xy_size^1.5: testing against ε is testing
    # with xy_size·ε^(-2/3) (the only use of xy_size below is NT), so the kernels keep their threshold.
    xy_tests = xy_size * eps ** (-2.0 / 3.0)
    if Xn < 5 or Yn < 5:
        stats.time_s = time.perf_counter() - t0
        return SmoothContourResult([], stats)

    def run(source):
        try:
            return _detect(source, Q, xy_tests, l_min, stats, progress, compiled)
        except jit.KernelFailure as exc:
            # a broken Numba install (or a compiler bug) must not stop the detection: same curves, slower
            jit.fall_back(log, "smooth contours", exc)
            fresh = SmoothContourStats(l_min=stats.l_min)
            stats.__dict__.update(fresh.__dict__)
            return _detect(source, Q, xy_tests, l_min, stats, progress, False)

    if not wrap:
        curves = run(img)
    else:
        M = WRAP_MARGIN
        padded = np.pad(img, M, mode="wrap")
        raw = run(padded)
        curves = []
        for c in raw:
            x = c[:, 0] - M
            y = c[:, 1] - M
            inside = (x >= -0.5) & (x < Xn - 0.5) & (y >= -0.5) & (y < Yn - 0.5)
            if not inside.any():
                continue
            edges = np.diff(np.concatenate([[0], inside.astype(np.int8), [0]]))
            for a, b in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]):
                if b - a >= 2:
                    piece = np.stack([x[a:b], y[a:b]], axis=1)
                    if seam_points:
                        head = _border_crossing(piece[0], (x[a - 1], y[a - 1]), Xn, Yn) if a > 0 else None
                        tail = _border_crossing(piece[-1], (x[b], y[b]), Xn, Yn) if b < x.size else None
                        piece = np.concatenate([p for p in ([head] if head is not None else [], piece,
                                                            [tail] if tail is not None else []) if len(p)])
                    curves.append(piece)
    stats.curves = len(curves)
    stats.points = int(sum(c.shape[0] for c in curves))
    stats.time_s = time.perf_counter() - t0
    log.debug("smooth contours: %s", stats)
    return SmoothContourResult(curves, stats)


def detect_smooth_contours(image, *, Q: float = 2.0, wrap: bool = False) -> list[np.ndarray]:
    """Detect smooth contours in a grey-level image (IPOL 2016 method, docs/design/smooth_contours.md).

    Parameters
    ----------
    image : (H, W) array
        Grey levels, e.g. 0–255 for an 8-bit image.
    Q : float
        Quantisation step of the pixel values (2 by default; 1 for clean 8-bit images,
        the real step for float images, 0 for none).
    wrap : bool
        The image is tileable: filter with wrap-around borders (periodic padding by
        ``WRAP_MARGIN`` pixels), so the borders give no false contours; curves are cut
        where they leave the image and every point lies in [−½, W−½) × [−½, H−½).

    Returns
    -------
    list of (n, 2) float64 arrays
        Ordered sub-pixel points (x = column, y = row, pixel centres at integers). A
        closed curve repeats its first point last. The brighter side is on the right
        when walking along a curve with y pointing down.
    """
    return detect_smooth_contours_ex(image, Q=Q, wrap=wrap).curves
