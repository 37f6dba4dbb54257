# SPDX-License-Identifier: GPL-3.0-or-later
"""Per-texel transition times for the structure-aware morph (issue 23). Uses no bpy.

The paper's blend mixes A and B with the same ratio α at every texel (§5.3): where the transport
found no counterpart for a structure, both materials' structures show at once, half-visible — a
double image (the paper's own limitation, §7). The ``height`` transition instead gives every
texel p of A's domain a *time* τ(p) ∈ [0, 1] at which it changes from A to B, and blends it with
β = smoothstep((α − τ·(1 − w))/w) (``shaders.morph_programs.transition_ratio``, w the width):
B's raised structures emerge out of A's low ones, as height blending does, and the change is a
front that sweeps the surface instead of a fade. Per texel, β is continuous in α (a finite
width w: no popping), 0 at α = 0 and 1 at α = 1 (endpoints exact); with an α map the painted
α drives the same front.

τ comes from the structure signals of both materials (the height, or the albedo's luma for a
material whose height is flat), each smoothed by a Gaussian of σ = :data:`SMOOTHING` × width
(periodic when the materials tile: the front follows the mesostructures, not texel noise) and
standardised (zero mean, unit variance):

    τ(p) = Φ((z_A(p) − z_B(f(p))) / √2),

Φ the standard normal CDF: a texel where B stands higher than A changes early, one where A stands
higher late, and since the difference of two independent unit variables has variance 2, τ is
spread evenly over [0, 1] (about as much of the surface changes at every α). τ is a function of p
alone — p₂ = f(p₁) does not depend on α — so it is baked once per transport, into the third
channel of the ``warp`` image the programs already sample at p₁ (no extra texture fetch in the
node group). The width and the smoothing were chosen with tests/benchmarks/bench_double_images.py
and the crops of tools/render_transition_crops.py.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SMOOTHING", "structure_signal", "transition_times"]

F32 = np.float32
#: σ of the smoothing of the structure signals, as a fraction of the material's width.
SMOOTHING = 1.0 / 100.0
#: Below this standard deviation a height map counts as flat (the albedo's luma is used instead).
FLAT_STD = 1e-4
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
    (H, W) float32 ndarray
        Zero mean and unit variance (all zeros when both signals are flat).
    """
    h = np.asarray(height, F32)
    src = h
    if float(h.std()) < FLAT_STD and albedo is not None:
        src = np.asarray(albedo, F32) @ _LUMA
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
    signal_a, signal_b : (H, W) ndarray
        :func:`structure_signal` of A and of B (the same grid).
    target_uv : (H, W, 2) ndarray
        f(p) at A's texel centres p (UV); ``signal_a`` is read at p itself.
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
                         target_uv[..., 1], wrap=wrap, filter="bilinear")[0].reshape(H, W)
    return ndtr((np.asarray(signal_a, np.float64) - zb) / np.sqrt(2.0)).astype(F32)
