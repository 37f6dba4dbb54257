# SPDX-License-Identifier: GPL-3.0-or-later
"""The structure-aware ("height") transition of the full mode (matmorpher_addon/morph/transition.py)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from matmorpher.matmorpher_addon.morph import double_images as di
from matmorpher.matmorpher_addon.morph import frame as morph
from matmorpher.matmorpher_addon.morph import transition
from matmorpher.matmorpher_addon.coords import texel_centres_uv
from matmorpher.matmorpher_addon.material import Material, MaterialInfo
from matmorpher.matmorpher_addon.io.normal_maps import normals_from_height
from matmorpher.matmorpher_addon.morph.numpy_ops import NumpyOps
from matmorpher.matmorpher_addon.transport import identity_grid
from matmorpher.shaders import morph_programs as mp

MAPS = ("albedo", "normal", "roughness", "metallic", "height")


def smooth_grid(n: int = 17, amp: float = 0.03) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)
    u, v = np.meshgrid(t, t)
    return np.stack([u + amp * np.sin(2 * np.pi * v) * np.sin(np.pi * u) ** 2,
                     v + amp * np.sin(2 * np.pi * u) * np.sin(np.pi * v) ** 2], -1)


def material(height: np.ndarray, tint, name: str, seed: int) -> Material:
    rng = np.random.default_rng(seed)
    h = height.astype(np.float32)
    albedo = (np.stack([t * (0.4 + 0.6 * h) for t in tint], -1) + 0.05 * rng.random(h.shape + (3,)))
    return Material(albedo=albedo.clip(0, 1).astype(np.float32), normal=normals_from_height(h),
                    roughness=(0.3 + 0.4 * h).astype(np.float32), metallic=np.zeros_like(h), height=h,
                    info=MaterialInfo(name=name))


def noise(size: int, seed: int, scale: float) -> np.ndarray:
    x = gaussian_filter(np.random.default_rng(seed).standard_normal((size, size)), scale, mode="wrap")
    return ((x - x.min()) / (x.max() - x.min())).astype(np.float32)


@pytest.fixture(scope="module")
def pair():
    a = material(noise(128, 1, 6), (0.2, 0.5, 0.8), "A", 1)
    b = material(noise(128, 2, 4), (0.8, 0.5, 0.2), "B", 2)
    return a, b, morph.precompute(a), morph.precompute(b)


def test_structure_signal_is_standardised_and_periodic():
    h = noise(96, 3, 5)
    z = transition.structure_signal(h, wrap=True)
    assert abs(float(z.mean())) < 1e-4 and float(z.std()) == pytest.approx(1.0, abs=1e-4)
    # tileable: the signal of the shifted map is the shifted signal (the smoothing wraps around)
    np.testing.assert_allclose(transition.structure_signal(np.roll(h, (17, 40), (0, 1))),
                               np.roll(z, (17, 40), (0, 1)), atol=1e-4)


def test_flat_height_falls_back_to_the_albedo_and_flat_everything_to_zero():
    flat = np.full((32, 32), 0.5, np.float32)
    albedo = np.repeat(noise(32, 4, 2)[..., None], 3, 2)
    z = transition.structure_signal(flat, albedo)
    assert float(z.std()) == pytest.approx(1.0, abs=1e-3)
    assert not np.any(transition.structure_signal(flat, np.full((32, 32, 3), 0.3, np.float32)))


def test_times_spread_evenly_over_the_unit_interval():
    za = transition.structure_signal(noise(256, 5, 4))
    zb = transition.structure_signal(noise(256, 6, 4))
    uv = texel_centres_uv(256, 256)
    tau = transition.transition_times(za, zb, uv)
    assert 0.0 <= tau.min() and tau.max() <= 1.0
    counts = np.histogram(tau, bins=4, range=(0, 1))[0] / tau.size
    assert np.all(np.abs(counts - 0.25) < 0.08), counts
    # B higher than A changes early (small τ), A higher late
    assert tau[zb > za + 1].mean() < 0.3 and tau[za > zb + 1].mean() > 0.7


def test_ratio_is_continuous_monotone_and_exact_at_the_ends():
    cfg = mp.MorphConfig(transition="height")
    tau = np.linspace(0.0, 1.0, 101, dtype=np.float32).reshape(1, 101)
    warp = np.zeros((1, 101, 3), np.float32)
    warp[..., 2] = tau
    ops = NumpyOps({"warp": warp})
    u = (np.arange(101, dtype=np.float32) + 0.5) / 101
    p1 = np.stack([u, np.full_like(u, 0.5), np.zeros_like(u)]).reshape(3, 1, 101)
    prev = None
    alphas = np.linspace(0.0, 1.0, 201)
    for al in alphas:
        ops.begin_tile((1, 101))
        beta = np.asarray(mp.transition_ratio(ops, p1, np.full((1, 101), al, np.float32), cfg))
        assert 0.0 <= beta.min() and beta.max() <= 1.0
        if al == 0.0:
            assert not beta.any()
        if al == 1.0:
            assert np.all(beta == 1.0)
        if prev is not None:
            step = beta - prev
            assert step.min() >= -1e-6                                   # monotone in α
            assert step.max() <= 1.5 / cfg.transition_width * (alphas[1] - alphas[0]) + 1e-5   # no popping
        prev = beta
    # uniform: β = α
    ops.begin_tile((1, 101))
    assert mp.transition_ratio(ops, p1, 0.3, mp.MorphConfig(transition="uniform")) == 0.3


@pytest.mark.parametrize("alpha", [0.0, 1.0])
def test_endpoints_are_exact(pair, alpha):
    a, b, pa, pb = pair
    m = morph.morph_frame(a, b, smooth_grid(), alpha, morph.MorphSettings(), pa, pb)
    ref = morph.morph_frame(a, b, smooth_grid(), alpha, morph.MorphSettings(transition="uniform"), pa, pb)
    for k in MAPS:
        np.testing.assert_array_equal(getattr(m, k), getattr(ref, k))


def test_middle_frame_is_a_front_and_not_a_fade(pair):
    a, b, pa, pb = pair
    s = morph.MorphSettings()
    m = morph.morph_frame(a, b, smooth_grid(), 0.5, s, pa, pb)
    u = morph.morph_frame(a, b, smooth_grid(), 0.5, morph.MorphSettings(transition="uniform"), pa, pb)
    sa, sb = di.warped_sources(a, b, smooth_grid(), 0.5, s)
    front, fade = di.pair_scores(m, sa, sb)["all"], di.pair_scores(u, sa, sb)["all"]
    # (at 128 px the fronts' seams weigh more than at 1K, where the benchmark asks for a third)
    assert fade > 0.8 and front < fade / 2, (front, fade)
    # most texels are (nearly) pure A or pure B, about half each
    hb = np.abs(m.height - sb["height"]) < 0.02
    ha = np.abs(m.height - sa["height"]) < 0.02
    assert (ha | hb).mean() > 0.6 and 0.3 < hb.mean() < 0.7


def test_raised_structures_of_b_emerge_first():
    """A flat, B a raised disc: early in the morph only the disc shows B."""
    n = 64
    y, x = np.mgrid[0:n, 0:n]
    disc = np.clip(1.5 - np.hypot(x - 32, y - 32) / 8.0, 0, 1).astype(np.float32)
    flat = np.full((n, n), 0.5, np.float32)
    a = Material(albedo=np.full((n, n, 3), 0.4, np.float32), normal=normals_from_height(flat),
                 roughness=flat.copy(), metallic=np.zeros_like(flat), height=flat, info=MaterialInfo(name="A"))
    b = material(disc, (0.8, 0.5, 0.2), "B", 4)
    m = morph.morph_frame(a, b, identity_grid(9), 0.3, morph.MorphSettings())
    centre = np.hypot(x - 32, y - 32) < 4
    far = np.hypot(x - 32, y - 32) > 20
    assert np.abs(m.albedo[centre] - b.albedo[centre]).max() < 0.02
    assert np.abs(m.albedo[far] - a.albedo[far]).max() < 0.02


def test_thirty_frames_have_no_jumps(pair):
    a, b, pa, pb = pair
    frames = [morph.morph_frame(a, b, smooth_grid(), float(al), morph.MorphSettings(), pa, pb)
              for al in np.linspace(0, 1, 30)]
    for k in ("albedo", "height", "roughness"):
        seq = np.stack([getattr(f, k) for f in frames])
        rng = seq.max() - seq.min()
        assert np.abs(np.diff(seq, axis=0)).max() <= 0.25 * rng, k


def test_painted_alpha_map_drives_the_front(pair):
    a, b, pa, pb = pair
    amap = np.zeros(a.shape, np.float32)
    amap[:, 64:] = 1.0
    amap = gaussian_filter(amap, 3, mode="wrap")
    m = morph.morph_frame(a, b, identity_grid(9), amap, morph.MorphSettings(), pa, pb)
    # (an α map of 0 or 1 is exact up to the inverse-CDF tables, < 1/255, as in the uniform blend)
    np.testing.assert_allclose(m.albedo[:, 10:20], a.albedo[:, 10:20], atol=1e-3)
    np.testing.assert_allclose(m.albedo[:, 80:100], b.albedo[:, 80:100], atol=1e-3)
    # half-way α painted: about half the texels are B there (a front), not all half-mixed
    half = morph.morph_frame(a, b, identity_grid(9), np.full(a.shape, 0.5, np.float32), morph.MorphSettings(), pa, pb)
    one = morph.morph_frame(a, b, identity_grid(9), 0.5, morph.MorphSettings(), pa, pb)
    np.testing.assert_allclose(half.albedo, one.albedo, atol=2e-5)


def test_uniform_is_the_paper_blend(pair):
    """--transition uniform runs the programs' uniform configuration (the paper's §5.3 blend)."""
    a, b, pa, pb = pair
    m = morph.morph_frame(a, b, identity_grid(5), 0.3, morph.MorphSettings(transition="uniform"), pa, pb)
    np.testing.assert_allclose(m.height, 0.7 * a.height + 0.3 * b.height, atol=1e-6)
    with pytest.raises(Exception, match="transition"):
        morph.MorphSettings(transition="fade")


def test_structure_signals_live_on_a_grid_of_at_most_max_side():
    assert transition.signal_shape((512, 1024)) == (512, 1024)
    assert transition.signal_shape((4096, 4096)) == (transition.MAX_SIDE,) * 2
    assert transition.signal_shape((2048, 4096)) == (transition.MAX_SIDE // 2, transition.MAX_SIDE)
    z = transition.structure_signal(noise(2048, 3, 12)[:, :1024].copy(), wrap=False)
    assert z.shape == (1024, 512)
    assert abs(float(z.mean())) < 1e-4 and abs(float(z.std()) - 1.0) < 1e-3


def test_times_from_capped_signals_match_times_at_full_size(monkeypatch):
    """At 2K (signals on 1K, τ resampled ×2) τ stays within 0.01 of τ computed from full-size signals."""
    size = 2048
    rng = np.random.default_rng(0)
    ha = noise(size, 1, 24) + 0.2 * rng.random((size, size), np.float32)   # structures and texel grain
    hb = noise(size, 2, 16) + 0.2 * rng.random((size, size), np.float32)
    grid = smooth_grid(129, 0.02)
    capped_signals = transition.structure_signal(ha), transition.structure_signal(hb)
    assert capped_signals[0].shape == (1024, 1024)
    capped = morph.displacement_image(grid, (size, size), capped_signals)[..., 2]
    monkeypatch.setattr(transition, "MAX_SIDE", 1 << 20)
    full_signals = transition.structure_signal(ha), transition.structure_signal(hb)
    assert full_signals[0].shape == (size, size)
    full = morph.displacement_image(grid, (size, size), full_signals)[..., 2]
    diff = np.abs(capped - full)
    assert diff.max() < 0.01 and diff.mean() < 0.002, (diff.max(), diff.mean())
    assert capped.min() >= 0.0 and capped.max() <= 1.0
