# SPDX-License-Identifier: GPL-3.0-or-later
"""Per-texel transition times of the structure-aware ("height") morph. Uses no bpy.

Not in the paper: its blend mixes A and B with the same α at every texel (Gauthier et al. 2021,
§5.3), so a structure the transport found no counterpart for shows twice, half-visible (§7).
The ``height`` transition gives every texel p of A's domain a time τ(p) ∈ [0, 1] at which it
changes from A to B (``shaders.morph_programs.transition_ratio`` blends with
β = smoothstep((α − τ·(1 − w))/w)): B's raised structures emerge out of A's low ones, a front
instead of a fade, exact at α = 0 and 1. From the standardised, smoothed structure signals z_A,
z_B (:func:`structure_signal`, σ = :data:`SMOOTHING` × width),

    τ(p) = Φ((z_A(p) − z_B(f(p))) / √2)        (:func:`transition_times`),

Φ the standard normal CDF, so τ is spread evenly over [0, 1]. τ depends on p alone, so it is
baked once per transport into the third channel of the ``warp`` image. Both signals are smooth
over σ = W/100 texels, so they are computed on a grid of at most :data:`MAX_SIDE` texels a side
(:func:`signal_shape`; at 4K a sixteenth of the work and memory) and resampled bilinearly to the
material's grid, where τ is evaluated with the exact f (``morph.frame.displacement_image``). Formulas:
docs/design/formulas.md, "Structure-aware transition"; the width and the smoothing are compared
by tests/benchmarks/bench_double_images.py and tools/render_transition_crops.py.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SMOOTHING", "MAX_SIDE", "signal_shape", "structure_signal", "transition_times"]

F32 = np.float32
#: σ of the smoothing of the structure signals, as a fraction of the material's width.
SMOOTHING = 1.0 / 100.0
#: Below this standard deviation a height map counts as flat (the albedo's luma is used instead).
FLAT_STD = 1e-4
#: Most texels a side of the grid the structure signals are computed on. At 1K the smoothing σ
#: is 10 texels, so their bilinear resampling to a larger grid changes τ by well under 0.01
#: (tests/engine/morph/test_transition.py compares with τ from full-size signals).
MAX_SIDE = 1024
_LUMA = np.array([0.299, 0.587, 0.114], F32)


def _smooth(x: np.ndarray, sigma: float, wrap: bool) -> np.ndarray:
    """Gaussian smoothing; periodic by FFT when the material tiles (O(n log n) at any σ)."""
    if sigma <= 0:
        return x.astype(np.float64)
    if wrap:
        from scipy.ndimage import fourier_gaussian

        f = np.fft.rfft2(x.astype(np.float64))
        return np.fft.irfft2(fourier_gaussian(f, sigma, n=x.shape[1]), s=x.shape)
    from scipy.ndimage import gaussian_filter

    return gaussian_filter(x.astype(np.float64), sigma, mode="nearest")


def signal_shape(shape: tuple[int, int]) -> tuple[int, int]:
    """The grid of the structure signals of a material on ``shape``.

    Parameters
    ----------
    shape : (int, int)
        The material's (H, W).

    Returns
    -------
    (int, int)
        ``shape`` itself when neither side exceeds :data:`MAX_SIDE`, else ``shape`` scaled down
        (aspect kept) so that its longer side is :data:`MAX_SIDE`.
    """
    H, W = (int(n) for n in shape)
    longest = max(H, W)
    if longest <= MAX_SIDE:
        return (H, W)
    k = MAX_SIDE / longest
    return (max(1, round(H * k)), max(1, round(W * k)))


def structure_signal(height: np.ndarray, albedo: np.ndarray | None = None, *, wrap: bool = True) -> np.ndarray:
    """The smoothed, standardised structure signal z of one material (module docstring).

    Parameters
    ----------
    height : (H, W) array_like
    albedo : (H, W, 3) array_like, optional
        Used (its luma) when the height is flat.
    wrap : bool
        The material tiles.

    Returns
    -------
    (h, w) float32 ndarray
        On :func:`signal_shape` of (H, W); zero mean and unit variance (all zeros when both
        signals are flat).
    """
    h = np.asarray(height, F32)
    src = h
    if float(h.std()) < FLAT_STD and albedo is not None:
        src = np.asarray(albedo, F32) @ _LUMA
    small = signal_shape(src.shape)
    if small != src.shape:
        from ..io.materials import resample_image

        src = resample_image(src, small, wrap=wrap)  # anti-aliased: the smoothing below is wider
    s = _smooth(src, SMOOTHING * src.shape[1], wrap)
    std = float(s.std())
    if std < FLAT_STD * 1e-2:
        return np.zeros(src.shape, F32)
    return ((s - s.mean()) / std).astype(F32)


def transition_times(signal_a: np.ndarray, signal_b: np.ndarray, target_uv: np.ndarray,
                     *, wrap: bool = True) -> np.ndarray:
    """τ(p) = Φ((z_A(p) − z_B(f(p)))/√2) at the texel centres p of A's grid.

    Parameters
    ----------
    signal_a : (h, W) ndarray
        :func:`structure_signal` of A at the texels p (all of them, or a band of rows).
    signal_b : (H, W) ndarray
        :func:`structure_signal` of B (the same grid as A's whole signal).
    target_uv : (h, W, 2) ndarray
        f(p) at those texel centres p (UV).
    wrap : bool
        B tiles (Repeat sampling).

    Returns
    -------
    (H, W) float32 ndarray in [0, 1]
    """
    from scipy.special import ndtr

    from . import resample

    H, W = signal_b.shape
    zb = resample.sample(np.ascontiguousarray(signal_b, F32).reshape(-1, 1), (H, W), target_uv[..., 0],
                         target_uv[..., 1], wrap=wrap, filter="bilinear")[0].reshape(target_uv.shape[:-1])
    return ndtr((np.asarray(signal_a, np.float64) - zb) / np.sqrt(2.0)).astype(F32)

