# SPDX-License-Identifier: GPL-3.0-or-later
"""morph_frame (morph/frame.py): endpoints, modes, paper Fig. 6, α maps and bad inputs (paper §5.3)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from matmorpher.matmorpher_addon.morph import frame as morph
from matmorpher.matmorpher_addon.morph import normal_details as nd
from matmorpher.matmorpher_addon.errors import MatMorpherError
from matmorpher.matmorpher_addon.material import Material, MaterialInfo, flat_material
from matmorpher.matmorpher_addon.morph.numpy_ops import NumpyOps, as_vector, from_vector
from matmorpher.matmorpher_addon.transport import identity_grid
from matmorpher.shaders import morph_programs as mp

MAPS = ("albedo", "roughness", "metallic", "height")


def smooth_grid(n: int = 17, amp: float = 0.04) -> np.ndarray:
    """A periodic-border, fold-free, non-identity transport grid."""
    t = np.linspace(0.0, 1.0, n)
    u, v = np.meshgrid(t, t)
    return np.stack([u + amp * np.sin(2 * np.pi * v) * np.sin(np.pi * u) ** 2,
                     v + amp * np.sin(2 * np.pi * u) * np.sin(np.pi * v) ** 2], -1)


@pytest.fixture(scope="module")
def real_pair(materials_root):
    from matmorpher.matmorpher_addon.io import materials as io_materials

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a, b = io_materials.load_pair(materials_root / "paving_stones_130", materials_root / "metal_plates_006",
                                     resolution=256)
    return a, b, morph.precompute(a), morph.precompute(b)


def synthetic_material(h, w, seed, name):
    rng = np.random.default_rng(seed)
    r, c = np.mgrid[0:h, 0:w].astype(np.float64)
    hgt = 0.5 + 0.25 * np.sin(2 * np.pi * (2 * c / w + seed * r / h)) + 0.05 * rng.random((h, w))
    normal = nd.add_details(nd.coarse_normal(hgt.astype(np.float32), 0.3),
                            np.dstack([rng.normal(0, 0.1, (h, w, 2)), np.ones((h, w))]).astype(np.float32))
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    return Material(albedo=rng.random((h, w, 3)).astype(np.float32), normal=normal.astype(np.float32),
                    roughness=rng.random((h, w)).astype(np.float32), metallic=(rng.random((h, w)) > 0.5).astype(np.float32),
                    height=hgt.astype(np.float32), info=MaterialInfo(name=name))


def mean_errors(m, ref):
    errs = {k: float(np.abs(getattr(m, k) - getattr(ref, k)).mean()) * 255 for k in MAPS}
    errs["normal_deg"] = float(nd.angle_deg(m.normal, ref.normal).mean())
    return errs


@pytest.mark.parametrize("mode, inverse", [("full", "raster"), ("warp", "raster"), ("linear", "raster"),
                                           ("full", "fixed_point"), ("warp", "fixed_point")])
def test_endpoints_return_the_inputs(real_pair, mode, inverse):
    a, b, pa, pb = real_pair
    s = morph.MorphSettings(mode=mode, inverse=inverse)
    for alpha, ref in ((0.0, a), (1.0, b)):
        m = morph.morph_frame(a, b, smooth_grid(), alpha, s, pa, pb)
        m.validate()
        e = mean_errors(m, ref)
        assert all(e[k] <= 1.0 for k in MAPS), (mode, alpha, e)
        assert e["normal_deg"] <= 0.5, (mode, alpha, e)


def test_endpoints_ycbcr_and_map_alpha(real_pair):
    a, b, pa, pb = real_pair
    s = morph.MorphSettings(color_space="ycbcr")
    for alpha, ref in ((0.0, a), (1.0, b)):
        m = morph.morph_frame(a, b, smooth_grid(), np.full(a.shape, alpha, np.float32), s, pa, pb)
        e = mean_errors(m, ref)
        assert all(e[k] <= 1.0 for k in MAPS) and e["normal_deg"] <= 0.5, (alpha, e)


def test_middle_is_a_real_blend_and_modes_differ(real_pair):
    a, b, pa, pb = real_pair
    # the paper's blend (the uniform transition): the same ratio at every texel
    outs = {mode: morph.morph_frame(a, b, smooth_grid(), 0.5, morph.MorphSettings(mode=mode, transition="uniform"),
                                    pa, pb)
            for mode in ("full", "warp", "linear")}
    for m in outs.values():
        assert np.all(np.isfinite(m.albedo)) and np.all(np.isfinite(m.normal))
        np.testing.assert_allclose(np.linalg.norm(m.normal, axis=-1), 1.0, atol=1e-4)
        assert 0.0 <= m.albedo.min() and m.albedo.max() <= 1.0
    lin = outs["linear"]
    np.testing.assert_allclose(lin.height, 0.5 * (a.height + b.height), atol=1e-6)
    np.testing.assert_allclose(lin.roughness, 0.5 * (a.roughness + b.roughness), atol=1e-6)
    assert np.abs(outs["full"].albedo - lin.albedo).mean() > 2 / 255
    assert np.abs(outs["warp"].height - lin.height).mean() > 1 / 255  # the warp moved things
    np.testing.assert_allclose(outs["full"].height, outs["warp"].height, atol=1e-6)  # same fetches
    # √(mean of squares) ≥ mean: squared-space roughness is never below the plain blend
    assert np.all(outs["full"].roughness >= outs["warp"].roughness - 1e-5)


def test_roughness_squared_and_metallic_linear_identity_grid():
    a = synthetic_material(32, 32, 1, "a")
    b = synthetic_material(32, 32, 2, "b")
    m = morph.morph_frame(a, b, identity_grid(9), 0.3, morph.MorphSettings(mode="full", transition="uniform"))
    np.testing.assert_allclose(m.roughness, np.sqrt(0.7 * a.roughness ** 2 + 0.3 * b.roughness ** 2), atol=1e-5)
    np.testing.assert_allclose(m.metallic, 0.7 * a.metallic + 0.3 * b.metallic, atol=1e-6)
    np.testing.assert_allclose(m.height, 0.7 * a.height + 0.3 * b.height, atol=1e-6)


def plateau_pair(h=16, w=256, slope=10.0, ramp=40):
    """Paper Fig. 6: A flat, B with plateaus joined by ramps of slope h/d = ``slope`` (in normal units)."""
    x = np.arange(w, dtype=np.float64)
    up = np.clip((x - 40) / ramp, 0, 1)
    down = np.clip((x - 150) / ramp, 0, 1)
    profile = 0.1 + 0.6 * (up - down)  # low plateau, ramp up, high plateau, ramp down
    hb = np.tile(profile, (h, 1)).astype(np.float32)
    factor = 8 * (0.6 / ramp) / slope  # Sobel slope / factor = slope on the ramps
    b = flat_material(h, w, "plateau")
    b.height = hb
    b.normal = nd.coarse_normal(hb, factor)
    a = flat_material(h, w, "flat")
    a.height = np.full((h, w), 0.1, np.float32)
    return a, b, factor


def test_fig6_reoriented_slope_follows_linear_geometry_slerp_does_not():
    a, b, factor = plateau_pair()
    pa, pb = morph.precompute(a), morph.precompute(b)
    assert pb.height_factor.factor == pytest.approx(factor, rel=0.01)
    col = 60  # middle of the rising ramp (40 … 80)
    for alpha in (0.25, 0.5, 0.75):
        m = morph.morph_frame(a, b, identity_grid(5), alpha, morph.MorphSettings(mode="full", transition="uniform"),
                              pa, pb)
        n = m.normal[8, col]
        theta = math.degrees(math.atan2(math.hypot(n[0], n[1]), n[2]))
        expected = math.degrees(math.atan(alpha * 10.0))
        assert abs(theta - expected) < 2.0, (alpha, theta, expected)
        # SLERP of the normal maps gives α·atan(h/d): far from the geometry's slope
        s = from_vector(mp.slerp(NumpyOps({}), as_vector(a.normal[8:9, col:col + 2]),
                                 as_vector(b.normal[8:9, col:col + 2]), alpha))[0, 0]
        theta_s = math.degrees(math.atan2(math.hypot(s[0], s[1]), s[2]))
        assert abs(theta_s - alpha * math.degrees(math.atan(10.0))) < 0.1
        assert abs(theta_s - expected) > 2.0
        # on the plateaus the normal stays flat
        assert nd.angle_deg(m.normal[8, 110], np.float32([0, 0, 1])) < 0.5


def test_alpha_map_blends_per_texel():
    a = synthetic_material(32, 64, 1, "a")
    b = synthetic_material(32, 64, 2, "b")
    amap = np.zeros((32, 64), np.float32)
    amap[:, 32:] = 1.0
    for mode in ("full", "linear"):
        m = morph.morph_frame(a, b, identity_grid(9), amap, morph.MorphSettings(mode=mode, wrap=False))
        left, right = slice(2, 28), slice(36, 62)  # away from the step (bilinear α, Sobel)
        assert np.abs(m.albedo[:, left] - a.albedo[:, left]).mean() < 1 / 255
        assert np.abs(m.albedo[:, right] - b.albedo[:, right]).mean() < 1 / 255
        assert np.abs(m.height[:, right] - b.height[:, right]).max() < 1e-5


def test_alpha_out_of_range_is_clamped_with_a_warning():
    a = synthetic_material(16, 16, 1, "a")
    b = synthetic_material(16, 16, 2, "b")
    pa, pb = morph.precompute(a), morph.precompute(b)
    ref = morph.morph_frame(a, b, smooth_grid(9, 0.02), 1.0, morph.MorphSettings(), pa, pb)
    with pytest.warns(UserWarning, match="outside"):
        m = morph.morph_frame(a, b, smooth_grid(9, 0.02), 1.7, morph.MorphSettings(), pa, pb)
    np.testing.assert_array_equal(m.albedo, ref.albedo)
    amap = np.full((16, 16), -0.5, np.float32)
    with pytest.warns(UserWarning, match="outside"):
        m = morph.morph_frame(a, b, smooth_grid(9, 0.02), amap, morph.MorphSettings(), pa, pb)
    assert np.abs(m.albedo - a.albedo).mean() < 1 / 255


def test_alpha_map_of_another_size_is_resampled_with_a_warning():
    a = synthetic_material(32, 32, 1, "a")
    b = synthetic_material(32, 32, 2, "b")
    with pytest.warns(UserWarning, match="resampled"):
        m = morph.morph_frame(a, b, identity_grid(5), np.full((7, 11), 0.5, np.float32), morph.MorphSettings())
    ref = morph.morph_frame(a, b, identity_grid(5), 0.5, morph.MorphSettings())
    np.testing.assert_allclose(m.albedo, ref.albedo, atol=1e-5)
    assert morph.prepare_alpha(np.ones((7, 11)), (32, 32)).shape == (32, 32)


@pytest.mark.parametrize("bad", [float("nan"), "x", np.full((4, 4), np.inf), np.zeros((2, 2, 2, 2))])
def test_bad_alpha_is_a_clear_error(bad):
    a = synthetic_material(8, 8, 1, "a")
    with pytest.raises(MatMorpherError, match="alpha"):
        morph.morph_frame(a, a, identity_grid(3), bad)


def test_bad_inputs_are_clear_errors():
    a = synthetic_material(16, 16, 1, "a")
    b = synthetic_material(8, 8, 2, "b")
    with pytest.raises(MatMorpherError, match="load_pair"):
        morph.morph_frame(a, b, identity_grid(3), 0.5)
    with pytest.raises(MatMorpherError, match="mode"):
        morph.MorphSettings(mode="fancy")
    with pytest.raises(MatMorpherError, match="colour space"):
        morph.MorphSettings(color_space="hsv")
    folded = identity_grid(5)
    folded[2, 2] = (0.9, 0.9)  # a vertex pushed across its neighbours
    with pytest.raises(MatMorpherError):
        morph.morph_frame(a, a, folded, 1.0)


def test_precompute_cancel_and_stale_precomputation():
    from matmorpher.matmorpher_addon.errors import Cancelled

    a = synthetic_material(16, 16, 1, "a")
    with pytest.raises(Cancelled):
        morph.precompute(a, progress=lambda f, msg: False)
    b = synthetic_material(32, 32, 2, "b")
    stale = morph.precompute(b)  # wrong grid for a: recomputed, not used
    m = morph.morph_frame(a, a, identity_grid(3), 0.0, morph.MorphSettings(), stale, stale)
    assert np.abs(m.albedo - a.albedo).mean() < 1 / 255


def test_program_inputs_fit_eevee_budget(real_pair):
    a, b, pa, pb = real_pair
    for mode in ("full", "warp", "linear"):
        cfg = mp.MorphConfig(mode=mode, alpha_source="image")
        images, luts, cfg2 = morph.program_inputs(pa, pb, cfg, target=smooth_grid(),
                                                  alpha_map=np.zeros(a.shape, np.float32))
        assert set(images) == set(cfg.images()) and set(luts) == set(cfg.luts())
        assert len(images) + len(luts) <= 16
        assert cfg2.height_factor_a == pa.height_factor.factor
        for v in images.values():
            assert v.shape == a.shape + (3,) and v.dtype == np.float32


def test_fixed_point_program_error_against_rasterised_inverse(real_pair):
    """The UV-object path (shaders fixed-point program) against the exact rasterised inverse."""
    from matmorpher.matmorpher_addon.morph import inverse_warp
    from matmorpher.matmorpher_addon.coords import texel_centres_uv
    from matmorpher.matmorpher_addon.morph.evaluate_program import evaluate

    a, _, _, _ = real_pair
    H, W = a.shape
    target = smooth_grid()
    cfg = mp.MorphConfig(fixed_point_iterations=16)
    o = NumpyOps({"warp": morph.displacement_image(target, (H, W))})
    q = texel_centres_uv(H, W).astype(np.float32)
    for alpha in (0.5, 1.0):
        p_fp = evaluate(lambda ops, q: {"p": mp.inverse_fixed_point(ops, q, alpha, cfg)}, o, {"q": q}, (H, W))["p"]
        p_rast = inverse_warp.rasterized_inverse(target, alpha, (H, W))
        d = p_fp[..., :2] - p_rast
        d -= np.round(d)  # periodic
        err = np.abs(d) * np.array([W, H])
        assert err.mean() < 0.1 and err.max() < 0.5, (alpha, err.mean(), err.max())


def test_morph_frame_reports_progress_and_cancels():
    from matmorpher.matmorpher_addon.errors import Cancelled

    a = synthetic_material(64, 64, 1, "a")
    b = synthetic_material(64, 64, 2, "b")
    seen = []
    morph.morph_frame(a, b, smooth_grid(9, 0.02), 0.5, morph.MorphSettings(tile_rows=8),
                      progress=lambda f, m: seen.append(f))
    assert seen and seen[-1] == pytest.approx(1.0) and all(0 <= f <= 1 for f in seen)
    with pytest.raises(Cancelled):
        morph.morph_frame(a, b, smooth_grid(9, 0.02), 0.5, morph.MorphSettings(tile_rows=8),
                          progress=lambda f, m: f < 0.5)


def test_threads_and_tiles_do_not_change_results():
    a = synthetic_material(48, 40, 1, "a")
    b = synthetic_material(48, 40, 2, "b")
    pa, pb = morph.precompute(a), morph.precompute(b)
    ref = morph.morph_frame(a, b, smooth_grid(9, 0.03), 0.4, morph.MorphSettings(threads=1, tile_rows=48), pa, pb)
    for threads, rows in ((2, 5), (3, 7), (1, 1)):
        m = morph.morph_frame(a, b, smooth_grid(9, 0.03), 0.4, morph.MorphSettings(threads=threads, tile_rows=rows),
                              pa, pb)
        for k in ("albedo", "normal", "roughness", "metallic", "height"):
            np.testing.assert_allclose(getattr(m, k), getattr(ref, k), atol=2e-5, err_msg=k)
