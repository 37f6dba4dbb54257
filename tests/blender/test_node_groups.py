# SPDX-License-Identifier: GPL-3.0-or-later
"""node_groups in Blender: idempotent stamped builders, the grid displacement, packed images, Eevee.

- the builder reuses a group by name, rebuilds a stale one *in place* (same
  datablock, same socket identifiers, modifier values kept), never makes ``.001``;
- the geometry-nodes group moves each vertex to f_S(p) exactly (α from the value,
  vertex weights or an image), offsets z by the morphed height and stores α; one group per
  transition, with one interface;
- float images come back bit-exact after save and reload (packed, Non-Color);
- an Eevee render of the morph material runs and differs from a linear mix.
"""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from matmorpher.matmorpher_addon.morph import frame as morph
from matmorpher.matmorpher_addon.io import procedural  # noqa: E402
from matmorpher.node_groups import GROUP_VERSION, geometry, morph_group  # noqa: E402
from matmorpher.node_groups.blender_compat import eevee_engine, new_node_material  # noqa: E402
from matmorpher.node_groups.builder import (STAMP_KEY, ensure_float_image, group_input_identifier,  # noqa: E402
                                            get_modifier_input, image_pixels, set_modifier_input)
from matmorpher.shaders import morph_programs as programs  # noqa: E402

pytestmark = pytest.mark.blender


@pytest.fixture
def empty_scene():
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    yield
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)


def grid_object(n: int = 9, amp: float = 0.05):
    """A 1 × 1 grid with rest (FLOAT2) and target (FLOAT_VECTOR) point attributes."""
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=n - 1, y_subdivisions=n - 1, size=1.0)
    ob = bpy.context.object
    me = ob.data
    co = np.empty(len(me.vertices) * 3, np.float32)
    me.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    rest = co[:, :2] + 0.5
    target = rest + amp * np.stack([np.sin(2 * np.pi * rest[:, 1]), np.sin(2 * np.pi * rest[:, 0])], -1)
    a = me.attributes.new(geometry.REST_ATTRIBUTE, "FLOAT2", "POINT")
    a.data.foreach_set("vector", rest.astype(np.float32).ravel())
    t3 = np.concatenate([target, np.zeros((len(target), 1))], -1).astype(np.float32)
    a = me.attributes.new(geometry.TARGET_ATTRIBUTE, "FLOAT_VECTOR", "POINT")
    a.data.foreach_set("vector", t3.ravel())
    return ob, co, rest, target


def evaluated(ob):
    dg = bpy.context.evaluated_depsgraph_get()
    ob.update_tag()
    dg.update()
    ev = ob.evaluated_get(dg)
    me = ev.to_mesh()
    co = np.empty(len(me.vertices) * 3, np.float32)
    me.vertices.foreach_get("co", co)
    alpha = np.empty(len(me.vertices), np.float32)
    me.attributes[geometry.ALPHA_OUT_ATTRIBUTE].data.foreach_get("value", alpha)
    ev.to_mesh_clear()
    return co.reshape(-1, 3), alpha


def test_builder_idempotent_and_rebuilds_stale_in_place(empty_scene):
    g1 = geometry.ensure_displace_group()
    n_nodes = len(g1.nodes)
    assert g1[STAMP_KEY] == GROUP_VERSION
    assert geometry.ensure_displace_group() == g1
    assert [g.name for g in bpy.data.node_groups] == [geometry.GROUP_NAME]
    ob, *_ = grid_object()
    mod = geometry.add_displace_modifier(ob)
    set_modifier_input(mod, "Alpha", 0.25)
    ident = {i.name: i.identifier for i in g1.interface.items_tree}
    # an older MatMorpher's group: other stamp, an extra node
    g1[STAMP_KEY] = "0.0.1"
    g1.nodes.new("ShaderNodeMath")
    g2 = geometry.add_displace_modifier(ob).node_group
    assert g2 == g1 and g2[STAMP_KEY] == GROUP_VERSION and len(g2.nodes) == n_nodes
    assert {i.name: i.identifier for i in g2.interface.items_tree} == ident
    assert get_modifier_input(mod, "Alpha") == pytest.approx(0.25)
    assert len(ob.modifiers) == 1
    assert not any(g.name.endswith(".001") for g in bpy.data.node_groups)
    # nodes are laid out, not stacked at the origin
    locs = {tuple(n.location) for n in g2.nodes}
    assert len(locs) == len(g2.nodes)


def test_one_displacement_group_per_transition_with_one_interface(empty_scene):
    uniform, height = geometry.ensure_displace_group("uniform"), geometry.ensure_displace_group("height")
    assert uniform.name == geometry.GROUP_NAME and height.name == geometry.group_name("height") != uniform.name
    assert geometry.ensure_displace_group("height") == height and len(bpy.data.node_groups) == 2

    def interface(g):
        return [(i.name, i.identifier, i.in_out, i.socket_type) for i in g.interface.items_tree]
    assert interface(height) == interface(uniform)  # a modifier switched between them keeps its values
    # only the height group reads the Warp image (its τ); the uniform one leaves it unused
    assert [n.label for n in height.nodes if n.bl_idname == "GeometryNodeImageTexture" and n.label == "warp"]
    assert not [n for n in uniform.nodes if n.bl_idname == "GeometryNodeImageTexture" and n.label == "warp"]
    with pytest.raises(ValueError):
        geometry.group_name("linear")


def test_displacement_value_weights_image_and_height(empty_scene):
    ob, co, rest, target = grid_object()
    n = len(rest)
    vg = ob.vertex_groups.new(name=geometry.ALPHA_WEIGHT_ATTRIBUTE)
    weights = rest[:, 0] * 0.8 + 0.1
    for i in range(n):
        vg.add([i], float(weights[i]), "REPLACE")
    mod = geometry.add_displace_modifier(ob)
    # constant heights: h_α = (1 - α)·0.2 + α·0.8 exactly, whatever the sampling; the height is the
    # third channel of the packed rmh images (roughness and metallic differ, so a wrong channel shows)
    for name, rmh in (("Height A", (0.9, 0.1, 0.2)), ("Height B", (0.3, 0.6, 0.8))):
        set_modifier_input(mod, name, ensure_float_image(f"mm test {name}", np.full((8, 8, 3), rmh, np.float32)))
    set_modifier_input(mod, "Height Scale", 0.5)
    set_modifier_input(mod, "Size", (2.0, 1.0, 1.0))
    # α image: a function of u only, constant along v; sampled at the rest position
    ramp = np.tile(np.linspace(0.0, 1.0, 64, dtype=np.float32), (4, 1))  # texel centres u=(c+.5)/64
    set_modifier_input(mod, "Alpha Image", ensure_float_image("mm test alpha", ramp))
    img_alpha = np.clip((rest[:, 0] * 64 - 0.5) / 63.0, 0.0, 1.0)
    for source, expected in ((geometry.ALPHA_SOURCES["VALUE"], np.full(n, 0.3)),
                             (geometry.ALPHA_SOURCES["VERTEX_WEIGHTS"], weights),
                             (geometry.ALPHA_SOURCES["IMAGE"], img_alpha)):
        set_modifier_input(mod, "Alpha", 0.3)
        set_modifier_input(mod, "Alpha Source", source)
        got, alpha = evaluated(ob)
        if source == geometry.ALPHA_SOURCES["IMAGE"]:
            # REPEAT wraps the ramp at u = 0 and 1 (half a texel blends 1 and 0): skip the border columns
            inner = (rest[:, 0] > 0.02) & (rest[:, 0] < 0.98)
            np.testing.assert_allclose(alpha[inner], expected[inner], atol=1e-5)
            expected = alpha.astype(np.float64)
        np.testing.assert_allclose(alpha, expected, atol=1e-6)
        exp_xy = co[:, :2] + np.array([2.0, 1.0]) * expected[:, None] * (target - rest)
        np.testing.assert_allclose(got[:, :2], exp_xy, atol=1e-6)
        h = 0.2 + 0.6 * expected
        np.testing.assert_allclose(got[:, 2], 0.5 * (h - 0.5), atol=1e-6)


def test_float_images_and_stamps_survive_save_reload(empty_scene, tmp_path):
    rng = np.random.default_rng(3)
    data = (rng.standard_normal((16, 24, 3)) * 2).astype(np.float32)  # negative and > 1 values
    lut = rng.random((1, 4096, 3)).astype(np.float32)
    img = ensure_float_image("mm test offsets", data)
    ensure_float_image("mm test lut", lut)
    again = ensure_float_image("mm test offsets", data * 0.5)
    assert again == img and len([i for i in bpy.data.images if i.name.startswith("mm test offsets")]) == 1
    ensure_float_image("mm test offsets", data)
    ob, *_ = grid_object()
    geometry.add_displace_modifier(ob)  # a group needs a user to be saved (images have a fake user)
    path = tmp_path / "persist.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=str(path))
    img = bpy.data.images["mm test offsets"]
    assert img.packed_file is not None and img.colorspace_settings.name == "Non-Color" and img.use_fake_user
    np.testing.assert_array_equal(image_pixels(img)[..., :3], data)
    np.testing.assert_array_equal(image_pixels(bpy.data.images["mm test lut"])[..., :3], lut)
    assert bpy.data.node_groups[geometry.GROUP_NAME][STAMP_KEY] == GROUP_VERSION
    # reopened file: the builder reuses the group rather than duplicating it
    geometry.ensure_displace_group()
    assert len(bpy.data.node_groups) == 1


def morph_scene(mode: str, res: int = 64, pair_res: int = 64):
    """A lit plane under an orthographic camera with the traced morph material of ``mode``."""
    a, b = procedural.demo_pair(pair_res)
    n = 9
    t = np.linspace(0, 1, n)
    u, v = np.meshgrid(t, t)
    target = np.stack([u + 0.04 * np.sin(2 * np.pi * v) * np.sin(np.pi * u) ** 2,
                       v + 0.04 * np.sin(2 * np.pi * u) * np.sin(np.pi * v) ** 2], -1)
    cfg = programs.MorphConfig(mode=mode, fixed_point_iterations=8)
    images, luts, cfg = morph.program_inputs(morph.precompute(a), morph.precompute(b), cfg, target=target)
    if mode != "full":  # the plain blends read the maps themselves
        for name, m in (("A", a), ("B", b)):
            images[f"{name}.albedo"] = m.albedo
            images[f"{name}.normal"] = m.normal
            images[f"{name}.rmh"] = np.stack([m.roughness, m.metallic, m.height], -1)
    bl = {k: ensure_float_image(f"mm {mode} {k}", v) for k, v in images.items() if k in cfg.images()}
    for k in cfg.luts():
        tab = luts[k] if luts[k].ndim == 2 else luts[k][:, None]
        bl[k] = ensure_float_image(f"mm {mode} {k}", tab[None])
    group = morph_group.ensure_morph_group(f"MM {mode}", bl, cfg, path="uv", material_size=(pair_res, pair_res),
                                           uv_map="UVMap")
    bpy.ops.mesh.primitive_plane_add(size=1.0)
    ob = bpy.context.object
    mat = new_node_material(f"mm {mode}")
    ob.data.materials.append(mat)
    node = morph_group.add_group_node(mat, group)
    node.inputs["Alpha"].default_value = 0.5
    morph_group.wire_principled(mat, node)
    bpy.ops.object.light_add(type="SUN", rotation=(0.6, 0.3, 0.0))
    bpy.context.object.data.energy = 3.0
    bpy.ops.object.camera_add(location=(0, 0, 2))
    cam = bpy.context.object
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = 1.0
    sc = bpy.context.scene
    sc.camera = cam
    sc.render.engine = eevee_engine()
    sc.render.resolution_x = sc.render.resolution_y = res
    sc.render.resolution_percentage = 100
    sc.eevee.taa_render_samples = 1
    sc.view_settings.view_transform = "Standard"
    return group


def render(path) -> np.ndarray:
    sc = bpy.context.scene
    sc.render.filepath = str(path)
    sc.render.image_settings.file_format = "OPEN_EXR"
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(str(path))
    px = image_pixels(img)
    bpy.data.images.remove(img)
    return px


def test_eevee_render_of_morph_differs_from_linear_mix(empty_scene, tmp_path):
    group = morph_scene("full")
    counts = morph_group.count_nodes(group)
    assert counts["images"] <= 16  # Eevee's sampler limit (docs/design/product.md, the Blender layer)
    full = render(tmp_path / "full.exr")
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    morph_scene("linear")
    lin = render(tmp_path / "linear.exr")
    assert np.isfinite(full).all() and full[..., :3].mean() > 0.02  # something was lit and rendered
    diff = np.abs(full[..., :3] - lin[..., :3]).mean()
    print(f"\nEevee 64 px: full vs linear mean |diff| {diff:.4f}; morph group {counts}")
    assert diff > 0.01


def test_morph_group_reused_and_rebuilt_on_config_change(empty_scene):
    a, b = procedural.demo_pair(32)
    pre = morph.precompute(a, color_spaces=("rgb", "ycbcr")), morph.precompute(b, color_spaces=("rgb", "ycbcr"))
    target = np.stack(np.meshgrid(np.linspace(0, 1, 5), np.linspace(0, 1, 5)), -1)

    def group_for(color_space):
        cfg = programs.MorphConfig(mode="full", color_space=color_space)
        images, luts, cfg = morph.program_inputs(*pre, cfg, target=target)
        bl = {k: ensure_float_image(f"mm {k}", images[k]) for k in cfg.images()}
        bl.update({k: ensure_float_image(f"mm {k}", (luts[k] if luts[k].ndim == 2 else luts[k][:, None])[None])
                   for k in cfg.luts()})
        return morph_group.ensure_morph_group("MM reuse", bl, cfg, path="grid", material_size=(32, 32),
                                              uv_map="UVMap")

    g1 = group_for("rgb")
    stamp, n1 = g1[STAMP_KEY], len(g1.nodes)
    mat = new_node_material("mm reuse")
    node = morph_group.add_group_node(mat, g1)
    morph_group.wire_principled(mat, node)
    linked = {l.from_socket.identifier for l in mat.node_tree.links if l.from_node == node}
    assert group_for("rgb") == g1 and len(g1.nodes) == n1 and g1[STAMP_KEY] == stamp
    g2 = group_for("ycbcr")
    assert g2 == g1 and g2[STAMP_KEY] != stamp
    assert [g.name for g in bpy.data.node_groups] == ["MM reuse"]
    # the material's links from the group survive the rebuild (same socket identifiers)
    assert {l.from_socket.identifier for l in mat.node_tree.links if l.from_node == node} == linked
    assert len(linked) == 4
    counts = morph_group.count_nodes(g2)
    assert counts["images"] <= 16 and counts["total"] < 400
