# SPDX-License-Identifier: GPL-3.0-or-later
"""The double-image measure on known cases (matmorpher_addon/morph/double_images.py).

A cross-fade of two unrelated patterns must score as fully double, a hard spatial switch and a
pure warp of one pattern as single; the last through the morph itself (a material and its own
warped copy, the exact transport between them).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from matmorpher.matmorpher_addon.morph import double_images as di
from matmorpher.matmorpher_addon.morph import frame as morph
from matmorpher.matmorpher_addon.coords import texel_centres_uv
from matmorpher.matmorpher_addon.material import Material, MaterialInfo
from matmorpher.matmorpher_addon.io.normal_maps import normals_from_height

N = 384


def noise(seed: int, channels: int = 4, scale: float = 3.0) -> np.ndarray:
    """Band-limited periodic noise, standardised, (N, N, channels)."""
    r = np.random.default_rng(seed).standard_normal((N, N, channels))
    x = gaussian_filter(r, (scale, scale, 0), mode="wrap")
    return (x - x.mean()) / x.std()


@pytest.fixture(scope="module")
def two_patterns():
    return noise(1), noise(2)


@pytest.mark.parametrize("alpha, low, high", [(0.0, 0.0, 0.01), (0.25, 0.6, 0.8), (0.5, 0.88, 1.0),
                                              (0.75, 0.6, 0.8), (1.0, 0.0, 0.01)])
def test_cross_fade_of_unrelated_patterns_is_double(two_patterns, alpha, low, high):
    a, b = two_patterns
    res = di.double_image_score((1 - alpha) * a + alpha * b, a, b)
    # 4α(1 − α) times the sources' distinctness (≈ 0.95 for independent noise in a 2-texel window)
    assert low <= res.score <= high, res.score
    assert res.share_b == pytest.approx(alpha, abs=0.02)


def test_hard_switch_is_single(two_patterns):
    a, b = two_patterns
    x = np.arange(N)[None, :, None]
    half = np.where(x < N // 2, a, b)
    assert di.double_image_score(half, a, b).score < 0.03
    blocks = np.where(((np.arange(N)[:, None, None] // 96 + x // 96) % 2) == 0, a, b)
    assert di.double_image_score(blocks, a, b).score < 0.15   # only within a window of the seams


def test_fine_patchwork_is_double(two_patterns):
    """Salt-and-pepper of A and B texels: every texel single, the picture a superposition."""
    a, b = two_patterns
    mask = np.random.default_rng(3).random((N, N, 1)) < 0.5
    assert di.double_image_score(np.where(mask, a, b), a, b).score > 0.8


def test_identical_sources_are_never_double(two_patterns):
    a, _ = two_patterns
    assert di.double_image_score(a, a, 1.01 * a + 0.02).score < 1e-3


def test_shapes_must_agree(two_patterns):
    a, b = two_patterns
    with pytest.raises(ValueError, match="shape"):
        di.double_image_score(a, a, b[:10])


def _pattern(uv: np.ndarray) -> np.ndarray:
    """An analytic periodic height pattern, exact at any UV."""
    u, v = uv[..., 0], uv[..., 1]
    h = (np.sin(2 * np.pi * (5 * u + 2 * v)) + 0.7 * np.sin(2 * np.pi * (-3 * u + 7 * v) + 1.0)
         + 0.5 * np.sin(2 * np.pi * (11 * u + 4 * v) + 2.0))
    return (0.5 + h / 5.0).astype(np.float32)


def _disp(uv: np.ndarray, amp: float) -> np.ndarray:
    u, v = uv[..., 0], uv[..., 1]
    return np.stack([amp * np.sin(2 * np.pi * v) * np.sin(np.pi * u) ** 2,
                     amp * np.sin(2 * np.pi * u) * np.sin(np.pi * v) ** 2], -1)


def _material(h: np.ndarray, name: str) -> Material:
    albedo = np.stack([0.2 + 0.6 * h, 0.3 + 0.4 * h, 0.5 - 0.3 * h], -1).clip(0, 1).astype(np.float32)
    return Material(albedo=albedo, normal=normals_from_height(h), roughness=np.full_like(h, 0.5),
                    metallic=np.zeros_like(h), height=h, info=MaterialInfo(name=name))


def test_pure_warp_of_one_pattern_is_single():
    """B is A's pattern pulled along a known warp f; with f as the transport, every frame's two
    sources show the same structure (single), while the linear mix of A and B is double."""
    size, amp, n = 256, 0.08, 33
    uv = texel_centres_uv(size, size).astype(np.float64)
    a = _material(_pattern(uv), "A")
    p = uv.copy()                       # B(y) = A(f⁻¹(y)): fixed point p = y − d(p) (a contraction)
    for _ in range(60):
        p = uv - _disp(p, amp)
    b = _material(_pattern(p), "B")
    t = np.linspace(0.0, 1.0, n)
    rest = np.stack(np.meshgrid(t, t), -1)
    target = rest + _disp(rest, amp)
    settings = morph.MorphSettings(transition="uniform")   # the paper's blend: aligned, so single
    frame = morph.morph_frame(a, b, target, 0.5, settings)
    sa, sb = di.warped_sources(a, b, target, 0.5, settings)
    warped = di.pair_scores(frame, sa, sb)["all"]
    lin_settings = morph.MorphSettings(mode="linear")
    lin = morph.morph_frame(a, b, target, 0.5, lin_settings)
    la, lb = di.warped_sources(a, b, target, 0.5, lin_settings)
    linear = di.pair_scores(lin, la, lb)["all"]
    assert warped < 0.05, warped
    assert linear > 0.5, linear
