# SPDX-License-Identifier: GPL-3.0-or-later
"""How *double* a morph frame looks: are its edges, neighbourhood by neighbourhood, those of the
warped A, of the warped B, or of both at once? Uses no bpy.

A frame M_α is made, texel by texel, of A fetched at p₁ and B fetched at p₂ (paper §5.3; the
linear mix fetches both at q). Call those two images the frame's *sources* A_w and B_w
(:func:`warped_sources`). A double image is a neighbourhood where the frame shows the structure
of both sources at once, each at a visible strength, and the two structures are different (a
cross-fade of two unrelated patterns). It is *not* double where one source dominates (a hard or
soft spatial switch, away from its seam), nor where the two sources show the same structure (the
transport aligned them: a pure warp of one pattern).

The measure (:func:`double_image_score`), per Gaussian window of scale ``window`` (default 1/128
of the width), on the gradients (Gaussian derivatives at 1/512 of the width, both components
as samples) of the frame F and the sources A_w, B_w:

- the sources are standardised to their local gradient energy (floored at a tenth of its mean
  over the image, so a flat source stays weak), and F's gradient is regressed on them by least
  squares: ∇F ≈ a·∇Â + b·∇B̂, a and b each source's visible amplitude relative to its own contrast;
- ``balance`` = 2·min(a², b²)/(a² + b²): 1 when both show at the same strength, 0 when one does;
- ``distinct`` = 1 − r², r the local correlation of ∇A_w and ∇B_w: 0 where the sources' edges are
  the same (aligned structures cannot be double), 1 where they are unrelated;
- double = balance · distinct ∈ [0, 1].

The frame's score is the mean of that map weighted by where either source has structure (each
source's local energy over its mean), so flat regions do not count. 0 is a single image, 1 a
fully double one; a cross-fade at α = ¼ of two unrelated patterns scores 2·(1/16)/(10/16) = 0.2.
Validated on known cases in tests/engine/morph/test_double_images.py (cross-fade, hard switch, pure
warp through the morph itself); the figures per pair are tests/benchmarks/bench_double_images.py.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DoubleImageResult", "double_image_score", "warped_sources", "frame_channels", "stacked", "pair_scores"]

F64 = np.float64
#: Gaussian derivative scale, as a fraction of the image width (1 texel at 1K, at least 1).
DERIVATIVE = 1.0 / 1024.0
#: Window scale (σ), as a fraction of the image width (2 texels at 1K), at least MIN_WINDOW texels.
WINDOW = 1.0 / 512.0
MIN_WINDOW = 2.0
#: Each source's local energy is floored at this fraction of its mean over the image.
ENERGY_FLOOR = 0.1
#: Ridge of the 2×2 least squares (relative to the standardised energy, 1).
RIDGE = 1e-3


@dataclass
class DoubleImageResult:
    """The double-image measure of one frame and one channel (see the module docstring)."""

    score: float
    """weighted mean of ``map``: 0 a single image, 1 fully double"""
    map: np.ndarray
    """(H, W) per-texel-neighbourhood doubleness in [0, 1]"""
    weight: np.ndarray
    """(H, W) where either source has structure (the weights of ``score``)"""
    share_b: float
    """weighted mean local share of B (0 at α = 0, 1 at α = 1, α in a cross-fade)"""


def _as_planes(x) -> np.ndarray:
    x = np.asarray(x, F64)
    return x[None] if x.ndim == 2 else np.moveaxis(x, -1, 0)


def _grads(planes: np.ndarray, sd: float, wrap: bool) -> list[np.ndarray]:
    from scipy.ndimage import gaussian_filter

    mode = "wrap" if wrap else "nearest"
    out = []
    for p in planes:
        p = p - p.mean()
        out.append(gaussian_filter(p, sd, order=(0, 1), mode=mode))
        out.append(gaussian_filter(p, sd, order=(1, 0), mode=mode))
    return out


def double_image_score(frame, source_a, source_b, *, window: float | None = None,
                       derivative: float | None = None, wrap: bool = True) -> DoubleImageResult:
    """The double-image measure of ``frame`` made of ``source_a`` and ``source_b`` (module docstring).

    Parameters
    ----------
    frame, source_a, source_b : (H, W) or (H, W, C) array_like
        One channel (or C channels, whose gradients count as more samples) of the frame and of
        its two sources on the frame's grid (:func:`warped_sources`).
    window : float, optional
        σ of the neighbourhood in texels (default :data:`WINDOW` × W).
    derivative : float, optional
        σ of the Gaussian derivative in texels (default :data:`DERIVATIVE` × W, at least 1).
    wrap : bool
        The images tile (periodic filters).

    Returns
    -------
    DoubleImageResult

    Raises
    ------
    ValueError
        Arrays of different shapes.
    """
    from scipy.ndimage import gaussian_filter

    f, a, b = (_as_planes(x) for x in (frame, source_a, source_b))
    if not (f.shape == a.shape == b.shape):
        raise ValueError(f"frame and sources differ in shape: {f.shape}, {a.shape}, {b.shape}")
    H, W = f.shape[1:]
    win = max(MIN_WINDOW, WINDOW * W) if window is None else float(window)
    sd = max(1.0, DERIVATIVE * W) if derivative is None else float(derivative)
    mode = "wrap" if wrap else "nearest"
    ga, gb = (_grads(x, sd, wrap) for x in (a, b))
    # each channel in units of its sources' RMS gradient (and its values in units of their std), so
    # that every channel counts alike
    scale = []
    for c in range(f.shape[0]):
        rms = np.sqrt(0.5 * sum(float(np.mean(g[i] ** 2)) for g in (ga, gb) for i in (2 * c, 2 * c + 1))) + 1e-30
        for g in (ga, gb):
            g[2 * c] /= rms
            g[2 * c + 1] /= rms
        scale.append(np.sqrt(0.5 * (a[c].var() + b[c].var())) + 1e-12)

    def local(x, y):
        return gaussian_filter(sum(p * q for p, q in zip(x, y)), win, mode=mode)

    # the local share of B: F − A projected on B − A in the window (all channels), clipped to [0, 1]
    sf = [(f[c] - a[c]) / scale[c] for c in range(len(scale))]
    sd_ = [(b[c] - a[c]) / scale[c] for c in range(len(scale))]
    num = gaussian_filter(sum(x * y for x, y in zip(sf, sd_)), win, mode=mode)
    den = gaussian_filter(sum(y * y for y in sd_), win, mode=mode)
    share = np.clip(num / np.maximum(den, 1e-12), 0.0, 1.0)
    both = 4.0 * share * (1.0 - share)
    # how unlike the two sources' edges are there: 1 − r², r the local correlation of their gradients
    saa, sbb, sab = local(ga, ga), local(gb, gb), local(ga, gb)
    r2 = sab * sab / np.maximum(saa * sbb, 1e-60)
    distinct = 1.0 - np.clip(r2, 0.0, 1.0)
    dmap = both * distinct
    # where a double image can be seen at all: both sources have structure there
    weight = np.sqrt(saa / max(saa.mean(), 1e-30) * (sbb / max(sbb.mean(), 1e-30)))
    ws = max(float(weight.sum()), 1e-30)
    return DoubleImageResult(score=float((dmap * weight).sum() / ws), map=dmap.astype(np.float32),
                             weight=weight.astype(np.float32), share_b=float((share * weight).sum() / ws))


def frame_channels(m) -> dict[str, np.ndarray]:
    """The channels the measure looks at: the albedo (R, G, B) and the height (what the eye and the shading see)."""
    return {"albedo": np.asarray(m.albedo, F64), "height": np.asarray(m.height, F64)}


def warped_sources(a, b, target, alpha, settings=None):
    """The frame's sources: A fetched at p₁ = f_S⁻¹(q) and B at p₂ = f(p₁), on the frame's grid.

    With the mode ``linear`` these are A and B themselves. The fetch uses ``settings.filter``
    (``bilinear`` for ``linear``, which fetches at texel centres), as :func:`morph.morph_frame` does.

    Parameters
    ----------
    a, b : Material
        On the same grid.
    target : (N, N, 2) ndarray
        The transport grid.
    alpha : float or (H, W) ndarray
    settings : MorphSettings, optional
        The frame's settings (:mod:`.settings`; the defaults when None).

    Returns
    -------
    (dict, dict)
        :func:`frame_channels` of A_w and of B_w.
    """
    from . import resample
    from .frame import frame_points, prepare_alpha
    from .settings import MorphSettings

    settings = settings if settings is not None else MorphSettings()
    if settings.mode == "linear":
        return frame_channels(a), frame_channels(b)
    alpha = prepare_alpha(alpha, a.shape, wrap=settings.wrap)
    p1, p2 = frame_points(target, alpha, a.shape, settings)
    out = []
    for m, p in ((a, p1), (b, p2)):
        ch = frame_channels(m)
        data = np.concatenate([ch["albedo"], ch["height"][..., None]], -1).reshape(-1, 4).astype(np.float32)
        s = resample.sample(data, m.shape, p[..., 0], p[..., 1], wrap=settings.wrap, filter=settings.filter)
        s = np.moveaxis(s.reshape((4,) + m.shape), 0, -1).astype(F64)
        out.append({"albedo": s[..., :3], "height": s[..., 3]})
    return out[0], out[1]


def stacked(channels: dict) -> np.ndarray:
    """The :func:`frame_channels` of one image as one (H, W, 4) stack: albedo R, G, B and height."""
    return np.concatenate([channels["albedo"], channels["height"][..., None]], -1)


def pair_scores(frame, sources_a: dict, sources_b: dict, **kw) -> dict[str, float]:
    """:func:`double_image_score` of a frame (a Material) against its sources (:func:`warped_sources`):
    ``"all"`` on albedo and height together (the figure the benchmark holds to its goal), and
    ``"albedo"`` and ``"height"`` alone."""
    ch = frame_channels(frame)
    res = {"all": double_image_score(stacked(ch), stacked(sources_a), stacked(sources_b), **kw).score}
    for k in ch:
        res[k] = double_image_score(ch[k], sources_a[k], sources_b[k], **kw).score
    return res
