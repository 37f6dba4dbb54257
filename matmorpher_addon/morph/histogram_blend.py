# SPDX-License-Identifier: GPL-3.0-or-later
"""Gaussianisation and inverse-CDF lookup tables for histogram-aware colour blending (paper §5.1). Uses no bpy.

Precomputation of Alg. 1 (docs/design/formulas.md, histogram-aware blend): per channel I, the empirical
CDF F with 4096 bins, the gaussianised channel G = T⁻¹(F(I)) with T the CDF of a
Gaussian (μ = ½, σ = ⅙) truncated to [0, 1], and the 4096-entry inverse-CDF table
LUT⁻¹(u_j) = F⁻¹(u_j), u_j = j/4095. The per-texel blend itself is the program
``shaders.morph_programs.blend_albedo_histogram``; this module also supplies the
table of T that program reads (:func:`t_table`).

O(pixels), no sort: the interleaved channels are quantised once to uint16 bin
indices (channel c in c·4096 … c·4096 + 4095), one ``np.bincount`` gives all the
histograms, G of each bin (T⁻¹ of the mid-bin CDF) is tabulated and applied with
one ``np.take``. F⁻¹ inverts the CDF that is linear inside each occupied bin (empty
bins are jumped), so the round trip LUT⁻¹(T(G(I))) returns the centre of I's bin
(within 1/8192) up to the table sampling.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from ...shaders.ops import GAUSS_MU, GAUSS_SIGMA, LUT_SIZE

log = logging.getLogger(__name__)

__all__ = [
    "BINS", "truncated_gaussian_cdf", "truncated_gaussian_inv", "t_table", "rgb_to_ycbcr", "ycbcr_to_rgb",
    "ChannelGaussianisation", "gaussianise_channel", "Gaussianisation", "gaussianise", "HistogramPlan",
    "histogram_plan",
]

F32 = np.float32
BINS = 4096
_LEVELS = 65536
_ERF_HALF = math.erf(1.0 / (2.0 * GAUSS_SIGMA * math.sqrt(2.0)))


def truncated_gaussian_cdf(x):
    """T(x) = ½(1 + erf((x − μ)/(σ√2)) / erf(1/(2σ√2))) on [0, 1] (float64).

    The CDF of the Gaussian N(μ, σ²) truncated to [0, 1] (``GAUSS_MU``, ``GAUSS_SIGMA``):
    the target histogram of the Gaussianised albedo (paper §5.1).

    Parameters
    ----------
    x : float or ndarray
        In [0, 1].

    Returns
    -------
    float or ndarray
        T(x) in [0, 1].
    """
    from scipy.special import erf

    x = np.clip(np.asarray(x, np.float64), 0.0, 1.0)
    return 0.5 * (1.0 + erf((x - GAUSS_MU) / (GAUSS_SIGMA * math.sqrt(2.0))) / _ERF_HALF)


def truncated_gaussian_inv(u):
    """T⁻¹(u) = μ + σ√2·erfinv((2u − 1)·erf(1/(2σ√2))), clipped to [0, 1] (float64).

    Parameters
    ----------
    u : float or ndarray
        In [0, 1].

    Returns
    -------
    float or ndarray
        T⁻¹(u).
    """
    from scipy.special import erfinv

    u = np.clip(np.asarray(u, np.float64), 0.0, 1.0)
    return np.clip(GAUSS_MU + GAUSS_SIGMA * math.sqrt(2.0) * erfinv((2.0 * u - 1.0) * _ERF_HALF), 0.0, 1.0)


def t_table(n: int = LUT_SIZE) -> np.ndarray:
    """The ``T`` lookup table of ``shaders.ops``: T(i/(n − 1)).

    Parameters
    ----------
    n : int
        Entries (``LUT_SIZE``).

    Returns
    -------
    (n,) float32 ndarray
    """
    return truncated_gaussian_cdf(np.linspace(0.0, 1.0, n)).astype(F32)


_YCC = np.array([[0.299, 0.587, 0.114],
                 [-0.168736, -0.331264, 0.5],
                 [0.5, -0.418688, -0.081312]], np.float32)
_YCC_INV = np.array([[1.0, 0.0, 1.402],
                     [1.0, -0.344136, -0.714136],
                     [1.0, 1.772, 0.0]], np.float32)


def rgb_to_ycbcr(rgb: np.ndarray) -> np.ndarray:
    """Full-range BT.601 (docs/design/formulas.md): RGB -> (Y, Cb, Cr), chroma offset ½.

    Parameters
    ----------
    rgb : (..., 3) ndarray

    Returns
    -------
    (..., 3) float32 ndarray
    """
    out = np.asarray(rgb, F32) @ _YCC.T
    out[..., 1:] += F32(0.5)
    return out


def ycbcr_to_rgb(ycc: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rgb_to_ycbcr` (the same constants as the program's ``ycbcr_to_rgb``).

    Parameters
    ----------
    ycc : (..., 3) ndarray

    Returns
    -------
    (..., 3) ndarray
        RGB (not clamped).
    """
    y = np.array(ycc, F32, copy=True)
    y[..., 1:] -= F32(0.5)
    return y @ _YCC_INV.T


@dataclass
class ChannelGaussianisation:
    """G = T⁻¹(F(I)) of one channel and its inverse-CDF table."""

    gauss: np.ndarray
    """(H, W) float32 in [0, 1]."""
    lut: np.ndarray
    """(4096,) float32: F⁻¹(j/4095)."""
    occupied_bins: int


_STEP = 3 * (1 << 16)


def _pool():
    """The shared pool (:mod:`.parallel`): ufuncs and ``np.take`` release the GIL, ``np.bincount``
    does not, so quantising chunk i + 1 overlaps with counting chunk i."""
    from ..parallel import pool

    return pool()


def _histograms(flat: np.ndarray, channels: int) -> tuple[np.ndarray, np.ndarray]:
    """Bin indices ``c·BINS + min(floor(x·BINS), BINS − 1)`` (uint16) of an interleaved
    (pixels·channels,) float32 array, and the per-channel histograms (channels, BINS)."""
    n = flat.size
    step = (_STEP // channels) * channels
    offsets = np.tile(np.arange(channels, dtype=np.uint16) * BINS, step // channels)
    idx = np.empty(n, np.uint16)

    def quantise(s: int) -> int:
        e = min(n, s + step)
        b = np.multiply(flat[s:e], F32(BINS - 1e-3))  # x ≤ 1 gives < BINS: no clipping pass
        if b.min() < 0.0 or b.max() >= BINS:  # (checked on the chunk, in cache) clamp to the end bins
            np.maximum(b, F32(0), out=b)
            np.minimum(b, F32(BINS - 0.5), out=b)
        ib = idx[s:e]
        np.copyto(ib, b, casting="unsafe")  # truncation = floor for b >= 0
        ib += offsets[:e - s]
        return s

    hist = np.zeros(channels * BINS, np.int64)
    from ..parallel import default_threads

    it = _pool().map(quantise, range(0, n, step)) if default_threads() > 1 else map(quantise, range(0, n, step))
    for s in it:
        hist += np.bincount(idx[s:min(n, s + step)], minlength=channels * BINS)
    return idx, hist.reshape(channels, BINS)


def _tables(counts: np.ndarray, lut_size: int) -> tuple[np.ndarray, np.ndarray, int]:
    """G of every bin (T⁻¹ of the mid-bin CDF) and the inverse-CDF table of one channel."""
    counts = counts.astype(np.float64)
    total = counts.sum()
    if total <= 0:
        raise ValueError("empty channel")
    f_edges = np.concatenate([[0.0], np.cumsum(counts) / total])  # F at x_k = k/BINS
    f_edges[-1] = 1.0
    g_bins = truncated_gaussian_inv(0.5 * (f_edges[:-1] + f_edges[1:])).astype(F32)
    # inverse of the CDF that is linear inside each occupied bin (empty bins are jumped)
    occ = np.flatnonzero(counts)
    f_left = f_edges[occ]
    f_right = f_edges[occ + 1]
    p = counts[occ] / total
    u = np.linspace(0.0, 1.0, lut_size)
    j = np.clip(np.searchsorted(f_right, u, side="left"), 0, occ.size - 1)
    frac = np.clip((u - f_left[j]) / p[j], 0.0, 1.0)
    lut = ((occ[j] + frac) / BINS).astype(F32)
    return g_bins, lut, int(occ.size)


@dataclass
class HistogramPlan:
    """A gaussianisation with its histograms done and its lookup pending (:func:`histogram_plan`):
    per-texel bin indices and G of every bin, so a caller can look up rows band by band."""

    idx: np.ndarray
    """(pixels·channels,) uint16 interleaved bin indices ``c·BINS + bin``."""
    g_all: np.ndarray
    """(channels·BINS,) float32: G of every bin."""
    luts: np.ndarray
    """(lut_size, channels) float32 inverse CDFs."""
    occupied: list[int]
    """occupied bins per channel."""
    channels: int
    width: int
    """W of the image."""

    def rows(self, r0: int, r1: int) -> np.ndarray:
        """The gaussianised rows r0 … r1 − 1, (r1 − r0, W, channels) float32 (contiguous)."""
        c, w = self.channels, self.width
        return np.take(self.g_all, self.idx[r0 * w * c:r1 * w * c].astype(np.intp)).reshape(r1 - r0, w, c)


def histogram_plan(data: np.ndarray, lut_size: int = LUT_SIZE) -> HistogramPlan:
    """Histograms and tables of an image, the lookup left to the caller (:meth:`HistogramPlan.rows`).

    Parameters
    ----------
    data : (H, W, C) or (H, W) ndarray
        Values in [0, 1] (float32; others are converted).
    lut_size : int
        Entries of each inverse-CDF table.

    Returns
    -------
    HistogramPlan
    """
    data = np.ascontiguousarray(data, F32)
    channels = 1 if data.ndim == 2 else data.shape[2]
    idx, hists = _histograms(data.ravel(), channels)
    g_all = np.empty(channels * BINS, F32)
    luts = np.empty((lut_size, channels), F32)
    occupied = []
    for c in range(channels):
        g_all[c * BINS:(c + 1) * BINS], luts[:, c], o = _tables(hists[c], lut_size)
        occupied.append(o)
    return HistogramPlan(idx=idx, g_all=g_all, luts=luts, occupied=occupied, channels=channels, width=data.shape[1])


def _gaussianise_interleaved(data: np.ndarray, lut_size: int = LUT_SIZE, out: np.ndarray | None = None):
    """(H, W, C) or (H, W) float32 -> gaussianised (same shape), LUTs (lut_size, C), occupied bins.

    ``out`` (same shape, may be a strided view such as a channel slice of a packed
    array) receives the result in place.
    """
    data = np.asarray(data, F32)
    plan = histogram_plan(data, lut_size)
    channels = plan.channels
    if out is None:
        out = np.empty(data.shape, F32)
    dst = out.reshape(-1, channels)  # a view (no copy) for contiguous pixels, any channel stride
    n = plan.idx.size
    step = (_STEP // channels) * channels
    g_all, idx = plan.g_all, plan.idx

    def lookup(s: int) -> None:
        e = min(n, s + step)
        dst[s // channels:e // channels] = np.take(g_all, idx[s:e].astype(np.intp)).reshape(-1, channels)

    from ..parallel import map_bands

    map_bands(lookup, range(0, n, step))
    return out, plan.luts, plan.occupied


def gaussianise_channel(channel: np.ndarray, lut_size: int = LUT_SIZE) -> ChannelGaussianisation:
    """Gaussianise one channel with a 4096-bin histogram; O(pixels), no sort.

    G of a texel is T⁻¹ of the CDF at the middle of its bin (so G is quantised to the
    4096 bins); LUT⁻¹ maps that back to the bin centre, within 1/8192 of the input.

    Parameters
    ----------
    channel : (H, W) ndarray
        Values in [0, 1].
    lut_size : int
        Entries of the inverse-CDF table.

    Returns
    -------
    ChannelGaussianisation
        G (H, W) float32, the table F⁻¹(j/(n − 1)) and the number of occupied bins.
    """
    g, luts, occ = _gaussianise_interleaved(np.asarray(channel, F32), lut_size)
    return ChannelGaussianisation(gauss=g, lut=luts[:, 0], occupied_bins=occ[0])


@dataclass
class Gaussianisation:
    """The gaussianised albedo of one material in one colour space (the ``X.gauss_*`` image
    and the ``X.lut_*`` table of ``shaders.ops``)."""

    color_space: str
    gauss: np.ndarray
    """(H, W, 3) float32: RGB -> (G_R, G_G, G_B); YCbCr -> (G_Y, Cb, Cr)."""
    lut: np.ndarray
    """(4096, 3) float32 inverse CDFs; YCbCr: Y in channel 0, channels 1, 2 the identity."""
    time_s: float


def gaussianise(albedo: np.ndarray, color_space: str = "rgb", *, out: np.ndarray | None = None) -> Gaussianisation:
    """Gaussianise an albedo per channel (RGB) or its luma only (YCbCr), paper §5.1.

    Parameters
    ----------
    albedo : (H, W, 3) ndarray
        sRGB-encoded values in [0, 1].
    color_space : {"rgb", "ycbcr"}
    out : (H, W, 3) float32 ndarray, optional
        An array or view (e.g. channels of a packed image) to write the gaussianised
        image into; ``result.gauss`` is then ``out``.

    Returns
    -------
    Gaussianisation
        The gaussianised image, the (4096, 3) inverse CDFs (YCbCr: Y in channel 0, the
        others the identity) and the time.

    Raises
    ------
    ValueError
        An unknown colour space or an ``out`` of another shape or type (callers check
        the user's settings before: a programming error here).
    """
    t0 = time.perf_counter()
    albedo = np.asarray(albedo, F32)
    if albedo.ndim != 3 or albedo.shape[2] != 3:
        raise ValueError(f"albedo must be (H, W, 3), not {albedo.shape}")
    H, W, _ = albedo.shape
    if out is not None and (out.shape != albedo.shape or out.dtype != F32):
        raise ValueError(f"out must be a float32 array of shape {albedo.shape}")
    if color_space == "rgb":
        gauss, lut, _ = _gaussianise_interleaved(albedo, out=out)
    elif color_space == "ycbcr":
        ycc = rgb_to_ycbcr(albedo)
        r = gaussianise_channel(ycc[..., 0])
        gauss = ycc if out is None else out
        if out is not None:
            gauss[..., 1:] = ycc[..., 1:]
        gauss[..., 0] = r.gauss
        lut = np.empty((LUT_SIZE, 3), F32)
        lut[:, 0] = r.lut
        lut[:, 1] = lut[:, 2] = np.linspace(0.0, 1.0, LUT_SIZE, dtype=F32)
    else:
        raise ValueError(f"color_space must be 'rgb' or 'ycbcr', not {color_space!r}")
    return Gaussianisation(color_space=color_space, gauss=gauss, lut=lut, time_s=time.perf_counter() - t0)
