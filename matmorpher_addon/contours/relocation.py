# SPDX-License-Identifier: GPL-3.0-or-later
"""Relocating coarse-scale curves on the full-size image: each point moved along the curve's normal
to the maximum of the fine image's derivative across it (matched filter along the curve, weighted
local quadratic fits). Uses no bpy. The method and its measured settings:
``docs/design/smooth_contours.md`` §6.3."""

from __future__ import annotations

import logging

import numpy as np

from .. import jit
from . import relocation_jit
from .coverage import COVER_SPACING
from .curve_arrays import chord_tangents, curve_spans, segment_mean, segment_quadratic
from .sampling import bilinear

__all__ = ["GAUSSIAN_TRUNCATE", "REACH_PER_FACTOR", "REFINE_SPACING", "REFINE_PASSES", "MATCH_HALF", "FIT_HALF",
           "LONG_FIT_HALF", "LONG_FIT_AGREE_PX", "FINAL_SIGMA", "FineGradient", "gaussian_smoothed", "refine_on_fine",
           "relocate"]

REACH_PER_FACTOR = 1.5
"""Search half-width of the first relocation pass, in units of f px (pass p: divided by 1 + p)."""
REFINE_SPACING = 1.0
"""Spacing (fine px) of the points relocated on the fine image."""
REFINE_PASSES = 2
"""Relocation passes of a 1/4 (and coarser) curve: the first catches the edge (σ = f/2, 1/2 px steps), the
second places it (σ = ``FINAL_SIGMA``, 1/4 px steps, half the reach). A 1/2 curve gets one pass."""
MATCH_HALF = 4.0
"""Half-length, in units of f px, of the matched filter along the curve (profiles averaged over ±4f px)."""
FIT_HALF = 8.0
"""Half-length, in units of f px, of the local quadratic fit that smooths the relocated positions."""
LONG_FIT_HALF = 16.0
"""Half-length, in units of f px, of the longer fit the last pass uses where it agrees with the
``FIT_HALF`` one within ``LONG_FIT_AGREE_PX``."""
LONG_FIT_AGREE_PX = 0.75
"""Largest distance (fine px) between the two fits at which the longer one is used."""
FINAL_SIGMA = 1.0
"""σ (fine px) of the smoothing of the last relocation pass (the first uses f/2)."""
GAUSSIAN_TRUNCATE = 3.0
"""The smoothing Gaussians are cut at this many σ."""

log = logging.getLogger(__name__)


class FineGradient:
    """The fine image (its 3 × 3 median) smoothed by Gaussians, each σ computed once, for relocating coarse curves.

    Parameters
    ----------
    img : (H, W) float64 ndarray
        The detection image (factor 1), 0–255.
    wrap : bool
        Periodic borders (tileable maps); else mirrored.
    median : (H, W) float64 ndarray, optional
        Its 3 × 3 median (``scale_pyramid.scale_images`` returns it), used instead of ``img``.

    Attributes
    ----------
    cache : dict
        σ → the smoothed image; :func:`.extension.extend_ends` also keeps its null laws here.
    """

    def __init__(self, img: np.ndarray, wrap: bool, median: np.ndarray | None = None):
        self.img = img if median is None else median
        self.wrap = wrap
        self.cache: dict[float, np.ndarray] = {}

    def smoothed(self, sigma: float) -> np.ndarray:
        """The image smoothed at ``sigma`` px (Gaussian truncated at 3σ): (H, W) float64."""
        if sigma not in self.cache:
            self.cache[sigma] = gaussian_smoothed(self.img, sigma, self.wrap)
        return self.cache[sigma]


def gaussian_smoothed(img: np.ndarray, sigma: float, wrap: bool) -> np.ndarray:
    """``img`` smoothed by a Gaussian of ``sigma`` px truncated at 3σ (the relocation only needs the maximum's
    place), borders periodic or mirrored: the values of ``scipy.ndimage.gaussian_filter(img, sigma,
    truncate=3, mode="wrap" | "mirror")``, which the compiled twin computes about four times faster.

    Parameters
    ----------
    img : (H, W) float64 ndarray
    sigma : float
        Pixels, > 0.
    wrap : bool
        Periodic borders; else mirrored.

    Returns
    -------
    (H, W) float64 ndarray
    """
    if jit.available():
        radius = int(GAUSSIAN_TRUNCATE * sigma + 0.5)  # SciPy's own radius and weights
        x = np.arange(-radius, radius + 1, dtype=np.float64)
        weights = np.exp(-0.5 / (sigma * sigma) * x * x)
        try:
            return jit.call(relocation_jit.separable_filter, np.ascontiguousarray(img, np.float64),
                            weights / weights.sum(), bool(wrap))
        except jit.KernelFailure as exc:
            jit.fall_back(log, "Gaussian smoothing", exc)
    from scipy import ndimage

    return ndimage.gaussian_filter(np.asarray(img, np.float64), sigma, mode="wrap" if wrap else "mirror",
                                   truncate=GAUSSIAN_TRUNCATE)


def refine_on_fine(P: np.ndarray, sizes: np.ndarray, grad: "FineGradient", f: int, *, step: float = 0.25,
                   reach: float | None = None, spacing: float = COVER_SPACING, sigma: float | None = None,
                   match_half: float = MATCH_HALF, fit_half: float = FIT_HALF,
                   long_half: float | None = None, weighted: bool = True) -> np.ndarray:
    """Move the points of mapped coarse curves across them to the fine image's edge (one pass).

    Each point is moved along the curve's right-hand normal (towards its bright side), within
    ±``reach`` px, to the maximum of the derivative across the curve of the fine image smoothed
    at ``sigma``; the derivative profiles are first averaged along the curve over ±``match_half``·f px
    (a matched filter), and the positions then smoothed by a local quadratic fit over
    ±``fit_half``·f px, weighted by each maximum's height squared (a maximum at the end of the
    search has no weight). Why and how these were chosen: ``docs/design/smooth_contours.md`` §6.3.

    Parameters
    ----------
    P : (M, 2) ndarray
        The curves' points in fine pixels, concatenated, ``spacing`` px apart.
    sizes : (C,) int ndarray
        Points per curve.
    grad : FineGradient
        The fine image and its smoothed versions.
    f : int
        The coarse scale's factor.
    step : float
        Search step, fine px.
    reach : float, optional
        Search half-width, fine px (default f).
    spacing : float
        The curves' resampling, fine px.
    sigma : float, optional
        Smoothing of the fine image, fine px (default f/2).
    match_half, fit_half : float
        Half-lengths of the matched filter and of the fit, in units of f px.
    long_half : float, optional
        Also fit over ±``long_half``·f px and keep that fit where it agrees with the short one within
        ``LONG_FIT_AGREE_PX``.
    weighted : bool
        Weight the local fits by the located maxima's squared heights (False: all points alike).

    Returns
    -------
    (M, 2) float64 ndarray
        The moved points, same layout.
    """
    P = np.asarray(P, np.float64)
    if P.shape[0] == 0:
        return P.copy()
    starts, ends = curve_spans(sizes)
    T = chord_tangents(P, starts, ends)
    T /= np.maximum(np.hypot(T[:, 0], T[:, 1]), 1e-12)[:, None]
    nx, ny = -T[:, 1], T[:, 0]  # right-hand normal (y down): towards the brighter side
    reach = float(f) if reach is None else float(reach)
    G = grad.smoothed(0.5 * f if sigma is None else float(sigma))
    offs = np.arange(-reach - step, reach + step + 1e-9, step)
    X = P[:, 0, None] + offs[None, :] * nx[:, None]
    Y = P[:, 1, None] + offs[None, :] * ny[:, None]
    v = bilinear(G, Y, X, grad.wrap)
    d = 0.5 * (v[:, 2:] - v[:, :-2]) / step  # derivative along the normal (one field sampled, not two)
    offs = offs[1:-1]
    # matched filter along the edge: the derivative profiles of the neighbours within ±2f px are averaged
    # before the maximum is taken (grain blobs a few px across move single profiles, not their mean)
    d = segment_mean(d, starts, ends, int(round(match_half * f / spacing)))
    k = np.argmax(d, axis=1)
    inner = (k > 0) & (k < offs.size - 1)
    kk = np.clip(k, 1, offs.size - 2)
    i = np.arange(P.shape[0])
    a, b, c = d[i, kk - 1], d[i, kk], d[i, kk + 1]
    den = a - 2 * b + c
    delta = np.where(inner & (den < 0), 0.5 * (a - c) / np.where(den < 0, den, -1.0), 0.0)
    shift = np.where(inner, offs[kk] + np.clip(delta, -0.5, 0.5) * step, 0.0)
    Q = P + shift[:, None] * np.stack([nx, ny], 1)
    # the fits weight each located maximum by its height squared: a step edge of contrast C under noise is
    # located with a variance ∝ 1/C² (the peak's curvature scales with C), so this is the inverse-variance
    # weighting; where a grain blob eats into the border, the (matched-filtered) peak drops and that stretch
    # leans on its neighbours. A maximum at the end of the search (no edge within reach) gets no weight.
    wts = np.where(inner, np.maximum(d[i, kk], 0.0), 0.0) ** 2 if weighted else None
    if wts is not None:
        wts /= max(float(wts.mean()), 1e-300)  # scale-free (the sums of powers of j stay of order 1·n)
    short = segment_quadratic(Q, starts, ends, int(round(fit_half * f / spacing)), wts)
    if not long_half:
        return short
    long = segment_quadratic(Q, starts, ends, int(round(long_half * f / spacing)), wts)
    agree = np.hypot(long[:, 0] - short[:, 0], long[:, 1] - short[:, 1]) <= LONG_FIT_AGREE_PX
    return np.where(agree[:, None], long, short)


def relocate(P: np.ndarray, sizes: np.ndarray, grad: "FineGradient", f: int, *, spacing: float = REFINE_SPACING,
             movable: np.ndarray | None = None) -> np.ndarray:
    """Place mapped coarse curves of scale f on the fine image's edge: ``REFINE_PASSES`` passes of
    :func:`refine_on_fine` at f ≥ 4 (one at f = 2). Later passes start near the edge, so they reach less and
    smooth finer: the first only has to catch the edge (σ f/2, 1/2 px steps); the last places it (σ
    ``FINAL_SIGMA``, 1/4 px steps, the long fit where it agrees).

    Parameters
    ----------
    P : (M, 2) ndarray
        The curves' points in fine pixels, concatenated, ``spacing`` px apart.
    sizes : (C,) int ndarray
        Points per curve.
    grad : FineGradient
        The fine image and its smoothed versions.
    f : int
        The coarse scale's factor.
    spacing : float
        The curves' resampling, fine px.
    movable : (M,) bool ndarray, optional
        Only these points move (the others, placed already, stay as they are in every pass).

    Returns
    -------
    (M, 2) float64 ndarray
        The placed points, same layout.
    """
    passes = REFINE_PASSES if f > 2 else 1
    out = np.asarray(P, np.float64)
    for p in range(passes):
        moved = refine_on_fine(out, sizes, grad, f, reach=REACH_PER_FACTOR * f / (1 + p), spacing=spacing,
                               sigma=None if p == 0 else min(FINAL_SIGMA, 0.5 * f),
                               step=0.5 if p < passes - 1 else 0.25,
                               long_half=LONG_FIT_HALF if p == passes - 1 else None)
        out = moved if movable is None else np.where(movable[:, None], moved, out)
    return out
