# SPDX-License-Identifier: GPL-3.0-or-later
"""Gaussianisation, inverse-CDF tables, truncated Gaussian and the histogram-aware blend (paper §5.1)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from matmorpher.matmorpher_addon.morph import histogram_blend as hb
from matmorpher.matmorpher_addon.morph.numpy_ops import NumpyOps, as_vector, from_vector
from matmorpher.shaders import morph_programs as mp


def soft_clip_reference(x, w):
    """Burley's S*(x, W), all four branches, written from docs/design/formulas.md (scalar, float64)."""
    u = min(x, 1.0 - x)
    if u >= 0.5 - 0.25 * w:
        r = (u - 0.5) / w + 0.5
    elif w >= 2.0 / 3.0:
        r = 8 * (1 / w - 1) * (u / (2 - w)) ** 2 + (3 - 2 / w) * u / (2 - w)
    elif u >= 0.5 - 0.75 * w:
        r = ((u - (0.5 - 0.75 * w)) / w) ** 2
    else:
        r = 0.0
    return r if x <= 0.5 else 1.0 - r


def test_truncated_gaussian_cdf_and_inverse():
    x = np.linspace(0, 1, 1001)
    t = hb.truncated_gaussian_cdf(x)
    assert t[0] == pytest.approx(0.0, abs=1e-15) and t[-1] == pytest.approx(1.0, abs=1e-15)
    assert t[500] == pytest.approx(0.5, abs=1e-15)
    assert np.all(np.diff(t) > 0)
    np.testing.assert_allclose(hb.truncated_gaussian_inv(t), x, atol=1e-9)
    # independent: the truncated normal of scipy.stats
    from scipy.stats import truncnorm

    ref = truncnorm.cdf(x, (0 - 0.5) * 6, (1 - 0.5) * 6, loc=0.5, scale=1 / 6)
    np.testing.assert_allclose(t, ref, atol=1e-12)


def test_t_table_is_accurate_with_linear_interpolation():
    table = hb.t_table()
    assert table.shape == (4096,) and table.dtype == np.float32
    ops = NumpyOps({}, {"T": table})
    x = np.random.default_rng(1).random((64, 64)).astype(np.float32)
    err = np.abs(ops.lut("T", x, 0) - hb.truncated_gaussian_cdf(x))
    assert err.max() < 2e-6  # float32 storage dominates the 7e-8 interpolation error


def test_gaussianised_channel_is_truncated_gaussian_and_lut_round_trips():
    rng = np.random.default_rng(0)
    img = rng.beta(2, 5, size=(512, 512)).astype(np.float32)  # continuous, skewed
    r = hb.gaussianise_channel(img)
    g = r.gauss
    assert g.dtype == np.float32 and g.shape == img.shape
    # the empirical CDF of G matches T (Kolmogorov–Smirnov distance)
    gs = np.sort(g.ravel())
    emp = np.arange(1, gs.size + 1) / gs.size
    assert np.abs(emp - hb.truncated_gaussian_cdf(gs)).max() < 2e-3
    assert abs(g.std() - 0.1642) < 0.003  # std of N(½, ⅙) truncated to [0, 1]
    # round trip LUT⁻¹(T(G(I))) = I within the bin (1/4096) on a continuous image; in the
    # sparse tail the 4096-entry table is coarser than the bins (a few texels, ≤ 0.03)
    ops = NumpyOps({}, {"T": hb.t_table(), "L": r.lut})
    back = ops.lut("L", ops.lut("T", g, 0), 0)
    err = np.abs(back - img) * 4096
    assert err.mean() < 0.5 and np.percentile(err, 99) < 1.0 and err.max() < 0.03 * 4096


def test_lut_round_trip_on_8bit_rgb():
    rng = np.random.default_rng(2)
    img = (np.round(rng.beta(2, 3, size=(256, 256, 3)) * 255) / 255).astype(np.float32)
    g = hb.gaussianise(img, "rgb")
    assert g.gauss.shape == img.shape and g.lut.shape == (4096, 3)
    ops = NumpyOps({}, {"T": hb.t_table(), "L": g.lut})
    for c in range(3):
        back = ops.lut("L", ops.lut("T", g.gauss[..., c], 0), c)
        assert np.abs(back - img[..., c]).mean() < 0.2 / 255


def test_gaussianisation_sorts_nothing(monkeypatch):
    """O(pixels): histograms and table lookups only — any sort would fail here."""
    def forbidden(*a, **k):
        raise AssertionError("gaussianisation must not sort")

    img = np.random.default_rng(3).random((128, 128, 3)).astype(np.float32)
    for name in ("sort", "argsort", "partition", "argpartition", "unique", "percentile", "quantile", "median"):
        monkeypatch.setattr(np, name, forbidden)
    hb.gaussianise(img, "rgb")
    hb.gaussianise(img, "ycbcr")


def test_gaussianisation_cost_is_linear_in_pixels():
    """Doubling the pixels must not cost much more than double (no n log n sort, no quadratic step)."""
    import time

    rng = np.random.default_rng(4)
    small = rng.random((512, 512, 3)).astype(np.float32)
    big = rng.random((1024, 1024, 3)).astype(np.float32)

    def best(img, n=5):
        ts = []
        for _ in range(n):
            t0 = time.perf_counter()
            hb.gaussianise(img)
            ts.append(time.perf_counter() - t0)
        return min(ts)

    best(small, 1)
    ratio = best(big) / best(small)
    assert ratio < 8.0, f"4x the pixels cost {ratio:.1f}x (shared CPU: loose bound)"


def test_ycbcr_round_trip_and_mode():
    rng = np.random.default_rng(5)
    rgb = rng.random((64, 64, 3)).astype(np.float32)
    np.testing.assert_allclose(hb.ycbcr_to_rgb(hb.rgb_to_ycbcr(rgb)), rgb, atol=2e-5)
    ycc = hb.rgb_to_ycbcr(np.array([1.0, 1.0, 1.0], np.float32))
    np.testing.assert_allclose(ycc, [1.0, 0.5, 0.5], atol=1e-5)
    # the program's conversion is the same as the module's
    ops = NumpyOps({})
    y = hb.rgb_to_ycbcr(rgb)
    back = from_vector(mp.ycbcr_to_rgb(ops, y[..., 0], y[..., 1], y[..., 2]))
    np.testing.assert_allclose(back, rgb, atol=2e-5)
    g = hb.gaussianise(rgb, "ycbcr")
    np.testing.assert_allclose(g.gauss[..., 1:], y[..., 1:], atol=1e-6)


@pytest.mark.parametrize("w", [1 / math.sqrt(2), 0.75, 0.9, 1.0])
def test_soft_clip_program_matches_formula(w):
    x = np.linspace(0, 1, 2001).astype(np.float32)
    ops = NumpyOps({})
    got = mp.soft_clip(ops, x, np.full_like(x, w))
    ref = np.array([soft_clip_reference(float(v), w) for v in x])
    np.testing.assert_allclose(got, ref, atol=2e-6)
    assert np.all(np.diff(got) >= -1e-6)  # monotone
    if w == 1.0:
        np.testing.assert_allclose(got, x, atol=1e-6)  # identity at the endpoints of the blend


def test_blend_weight_never_below_two_thirds():
    """The program builds only the W ≥ 2/3 branches of S*: W(α) ≥ 1/√2 for every α."""
    a = np.linspace(0, 1, 1001).astype(np.float32)
    w = mp.blend_weight(NumpyOps({}), a)
    assert w.min() >= 1 / math.sqrt(2) - 1e-6 > 2 / 3


def test_histogram_blend_endpoints_and_contrast():
    rng = np.random.default_rng(6)
    a = (np.round(rng.beta(2, 5, size=(128, 128, 3)) * 255) / 255).astype(np.float32)
    b = (np.round(rng.beta(5, 2, size=(128, 128, 3)) * 255) / 255).astype(np.float32)
    ga, gb = hb.gaussianise(a), hb.gaussianise(b)
    ops = NumpyOps({}, {"A.lut_rgb": ga.lut, "B.lut_rgb": gb.lut, "T": hb.t_table()})
    cfg = mp.MorphConfig()
    g1, g2 = as_vector(ga.gauss), as_vector(gb.gauss)

    def blend(alpha):
        return from_vector(mp.blend_albedo_histogram(ops, g1, g2, alpha, cfg))

    out0, out1 = blend(0.0), blend(1.0)
    assert np.abs(out0 - a).mean() < 1 / 255 and np.abs(out1 - b).mean() < 1 / 255
    half = blend(0.5)
    ref = 0.5 * (a.std(axis=(0, 1)) + b.std(axis=(0, 1)))
    assert np.all(half.std(axis=(0, 1)) >= 0.95 * ref)
    assert np.all((0.5 * (a + b)).std(axis=(0, 1)) < 0.85 * ref)


def _std_ratio(m, a, b, alpha=0.5):
    ref = (1 - alpha) * a.albedo.std(axis=(0, 1)) + alpha * b.albedo.std(axis=(0, 1))
    return m.albedo.std(axis=(0, 1)) / ref


def test_histogram_blend_keeps_contrast_on_real_materials(shared_set):
    """Two real sets at α = 0.5: full keeps ≥ 95% of the interpolated std (RGB; YCbCr ≥ 94%), linear < 85%.

    Measured on the identity grid, so the figure is the blend's alone: a warp also
    resamples both inputs bilinearly between texels, which lowers the std of every
    mode alike (reported by the second half of this test).
    """
    from matmorpher.matmorpher_addon.io import materials as io_materials
    from matmorpher.matmorpher_addon.morph import frame as morph
    from matmorpher.matmorpher_addon.transport import identity_grid

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a, b = io_materials.load_pair(shared_set("paving_stones_130"), shared_set("wood_floor_040"), resolution=512)
    pa, pb = morph.precompute(a, color_spaces=("rgb", "ycbcr")), morph.precompute(b, color_spaces=("rgb", "ycbcr"))
    grid = identity_grid(17)
    linear = morph.morph_frame(a, b, grid, 0.5, morph.MorphSettings(mode="linear"), pa, pb)
    rl = _std_ratio(linear, a, b)
    assert np.all(rl < 0.85), rl
    # YCbCr (the default) histogram-blends the luma only and mixes the chroma linearly, which
    # costs ~1% of the per-channel std here (measured 0.954, 0.948, 0.977; RGB ≥ 0.95)
    for cs, floor in (("rgb", 0.95), ("ycbcr", 0.94)):
        full = morph.morph_frame(a, b, grid, 0.5, morph.MorphSettings(mode="full", color_space=cs,
                                                                      transition="uniform"), pa, pb)
        rf = _std_ratio(full, a, b)
        assert np.all(rf >= floor), (cs, rf)
    # with a real warp, full still keeps far more contrast than the plain warp
    t = np.linspace(0, 1, 17)
    u, v = np.meshgrid(t, t)
    warped = np.stack([u + 0.03 * np.sin(2 * np.pi * v) * np.sin(np.pi * u) ** 2,
                       v + 0.03 * np.sin(2 * np.pi * u) * np.sin(np.pi * v) ** 2], -1)
    fw = morph.morph_frame(a, b, warped, 0.5, morph.MorphSettings(mode="full", transition="uniform"), pa, pb)
    ww = morph.morph_frame(a, b, warped, 0.5, morph.MorphSettings(mode="warp"), pa, pb)
    assert np.all(_std_ratio(fw, a, b) > _std_ratio(ww, a, b) + 0.1)


def test_out_of_range_values_go_to_the_end_bins():
    img = np.random.default_rng(7).uniform(-0.5, 1.5, size=(64, 64, 3)).astype(np.float32)
    g = hb.gaussianise(img)
    assert np.all(np.isfinite(g.gauss)) and g.gauss.min() >= 0 and g.gauss.max() <= 1
    assert g.lut.min() >= 0 and g.lut.max() <= 1
    low = img[..., 0] < 0
    assert np.ptp(g.gauss[..., 0][low]) == 0  # all below-range texels share the first bin
