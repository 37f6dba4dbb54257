# SPDX-License-Identifier: GPL-3.0-or-later
"""Multi-scale smooth contour detection: the a-contrario detector on an image and on coarser versions of it.
Uses no bpy.

Why. The detector of :mod:`.smooth_contours` works at one fixed scale: its
Gaussian (σ ≈ 1 px), its 5×5 chaining window and its lateral regions (≤ 2√2 px)
are a few pixels wide. On a noisy scanned texture (asphalt, rock) an edge that a
person sees at once is softer than that and its pixels are dominated by grain:
the edge points of the non-maximum suppression break into chains shorter than
L_min, and nothing is validated (issue 13: 0 points on a road's four painted
lines at 1K, 11 curves at 512 px). Averaging f × f pixels divides white grain by
f and makes a soft edge f times sharper, so the same detector finds those edges
on the image downsampled by 2 or 4.

What. The detector runs on the image (factor 1) and on its area averages by 2
and 4 (``SCALES``; a scale is skipped when its short side would be under
``MIN_SIDE`` pixels). Each scale is an a-contrario detection of its own, with
its own number of tests (the coarse image's size in NT, its own L_min), so the
method keeps its single parameter Q and no threshold is added. Multiple testing
across scales: the expected number of false pieces of one detection is ≤ its ε,
so the scales share the method's budget ε = 1 (by the union bound, pure noise
still gives ≤ 1 false piece on average over all scales together): factor 1 keeps
``FINE_SHARE`` = 0.9 of it (so today's single-scale detection loses only the
pieces with 0.9 ≤ NFA < 1: with ε = 1/2 the shared metal_plates_006 albedo lost
6 % of its points) and the coarser scales share the other 0.1 equally. Their
threshold is still lower than factor 1's: NT grows as (XY)^1.5, 64 times smaller
at 1/4 than at full size.

The coarse images are edge-preserving averages (``scale_images``): the fine image
goes through a 3 × 3 median before the 2 × 2 average (scale 1/2), and the 1/2
image through two 3 × 3 median passes (about a 5 × 5 median's footprint) before the
next 2 × 2 average (scale 1/4). Why: real grain has a heavy tail (stones, pores)
and is correlated over a few pixels, so a plain f × f average lowers it far less
than f times (σ 20 → 13.5 at 1/4) and the terraces under grain σ 20 (step 60) were
found at 0.39 recall; with the medians, 0.94. The a-contrario test then runs on
these images, and its ≤ ε bound assumes independent pixels under the noise model:
a median taken *before* each average keeps neighbouring coarse pixels almost
independent (its window reaches one or two pixels into the next block, against 6
of 9 shared inputs for a 3 × 3 median taken on the coarse image, which gave 1.0 and
0.5 false curves per 512² grain image at ε = 1 for scales 1/2 and 1/4). Measured on
pure noise (``test_pure_noise…`` and the benchmark): 0 false curves on 20 512²
images (grain rounded, Q = 1; white, Q = 0) with each coarse scale at ε = 1, twenty
times its share.

The quantisation step follows the contour module's rule for downsampling
(averaging f × f texels turns one staircase step into f finer ones): a scale f
runs with ``Q · max(1, step/f)`` where the factor-1 image runs with
``Q · max(1, step)``.

Coarse curves are mapped back to the full-resolution pixel grid, relocated on the
full-size image (:func:`refine_on_fine`), cut where they bend tighter than their
scale resolves (:func:`split_at_bends`: a corner comes out of scale f as a round bend
of radius 2–2.5f) and prolonged at their ends as far as the full-size image carries
the edge (:func:`extend_ends`: each prolongation an a-contrario test of its own, with
half of the scale's ε; the coarse scale stops its curves 2–3f px before corners and
junctions). Tileable maps: a coarse curve through the seam keeps its crossing of the
tile border (``seam_points``). Mapping back: a coarse pixel centre x_c covers fine
pixels f·x_c … f·x_c + f − 1, so x = f·x_c + (f − 1)/2. The curves are then
resampled every ``COVER_SPACING`` px and merged from fine to coarse: a point of a
coarse curve that lies within ``cover_px`` (1 px) of a point already kept (from a
finer scale) is dropped, and what remains
of the curve is kept as its runs of at least ``MIN_RUN_PX`` px. So an edge found
at several scales comes out once, at the finest scale that found it, and the
factor-1 detection is never changed by the coarser ones.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from .. import jit as _jit
from ..progress import Progress, check, sub_range
from .smooth import detect_smooth_contours_ex

log = logging.getLogger(__name__)

__all__ = ["SCALES", "MIN_SIDE", "ScaleReport", "MultiscaleResult", "multiscale_contours", "coarse_image",
           "scale_images", "to_fine_grid", "merge_coarse_curves", "refine_on_fine", "resample_many"]

SCALES = (1, 2, 4)
"""Downsampling factors of the scales, finest first."""
MIN_SIDE = 48
"""A coarse scale runs only if its image keeps at least this many pixels on its short side."""
COVER_SPACING = 0.5
"""Spacing (fine px) at which coarse curves are resampled for the coverage test."""
MIN_RUN_PX = 6.0
"""Shortest piece (fine px) of a partly covered coarse curve that is kept."""
RUN_PER_FACTOR = 4.0
"""...and at scale f at least ``RUN_PER_FACTOR · f`` px: the short remnants of coarse curves that finer ones
cover are where a coarse curve rounds a junction (painted lines crossing: at grain σ 20 the 1/4 remnants
were 0.04 precise within 1 px); dropping them raises that test's precision from 0.95 to 0.98."""
COVER_PER_FACTOR = 0.5
REACH_PER_FACTOR = 1.5
MEDIAN_PASSES = {2: 1, 4: 2}
"""3 × 3 median passes applied before the 2 × 2 average that makes scale f from scale f/2 (two passes: about a
5 × 5 median's footprint at a fraction of its cost; see the module text)."""
FINE_SHARE = 0.9
"""Share of the NFA budget ε = 1 that the factor-1 detection keeps (the coarser scales share the rest)."""
REFINE_SPACING = 1.0
"""Spacing (fine px) of the points relocated on the fine image."""
REFINE_PASSES = 2
"""Relocations of a 1/4 (and coarser) curve on the fine image: the first catches the edge (σ = f/2, 1/2 px
steps), the second places it (σ = ``FINAL_SIGMA``, 1/4 px steps, half the reach). A 1/2 curve is relocated
once, at σ = 1 px: its second pass changed no figure."""
MATCH_HALF = 4.0
"""Half-length, in units of f px, of the matched filter along the curve (profiles averaged over ±4f px)."""
FIT_HALF = 8.0
"""Half-length, in units of f px, of the local quadratic fit that smooths the relocated positions."""
PRE_COVER = {2: 2.0}
"""Before relocating the curves of scale f, their points within ``PRE_COVER[f]`` px of finer ones are taken as
duplicates, and only the other runs (with ``PRE_MARGIN``·f px of context on each side, for the filters along
the curve) are relocated. At 1/2 a curve maps within 2 px of the edge it retraces (a 2-px groove's wall) and a
coarse scale cannot separate edges closer than that: on metal_plates_006/height every 1/2 curve was such a
duplicate, and skipping their relocation saves 0.13 s of 0.9 (a sixth of the whole). Not at 1/4: there it cost
precision under heavy grain (painted lines σ 50: 0.91 → 0.90) for little time."""
PRE_MARGIN = 2.0
LONG_FIT_HALF = 16.0
"""...and of the longer fit the last pass uses wherever the curve is that smooth: where the two fits agree
within ``LONG_FIT_AGREE_PX`` (on straight or gently curved stretches; not at ends, junctions, tight bends)."""
LONG_FIT_AGREE_PX = 0.75
"""About the relocation's own error on heavy grain (0.7 px RMS under σ 50): where the fits differ by more, the
long window is bending the curve, not averaging noise. Painted lines under σ 50: precision within 1 px
0.89 → 0.91, σ 35 0.94 → 0.95; nothing lost elsewhere."""
FINAL_SIGMA = 1.0
"""σ (fine px) of the smoothing of the last relocation pass (the first uses f/2 to catch the edge)."""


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


@dataclass
class MultiscaleResult:
    curves: list[np.ndarray]
    """(n, 2) polylines (x = column, y = row) on the pixel grid of the input image, finest scale first
    (coarse curves resampled 1 px apart, like the detector's points)."""
    scale_of_curve: list[int]
    """downsampling factor that found each curve."""
    scales: list[ScaleReport] = field(default_factory=list)
    time_s: float = 0.0
    raw_points: int = 0
    """points output by the detector at all scales, before the merge."""


def coarse_image(img: np.ndarray, factor: int, *, wrap: bool = True) -> np.ndarray:
    """Area average of ``img`` by ``factor`` (exact f × f blocks when the sides divide, else anti-aliased).

    Parameters
    ----------
    img : (H, W) ndarray
    factor : int
        1 returns ``img`` itself.
    wrap : bool
        Tileable image (periodic filter in the anti-aliased case).

    Returns
    -------
    (H / f, W / f) float64 ndarray
    """
    if factor == 1:
        return img
    h, w = img.shape
    if h % factor == 0 and w % factor == 0:
        return img.reshape(h // factor, factor, w // factor, factor).mean(axis=(1, 3), dtype=np.float64)
    from skimage.transform import resize

    return resize(np.asarray(img, np.float64), (max(1, round(h / factor)), max(1, round(w / factor))), order=1,
                  mode="wrap" if wrap else "edge", anti_aliasing=True, preserve_range=True)


def to_fine_grid(curve: np.ndarray, fine_shape, coarse_shape) -> np.ndarray:
    """A coarse-scale curve in the pixel coordinates of the fine image (pixel centres at integers).

    Parameters
    ----------
    curve : (n, 2) ndarray
        (x, y) in the coarse image's pixels.
    fine_shape, coarse_shape : (int, int)
        (H, W) of the two images.

    Returns
    -------
    (n, 2) float64 ndarray
    """
    sy = fine_shape[0] / coarse_shape[0]
    sx = fine_shape[1] / coarse_shape[1]
    out = np.empty_like(curve, dtype=np.float64)
    out[:, 0] = (curve[:, 0] + 0.5) * sx - 0.5
    out[:, 1] = (curve[:, 1] + 0.5) * sy - 0.5
    return out


class _FineGradient:
    """The fine image after its 3 × 3 median and a Gaussian of σ px, for relocating coarse curves.

    The median (the one scale 1/2 is made from, computed once) removes the grain's heavy tail
    without moving a straight edge; on the painted lines under grain σ 50 it raises the
    relocation's precision within 1 px from 0.87 to 0.88, and it costs nothing more."""

    def __init__(self, img: np.ndarray, wrap: bool, median: np.ndarray | None = None):
        self.img = img if median is None else median
        self.wrap = wrap
        self.cache: dict[float, np.ndarray] = {}

    def smoothed(self, sigma: float) -> np.ndarray:
        if sigma not in self.cache:
            from scipy import ndimage

            # truncated at 3σ: the relocation only needs the maximum's place
            self.cache[sigma] = ndimage.gaussian_filter(self.img, sigma, mode="wrap" if self.wrap else "mirror",
                                                        truncate=3.0)
        return self.cache[sigma]


def _curve_spans(sizes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For concatenated curves of ``sizes`` points: each point's curve's first index and one past its last."""
    starts = np.repeat(np.cumsum(sizes) - sizes, sizes)
    return starts, starts + np.repeat(sizes, sizes)


def _chord_tangents(P: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Tangents (not normalised) by central differences inside each curve, one-sided at its ends."""
    i = np.arange(P.shape[0])
    return P[np.minimum(i + 1, ends - 1)] - P[np.maximum(i - 1, starts)]


def _run_bounds(mask: np.ndarray, sizes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First index and one past the last of each run of ``mask``-ed points, runs cut at the curves' ends."""
    first = np.zeros(mask.shape[0], bool)
    first[np.cumsum(sizes) - sizes] = True
    last = np.zeros(mask.shape[0], bool)
    last[np.cumsum(sizes) - 1] = True
    return (np.nonzero(mask & (first | ~np.roll(mask, 1)))[0],
            np.nonzero(mask & (last | ~np.roll(mask, -1)))[0] + 1)


def _runs_of(P: np.ndarray, sizes: np.ndarray, mask: np.ndarray, min_len: float,
             spacing: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The runs of ``mask``-ed points within each curve (a run never spans two curves) whose
    ``points × spacing`` is at least ``min_len``, as concatenated curves ``(P, sizes)``."""
    a, b = _run_bounds(mask, sizes)
    keep = (b - a) * spacing >= min_len
    a, b = a[keep], b[keep]
    if a.size == 0:
        return np.zeros((0, 2)), np.zeros(0, np.int64)
    idx = np.concatenate([np.arange(x, y) for x, y in zip(a.tolist(), b.tolist())])
    return P[idx], (b - a).astype(np.int64)


def refine_on_fine(P: np.ndarray, sizes: np.ndarray, grad: "_FineGradient", f: int, *, step: float = 0.25,
                   reach: float | None = None, spacing: float = COVER_SPACING, sigma: float | None = None,
                   match_half: float = MATCH_HALF, fit_half: float = FIT_HALF,
                   long_half: float | None = None, weighted: bool = True) -> np.ndarray:
    """Move the points of mapped coarse curves across them to the fine image's edge.

    ``P`` holds the curves one after the other (``sizes`` points each), resampled every
    ``spacing`` px; the result has the same layout.

    Why: a coarse scale's sub-pixel position is good to a fraction of a *coarse* pixel,
    that is f times worse on the fine grid (≈1–2 px at f = 4 on grain), and a coarse
    curve that retraces a fine one would not be recognised as covered. Each point is
    moved along the curve's normal, within ±``reach`` px (f by default), to the maximum
    of the derivative across the curve of the fine image smoothed at ``sigma`` (f/2 by
    default; the derivative towards the brighter side, the side the detector puts on
    the right), the derivative profiles first averaged along the curve over
    ±``match_half``·f px (a matched filter: grain moves single profiles, not their mean),
    and the positions then smoothed by a local quadratic fit over ±``fit_half``·f px
    (the coarse curve itself wanders by a fraction of a coarse pixel between its
    points, and the located maxima by the grain; a quadratic fit, unlike a moving
    average, keeps arcs in place). Measured on the painted lines under grain σ 50
    (precision within 1 px): ±2f matched filter and ±f box smoothing 0.81; ±4f and a
    ±2f box 0.90 but curved terraces lose; ±4f and the ±8f quadratic fit, with the
    second pass at σ = 1 px, 0.89 with the terraces at 0.97; with ``long_half`` (the
    ±16f fit where it agrees with the ±8f one) 0.91. The fits are weighted (``weighted``)
    by each maximum's height squared, the inverse of its localisation variance; a maximum
    at the end of the search has no weight (the point takes its neighbours' fit; with
    none in its window, it keeps its place). The search steps by
    ``step`` = 1/4 px: with 1/2 px, the flat gradient maxima of the smooth ramps of
    16-bit height maps (facade_005) are missed and no point moves.

    Parameters
    ----------
    P : (M, 2) ndarray
        The curves' points in fine pixels, concatenated.
    sizes : int ndarray
        Points per curve.
    grad : _FineGradient
        The fine image and its smoothed derivatives.
    f : int
        The coarse scale's factor.
    step, reach, spacing : float
        Search step, search half-width (default f) and the curves' resampling, in fine pixels.
    weighted : bool
        Weight the local fits by the located maxima's squared heights (False: all points alike, as before
        issue 13's fourth session).

    Returns
    -------
    (M, 2) float64 ndarray
        The moved points, same layout.
    """
    from scipy import ndimage

    P = np.asarray(P, np.float64)
    if P.shape[0] == 0:
        return P.copy()
    starts, ends = _curve_spans(sizes)
    T = _chord_tangents(P, starts, ends)
    T /= np.maximum(np.hypot(T[:, 0], T[:, 1]), 1e-12)[:, None]
    nx, ny = -T[:, 1], T[:, 0]  # right-hand normal (y down): towards the brighter side
    reach = float(f) if reach is None else float(reach)
    G = grad.smoothed(0.5 * f if sigma is None else float(sigma))
    offs = np.arange(-reach - step, reach + step + 1e-9, step)
    X = P[:, 0, None] + offs[None, :] * nx[:, None]
    Y = P[:, 1, None] + offs[None, :] * ny[:, None]
    mode = "grid-wrap" if grad.wrap else "nearest"
    v = ndimage.map_coordinates(G, np.stack([Y.ravel(), X.ravel()]), order=1, mode=mode).reshape(X.shape)
    d = 0.5 * (v[:, 2:] - v[:, :-2]) / step  # derivative along the normal (one field sampled, not two)
    offs = offs[1:-1]
    # matched filter along the edge: the derivative profiles of the neighbours within ±2f px are averaged
    # before the maximum is taken (grain blobs a few px across move single profiles, not their mean)
    d = _segment_mean(d, starts, ends, int(round(match_half * f / spacing)))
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
    short = _segment_quadratic(Q, starts, ends, int(round(fit_half * f / spacing)), wts)
    if not long_half:
        return short
    long = _segment_quadratic(Q, starts, ends, int(round(long_half * f / spacing)), wts)
    agree = np.hypot(long[:, 0] - short[:, 0], long[:, 1] - short[:, 1]) <= LONG_FIT_AGREE_PX
    return np.where(agree[:, None], long, short)


def relocate(P: np.ndarray, sizes: np.ndarray, grad: "_FineGradient", f: int, *, spacing: float = REFINE_SPACING,
             movable: np.ndarray | None = None) -> np.ndarray:
    """Place mapped coarse curves of scale f on the fine image's edge: ``REFINE_PASSES`` passes of
    :func:`refine_on_fine` at f ≥ 4 (one at f = 2). Later passes start near the edge, so they reach less and
    smooth finer: the first only has to catch the edge (σ f/2, 1/2 px steps); the last places it (σ
    ``FINAL_SIGMA``, 1/4 px steps, the long fit where it agrees).

    Parameters
    ----------
    P, sizes
        The curves, concatenated, ``spacing`` px apart.
    grad : _FineGradient
    f : int
    spacing : float
    movable : bool ndarray, optional
        Only these points move (the others, placed already, stay as they are in every pass).

    Returns
    -------
    (M, 2) float64 ndarray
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


EXTEND_PER_FACTOR = 24.0
"""Longest prolongation (fine px, in units of f) tried beyond each end of a relocated curve of scale f (see
:func:`extend_ends`), counted from the curve's end. A coarse scale stops or rounds its curves 2–3f px before a
corner or a junction, but under heavy grain it also misses 30–60 px of a border leading into a crossing (no
chain of its own validates there), and a longer prolongation is also easier to validate (the evidence grows
with its length faster than the grain's). Painted lines σ 50 (recall / precision within 1 px; measured with
4,096 null paths and two turns each way): 4f 0.870 /
0.917, 8f 0.876 / 0.913, 16f 0.888 / 0.917, 24f 0.893 / 0.916, 32f 0.890 / 0.917; σ 35's precision falls
from 0.961 (4f) to 0.950 (24f), the terraces σ 20 gain recall (0.949 → 0.960). Straight prolongations (no
tracking) had gained nothing past 4f: they leave the border after ~30 px of a chord's direction error."""
EXTEND_BACK_PER_FACTOR = 2.0
"""The prolongation starts this far (fine px, in units of f) inside the curve's end and replaces that end."""
TANGENT_PER_FACTOR = 4.0
"""Length (fine px, in units of f) of the chord before that point which gives the prolongation's direction."""
EXTEND_LENGTH_STEP = 0.5
"""Lengths tried: every this many f px (the scale's own resolution; every 1 px tested 8f times more lengths
and raised N_T accordingly)."""
SIGN_STOP_PER_FACTOR = 2.0
"""A prolongation stops where the derivative across it sums to ≤ 0 over its last this many f px: the footprint
of the scale's own derivative (two coarse pixels). Why not each length step (f/2 px, as before issue 13's fifth
session): under heavy grain a true border has such a step often — on the painted lines under grain σ 50 the
derivative along the exact border sums to ≤ 0 over 3–4 % of its 2-px steps, so half of the 40-px prolongations
into the crossings stopped at a grain blob; over 8 px, 1–2 % (measured on the true borders). The window stays
shorter than what it must stop at (a crossing band's flat paint, 17 px, or past a corner). Painted lines σ 50
(recall / precision, bench seeds): step 0.893 / 0.917, 1f 0.897 / 0.914, 2f 0.904 / 0.910, 3f 0.904 / 0.905."""
EXTEND_SHARE = 0.5
"""Share of each coarse scale's ε that its curves' prolongations use (its detection keeps the rest)."""
EXTEND_NULL_PATHS = 1024
"""Random paths of the fine image, tracked like the prolongations, that give the null law of their statistic
(its median and MAD per length: with 1,024 paths their relative error is ~4 %, a few hundredths of z)."""
TRACK_TURNS = 1
"""At each step of f px a prolongation turns by one of −1, 0, +1 × ``TRACK_SHIFT_PX`` (a lateral move of that
many px over the step), the one whose derivative across sums highest: it follows a border that curves
(radius ≥ ~8f px) or whose first direction was a little off. Two turns each way (±0.5 and ±0.25 px) gave the
same recall (painted lines σ 50: 0.893 against 0.892) for less precision (0.910 against 0.918) at 1.2×
the cost; ±0.25 px alone lost 0.01 recall."""
TRACK_SHIFT_PX = 0.5
"""Random straight paths of the fine image that give the null law of the prolongation statistic."""
BEND_RADIUS_PER_FACTOR = 3.0
"""A relocated curve of scale f is cut where its radius of curvature (between the tangents ±f px away) is
below this many f px: a corner seen through scale f comes out as a bend of radius 2–2.5f (8–10 px measured
at f = 4 on the painted bands' 45° crossings); the grain's wobble of a straight relocated border has radii
of ~90 px, the terraces' level lines mostly over 30 px."""


def split_at_bends(P: np.ndarray, sizes: np.ndarray, f: int, *, spacing: float = REFINE_SPACING
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Cut relocated coarse curves where they bend tighter than their scale can resolve.

    Why. Scale f sees the image through a blur of about f fine px: a corner of the image (two painted bands
    crossing at 45°, a paving stone's corner) comes out as a round bend of radius ~f, which the
    relocation cannot place (the profiles across a tight bend point in all directions) and which is
    off the corner's two sides by up to a few f px (under grain σ 50, 0.5 recall within 20 px of the
    crossings against 0.92 elsewhere). The stretch where the radius of curvature, measured between the
    tangents f px before and after, is below ``BEND_RADIUS_PER_FACTOR`` · f is removed, and the two sides
    become curves of their own whose ends :func:`extend_ends` may prolong into the corner (if the fine
    image carries them there; else they stay as they are). Curves that bend more gently are untouched.

    Parameters
    ----------
    P : (M, 2) ndarray
        Relocated curves, concatenated, ``spacing`` px apart.
    sizes : int ndarray
    f : int
    spacing : float

    Returns
    -------
    (P, sizes)
        The pieces (runs of at least 2 points), same layout.
    """
    sizes = np.asarray(sizes, np.int64)
    if P.shape[0] == 0:
        return P, sizes
    h = max(1, int(round(f / spacing)))
    starts, ends = _curve_spans(sizes)
    T = _chord_tangents(P, starts, ends)
    i = np.arange(P.shape[0])
    ang = np.arctan2(T[:, 1], T[:, 0])
    a, b = np.maximum(i - h, starts), np.minimum(i + h, ends - 1)
    turn = np.abs(np.angle(np.exp(1j * (ang[b] - ang[a]))))
    arc = np.maximum((b - a) * spacing, 1e-9)
    bend = turn * BEND_RADIUS_PER_FACTOR * f > arc  # radius arc / turn below the limit
    if not bend.any():
        return P, sizes
    return _runs_of(P, sizes, ~bend, 2)


def extend_ends(P: np.ndarray, sizes: np.ndarray, grad: "_FineGradient", f: int, eps: float, *,
                spacing: float = REFINE_SPACING, seed: int = 0, cover: "_Cover | None" = None,
                within: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Prolong relocated coarse curves at their ends as far as the fine image carries the edge, each
    prolongation tracked along the edge and validated a contrario.

    Why. A coarse scale sees an edge through a blur of a few f px and a chaining of its own: where two
    painted bands cross, its curves stop or round the corner up to ~2f–3f px before it (under grain σ 50,
    half of the true edges within 20 px of a crossing were missed, 0.47 recall against 0.93 elsewhere).
    The fine image still holds the edge there, and where it ends: each end is prolonged from 2f px inside
    it, first along the chord of the 4f px before, then step by step (f px each), each step turning by
    at most ``TRACK_SHIFT_PX`` towards where the derivative across is highest, up to
    ``EXTEND_PER_FACTOR``·f px past the end; the prolongation is kept up to the length where it is the
    most meaningful, if it is meaningful at all, and placed on the edge in the relocation passes of the curves
    themselves.

    The test. Along a candidate of k samples (``spacing`` px apart) the statistic is the sum S_k of the
    fine image's derivative across the path, towards the side the curve has bright (the 3 × 3 median
    smoothed at σ = ``FINAL_SIGMA``). Its law under the background model "no edge along this path" is
    measured on the image itself: S_k of ``EXTEND_NULL_PATHS`` paths from random places and directions,
    tracked the same way (so the law includes what the tracking's choices add; grain is what they mostly
    see, and an edge they meet only widens the law: conservative). A prolongation of k samples has
    p = P(S ≥ S_k) (a Gaussian tail with the null's median and MAD-based spread for that k) and
    NFA = N_T · p with N_T = (number of ends tried) × (lengths tried),
    and is kept when NFA ≤ ``eps``: so the prolongations of all curves of one scale add at most ``eps``
    false pieces on average, and no threshold is added.

    Parameters
    ----------
    P : (M, 2) ndarray
        The relocated curves, concatenated, points ``spacing`` px apart.
    sizes : int ndarray
        Points per curve.
    grad : _FineGradient
    f : int
        The scale's factor.
    eps : float
        The prolongations' share of the NFA budget.
    spacing : float
    seed : int
        Of the null paths (the result is deterministic).
    cover, within
        What the finer scales kept, and the duplicate distance: a prolongation stops before its first
        point within ``within`` of it (it is for the edges that nothing found; the same edge found finer
        needs none, and a tangent run beside a curved edge found finer must not be taken for a new one).

    Returns
    -------
    (P, sizes)
        The curves with their validated prolongations, same layout.
    """
    from scipy import ndimage
    from scipy.special import log_ndtr

    sizes = np.asarray(sizes, np.int64)
    m = max(3, int(round(TANGENT_PER_FACTOR * f / spacing)))  # samples of the chord giving the tangent
    back = int(round(EXTEND_BACK_PER_FACTOR * f / spacing))  # samples of the end that the test may replace
    K = back + int(math.ceil(EXTEND_PER_FACTOR * f / spacing))
    first, last = np.cumsum(sizes) - sizes, np.cumsum(sizes) - 1
    closed = np.hypot(*(P[first] - P[last]).T) <= 2 * spacing if P.shape[0] else np.zeros(0, bool)
    # a closed curve has no end to prolong
    ok = np.nonzero((sizes >= max(2 * back + 2, back + m + 1)) & ~closed)[0]
    if ok.size == 0 or K < 1:
        return P, sizes
    starts = np.cumsum(sizes) - sizes
    G = grad.smoothed(FINAL_SIGMA)
    H, W = G.shape
    mode = "grid-wrap" if grad.wrap else "nearest"
    # ends: (point, outward direction, bright-side normal); the right-hand normal of the curve's direction
    # is its bright side (the detector's convention, as in refine_on_fine). The prolongation starts ``back``
    # samples inside the curve, along the chord of the ``m`` samples before: the last ~2f px of a coarse
    # curve are where its scale's blur bends it (into a corner's rounding, or off towards a crossing band)
    a, b = starts[ok] + back, starts[ok] + sizes[ok] - 1 - back
    p_end = np.concatenate([P[b], P[a]])
    t = np.concatenate([P[b] - P[b - m], P[a] - P[a + m]])
    t /= np.maximum(np.hypot(t[:, 0], t[:, 1]), 1e-12)[:, None]
    sgn = np.concatenate([np.ones(ok.size), -np.ones(ok.size)])  # a head's outward direction is backwards
    nrm = sgn[:, None] * np.stack([-t[:, 1], t[:, 0]], 1)
    k = np.arange(1, K + 1) * spacing

    c = max(1, int(round(f / spacing)))  # samples per step of the tracker
    steps = int(math.ceil(K / c))
    turns = np.arange(-TRACK_TURNS, TRACK_TURNS + 1) * (TRACK_SHIFT_PX / (c * spacing))

    def track(p0, d, side):
        """Follow the edge from p0 along d, one step of c samples at a time, each step turning by the one of
        ``turns`` whose derivative across (towards the ``side`` · right-hand normal) sums highest. Returns the
        cumulative sums S_1..S_K and the path's points."""
        n = p0.shape[0]
        ang = np.arctan2(d[:, 1], d[:, 0])
        cur = p0.copy()
        jj = np.arange(1, c + 1) * spacing
        vals, pts = [], []
        for _ in range(steps):
            th = ang[:, None] + turns[None, :]  # (n, T)
            ux, uy = np.cos(th), np.sin(th)
            X = cur[:, None, None, 0] + jj[None, None, :] * ux[..., None]
            Y = cur[:, None, None, 1] + jj[None, None, :] * uy[..., None]
            hx = (-0.5 * uy * side[:, None])[..., None]
            hy = (0.5 * ux * side[:, None])[..., None]
            coords = np.stack([np.concatenate([(Y + hy).ravel(), (Y - hy).ravel()]),
                               np.concatenate([(X + hx).ravel(), (X - hx).ravel()])])
            v = ndimage.map_coordinates(G, coords, order=1, mode=mode)
            half = X.size
            dv = (v[:half] - v[half:]).reshape(X.shape)  # (n, T, c)
            best_t = np.argmax(dv.sum(axis=2), axis=1)
            r = np.arange(n)
            vals.append(dv[r, best_t])
            pts.append(np.stack([X[r, best_t], Y[r, best_t]], axis=2))
            cur = pts[-1][:, -1]
            ang = th[r, best_t]
        S_ = np.cumsum(np.concatenate(vals, axis=1)[:, :K], axis=1)
        return S_, np.concatenate(pts, axis=1)[:, :K]

    # an end that lies on what a finer scale kept is not tried (its prolongation could only duplicate it,
    # and the tracking is the costly part: on metal_plates_006/height every coarse curve is such a duplicate)
    rows = np.arange(2 * ok.size)
    if cover is not None and cover.parts:
        rows = np.nonzero(~cover.covered(np.concatenate([P[last[ok]], P[first[ok]]]), within))[0]
    if rows.size == 0:
        return P, sizes
    S = np.zeros((2 * ok.size, K))
    C = np.zeros((2 * ok.size, K, 2))
    S[rows], C[rows] = track(p_end[rows], t[rows], sgn[rows])
    tried_row = np.zeros(2 * ok.size, bool)
    tried_row[rows] = True
    key = ("null", f, K, seed)
    if key not in grad.cache:  # the same tracker from random places and directions of the same image
        rng = np.random.default_rng(seed)
        R = EXTEND_NULL_PATHS
        ang = rng.uniform(0, 2 * math.pi, R)
        d0 = np.stack([np.cos(ang), np.sin(ang)], 1)
        lo = 0.0 if grad.wrap else K * spacing + 1
        p0 = np.stack([rng.uniform(lo, max(lo + 1, W - 1 - lo), R), rng.uniform(lo, max(lo + 1, H - 1 - lo), R)],
                      1)
        S0, _ = track(p0, d0, np.ones(R))
        mu = np.median(S0, axis=0)
        grad.cache[key] = (mu, np.maximum(1.4826 * np.median(np.abs(S0 - mu[None, :]), axis=0), 1e-12))
    mu, sd = grad.cache[key]
    log_p = log_ndtr(-(S - mu[None, :]) / sd[None, :]) / math.log(10)
    # lengths tried: every ``EXTEND_LENGTH_STEP``·f px (the scale's own resolution); fewer tests, lower N_T
    tried = np.arange(K) % max(1, int(round(EXTEND_LENGTH_STEP * f / spacing))) == \
        max(1, int(round(EXTEND_LENGTH_STEP * f / spacing))) - 1
    # an edge's contrast keeps its sign along it: a prolongation ends before the first length whose last
    # ``SIGN_STOP_PER_FACTOR``·f px sum the derivative to ≤ 0 (past a corner, or across a crossing band's flat
    # paint to the same border beyond it, which S alone would reach again)
    idx = np.nonzero(tried)[0]
    wn = max(1, int(round(SIGN_STOP_PER_FACTOR * f / spacing)))
    Sp = np.concatenate([np.zeros((S.shape[0], 1)), S], axis=1)
    inc = Sp[:, idx + 1] - Sp[:, np.maximum(idx + 1 - wn, 0)]
    stop = np.where((inc <= 0).any(axis=1), np.argmax(inc <= 0, axis=1), idx.size)
    allowed = np.zeros_like(S, bool)
    allowed[:, idx] = np.arange(idx.size)[None, :] < stop[:, None]
    if cover is not None and cover.parts:
        # past the curve's own end, no point may duplicate what a finer scale kept
        dup = cover.covered(C.reshape(-1, 2), within).reshape(C.shape[:2])
        dup[:, :back] = False
        allowed &= ~np.logical_or.accumulate(dup, axis=1)
    allowed &= tried_row[:, None]
    if not grad.wrap:  # a map that does not tile ends at its border: so do the prolongations
        inside = (C[..., 0] >= -0.5) & (C[..., 0] <= W - 0.5) & (C[..., 1] >= -0.5) & (C[..., 1] <= H - 0.5)
        allowed &= np.logical_and.accumulate(inside, axis=1)
    log_p = np.where(allowed, log_p, 0.0)
    log_nt = math.log10(rows.size * int(tried.sum()))
    best = np.argmin(log_p, axis=1)
    # kept when meaningful and reaching past the curve's own end (a shorter one would only swap the end's
    # relocated points for a straight stretch: on the curved terraces that lost 0.006 recall)
    take = np.where((log_nt + log_p[np.arange(best.size), best] <= math.log10(eps)) & (best + 1 > back), best + 1, 0)
    if not take.any():
        return P, sizes
    tail_n, head_n = np.zeros(sizes.size, np.int64), np.zeros(sizes.size, np.int64)
    tail_n[ok], head_n[ok] = take[:ok.size], take[ok.size:]
    where = np.full(sizes.size, -1)
    where[ok] = np.arange(ok.size)
    parts, flags, new_sizes = [], [], sizes.copy()
    for ci in range(sizes.size):
        s0, n = int(starts[ci]), int(sizes[ci])
        lo, hi = s0, s0 + n
        j = int(where[ci])
        head = tail = np.zeros((0, 2))
        if head_n[ci]:  # the prolongation replaces the curve's first ``back`` samples
            head = C[ok.size + j, :head_n[ci]][::-1]
            lo = s0 + back
        if tail_n[ci]:
            tail = C[j, :tail_n[ci]]
            hi = s0 + n - back
        parts.append(np.concatenate([head, P[lo:hi], tail]))
        flags.append(np.concatenate([np.ones(len(head), bool), np.zeros(hi - lo, bool), np.ones(len(tail), bool)]))
        new_sizes[ci] = parts[-1].shape[0]
    P, new = np.concatenate(parts), np.concatenate(flags)
    # the tracked prolongations are then placed on the fine image like the curves themselves (matched
    # filter, local fits): a curved border leaves its end's tangent (terraces: off by ~1 px after 10 px)
    grown = (head_n > 0) | (tail_n > 0)
    st = np.cumsum(new_sizes) - new_sizes
    idx = np.concatenate([np.arange(a, a + m_) for a, m_ in zip(st[grown].tolist(), new_sizes[grown].tolist())])
    # ...in the same passes as the curves of this scale (``relocate``): the tracked path wanders up to a few px
    # off the edge (each step turns towards a noisy maximum), which the last pass alone is too local to catch
    # (painted lines σ 50, 9 seeds: precision 0.910 → 0.916 with the 2f sign stop)
    moved = relocate(P[idx], new_sizes[grown], grad, f, spacing=spacing, movable=new[idx])
    P[idx] = moved  # only the new stretches moved: the rest was placed already
    return P, new_sizes


def resample_many(curves: list[np.ndarray], spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """All curves resampled every ``spacing`` px along their length (both ends kept), concatenated.

    One pass of NumPy for all curves (a scale holds hundreds to thousands).

    Parameters
    ----------
    curves : list of (n, 2) ndarray
    spacing : float
        In pixels.

    Returns
    -------
    points : (M, 2) float64 ndarray
        The curves one after the other.
    sizes : (len(curves),) int64 ndarray
        Points per curve.
    """
    curves = [np.asarray(c, np.float64) for c in curves if len(c) >= 2]
    if not curves:
        return np.zeros((0, 2)), np.zeros(0, np.int64)
    X = np.concatenate(curves)
    n = np.array([c.shape[0] for c in curves])
    first = np.cumsum(n) - n
    seg = np.hypot(*np.diff(X, axis=0).T)
    seg[first[1:] - 1] = 0.0  # no length between one curve's end and the next one's start
    s = np.concatenate([[0.0], np.cumsum(seg)])
    s0 = s[first]
    length = s[first + n - 1] - s0
    m = np.floor(length / spacing + 1e-9).astype(np.int64) + 1
    tail = length - (m - 1) * spacing > 0.5 * spacing
    sizes = m + tail
    owner = np.repeat(np.arange(len(curves)), sizes)
    k = np.arange(sizes.sum()) - np.repeat(np.cumsum(sizes) - sizes, sizes)
    t = np.minimum(k * spacing, length[owner])  # the extra last sample of a curve is its end
    # a strictly increasing abscissa: curve j's samples lie in its own stretch of s, offset by j
    # so np.interp never blends two curves (where one ends the next starts at the same s)
    key = s + np.repeat(np.arange(len(curves)), n) * 1.0
    tk = s0[owner] + t + owner * 1.0
    out = np.stack([np.interp(tk, key, X[:, 0]), np.interp(tk, key, X[:, 1])], axis=1)
    return out, sizes


def _segment_quadratic(v: np.ndarray, starts: np.ndarray, ends: np.ndarray, half: int,
                       weights: np.ndarray | None = None) -> np.ndarray:
    """Local quadratic fit in the sample index over ±half samples, never across a curve's ends, evaluated at
    each sample (curves concatenated; ``starts``/``ends`` per sample), each sample weighted by ``weights``
    (default: all 1; a window whose weights are all 0 keeps its sample in place). Sums of w·t^k and w·t^k·v
    over each window (t = j − i, the offset from the sample) come from cumulative sums, so all curves go in
    one pass."""
    n = v.shape[0]
    i = np.arange(n)
    lo = np.maximum(starts, i - half)
    hi = np.minimum(ends, i + half + 1)
    # centre the index on each curve's start so the powers stay small (|j| < the curve's size)
    j = (i - starts).astype(np.float64)
    c = j  # the sample's own centred index

    def window(a):
        cs = np.concatenate([np.zeros((1,) + a.shape[1:]), np.cumsum(a, axis=0)])
        return cs[hi] - cs[lo]

    wt = np.ones(n) if weights is None else np.asarray(weights, np.float64)
    s = [window(wt * j ** m) for m in range(5)]
    w = [window((wt * j ** m)[:, None] * v) for m in range(3)]
    # moments of t = j − c from those of j (binomial expansion)
    binom = ((1,), (1, 1), (1, 2, 1), (1, 3, 3, 1), (1, 4, 6, 4, 1))
    T = [sum(binom[k][m] * s[m] * (-c) ** (k - m) for m in range(k + 1)) for k in range(5)]
    TV = [sum(binom[k][m] * w[m] * ((-c) ** (k - m))[:, None] for m in range(k + 1)) for k in range(3)]
    # the fit's value at t = 0 is the first unknown of the 3 × 3 normal equations [T0 T1 T2; T1 T2 T3; T2 T3 T4]:
    # Cramer's rule on all samples at once (a batched LAPACK solve took 10 times longer)
    c0 = T[2] * T[4] - T[3] * T[3]
    c1 = T[2] * T[3] - T[1] * T[4]
    c2 = T[1] * T[3] - T[2] * T[2]
    det = T[0] * c0 + T[1] * c1 + T[2] * c2
    # at least 5 samples' worth of weight ((Σw)² / Σw², Kish's effective count): a window whose weight sits on
    # two or three samples would extrapolate a parabola through them
    n_eff = T[0] ** 2 / np.maximum(window(wt * wt), 1e-300) if weights is not None else (hi - lo)
    ok = ((hi - lo) >= 5) & (n_eff >= 5) & (np.abs(det) > 1e-9 * np.maximum(np.abs(T[0] * c0), 1e-300))
    out = v.copy()
    num = c0[:, None] * TV[0] + c1[:, None] * TV[1] + c2[:, None] * TV[2]
    out[ok] = num[ok] / det[ok, None]  # windows of < 5 samples (a curve's shortest ends) keep their place
    return out


def _segment_mean(v: np.ndarray, starts: np.ndarray, ends: np.ndarray, half: int) -> np.ndarray:
    """Moving average over ±half samples that never crosses a curve's ends (curves concatenated;
    ``starts``/``ends`` per sample)."""
    n = v.shape[0]
    cs = np.concatenate([np.zeros((1,) + v.shape[1:]), np.cumsum(v, axis=0)])
    i = np.arange(n)
    lo = np.maximum(starts, i - half)
    hi = np.minimum(ends, i + half + 1)
    cnt = (hi - lo).astype(np.float64)
    return (cs[hi] - cs[lo]) / (cnt[:, None] if v.ndim == 2 else cnt)


class _Cover:
    """Points kept so far, for the ``within cover_px`` test (periodic distances when wrapping)."""

    def __init__(self, shape, wrap: bool, cover_px: float):
        self.h, self.w = shape
        self.wrap = wrap
        self.cover = cover_px
        self.parts: list[np.ndarray] = []
        self.tree = None

    def _q(self, p):
        if not self.wrap:
            return p
        q = np.mod(p + 0.5, [self.w, self.h])
        return np.minimum(q, np.nextafter(np.array([self.w, self.h], np.float64), 0))

    def add(self, pts: np.ndarray) -> None:
        if len(pts):
            self.parts.append(np.asarray(pts, np.float64))
            self.tree = None

    def covered(self, pts: np.ndarray, within: float | None = None) -> np.ndarray:
        if not self.parts or len(pts) == 0:
            return np.zeros(len(pts), bool)
        if self.tree is None:
            from scipy.spatial import cKDTree

            allp = self._q(np.concatenate(self.parts))
            self.tree = cKDTree(allp, boxsize=[self.w, self.h] if self.wrap else None)
        tol = self.cover if within is None else float(within)
        d, _ = self.tree.query(self._q(pts), distance_upper_bound=tol * (1 + 1e-9), workers=-1)
        return d <= tol


def _uncovered_runs(P, sizes, cover, within, min_len, spacing, margin=0):
    """The runs of (concatenated, ``spacing`` px apart) curve points farther than ``within`` px from the kept
    points, widened by ``margin`` samples on each side within their curve, at least ``min_len`` px long."""
    if P.shape[0] == 0:
        return P, sizes
    free = ~cover.covered(P, within)
    if margin:
        free = _segment_mean(free.astype(np.float64), *_curve_spans(sizes), margin) > 0
    return _runs_of(P, sizes, free, min_len, spacing)


def merge_coarse_curves(P: np.ndarray, sizes: np.ndarray, cover: "_Cover", *, spacing: float = COVER_SPACING,
                        within: float | None = None,
                        min_run_px: float = MIN_RUN_PX) -> list[np.ndarray]:
    """The parts of coarse curves not within ``cover`` of what is kept, as runs of at least ``min_run_px`` px.

    Parameters
    ----------
    P, sizes
        The coarse curves on the fine grid, resampled every ``spacing`` px and concatenated
        (as :func:`resample_many` returns them).
    cover
        What the finer scales kept; the runs returned are added to it.
    spacing : float
        The resampling of ``P``, in fine pixels.
    min_run_px : float
        Shortest run kept, in fine pixels.

    Returns
    -------
    list of (n, 2) ndarray
        The new runs.
    """
    if P.shape[0] == 0:
        return []
    min_pts = max(2, int(math.ceil(min_run_px / spacing)) + 1)
    run_a, run_b = _run_bounds(~cover.covered(P, within), sizes)
    kept = [P[a:b].copy() for a, b in zip(run_a.tolist(), run_b.tolist()) if b - a >= min_pts]
    # added once per scale (one tree per scale): the detector's curves of one scale do not retrace each other
    for p in kept:
        cover.add(p)
    return kept


def median3(img: np.ndarray, *, wrap: bool = True) -> np.ndarray:
    """Exact 3 × 3 median (borders periodic, or mirrored like scipy's "reflect"), by a sorting network: sort
    each vertical triple, then the median is med(max of the lows, med of the mids, min of the highs) across
    the three columns (1.7× faster than ``scipy.ndimage.median_filter`` here, same values).

    Parameters
    ----------
    img : (H, W) array_like
    wrap : bool
        Periodic borders (tileable maps); else mirrored.

    Returns
    -------
    (H, W) float64 ndarray
    """
    p = np.pad(np.asarray(img, np.float64), 1, mode="wrap" if wrap else "symmetric")
    if _jit.available() and min(p.shape) >= 3:
        from .multiscale_jit import median3_padded

        try:  # the same network texel by texel, one pass (same values)
            return _jit.call(median3_padded, p)
        except _jit.KernelFailure as exc:
            _jit.fall_back(log, "3 x 3 median", exc)
    a, b, c = p[:-2], p[1:-1], p[2:]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    mid, hi = np.minimum(hi, c), np.maximum(hi, c)
    lo, mid = np.minimum(lo, mid), np.maximum(lo, mid)
    maxlo = np.maximum(np.maximum(lo[:, :-2], lo[:, 1:-1]), lo[:, 2:])
    minhi = np.minimum(np.minimum(hi[:, :-2], hi[:, 1:-1]), hi[:, 2:])
    m0, m1, m2 = mid[:, :-2], mid[:, 1:-1], mid[:, 2:]
    medmid = np.maximum(np.minimum(m0, m1), np.minimum(np.maximum(m0, m1), m2))
    return np.maximum(np.minimum(maxlo, medmid), np.minimum(np.maximum(maxlo, medmid), minhi))


def scale_images(img: np.ndarray, factors, *, wrap: bool = True) -> tuple[dict[int, np.ndarray], np.ndarray]:
    """The images the detector runs on at each factor, and the fine image's 3 × 3 median (shared with the
    relocation). Factor 2^k is made from factor 2^(k−1) by ``MEDIAN_PASSES`` 3 × 3 medians, then a 2 × 2 average;
    other factors by the f × f average of the fine median.

    Parameters
    ----------
    img : (H, W) ndarray
        The detection image (factor 1).
    factors : iterable of int
        The scales' factors (1, 2, 4, ...).
    wrap : bool
        Periodic borders.

    Returns
    -------
    (dict, ndarray)
        Factor → image (factor 1 is ``img`` itself), and the 3 × 3 median of ``img``.
    """
    need = [int(f) for f in factors if int(f) > 1]
    out: dict[int, np.ndarray] = {1: img}
    med1 = median3(img, wrap=wrap) if need else img
    prev, f = img, 1
    while f * 2 <= max(need, default=1):
        f *= 2
        src = med1
        if f > 2:
            src = prev
            for _ in range(MEDIAN_PASSES.get(f, MEDIAN_PASSES[4])):
                src = median3(src, wrap=wrap)
        prev = out[f] = coarse_image(src, 2, wrap=wrap)
    for f in need:
        if f not in out:
            out[f] = coarse_image(med1, f, wrap=wrap)
    return out, med1


def multiscale_contours(img: np.ndarray, *, Q: float = 2.0, step: float = 0.0, wrap: bool = True,
                        scales: tuple[int, ...] = SCALES, cover_px: float = 1.0,
                        progress: Progress | None = None) -> MultiscaleResult:
    """Smooth contours of a 0–255 greyscale image at several scales, merged without duplicates.

    Parameters
    ----------
    img : (H, W) float array, 0–255
    Q : quantisation parameter (8-bit levels)
    step : the image's real quantisation step in 0–255 units (0: continuous); see ``contours``
    wrap : tileable image (periodic filtering, periodic distances in the merge)
    scales : downsampling factors, 1 first; ``(1,)`` is the single-scale detector
    cover_px : a coarse point within this distance (fine px) of a kept point is a duplicate
    progress : ``progress(fraction, message) -> bool | None``; returning False cancels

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
    cover = _Cover((h, w), wrap, cover_px)
    images, med1 = scale_images(img, factors, wrap=wrap)
    grad = _FineGradient(img, wrap, median=med1)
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
                P, sizes = _uncovered_runs(P, sizes, cover, PRE_COVER[f], max(MIN_RUN_PX, RUN_PER_FACTOR * f),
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
