# SPDX-License-Identifier: GPL-3.0-or-later
"""Parity: the traced node group, baked by Cycles, against the NumPy backend (docs/design/product.md, tests).

Both backends run the same ``shaders`` program (``morph_uv``: the fixed-point
inverse on the UV map) on the same images of a real shared pair, downsampled to
128 px, with a smooth non-identity transport grid. Cycles bakes each group output
through an Emission shader on a 1 × 1 plane (UV unit = world unit) into a float
Non-Color image; the NumPy backend evaluates at the texel centres.

Tolerances: mean error ≤ 2/255 on albedo, roughness, metallic, height;
mean normal angle ≤ 2°. The maps are baked with one sample per texel, which Cycles takes
at the texel centre in every supported release (more samples jitter inside the texel, and
the jitter's footprint differs between releases: 16 samples gave a height error of
1.0/255 in 5.0 and 1.9/255 in 5.2 from the bake's own averaging, against 0.02/255 at one
sample), so the comparison holds the programs, not the bakers, to each other. The coarse normal is a 3×3 Sobel on the NumPy side
and an analytic Bump derivative on the node side (shaders/ops.py): normals are
held to ≤ 2° against both the NumPy backend as it is (Sobel, at the materials'
resolution) and a NumPy backend whose ``height_normal`` is the exact derivative of
the program's height (at twice the resolution, where the bake's jitter stays
inside one bilinear cell). Measured (paving_stones_130 → metal_plates_006, 128 px):
maps ≤ 0.03/255 mean, normals ≤ 1.6° (Sobel) and ≤ 0.11° (derivative), bpy 5.0.1. With
steeper coarse normals (a small height factor) the Sobel-vs-Bump part grows:
with the factor clamped at 1 it was 4–7.5° while the derivative parity stayed ≤ 1.2°.

The second test measures the fixed-point node path (what "apply to selected" gives
UV-mapped objects) against the NumPy morph with the *exact* rasterised inverse
(16 iterations, α = 1, smooth grid: maps ≤ 0.22/255 mean, normals ≤ 1.2°). The
third renders the preview grid itself (attributes → geometry-nodes displacement →
Cycles rasterisation → grid-path group) against the NumPy program fed with
``inverse_warp.rasterized_inverse`` (α = 0.7: ≤ 1.0/255 mean). The last holds the displaced grid's
heights (the geometry-nodes group of each transition, evaluated by Blender) to the NumPy ``grid_vertex``:
under the "height" transition they blend with the material's ratio β, not with α.
"""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from matmorpher.matmorpher_addon.morph import inverse_warp
from matmorpher.matmorpher_addon.morph import frame as morph
from matmorpher.matmorpher_addon.morph import normal_details  # noqa: E402
from matmorpher.matmorpher_addon.coords import texel_centres_uv  # noqa: E402
from matmorpher.matmorpher_addon.io.materials import load_pair  # noqa: E402
from matmorpher.matmorpher_addon.morph.numpy_ops import NumpyOps  # noqa: E402
from matmorpher.matmorpher_addon.morph.evaluate_program import evaluate  # noqa: E402
from matmorpher.node_groups import morph_group  # noqa: E402
from matmorpher.node_groups.blender_compat import eevee_engine, new_node_material  # noqa: E402
from matmorpher.node_groups.builder import ensure_float_image, image_pixels  # noqa: E402
from matmorpher.shaders import morph_programs as programs  # noqa: E402

pytestmark = pytest.mark.blender

RES = 128
OUTPUTS = {"albedo": "Albedo", "roughness": "Roughness", "metallic": "Metallic", "height": "Height",
           "normal": "Normal Color"}
PAIR = ("paving_stones_130", "metal_plates_006")


def smooth_grid(n: int = 17, amp: float = 0.04) -> np.ndarray:
    """A periodic, fold-free, non-identity transport grid target[l, k] = f(v_kl)."""
    t = np.linspace(0.0, 1.0, n)
    u, v = np.meshgrid(t, t)  # u along k (columns), v along l (rows)
    fu = u + amp * np.sin(2 * np.pi * v) * np.sin(np.pi * u) ** 2
    fv = v + amp * np.sin(2 * np.pi * u) * np.sin(np.pi * v) ** 2
    return np.stack([fu, fv], axis=-1)


def program_images(a, b, target, config: programs.MorphConfig, alpha_map=None):
    """The op protocol's images, tables and config (height factors set): the engine's own
    ``morph.frame.program_inputs``, the one source both backends use."""
    pre_a = morph.precompute(a, color_spaces=(config.color_space,), wrap=config.wrap)
    pre_b = morph.precompute(b, color_spaces=(config.color_space,), wrap=config.wrap)
    return morph.program_inputs(pre_a, pre_b, config, target=target, alpha_map=alpha_map)


def blender_images(images, luts):
    out = {k: ensure_float_image(f"mm test {k}", v) for k, v in images.items()}
    for k, t in luts.items():
        t = t if t.ndim == 2 else t[:, None]
        out[k] = ensure_float_image(f"mm test {k}", t[None])
    return out


class Baker:
    """A 1 × 1 plane whose material emits one group output, baked by Cycles."""

    def __init__(self, group):
        bpy.ops.mesh.primitive_plane_add(size=1.0)
        self.obj = bpy.context.object
        mat = new_node_material("mm parity bake")
        self.obj.data.materials.append(mat)
        nt = mat.node_tree
        nt.nodes.clear()
        self.group = nt.nodes.new("ShaderNodeGroup")
        self.group.node_tree = group
        self.emit = nt.nodes.new("ShaderNodeEmission")
        out = nt.nodes.new("ShaderNodeOutputMaterial")
        nt.links.new(self.emit.outputs[0], out.inputs["Surface"])
        self.tex = nt.nodes.new("ShaderNodeTexImage")
        nt.nodes.active = self.tex
        self.nt = nt
        self.targets = {}
        scene = bpy.context.scene
        scene.render.engine = "CYCLES"
        scene.cycles.device = "CPU"

    def bake(self, output: str, alpha: float, res: int, samples: int) -> np.ndarray:
        if res not in self.targets:
            img = bpy.data.images.new(f"mm parity target {res}", res, res, float_buffer=True)
            img.colorspace_settings.name = "Non-Color"
            self.targets[res] = img
        self.tex.image = self.targets[res]
        bpy.context.scene.cycles.samples = samples
        self.group.inputs["Alpha"].default_value = alpha
        self.nt.links.new(self.group.outputs[output], self.emit.inputs["Color"])
        bpy.ops.object.bake(type="EMIT", margin=0)
        return image_pixels(self.targets[res])[..., :3]


class DerivativeOps(NumpyOps):
    """NumPy backend whose ``height_normal`` is the exact derivative of the program's height.

    The Bump node differentiates the (bilinearly interpolated, warped) height
    analytically; the NumPy backend's Sobel is a discrete approximation of the same
    gradient (shaders/ops.py). To hold the node *program* to the NumPy *program*,
    this backend records the height the program passes to ``height_normal`` at
    q ± ε (central differences, ε = 0.1 output texel) and returns
    normalize(−8/W_m·∂h/∂u, −8/H_m·∂h/∂v, factor).
    """

    coarse = None
    record = None

    def height_normal(self, height, factor, wrap=True):
        if self.record is not None:
            self.record.append((np.array(height), factor))
            z = np.zeros(np.shape(height) + (3,), np.float32)
            z[..., 2] = 1.0
            return z
        return self.coarse


def reference_derivative(program, images, luts, alpha, out_res, material_res):
    ops = DerivativeOps(images, luts, material_shape=(material_res, material_res))
    q = texel_centres_uv(out_res, out_res)
    eps = 0.1 / out_res
    heights = []
    for d in ((eps, 0.0), (-eps, 0.0), (0.0, eps), (0.0, -eps)):
        ops.record = []
        evaluate(program, ops, {"q": q + np.array(d), "a": alpha}, (out_res, out_res), tile_rows=out_res)
        (h, factor), = ops.record
        heights.append(h)
    dhu = (heights[0] - heights[1]) / (2 * eps)
    dhv = (heights[2] - heights[3]) / (2 * eps)
    n = np.stack([-8.0 / material_res * dhu, -8.0 / material_res * dhv, np.full_like(dhu, factor)], -1)
    ops.coarse = (n / np.linalg.norm(n, axis=-1, keepdims=True)).astype(np.float32)
    ops.record = None
    return evaluate(program, ops, {"q": q, "a": alpha}, (out_res, out_res), tile_rows=out_res)


def decode_normal(c: np.ndarray) -> np.ndarray:
    n = c * 2.0 - 1.0
    return n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)


def errors(baked: dict, ref: dict) -> dict[str, float]:
    """Mean absolute error (×255) per scalar/colour map, mean angle (degrees) for normals."""
    e = {}
    for k, got in baked.items():
        if k == "normal":
            e[k] = float(np.mean(normal_details.angle_deg(decode_normal(got), ref[k])))
        else:
            r = ref[k]
            got = got if r.ndim == 3 else got[..., 0]
            e[k] = float(np.mean(np.abs(got - r)) * 255.0)
    return e


@pytest.fixture
def empty_scene():
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    yield
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)


@pytest.fixture(scope="module")
def pair(materials_root):
    for name in PAIR:
        if not (materials_root / name).is_dir():
            pytest.skip(f"shared set {name} missing")
    return load_pair(materials_root / PAIR[0], materials_root / PAIR[1], resolution=RES)


def run_both(a, b, target, config, alphas, alpha_map=None, derivative=True):
    """Bake every output at each α; NumPy references: Sobel backend and derivative backend.

    Maps are compared at the materials' resolution, baked with one sample at each texel
    centre. Normals are baked at twice that resolution, where every
    output texel lies inside one bilinear cell of the height, against
    :class:`DerivativeOps` at the same texels; the Sobel backend's normal is
    compared at the materials' resolution and only reported (it differs by the
    discrete-vs-analytic gradient, not by the program).
    """
    images, luts, config = program_images(a, b, target, config, alpha_map)
    group = morph_group.ensure_morph_group("MM parity", blender_images(images, luts), config, path="uv",
                                           material_size=(RES, RES))
    baker = Baker(group)
    ops = NumpyOps(images, luts, material_shape=(RES, RES))
    q = texel_centres_uv(RES, RES)

    def program(o, q, a):
        return programs.morph_uv(o, q, a, config)
    results = {}
    for alpha in alphas:
        ref = evaluate(program, ops, {"q": q, "a": alpha}, (RES, RES))
        baked = {k: baker.bake(out, alpha, RES, 1) for k, out in OUTPUTS.items()}
        e = errors(baked, ref)
        e["normal_vs_sobel"] = e.pop("normal")
        if derivative:
            ref2 = reference_derivative(program, images, luts, alpha, 2 * RES, RES)
            n2 = baker.bake("Normal Color", alpha, 2 * RES, 4)
            e["normal"] = errors({"normal": n2}, ref2)["normal"]
        results[alpha] = (e, baked, ref)
    return results, images, luts, config


def test_parity_real_pair_alpha_values_and_map(empty_scene, pair):
    a, b = pair
    target = smooth_grid()
    cfg = programs.MorphConfig(mode="full", color_space="rgb", fixed_point_iterations=8)
    res, *_ = run_both(a, b, target, cfg, (0.0, 0.5, 1.0))
    report = {alpha: r[0] for alpha, r in res.items()}
    # spatially varying α over A's domain, read from the "alpha" image
    uv = texel_centres_uv(RES, RES)
    amap = (0.5 + 0.45 * np.sin(2 * np.pi * uv[..., 0]) * np.cos(2 * np.pi * uv[..., 1])).astype(np.float32)
    cfg_map = programs.MorphConfig(mode="full", color_space="rgb", fixed_point_iterations=8,
                                   alpha_source="image")
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    res_map, *_ = run_both(a, b, target, cfg_map, (0.5,), alpha_map=amap)
    report["map"] = res_map[0.5][0]
    print("\nparity errors (maps: mean |err| x255; normals: mean degrees):")
    for case, e in report.items():
        print(f"  alpha={case}: " + ", ".join(f"{k} {v:.3f}" for k, v in e.items()))
    for case, e in report.items():
        for k in ("albedo", "roughness", "metallic", "height", "normal", "normal_vs_sobel"):
            assert e[k] <= 2.0, f"{k} at alpha={case}: {e[k]:.3f} > 2"
    # the metric can fail: the α = 0.5 albedo is far from the α = 0 one
    assert np.mean(np.abs(res[0.5][1]["albedo"] - res[0.0][1]["albedo"])) * 255 > 5
    assert np.mean(np.abs(res_map[0.5][1]["albedo"] - res[0.5][1]["albedo"])) * 255 > 1


def test_fixed_point_node_path_vs_rasterised_numpy(empty_scene, pair):
    a, b = pair
    target = smooth_grid()
    cfg = programs.MorphConfig(mode="full", color_space="rgb", fixed_point_iterations=16)
    alpha = 1.0  # the largest displacement
    res, images, luts, cfg = run_both(a, b, target, cfg, (alpha,), derivative=False)
    _, baked, _ = res[alpha]
    p1 = inverse_warp.rasterized_inverse(target, alpha, (RES, RES), wrap=True)
    p2 = inverse_warp.evaluate_grid(target, p1)
    ops = NumpyOps(images, luts, material_shape=(RES, RES))
    exact = evaluate(lambda o, p1, p2, a: programs.morph_texel(o, p1, p2, a, cfg), ops,
                     {"p1": p1, "p2": p2, "a": alpha}, (RES, RES))
    e = errors(baked, exact)
    print("\nfixed-point node path (16 iterations) vs rasterised NumPy, alpha=1:",
          ", ".join(f"{k} {v:.3f}" for k, v in e.items()))
    for k in ("albedo", "roughness", "metallic", "height"):
        assert e[k] <= 2.0, (k, e[k])
    assert e["normal"] <= 2.0


def test_parity_height_transition(empty_scene, pair):
    """The structure-aware transition (the sidebar's default): τ from the warp image's
    third channel, β per texel, on the UV path at α values and with an α map."""
    a, b = pair
    target = smooth_grid()
    cfg = programs.MorphConfig(mode="full", color_space="rgb", fixed_point_iterations=8, transition="height")
    res, images, *_ = run_both(a, b, target, cfg, (0.0, 0.4, 0.6, 1.0))
    assert images["warp"][..., 2].std() > 0.1  # τ is there, spread over [0, 1]
    report = {alpha: r[0] for alpha, r in res.items()}
    uv = texel_centres_uv(RES, RES)
    amap = (0.5 + 0.45 * np.sin(2 * np.pi * uv[..., 0]) * np.cos(2 * np.pi * uv[..., 1])).astype(np.float32)
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    cfg_map = programs.MorphConfig(mode="full", color_space="rgb", fixed_point_iterations=8, transition="height",
                                   alpha_source="image")
    res_map, *_ = run_both(a, b, target, cfg_map, (0.5,), alpha_map=amap)
    report["map"] = res_map[0.5][0]
    print("\nheight-transition parity errors (maps: mean |err| x255; normals: mean degrees):")
    for case, e in report.items():
        print(f"  alpha={case}: " + ", ".join(f"{k} {v:.3f}" for k, v in e.items()))
    for case, e in report.items():
        for k in ("albedo", "roughness", "metallic", "height", "normal"):
            assert e[k] <= 2.0, f"{k} at alpha={case}: {e[k]:.3f} > 2"
        # mid-transition the height has fronts a few texels wide, where the discrete Sobel and the
        # Bump node's analytic derivative part most (measured 2.3–3.0°; the program parity, "normal"
        # against the exact derivative, 0.27–0.33°)
        assert e["normal_vs_sobel"] <= 4.0, f"normal_vs_sobel at alpha={case}: {e['normal_vs_sobel']:.3f} > 4"
    # the metric can fail: the transition differs from the paper's uniform blend at the same α
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    uni = programs.MorphConfig(mode="full", color_space="rgb", fixed_point_iterations=8)
    res_uni, *_ = run_both(a, b, target, uni, (0.4,), derivative=False)
    assert np.mean(np.abs(res_uni[0.4][1]["height"] - res[0.4][1]["height"])) * 255 > 5


@pytest.mark.parametrize("transition", ["uniform", "height"])
def test_preview_grid_path_matches_rasterised_numpy(empty_scene, pair, transition):
    """The preview pipeline end to end: mesh attributes → geometry-nodes displacement →
    rasterisation (Cycles render, orthographic, top view) → morph group on the grid path,
    against the NumPy program with the exact rasterised inverse. Maps only: the normal
    on the grid path is relative to the displaced surface."""
    from matmorpher.node_groups import geometry
    from matmorpher.node_groups.builder import set_modifier_input

    a, b = pair
    res, n, alpha = RES, 17, 0.7
    target = smooth_grid(n)
    cfg = programs.MorphConfig(mode="full", color_space="rgb", transition=transition)
    images, luts, cfg = program_images(a, b, target, cfg)
    group = morph_group.ensure_morph_group("MM grid parity", blender_images(images, luts), cfg, path="grid",
                                           material_size=(RES, RES), uv_map="UVMap")
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=n - 1, y_subdivisions=n - 1, size=1.0)
    ob = bpy.context.object
    me = ob.data
    assert len(me.vertices) == n * n
    co = np.empty(n * n * 3, np.float32)
    me.vertices.foreach_get("co", co)
    rest = co.reshape(-1, 3)[:, :2] + 0.5
    # each mesh vertex is a transport-grid vertex: target[l, k] with k = u·(N-1), l = v·(N-1)
    k = np.rint(rest[:, 0] * (n - 1)).astype(int)
    l_ = np.rint(rest[:, 1] * (n - 1)).astype(int)
    for name, arr in ((geometry.REST_ATTRIBUTE, rest), (geometry.TARGET_ATTRIBUTE, target[l_, k])):
        at = me.attributes.new(name, "FLOAT2", "POINT")
        at.data.foreach_set("vector", arr.astype(np.float32).ravel())
    mod = geometry.add_displace_modifier(ob)
    set_modifier_input(mod, "Alpha", alpha)
    mat = new_node_material("mm grid parity")
    me.materials.append(mat)
    nt = mat.node_tree
    nt.nodes.clear()
    gnode = nt.nodes.new("ShaderNodeGroup")
    gnode.node_tree = group
    emit = nt.nodes.new("ShaderNodeEmission")
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(emit.outputs[0], out.inputs["Surface"])
    bpy.ops.object.camera_add(location=(0.0, 0.0, 2.0))
    cam = bpy.context.object
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = 1.0
    sc = bpy.context.scene
    sc.camera = cam
    sc.render.engine = "CYCLES"
    sc.cycles.device = "CPU"
    sc.cycles.samples = 16
    sc.cycles.pixel_filter_type = "BOX"
    sc.cycles.filter_width = 1.0
    sc.render.resolution_x = sc.render.resolution_y = res
    sc.render.resolution_percentage = 100
    sc.view_settings.view_transform = "Raw"
    sc.render.image_settings.file_format = "OPEN_EXR"
    ops = NumpyOps(images, luts, material_shape=(RES, RES))
    p1 = inverse_warp.rasterized_inverse(target, alpha, (res, res), wrap=False)
    ref = evaluate(lambda o, p1, a: programs.morph_grid(o, p1, a, cfg), ops, {"p1": p1, "a": alpha}, (res, res),
                   wrap=False)
    import tempfile
    errs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for key, output in (("albedo", "Albedo"), ("roughness", "Roughness"), ("height", "Height")):
            nt.links.new(gnode.outputs[output], emit.inputs["Color"])
            sc.render.filepath = f"{tmp}/{key}.exr"
            bpy.ops.render.render(write_still=True)
            img = bpy.data.images.load(sc.render.filepath)
            got = image_pixels(img)[..., :3]
            bpy.data.images.remove(img)
            r = ref[key] if ref[key].ndim == 3 else ref[key][..., None]
            # the grid border: half a texel of the sliding boundary
            errs[key] = float(np.mean(np.abs(got - r)[1:-1, 1:-1]) * 255)
    print(f"\npreview grid path ({transition}; Cycles render of the displaced grid) vs rasterised NumPy, "
          "alpha=0.7 (x255):",
          ", ".join(f"{k} {v:.3f}" for k, v in errs.items()))
    for key, e in errs.items():
        assert e <= 2.0, (key, e)


def test_displaced_heights_follow_the_transition(empty_scene, pair):
    """The preview's height displacement, evaluated by Blender's geometry nodes, against the NumPy
    ``grid_vertex`` of the same transition at α 0.4 / 0.6 (and the endpoints): the "height" group
    blends A's and B's heights with β = transition_ratio at the rest position (τ from the Warp
    image's third channel), the ratio the morph material shades with there; the "uniform" group
    blends with α as before. Positions move with α under both."""
    from matmorpher.node_groups import geometry
    from matmorpher.node_groups.builder import set_modifier_input

    a, b = pair
    n = 65
    target = smooth_grid(17)
    images, luts, _ = program_images(a, b, target, programs.MorphConfig(mode="full", color_space="rgb",
                                                                        transition="height"))
    assert images["warp"][..., 2].std() > 0.1  # τ is there, spread over [0, 1]
    bl = {k: ensure_float_image(f"mm test {k}", images[k]) for k in ("A.rmh", "B.rmh", "warp")}
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=n - 1, y_subdivisions=n - 1, size=1.0)
    ob = bpy.context.object
    me = ob.data
    co = np.empty(n * n * 3, np.float32)
    me.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    rest = co[:, :2] + 0.5
    fp = inverse_warp.evaluate_grid(target, rest.astype(np.float64)).astype(np.float32)
    for name, arr in ((geometry.REST_ATTRIBUTE, rest), (geometry.TARGET_ATTRIBUTE, fp)):
        at = me.attributes.new(name, "FLOAT2", "POINT")
        at.data.foreach_set("vector", arr.astype(np.float32).ravel())
    ops = NumpyOps(images, luts, material_shape=(RES, RES))

    def numpy_vertex(cfg, alpha):
        def program(o, p, fp, a):
            v = programs.grid_vertex(o, p, fp, a, cfg)
            return {"offset": v.offset, "height": v.height}
        return evaluate(program, ops, {"p": rest[None], "fp": fp[None], "a": np.full((1, n * n), alpha, np.float32)},
                        (1, n * n), wrap=False)

    def blender_vertex(alpha):
        dg = bpy.context.evaluated_depsgraph_get()
        ob.update_tag()
        dg.update()
        ev = ob.evaluated_get(dg)
        m = ev.to_mesh()
        got = np.empty(len(m.vertices) * 3, np.float32)
        m.vertices.foreach_get("co", got)
        ev.to_mesh_clear()
        return got.reshape(-1, 3)

    got = {}
    for transition in ("uniform", "height"):
        mod = geometry.add_displace_modifier(ob, transition=transition)
        assert mod.node_group.name == geometry.group_name(transition) and len(ob.modifiers) == 1
        for socket, key in (("Height A", "A.rmh"), ("Height B", "B.rmh"), ("Warp", "warp")):
            set_modifier_input(mod, socket, bl[key])
        set_modifier_input(mod, "Height Scale", 1.0)
        set_modifier_input(mod, "Midlevel", 0.0)
        set_modifier_input(mod, "Size", (1.0, 1.0, 1.0))
        cfg = programs.MorphConfig(wrap=True, transition=transition)
        for alpha in (0.0, 0.4, 0.6, 1.0):
            set_modifier_input(mod, "Alpha", alpha)
            g = blender_vertex(alpha)
            ref = numpy_vertex(cfg, alpha)
            h_ref = ref["height"][0]
            err = np.abs(g[:, 2] - h_ref)
            print(f"\ndisplaced heights ({transition}, alpha={alpha}): "
                  f"mean |err| {err.mean():.2e}, max {err.max():.2e}")
            # measured ≤ 6e-8 mean, ≤ 1.1e-6 max (bpy 5.0.1): the same bilinear fetches, float32 rounding
            assert err.mean() <= 1e-5 and err.max() <= 1e-4, (transition, alpha, err.mean(), err.max())
            np.testing.assert_allclose(g[:, :2], co[:, :2] + ref["offset"][0][:, :2], atol=1e-5)
            got[transition, alpha] = g
    # the metric can fail: mid-transition the height group's heights differ from the uniform blend's
    # (a front), and at the endpoints both give A's and B's heights
    for alpha in (0.4, 0.6):
        apart = np.abs(got["height", alpha][:, 2] - got["uniform", alpha][:, 2]).mean()
        print(f"height vs uniform transition, alpha={alpha}: mean |difference| {apart:.3f}")
        assert apart > 0.015  # measured 0.029–0.032
    for alpha in (0.0, 1.0):
        np.testing.assert_allclose(got["height", alpha], got["uniform", alpha], atol=1e-6)
