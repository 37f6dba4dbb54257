# SPDX-License-Identifier: GPL-3.0-or-later
"""The NumPy backend of the shaders op set: op semantics, sampling convention, tiling, the warp programs."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from matmorpher.matmorpher_addon.morph import normal_details as nd
from matmorpher.matmorpher_addon.coords import texel_centres_uv, uv_to_pixel_xy
from matmorpher.matmorpher_addon.morph.numpy_ops import NumpyOps, as_vector, from_vector
from matmorpher.matmorpher_addon.morph.evaluate_program import evaluate
from matmorpher.shaders import morph_programs as mp
from matmorpher.shaders import ops as ops_mod

SHADERS = Path(__file__).resolve().parents[3] / "shaders"


def test_backend_implements_every_op():
    assert ops_mod.missing_ops(NumpyOps({})) == []
    assert isinstance(NumpyOps({}), ops_mod.Ops)


def test_shaders_import_neither_numpy_nor_bpy():
    for path in SHADERS.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""] if node.level == 0 else []
            for n in names:
                assert n.split(".")[0] not in ("numpy", "bpy", "scipy", "matmorpher"), (path.name, n)


def test_op_semantics_match_blender_nodes():
    o = NumpyOps({})
    x = np.array([[-2.0, -0.5, 0.0, 0.5, 2.0]], np.float32)  # values are 2-D tiles
    np.testing.assert_array_equal(o.div(x, np.array([[1, 0, 2, 0, 4]], np.float32)), [[-2, 0, 0, 0, 0.5]])
    np.testing.assert_array_equal(o.sqrt(x), [[0, 0, 0, np.sqrt(0.5, dtype=np.float32), np.sqrt(2, dtype=np.float32)]])
    np.testing.assert_allclose(o.acos(x), np.arccos(np.clip(x, -1, 1)))
    np.testing.assert_array_equal(o.less_than(x, 0.0), [[1, 1, 0, 0, 0]])
    np.testing.assert_array_equal(o.select(o.less_than(x, 0.0), x, 10.0), [[-2, -0.5, 10, 10, 10]])
    np.testing.assert_array_equal(o.select(x * 0 + 1, x, 10.0), x)  # a 0/1 value not made by less_than
    np.testing.assert_array_equal(o.clamp(x, 0.0, 1.0), [[0, 0, 0, 0.5, 1]])
    np.testing.assert_allclose(o.mix(x, 1.0, 0.25), 0.75 * x + 0.25)
    v = o.vec3(x, 0.0, 1.0)
    assert v.shape == (3, 1, 5) and v.dtype == np.float32  # planar vectors
    z = o.normalize(o.vec3(np.zeros((1, 3), np.float32), 0.0, 0.0))
    np.testing.assert_array_equal(z, 0)  # normalize(0) = 0, no NaN
    np.testing.assert_allclose(o.dot(v, o.vec3(1.0, 2.0, 3.0)), x + 3)
    np.testing.assert_allclose(o.cross(o.vec3(1.0, 0.0, 0.0), o.vec3(0.0, 1.0, 0.0)).ravel(), [0, 0, 1])
    np.testing.assert_allclose(o.scale(v, x)[0], x * x)
    assert o.separate(o.vec3(1.0, 2.0, 3.0)) == (1.0, 2.0, 3.0)
    # Python floats stay Python floats (constant folding)
    assert o.add(1.0, 2.0) == 3.0 and o.sqrt(4.0) == 2.0 and o.clamp(1.5) == 1.0


def _reference_bilinear(img, uv, wrap):
    """scipy.ndimage.map_coordinates on the IPOL pixel coordinates of coords.py (independent path)."""
    from scipy.ndimage import map_coordinates

    h, w = img.shape[:2]
    xy = uv_to_pixel_xy(uv, h, w)
    mode = "grid-wrap" if wrap else "nearest"
    chans = [map_coordinates(img[..., c].astype(np.float64), [xy[..., 1], xy[..., 0]], order=1, mode=mode)
             for c in range(img.shape[2])]
    return np.stack(chans, -1)


@pytest.mark.parametrize("wrap", [True, False])
def test_sample_is_bilinear_in_blender_uv(wrap):
    rng = np.random.default_rng(0)
    img = rng.random((13, 17, 3)).astype(np.float32)
    o = NumpyOps({"A.x": img})
    o.begin_tile((1, 1))
    # at texel centres: the texel itself (v up: v near 1 is row 0)
    uv = texel_centres_uv(13, 17).astype(np.float32)
    got = from_vector(o.sample("A.x", o.vec3(uv[..., 0], uv[..., 1], 0.0), wrap))
    np.testing.assert_allclose(got, img, atol=1e-6)
    # anywhere, including beyond the borders
    q = rng.uniform(-0.2, 1.2, size=(50, 40, 2)).astype(np.float32)
    o.begin_tile((1, 1))
    got = from_vector(o.sample("A.x", o.vec3(q[..., 0], q[..., 1], 0.0), wrap))
    np.testing.assert_allclose(got, _reference_bilinear(img, q.astype(np.float64), wrap), atol=2e-5)


@pytest.mark.parametrize("wrap", [True, False])
def test_compiled_gather_and_numpy_fallback_agree_with_the_reference(wrap, monkeypatch):
    """The CSR-kernel gather and the np.take + einsum fallback are the same bilinear sample."""
    from matmorpher.matmorpher_addon.morph import numpy_ops as nbk

    rng = np.random.default_rng(7)
    img = rng.random((16, 12, 9)).astype(np.float32)  # a 9-channel bank, power-of-two and other sizes
    q = rng.uniform(-0.3, 1.3, size=(20, 30, 2)).astype(np.float32)
    ref = np.concatenate([_reference_bilinear(np.ascontiguousarray(img[..., i:i + 3]), q.astype(np.float64), wrap)
                          for i in (0, 3, 6)], -1)
    got = {}
    for name, kernel in (("compiled", nbk._csr_matvecs), ("fallback", None)):
        monkeypatch.setattr(nbk, "_csr_matvecs", kernel)
        o = NumpyOps({"A.rmh": img[..., 0:3], "A.detail": img[..., 3:6], "A.gauss_rgb": img[..., 6:9]})
        o.begin_tile((1, 1))
        uv = as_vector(q)
        got[name] = np.concatenate([from_vector(o.sample(k, uv, wrap)) for k in ("A.rmh", "A.detail", "A.gauss_rgb")], -1)
        np.testing.assert_allclose(got[name], ref, atol=2e-5)
    np.testing.assert_allclose(got["compiled"], got["fallback"], atol=1e-6)


def test_packed_views_share_one_bank_and_give_the_same_samples():
    rng = np.random.default_rng(1)
    packed = rng.random((32, 24, 9)).astype(np.float32)
    views = {"A.rmh": packed[..., 0:3], "A.detail": packed[..., 3:6], "A.gauss_rgb": packed[..., 6:9]}
    copies = {k: v.copy() for k, v in views.items()}
    o1, o2 = NumpyOps(views), NumpyOps(copies)
    assert o1._where["A.rmh"].data.base is packed or np.shares_memory(o1._where["A.rmh"].data, packed)
    q = rng.random((10, 11, 2)).astype(np.float32)
    uv = as_vector(q)
    for k in views:
        o1.begin_tile((1, 1))
        o2.begin_tile((1, 1))
        np.testing.assert_allclose(o1.sample(k, uv, True), o2.sample(k, uv, True), atol=1e-6)


def test_single_channel_image_reads_zero_elsewhere():
    a = np.random.default_rng(2).random((8, 8)).astype(np.float32)
    o = NumpyOps({"alpha": a})
    uv = texel_centres_uv(8, 8).astype(np.float32)
    s = o.sample("alpha", o.vec3(uv[..., 0], uv[..., 1], 0.0), False)
    np.testing.assert_allclose(s[0], a, atol=1e-6)
    np.testing.assert_array_equal(s[1:], 0)


def test_lut_is_linear_interpolation_with_clamping():
    rng = np.random.default_rng(3)
    table = np.cumsum(rng.random((4096, 3)), axis=0).astype(np.float32)
    o = NumpyOps({}, {"L": table})
    x = rng.uniform(-0.1, 1.1, size=(100, 7)).astype(np.float32)
    grid = np.linspace(0, 1, 4096)
    for c in range(3):
        ref = np.interp(np.clip(x, 0, 1), grid, table[:, c])
        np.testing.assert_allclose(o.lut("L", x, c), ref, rtol=1e-5)
    assert o.lut("L", 1.0, 2) == pytest.approx(float(table[-1, 2]))


@pytest.mark.parametrize("wrap", [True, False])
def test_height_normal_through_tiles_equals_whole_image(wrap):
    rng = np.random.default_rng(4)
    hgt = rng.random((37, 29)).astype(np.float32)
    o = NumpyOps({"A.h": np.repeat(hgt[..., None], 3, -1)})
    uv = texel_centres_uv(37, 29).astype(np.float32)

    def program(ops, p):
        h = ops.separate(ops.sample("A.h", p, wrap))[0]
        return {"n": ops.height_normal(ops.mul(h, 2.0), 0.5, wrap)}

    ref = nd.coarse_normal(hgt * 2, 0.5, wrap=wrap)
    for rows in (1, 5, 16, 100):
        out = evaluate(program, o, {"p": uv}, (37, 29), wrap=wrap, tile_rows=rows)
        np.testing.assert_allclose(out["n"], ref, atol=5e-5)


def test_height_normal_rescales_to_the_material_grid():
    """A map evaluated at twice the materials' resolution keeps the same normals."""
    x = np.arange(64, dtype=np.float32)
    hgt = np.tile(x / 64, (8, 1))  # ramp along u, 64 wide
    o = NumpyOps({"A.h": np.repeat(hgt[..., None], 3, -1)}, material_shape=(8, 64))
    ref = nd.coarse_normal(hgt, 0.1)[4, 10]

    def program(ops, p):
        return {"n": ops.height_normal(ops.separate(ops.sample("A.h", p, False))[0], 0.1, True)}

    uv = texel_centres_uv(16, 128).astype(np.float32)
    out = evaluate(program, o, {"p": uv}, (16, 128), wrap=True)
    assert nd.angle_deg(out["n"][8, 20], ref) < 0.1


def _smooth_grid(n=17, amp=0.04):
    t = np.linspace(0.0, 1.0, n)
    u, v = np.meshgrid(t, t)
    return np.stack([u + amp * np.sin(2 * np.pi * v) * np.sin(np.pi * u) ** 2,
                     v + amp * np.sin(2 * np.pi * u) * np.sin(np.pi * v) ** 2], -1)


def test_warp_program_matches_evaluate_grid():
    from matmorpher.matmorpher_addon.transport.grid_geometry import evaluate_grid
    from matmorpher.matmorpher_addon.morph.frame import displacement_image

    target = _smooth_grid()
    H = W = 256
    o = NumpyOps({"warp": displacement_image(target, (H, W))})
    rng = np.random.default_rng(5)
    p = rng.uniform(0.01, 0.99, size=(64, 64, 2)).astype(np.float32)
    out = evaluate(lambda ops, p: {"p2": mp.warp_forward(ops, p)}, o, {"p": p}, (64, 64))
    ref = evaluate_grid(target, p.astype(np.float64))
    err_texels = np.abs(out["p2"][..., :2] - ref).max() * W
    assert err_texels < 0.05


def test_grid_vertex_program_matches_the_engines_displaced_grid():
    """The program the geometry-nodes group traces, against ``inverse_warp.displaced_grid`` (f_S at the
    vertices, α_S sampled at the rest positions) and the height blend's known answer."""
    from matmorpher.matmorpher_addon.morph import inverse_warp
    from matmorpher.matmorpher_addon.transport.grid_geometry import identity_grid

    target = _smooth_grid()
    n = target.shape[0]
    alpha_map = np.clip(texel_centres_uv(32, 32)[..., 0] * 1.4 - 0.2, 0.0, 1.0).astype(np.float32)
    rest = identity_grid(n)
    a = np.asarray(inverse_warp.sample_alpha(alpha_map, rest, wrap=True), np.float32)
    rmh = {"A.rmh": np.full((8, 8, 3), (0.9, 0.1, 0.2), np.float32),  # height 0.2, 0.8: the third channel
           "B.rmh": np.full((8, 8, 3), (0.3, 0.6, 0.8), np.float32)}
    cfg = mp.MorphConfig()

    def program(ops, p, fp, alpha):
        v = mp.grid_vertex(ops, p, fp, alpha, cfg)
        return {"offset": v.offset, "height": v.height}

    out = evaluate(program, NumpyOps(rmh), {"p": rest.astype(np.float32), "fp": target.astype(np.float32),
                                            "alpha": a}, (n, n))
    moved = rest + out["offset"][..., :2]
    np.testing.assert_allclose(moved, inverse_warp.displaced_grid(target, alpha_map), atol=1e-6)
    assert np.abs(out["offset"][..., 2]).max() == 0.0
    np.testing.assert_allclose(out["height"], 0.2 + 0.6 * a, atol=1e-6)
    assert a.min() < 0.2 and a.max() > 0.8  # a real spread of α, not a constant


def test_grid_vertex_height_blends_with_the_shadings_transition_ratio():
    """Under the "height" transition the displaced grid's height blends with β = transition_ratio at the
    rest position (the ratio the morph material shades with there), not with α; the position still
    moves with α; α = 0 and 1 give A's and B's heights exactly; the uniform transition keeps α."""
    from matmorpher.matmorpher_addon.morph.frame import displacement_image
    from matmorpher.matmorpher_addon.transport.grid_geometry import identity_grid

    target = _smooth_grid()
    n = target.shape[0]
    rest = identity_grid(n).astype(np.float32)
    fp = target.astype(np.float32)
    rng = np.random.default_rng(11)
    warp = displacement_image(target, (32, 32))
    uv = texel_centres_uv(32, 32)
    warp[..., 2] = 0.5 + 0.45 * np.sin(2 * np.pi * uv[..., 0]) * np.cos(4 * np.pi * uv[..., 1])  # τ, spread
    images = {"A.rmh": rng.random((16, 16, 3)).astype(np.float32),
              "B.rmh": rng.random((16, 16, 3)).astype(np.float32), "warp": warp}
    height_cfg = mp.MorphConfig(transition="height")
    uniform_cfg = mp.MorphConfig()
    w = height_cfg.transition_width

    def vertex(cfg):
        def program(ops, p, fp, alpha):
            v = mp.grid_vertex(ops, p, fp, alpha, cfg)
            a = ops.clamp(alpha, 0.0, 1.0)
            return {"offset": v.offset, "height": v.height,
                    "h1": ops.separate(ops.sample("A.rmh", p, True))[2],
                    "h2": ops.separate(ops.sample("B.rmh", fp, True))[2],
                    "tau": ops.separate(ops.sample("warp", p, False))[2],
                    "beta": mp.transition_ratio(ops, p, a, cfg)}
        return program

    def run(cfg, alpha):
        a = np.full((n, n), alpha, np.float32)
        return evaluate(vertex(cfg), NumpyOps(images), {"p": rest, "fp": fp, "alpha": a}, (n, n))

    for alpha in (0.0, 0.4, 0.6, 1.0):
        out, uni = run(height_cfg, alpha), run(uniform_cfg, alpha)
        # β from its formula, τ the warp image's third channel at the rest position
        t = np.clip((alpha - out["tau"] * (1.0 - w)) / w, 0.0, 1.0)
        np.testing.assert_allclose(out["beta"], t * t * (3.0 - 2.0 * t), atol=1e-6)
        expected = (1.0 - out["beta"]) * out["h1"] + out["beta"] * out["h2"]  # blend_height(h1, h2, β)
        np.testing.assert_allclose(out["height"], expected, atol=1e-6)
        np.testing.assert_array_equal(out["offset"], uni["offset"])  # the position moves with α either way
        np.testing.assert_allclose(uni["height"], (1.0 - alpha) * uni["h1"] + alpha * uni["h2"], atol=1e-6)
        if alpha in (0.0, 1.0):
            # β is exactly α whatever τ; the height is A's or B's up to the lerp's rounding a + 1·(b − a)
            np.testing.assert_array_equal(out["beta"], np.full((n, n), alpha, np.float32))
            np.testing.assert_allclose(out["height"], out["h1"] if alpha == 0.0 else out["h2"], rtol=0, atol=6e-8)
            np.testing.assert_array_equal(out["height"], uni["height"])
        else:
            # the front: some vertices already (nearly) B, others still A, unlike the uniform blend
            assert out["beta"].min() < 0.05 and out["beta"].max() > 0.95
            assert np.abs(out["height"] - uni["height"]).max() > 0.1


def test_fixed_point_program_matches_engine_and_inverts():
    from matmorpher.matmorpher_addon.morph import inverse_warp
    from matmorpher.matmorpher_addon.transport.grid_geometry import evaluate_grid
    from matmorpher.matmorpher_addon.morph.frame import displacement_image

    target = _smooth_grid()
    H = W = 128
    cfg = mp.MorphConfig(fixed_point_iterations=16, wrap=False)
    o = NumpyOps({"warp": displacement_image(target, (H, W))})
    q = texel_centres_uv(H, W).astype(np.float32)
    out = evaluate(lambda ops, q: {"p": mp.inverse_fixed_point(ops, q, 0.7, cfg)}, o, {"q": q}, (H, W))
    p = out["p"][..., :2]
    ref = inverse_warp.fixed_point_inverse(target, 0.7, (H, W), iterations=16, wrap=False)
    assert np.abs(p - ref).max() * W < 0.1
    # f_S(p) = q: p + 0.7 (f(p) - p) = q
    fp = evaluate_grid(target, p.astype(np.float64))
    assert np.abs(p + 0.7 * (fp - p) - q).max() * W < 0.1
