# SPDX-License-Identifier: GPL-3.0-or-later
"""The artist's workflow through the bpy module in background mode.

One module-scoped run of the scripting contract on two shared material folders
(working grid 128 px, transport N = 32, preview grid 64², bakes at 64 px) feeds
most tests; the few Eevee renders are 32² with one sample. Independent checks:
the Blender-material reader against the folder loader, renders against each
other (α = 0 / 0.5 / 1, painted halves), the evaluated mesh against the stored
grid, and a fresh Blender process against this one.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import matmorpher  # noqa: E402
from matmorpher.matmorpher_addon.errors import MatMorpherError  # noqa: E402
from matmorpher.node_groups.blender_compat import eevee_engine, new_node_material, unified_paint_settings  # noqa: E402
from matmorpher.matmorpher_addon.io.images import read_image  # noqa: E402
from matmorpher.matmorpher_addon.io.materials import load_material  # noqa: E402

pytestmark = pytest.mark.blender

PAIR = ("paving_stones_130", "wood_floor_040")
RENDER_PX = 32
MAPS = ("albedo", "normal", "roughness", "metallic", "height")


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------

def _registered():
    if not hasattr(bpy.types.Scene, "matmorpher"):
        matmorpher.register()


def empty_scene():
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    _registered()
    return bpy.context.scene


def configure(s, a, b):
    s.source_a_dir = str(a)
    s.source_b_dir = str(b)
    s.working_resolution = 256  # see the contract fixture: at 128 px paving_stones_130 has no contour
    s.grid_size = 32
    s.preview_subdivisions = 64


def render_setup(scene):
    """Orthographic top view of the preview plane, a sun, Eevee, 32², one sample."""
    cam = bpy.data.objects.get("mm test camera")
    if cam is None:
        cam = bpy.data.objects.new("mm test camera", bpy.data.cameras.new("mm test camera"))
        scene.collection.objects.link(cam)
        sun = bpy.data.objects.new("mm test sun", bpy.data.lights.new("mm test sun", 'SUN'))
        sun.rotation_euler = (0.4, 0.3, 0.0)
        scene.collection.objects.link(sun)
    cam.location = (0.0, 0.0, 3.0)
    cam.data.type = 'ORTHO'
    cam.data.ortho_scale = 1.6  # inside the plane: no background at the borders
    scene.camera = cam
    scene.render.engine = eevee_engine()
    scene.eevee.taa_render_samples = 1
    scene.render.resolution_x = scene.render.resolution_y = RENDER_PX
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = 'OPEN_EXR'
    scene.render.image_settings.color_depth = '32'


def render(scene, path) -> np.ndarray:
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    px, _ = read_image(path)
    return px[..., :3]


def image_hash(img) -> str:
    buf = np.empty(len(img.pixels), np.float32)
    img.pixels.foreach_get(buf)
    return hashlib.blake2b(buf.tobytes(), digest_size=16).hexdigest()


def blender_material(name: str, folder: Path, size: int | None = None):
    """A Principled BSDF material with the folder's maps as Image Texture nodes (how artists build them).

    ``size`` scales the loaded images (test speed); the reader must then match them, not the files.
    """
    mat = new_node_material(name)
    nt = mat.node_tree
    bsdf = nt.nodes["Principled BSDF"]
    out = nt.nodes["Material Output"]
    files = {p.stem: p for p in folder.iterdir()}

    def tex(key, space):
        node = nt.nodes.new("ShaderNodeTexImage")
        node.image = bpy.data.images.load(str(files[key]), check_existing=False)
        node.image.colorspace_settings.name = space
        if size:
            node.image.scale(size, size)
        return node

    nt.links.new(tex("albedo", "sRGB").outputs["Color"], bsdf.inputs["Base Color"])
    nt.links.new(tex("roughness", "Non-Color").outputs["Color"], bsdf.inputs["Roughness"])
    nmap = nt.nodes.new("ShaderNodeNormalMap")
    nt.links.new(tex("normal", "Non-Color").outputs["Color"], nmap.inputs["Color"])
    nt.links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])
    disp = nt.nodes.new("ShaderNodeDisplacement")
    nt.links.new(tex("height", "Non-Color").outputs["Color"], disp.inputs["Height"])
    nt.links.new(disp.outputs["Displacement"], out.inputs["Displacement"])
    return mat


def material_fingerprint(mat) -> dict:
    nt = mat.node_tree
    return {
        "nodes": sorted((n.name, n.bl_idname) for n in nt.nodes),
        "links": sorted((l.from_node.name, l.from_socket.identifier, l.to_node.name, l.to_socket.identifier)
                        for l in nt.links),
        "images": {n.image.name: (image_hash(n.image), n.image.is_dirty, n.image.colorspace_settings.name,
                                  n.image.filepath)
                   for n in nt.nodes if n.bl_idname == "ShaderNodeTexImage"},
    }


def datablock_names() -> dict[str, list[str]]:
    return {kind: sorted(x.name for x in getattr(bpy.data, kind))
            for kind in ("objects", "meshes", "materials", "images", "node_groups")}


# ---------------------------------------------------------------------------
# the scripting contract, once
# ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def contract(shared_set, tmp_path_factory):
    """Run the README's ``blender -b`` contract exactly as written; keep what it made."""
    a, b = (shared_set(n) for n in PAIR)
    tmp = tmp_path_factory.mktemp("operators")
    scene = empty_scene()
    s = bpy.context.scene.matmorpher
    # 256: at 128 px paving_stones_130 holds one borderline height curve (NFA just under 1), which the
    # multi-scale detection's shared budget (ε = 0.9 at full size) rejects; at 256 auto finds ~3800 points
    s.working_resolution = 256
    s.grid_size = 32
    s.preview_subdivisions = 64
    # --- the contract ---
    s = bpy.context.scene.matmorpher
    s.source_a_dir = str(a); s.source_b_dir = str(b)  # noqa: E702
    assert bpy.ops.matmorpher.compute_transport() == {'FINISHED'}
    assert bpy.ops.matmorpher.create_preview() == {'FINISHED'}
    s.alpha = 0.5
    out = tmp / "bake"
    assert bpy.ops.matmorpher.bake_sequence(directory=str(out), frames=5, resolution=64) == {'FINISHED'}
    # ---
    render_setup(scene)
    renders = {}
    for alpha in (0.0, 0.5, 1.0):
        s.alpha = alpha
        renders[alpha] = render(scene, tmp / f"alpha_{alpha}.exr")
    s.alpha = 0.5
    return {"scene": scene, "tmp": tmp, "bake": out, "renders": renders, "a": a, "b": b}


def test_registers_panels_operators_and_properties():
    _registered()
    for idname in ("compute_transport", "show_contours", "create_preview", "paint_alpha", "bake_sequence",
                   "apply_to_selected"):
        assert hasattr(bpy.ops.matmorpher, idname)
    panels = [getattr(bpy.types, n) for n in dir(bpy.types) if n.startswith("VIEW3D_PT_matmorpher")]
    labels = {p.bl_label for p in panels}
    assert {"Sources", "Contours", "Transport", "Morph", "Paint α", "Bake"} <= labels
    assert all(p.bl_category == "MatMorpher" and p.bl_region_type == 'UI' for p in panels)
    s = empty_scene().matmorpher
    assert s.contour_channels == {'AUTO'} and s.grid_size == 128 and s.lam == 200.0
    assert s.neighbours == 10 and s.iterations == 10 and abs(s.s_exponent - 0.1) < 1e-6
    # α is animatable: a keyframe drives it
    scene = bpy.context.scene
    s.alpha = 0.0
    scene.keyframe_insert('matmorpher.alpha', frame=1)
    s.alpha = 1.0
    scene.keyframe_insert('matmorpher.alpha', frame=11)
    scene.frame_set(6)
    assert 0.2 < s.alpha < 0.8
    assert not bpy.ops.matmorpher.compute_transport.poll()  # no sources yet


def test_contract_writes_the_morph_files(contract):
    out = contract["bake"]
    names = sorted(p.name for p in out.iterdir())
    expected = sorted([f"{m}_{i:04d}.png" for m in MAPS for i in range(1, 6)] + ["preview.png"])
    assert names == expected, names  # no staging folder or partial file left
    first, _ = read_image(out / "albedo_0001.png")
    last, _ = read_image(out / "albedo_0005.png")
    mid, _ = read_image(out / "height_0003.png")
    assert first.shape[:2] == (64, 64) and mid.shape[:2] == (64, 64)
    # frame 1 is A, frame 5 is B: compare with the sources at the bake size (independent loader)
    from matmorpher.matmorpher_addon.io.materials import load_pair
    a, b = load_pair(contract["a"], contract["b"], resolution=64)
    assert np.abs(first[..., :3] - a.albedo).mean() < 3 / 255
    assert np.abs(last[..., :3] - b.albedo).mean() < 3 / 255
    assert np.abs(first[..., :3] - last[..., :3]).mean() > 10 / 255


def test_contract_report_and_grid(contract):
    s = contract["scene"].matmorpher
    assert s.has_transport and s.report_points_a > 0 and s.report_points_b > 0
    assert s.report_time > 0 and s.report_status
    from matmorpher.operators import sources
    t = sources.stored_transport(contract["scene"])
    assert t.shape == (32, 32, 2) and np.isfinite(t).all()
    assert np.abs(t - sources_identity(32)).max() > 1e-3  # a real, non-identity transport


def sources_identity(n):
    from matmorpher.matmorpher_addon.transport import identity_grid
    return identity_grid(n)


def test_preview_mesh_carries_rest_and_target(contract):
    s = contract["scene"].matmorpher
    obj = s.preview_object
    me = obj.data
    n = len(me.vertices)
    assert n == 64 * 64
    rest = np.empty(2 * n, np.float32)
    tgt = np.empty(2 * n, np.float32)
    me.attributes["mm_rest"].data.foreach_get("vector", rest)
    me.attributes["mm_target"].data.foreach_get("vector", tgt)
    assert me.attributes["mm_rest"].data_type == 'FLOAT2'
    from matmorpher.matmorpher_addon.transport.grid_geometry import evaluate_grid
    from matmorpher.operators import sources
    grid = sources.stored_transport(contract["scene"])
    np.testing.assert_allclose(tgt.reshape(-1, 2), evaluate_grid(grid, rest.reshape(-1, 2).astype(np.float64)),
                               atol=1e-5)
    # the modifier moves vertices to f_S = (1-α)p + αf(p), in object units (2 per UV unit)
    s.alpha = 0.5
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    co = np.empty(3 * n, np.float32)
    ev.data.vertices.foreach_get("co", co)
    want = (0.5 * rest.reshape(-1, 2) + 0.5 * tgt.reshape(-1, 2) - 0.5) * 2.0
    np.testing.assert_allclose(co.reshape(-1, 3)[:, :2], want, atol=1e-4)
    assert obj.data.materials[0] == s.morph_material and s.morph_material.matmorpher.role == 'PREVIEW'
    group = s.morph_material.node_tree.nodes["MatMorpher Morph"].node_tree
    assert group.name == "MatMorpher Morph (preview grid)"
    luts = [n for n in group.nodes if n.bl_idname == "ShaderNodeTexImage"
            and (n.label == "T" or ".lut_" in n.label or n.label.startswith("fused "))]
    assert luts and all(n.interpolation == 'Closest' for n in luts)  # no Eevee mipmaps on table lookups


def test_preview_displacement_follows_the_transition(contract):
    """The preview's geometry-nodes group is the one of the material's transition, fed the material's
    images; its heights are the NumPy ``grid_vertex`` of that transition (β under "height", α under
    "uniform"); changing Transition and pressing Create Preview again switches the group and keeps
    the modifier's settings."""
    from matmorpher.matmorpher_addon.morph.evaluate_program import evaluate
    from matmorpher.matmorpher_addon.morph.numpy_ops import NumpyOps
    from matmorpher.node_groups import geometry
    from matmorpher.node_groups.builder import get_modifier_input, image_pixels, set_modifier_input
    from matmorpher.operators import node_bridge
    from matmorpher.shaders import morph_programs as programs

    s = contract["scene"].matmorpher
    obj = s.preview_object
    me = obj.data
    n = len(me.vertices)
    rest = np.empty(2 * n, np.float32)
    tgt = np.empty(2 * n, np.float32)
    me.attributes["mm_rest"].data.foreach_get("vector", rest)
    me.attributes["mm_target"].data.foreach_get("vector", tgt)

    def heights():
        dg = bpy.context.evaluated_depsgraph_get()
        obj.update_tag()
        dg.update()
        co = np.empty(3 * n, np.float32)
        obj.evaluated_get(dg).data.vertices.foreach_get("co", co)
        return co.reshape(-1, 3)[:, 2]

    def numpy_heights(transition, alpha):
        images = {k: image_pixels(bpy.data.images[node_bridge.image_name(k)])[..., :3]
                  for k in ("A.rmh", "B.rmh", "warp")}
        cfg = programs.MorphConfig(wrap=True, transition=transition)
        out = evaluate(lambda o, p, fp, a: {"h": programs.grid_vertex(o, p, fp, a, cfg).height}, NumpyOps(images),
                       {"p": rest.reshape(1, n, 2), "fp": tgt.reshape(1, n, 2),
                        "a": np.full((1, n), alpha, np.float32)}, (1, n), wrap=False)
        return out["h"][0] - 0.5  # Height Scale 1, Midlevel 0.5

    assert s.transition == 'HEIGHT' and s.mode == 'FULL'
    mod = obj.modifiers[node_bridge.MODIFIER_NAME]
    assert mod.node_group.name == geometry.group_name("height")
    for socket, key in (("Height A", "A.rmh"), ("Height B", "B.rmh"), ("Warp", "warp")):
        assert get_modifier_input(mod, socket) == bpy.data.images[node_bridge.image_name(key)], socket
    s.alpha = 0.5
    set_modifier_input(mod, "Height Scale", 1.0)
    try:
        got_height = heights()
        np.testing.assert_allclose(got_height, numpy_heights("height", 0.5), atol=1e-5)
        s.transition = 'UNIFORM'
        assert bpy.ops.matmorpher.create_preview() == {'FINISHED'}
        assert [m.name for m in obj.modifiers] == [node_bridge.MODIFIER_NAME]
        mod = obj.modifiers[node_bridge.MODIFIER_NAME]
        assert mod.node_group.name == geometry.GROUP_NAME == geometry.group_name("uniform")
        assert get_modifier_input(mod, "Height Scale") == pytest.approx(1.0)  # the user's setting is kept
        got_uniform = heights()
        np.testing.assert_allclose(got_uniform, numpy_heights("uniform", 0.5), atol=1e-5)
        assert np.abs(got_uniform - got_height).mean() > 1e-3  # the front is not the cross-fade
    finally:
        s.transition = 'HEIGHT'
        assert bpy.ops.matmorpher.create_preview() == {'FINISHED'}
        mod = obj.modifiers[node_bridge.MODIFIER_NAME]
        assert mod.node_group.name == geometry.group_name("height")
        set_modifier_input(mod, "Height Scale", 0.0)
    np.testing.assert_allclose(heights(), 0.0, atol=1e-6)


def test_renders_differ_with_alpha(contract):
    r = contract["renders"]
    d = {k: float(np.abs(r[0.5] - r[k]).mean()) for k in (0.0, 1.0)}
    assert d[0.0] > 2e-3 and d[1.0] > 2e-3, d
    assert float(np.abs(r[0.0] - r[1.0]).mean()) > 2e-3


def _halves_changed(base, painted):
    """Mean change in the left (painted) and right (unpainted) quarter columns of a render."""
    w = base.shape[1]
    diff = np.abs(painted - base).mean(axis=2)
    return float(diff[:, : w // 4].mean()), float(diff[:, -(w // 4):].mean())


def test_weight_painted_alpha_changes_only_where_painted(contract):
    scene = contract["scene"]
    s = scene.matmorpher
    obj = s.preview_object
    assert bpy.ops.matmorpher.paint_alpha(target='VERTEX_WEIGHTS') == {'FINISHED'}
    assert bpy.context.mode == 'PAINT_WEIGHT'
    assert obj.vertex_groups.active.name == "matmorpher_alpha"
    assert unified_paint_settings(scene.tool_settings, scene.tool_settings.weight_paint).weight == 1.0
    bpy.ops.object.mode_set(mode='OBJECT')
    try:
        s.alpha_source = 'VERTEX_WEIGHTS'
        base = contract["renders"][0.0]  # all weights 0 is α = 0 everywhere
        vg = obj.vertex_groups["matmorpher_alpha"]
        rest = np.empty(2 * len(obj.data.vertices), np.float32)
        obj.data.attributes["mm_rest"].data.foreach_get("vector", rest)
        left = np.flatnonzero(rest.reshape(-1, 2)[:, 0] < 0.4).tolist()
        vg.add(left, 1.0, 'REPLACE')
        obj.data.update()
        painted = render(scene, contract["tmp"] / "weights_left.exr")
        changed, unchanged = _halves_changed(base, painted)
        assert changed > 5e-3 and unchanged < 1e-4, (changed, unchanged)
        vg.add(left, 0.0, 'REPLACE')
    finally:
        s.alpha_source = 'VALUE'


def test_image_painted_alpha_changes_only_where_painted(contract):
    scene = contract["scene"]
    s = scene.matmorpher
    assert bpy.ops.matmorpher.paint_alpha(target='IMAGE') == {'FINISHED'}
    assert bpy.context.mode == 'PAINT_TEXTURE'
    img = s.alpha_image
    ip = scene.tool_settings.image_paint
    assert ip.mode == 'IMAGE' and ip.canvas == img
    assert img.colorspace_settings.name == "Non-Color" and img.packed_file is not None
    assert tuple(unified_paint_settings(scene.tool_settings, ip).color) == (1.0, 1.0, 1.0)
    bpy.ops.object.mode_set(mode='OBJECT')
    try:
        base = contract["renders"][0.0]  # a black α image is α = 0 everywhere
        w, h = img.size
        px = np.zeros((h, w, 4), np.float32)
        px[..., 3] = 1.0
        px[:, : int(0.4 * w), :3] = 1.0  # left 40 % of A's domain turns into B
        img.pixels.foreach_set(px.ravel())
        img.update()
        img.pack()
        s.preview_object.update_tag()
        painted = render(scene, contract["tmp"] / "image_left.exr")
        changed, unchanged = _halves_changed(base, painted)
        assert changed > 5e-3 and unchanged < 1e-4, (changed, unchanged)
        # the bake follows the painted α: one frame, left half B, right half A
        out = contract["tmp"] / "bake_painted"
        assert bpy.ops.matmorpher.bake_sequence(directory=str(out), frames=1, resolution=64) == {'FINISHED'}
        alb, _ = read_image(out / "albedo.png")
        from matmorpher.matmorpher_addon.io.materials import load_pair
        a, b = load_pair(contract["a"], contract["b"], resolution=64)
        right = np.abs(alb[:, 40:, :3] - a.albedo[:, 40:]).mean()
        left = np.abs(alb[:, :20, :3] - b.albedo[:, :20]).mean()
        assert right < 3 / 255 and left < 6 / 255, (left, right)
    finally:
        px = np.zeros((h, w, 4), np.float32)
        px[..., 3] = 1.0
        img.pixels.foreach_set(px.ravel())
        img.pack()
        s.alpha_source = 'VALUE'


def test_save_reload_in_a_fresh_process_renders_the_same(contract, tmp_path):
    scene = contract["scene"]
    scene.matmorpher.alpha = 0.5
    blend = tmp_path / "morph.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend), copy=True)
    here = contract["renders"][0.5]  # rendered in this process before the painting tests (which undo their paint)
    there_path = tmp_path / "there.exr"
    script = (
        "import bpy, matmorpher, json\n"
        "matmorpher.register()\n"
        f"bpy.ops.wm.open_mainfile(filepath={str(blend)!r})\n"
        "s = bpy.context.scene\n"
        f"s.render.filepath = {str(there_path)!r}\n"
        "bpy.ops.render.render(write_still=True)\n"
        "from matmorpher.operators import sources\n"
        "t = sources.stored_transport(s)\n"
        f"ok = bpy.ops.matmorpher.bake_sequence(directory={str(tmp_path / 'rebake')!r}, frames=1, resolution=32)\n"
        "print('MMJSON', json.dumps({'alpha': s.matmorpher.alpha, 'grid': None if t is None else list(t.shape),"
        " 'preview': s.matmorpher.preview_object.name, 'bake': sorted(ok), 'unpacked_generated': sorted("
        "i.name for i in bpy.data.images if i.packed_file is None and i.source == 'GENERATED' and i.users)}))\n"
        "matmorpher.unregister()\n"  # the 4.2 bpy module crashes, 4.5's hangs, on exit with an add-on registered
    )
    env = dict(os.environ)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=240, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    info = json.loads(next(l for l in done.stdout.splitlines() if l.startswith("MMJSON"))[7:])
    assert info["alpha"] == 0.5 and info["grid"] == [32, 32, 2] and info["preview"] == "MatMorpher Preview"
    assert info["bake"] == ["FINISHED"] and (tmp_path / "rebake" / "albedo.png").is_file()  # no new solve needed
    assert info["unpacked_generated"] == [], info
    there, _ = read_image(there_path)
    np.testing.assert_allclose(there[..., :3], here, atol=1.5 / 255)
    assert float(np.abs(there[..., :3] - here).mean()) < 0.2 / 255


def test_reruns_replace_their_own_outputs(contract):
    before = datablock_names()
    s = contract["scene"].matmorpher
    vg = s.preview_object.vertex_groups["matmorpher_alpha"]
    vg.add([5, 6, 7], 0.25, 'REPLACE')  # painted weights survive a rebuilt preview
    assert bpy.ops.matmorpher.compute_transport() == {'FINISHED'}
    assert bpy.ops.matmorpher.create_preview() == {'FINISHED'}
    assert bpy.ops.matmorpher.show_contours() == {'FINISHED'}
    after = datablock_names()
    added = {k: sorted(set(after[k]) - set(before[k])) for k in after}
    # the contours object (and its mesh) is the only new thing; a rerun adds nothing
    assert added["objects"] == ["MatMorpher Contours"] and added["meshes"] == ["MatMorpher Contours"]
    assert not added["materials"] and not added["images"] and not added["node_groups"], added
    assert bpy.ops.matmorpher.show_contours() == {'FINISHED'}
    assert datablock_names() == after
    assert not any(".00" in n for names in after.values() for n in names), after
    assert s.contours_object.parent == s.preview_object and len(s.contours_object.data.edges) > 0
    from matmorpher.operators.preview_grid import vertex_weights
    w = vertex_weights(s.preview_object)
    assert np.allclose(w[[5, 6, 7]], 0.25) and np.count_nonzero(w) == 3
    vg.add([5, 6, 7], 0.0, 'REPLACE')


def test_blender_material_sources_are_read_and_never_modified(shared_set, tmp_path):
    a_dir, b_dir = (shared_set(n) for n in PAIR)
    scene = empty_scene()
    from matmorpher.operators.material_source import read_material
    full = blender_material("Full size", a_dir)
    got = read_material(full)
    ref = load_material(a_dir)
    for m in ("albedo", "roughness", "height", "normal"):  # same pixels, same row order as the files
        assert np.abs(got.map(m) - ref.map(m)).max() < 1e-5, m
    assert np.all(got.metallic == 0.0)  # the unlinked Metallic socket's value
    mat_a = blender_material("Stones", a_dir, size=192)
    mat_b = blender_material("Planks", b_dir, size=192)
    before = (material_fingerprint(mat_a), material_fingerprint(mat_b))
    s = scene.matmorpher
    s.source_a_material = mat_a
    s.source_b_material = mat_b
    assert s.source_a_type == 'MATERIAL'
    s.working_resolution = 128
    s.grid_size = 16
    s.preview_subdivisions = 32
    assert bpy.ops.matmorpher.compute_transport() == {'FINISHED'}
    assert bpy.ops.matmorpher.create_preview() == {'FINISHED'}
    bpy.ops.mesh.primitive_plane_add(size=1.0)
    plane = bpy.context.object
    assert bpy.ops.matmorpher.apply_to_selected() == {'FINISHED'}
    assert plane.active_material.name == "MatMorpher Morph (UV)"
    assert plane.active_material.matmorpher.role == 'APPLIED'
    applied = plane.active_material.node_tree
    assert applied.nodes["MatMorpher Morph"].node_tree.name == "MatMorpher Morph (UV)"  # the fixed-point path
    assert any('inputs["Alpha"]' in fc.data_path and fc.driver.variables[0].targets[0].data_path == "matmorpher.alpha"
               for fc in applied.animation_data.drivers)
    names = datablock_names()
    assert bpy.ops.matmorpher.apply_to_selected() == {'FINISHED'}  # a rerun replaces its own material
    assert datablock_names() == names
    assert bpy.ops.matmorpher.bake_sequence(directory=str(tmp_path / "b"), frames=2, resolution=32) == {'FINISHED'}
    assert (material_fingerprint(mat_a), material_fingerprint(mat_b)) == before
    assert mat_a.matmorpher.role == 'NONE' and mat_b.matmorpher.role == 'NONE'
    # the morph materials are not offered as sources
    morph = bpy.data.materials["MatMorpher Morph"]
    from matmorpher.operators.properties import _is_source_candidate
    assert not _is_source_candidate(None, morph) and _is_source_candidate(None, mat_a)


def test_error_reports(shared_set, tmp_path):
    a_dir, b_dir = (shared_set(n) for n in PAIR)
    scene = empty_scene()
    s = scene.matmorpher
    configure(s, tmp_path / "no such folder", b_dir)
    with pytest.raises(RuntimeError, match="does not exist"):
        bpy.ops.matmorpher.compute_transport()
    # a material without a Principled BSDF
    plain = new_node_material("Emission only")
    nt = plain.node_tree
    nt.nodes.remove(nt.nodes["Principled BSDF"])
    emit = nt.nodes.new("ShaderNodeEmission")
    nt.links.new(emit.outputs[0], nt.nodes["Material Output"].inputs["Surface"])
    s.source_a_material = plain
    with pytest.raises(RuntimeError, match="Principled BSDF"):
        bpy.ops.matmorpher.compute_transport()
    from matmorpher.operators.material_source import read_material
    with pytest.raises(MatMorpherError, match="Principled BSDF"):
        read_material(plain)
    # no transport yet: the preview and the bake say what to do
    with pytest.raises(RuntimeError, match="Compute"):
        bpy.ops.matmorpher.create_preview()
    # a solve cancelled midway changes nothing
    configure(s, a_dir, b_dir)
    assert bpy.ops.matmorpher.compute_transport() == {'FINISHED'}
    from matmorpher.operators import jobs, sources
    grid = sources.stored_transport(scene)
    report = (s.report_points_a, s.report_time, s.report_status)
    seen = []

    def cancel_during_solve(idname, fraction, message):
        seen.append(fraction)
        return fraction < 0.5
    s.lam = 300.0
    jobs.set_progress_hook(cancel_during_solve)
    try:
        with pytest.raises(RuntimeError, match="cancelled"):
            bpy.ops.matmorpher.compute_transport()
    finally:
        jobs.set_progress_hook(None)
    # the solve (0.35 -> 1 of the job) had started and was stopped midway, at the hook's first False
    assert any(0.35 < f < 0.5 for f in seen) and max(seen) < 0.75, seen
    np.testing.assert_array_equal(sources.stored_transport(scene), grid)
    assert (s.report_points_a, s.report_time, s.report_status) == report
    # a cancelled bake leaves no file behind
    out = tmp_path / "cancelled bake"
    jobs.set_progress_hook(lambda idname, f, m: f < 0.5)
    try:
        with pytest.raises(RuntimeError, match="cancelled"):
            bpy.ops.matmorpher.bake_sequence(directory=str(out), frames=3, resolution=32)
    finally:
        jobs.set_progress_hook(None)
    assert not out.exists() or not any(out.iterdir())


def test_job_thread_cancels_through_the_progress_callback():
    """The worker-thread path of the UI (Esc sets the job's cancel flag; the engine raises Cancelled)."""
    import threading

    from matmorpher.matmorpher_addon.errors import Cancelled
    from matmorpher.operators import jobs

    started = threading.Event()

    from matmorpher.matmorpher_addon import notices

    def work(payload, progress):
        notices.warn("engine warning kept for the report")
        for i in range(10_000):
            if progress(i / 10_000, f"step {i}") is False:
                raise Cancelled(f"stopped at step {i}")
            started.set()
            threading.Event().wait(0.001)
        return "finished"

    job = jobs._Job("matmorpher.test")
    t = threading.Thread(target=job.run, args=(work, None))
    t.start()
    assert started.wait(10)
    job.cancel.set()  # what Esc does in the modal handler
    t.join(10)
    assert job.done.is_set() and isinstance(job.error, Cancelled) and job.result is None
    assert 0.0 <= job.fraction < 1.0 and job.message.startswith("step")
    assert job.warnings == ["engine warning kept for the report"]
    # background mode: INVOKE_DEFAULT falls back to the synchronous execute()
    _registered()
    assert bpy.app.background


class _FakeLayout:
    """Records what a panel draws; every property and operator it names must exist."""

    def __init__(self, seen):
        self.seen = seen

    def __getattr__(self, name):
        if name in ("column", "row", "box", "split"):
            return lambda *a, **k: _FakeLayout(self.seen)
        if name == "operator":
            def operator(idname, **k):
                mod, op = idname.split(".")
                assert hasattr(getattr(bpy.ops, mod), op), idname
                self.seen.append(idname)
                return type("OpProps", (), {})()
            return operator
        if name == "prop":
            def prop(data, prop_name, **k):
                assert prop_name in data.bl_rna.properties, prop_name
                self.seen.append(prop_name)
            return prop
        return lambda *a, **k: None


def test_panels_draw_existing_properties_and_operators():
    scene = empty_scene()
    from matmorpher.operators import panels, sources
    scene[sources.TRANSPORT_KEY] = {"grid_size": 2, "target": np.zeros(8, np.float32), "direction": "a2b",
                                    "sources": ""}
    seen = []
    ctx = type("Ctx", (), {"scene": scene, "mode": 'OBJECT'})()
    for s_type in ('MATERIAL', 'FOLDER'):
        scene.matmorpher.source_a_type = scene.matmorpher.source_b_type = s_type
        scene.matmorpher.alpha_source = 'IMAGE'
        for cls in panels.classes:
            cls.draw(type("P", (), {"layout": _FakeLayout(seen)})(), ctx)
    for name in ("alpha", "alpha_source", "alpha_image", "grid_size", "lam", "bake_frames", "bake_directory",
                 "source_a_material", "source_a_dir", "contour_channels"):
        assert name in seen, name
    for op in ("matmorpher.compute_transport", "matmorpher.show_contours", "matmorpher.create_preview",
               "matmorpher.paint_alpha", "matmorpher.bake_sequence", "matmorpher.apply_to_selected"):
        assert op in seen, op


def test_material_reader_follows_separate_color_and_bump_and_flips_rows():
    """Hand-made images: an ORM-style packed image through Separate Color, height through a Bump node."""
    empty_scene()
    from matmorpher.operators.material_source import read_material
    h, w = 4, 6
    rng = np.random.default_rng(3)
    packed = rng.random((h, w, 3)).astype(np.float32)  # engine order: row 0 = top
    height = rng.random((h, w)).astype(np.float32)

    def image(name, rgb):
        img = bpy.data.images.new(name, w, h, float_buffer=True)
        img.colorspace_settings.name = "Non-Color"
        px = np.ones((h, w, 4), np.float32)
        px[..., :3] = rgb if rgb.ndim == 3 else rgb[..., None]
        img.pixels.foreach_set(px[::-1].ravel())  # Blender stores the bottom row first
        return img

    mat = new_node_material("Packed")
    nt = mat.node_tree
    bsdf = nt.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (0.2, 0.4, 0.6, 1.0)
    orm = nt.nodes.new("ShaderNodeTexImage")
    orm.image = image("orm", packed)
    sep = nt.nodes.new("ShaderNodeSeparateColor")
    nt.links.new(orm.outputs["Color"], sep.inputs["Color"])
    nt.links.new(sep.outputs["Green"], bsdf.inputs["Roughness"])
    nt.links.new(sep.outputs["Blue"], bsdf.inputs["Metallic"])
    tex_h = nt.nodes.new("ShaderNodeTexImage")
    tex_h.image = image("height", height)
    bump = nt.nodes.new("ShaderNodeBump")
    nt.links.new(tex_h.outputs["Color"], bump.inputs["Height"])
    nt.links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    m = read_material(mat)
    np.testing.assert_allclose(m.roughness, packed[..., 1], atol=1e-6)
    np.testing.assert_allclose(m.metallic, packed[..., 2], atol=1e-6)
    np.testing.assert_allclose(m.height, height, atol=1e-6)
    srgb = np.where(np.array([0.2, 0.4, 0.6]) <= 0.0031308, 12.92 * np.array([0.2, 0.4, 0.6]),
                    1.055 * np.array([0.2, 0.4, 0.6]) ** (1 / 2.4) - 0.055)
    np.testing.assert_allclose(m.albedo[0, 0], srgb, atol=1e-5)  # linear socket colour -> sRGB-encoded
    assert any("normal" in d for d in m.info.defaults_applied)  # derived from the height
    # something MatMorpher cannot read is named in the error
    noise = nt.nodes.new("ShaderNodeTexNoise")
    nt.links.new(noise.outputs["Fac"], bsdf.inputs["Roughness"])
    with pytest.raises(MatMorpherError, match="Noise Texture"):
        read_material(mat)


def test_ui_job_thread_runs_the_engine_bands_in_parallel(monkeypatch):
    """A job started the way ``invoke`` starts it (thread "matmorpher-<idname>") gets parallel bands."""
    import threading

    from matmorpher.matmorpher_addon.parallel import map_bands
    from matmorpher.operators import jobs

    monkeypatch.setenv("MATMORPHER_THREADS", "2")
    barrier = threading.Barrier(2, timeout=5)  # both bands must run at once, or the barrier breaks

    def band(_start):
        barrier.wait()
        return threading.get_ident()

    def work(payload, progress):
        return threading.current_thread().name, map_bands(band, [0, 1])

    job = jobs._Job("matmorpher.compute_transport")
    thread = jobs.start_job_thread(job, work, None)
    thread.join(20)
    assert job.error is None, job.trace
    name, idents = job.result
    assert name == "matmorpher-matmorpher.compute_transport"
    assert len(set(idents)) == 2


def test_two_jobs_keep_their_own_warnings_without_touching_global_state(monkeypatch):
    """Notices raised on a job's thread and on the engine workers it starts reach that job only."""
    import threading
    import warnings

    from matmorpher.matmorpher_addon import notices
    from matmorpher.matmorpher_addon.parallel import map_bands, worker_pool
    from matmorpher.operators import jobs

    monkeypatch.setenv("MATMORPHER_THREADS", "2")
    both_running = threading.Barrier(2, timeout=10)
    filters_before = list(warnings.filters)
    showwarning_before = warnings.showwarning

    def work(tag, progress):
        both_running.wait()  # the two jobs overlap in time
        notices.warn(f"{tag}: from the job thread")
        map_bands(lambda s: notices.warn(f"{tag}: from band {s}"), [0, 1])
        with worker_pool(2, "matmorpher-frame") as pool:
            list(pool.map(lambda i: notices.warn(f"{tag}: from frame worker {i}"), range(2)))
        notices.warn("the same text in both jobs")
        both_running.wait()
        return tag

    first, second = jobs._Job("matmorpher.first"), jobs._Job("matmorpher.second")
    threads = [jobs.start_job_thread(first, work, "A"), jobs.start_job_thread(second, work, "B")]
    for t in threads:
        t.join(30)
    for job, tag in ((first, "A"), (second, "B")):
        assert job.error is None, job.trace
        assert sorted(job.warnings) == sorted([f"{tag}: from the job thread", f"{tag}: from band 0",
                                               f"{tag}: from band 1", f"{tag}: from frame worker 0",
                                               f"{tag}: from frame worker 1", "the same text in both jobs"])
    assert warnings.filters == filters_before and warnings.showwarning is showwarning_before
    # a rerun reports the same warning again (nothing was swallowed by a once-per-location registry)
    again = jobs._Job("matmorpher.first")
    jobs.start_job_thread(again, lambda p, progress: notices.warn("the same text in both jobs"), None).join(10)
    assert again.warnings == ["the same text in both jobs"]
    # outside a job the engine's notice is an ordinary UserWarning
    with pytest.warns(UserWarning, match="library use"):
        notices.warn("library use")


def test_sidebar_ranges_are_what_the_engine_accepts():
    """Every transport and contour field's hard limits pass the engine's own checks (λ = 0 is not offered)."""
    from matmorpher.matmorpher_addon.contours import extraction as contours
    from matmorpher.matmorpher_addon.transport import check_settings
    from matmorpher.operators.compute_transport import contour_options, transport_settings

    s = empty_scene().matmorpher
    rna = type(s).bl_rna.properties
    numeric = ("grid_size", "lam", "s_exponent", "neighbours", "iterations", "contour_q", "contour_max_points")
    assert rna["lam"].hard_min > 0.0
    for name in numeric:
        prop = rna[name]
        ends = [prop.hard_min]
        if abs(prop.hard_max) < 1e6:
            ends.append(prop.hard_max)
        for value in ends:
            default = getattr(s, name)
            setattr(s, name, value)
            assert getattr(s, name) == pytest.approx(value)
            check_settings(transport_settings(s))  # raises MatMorpherError if rejected
            opts = contour_options(s)
            contours._check_settings(1024, 0.0, opts["Q"], opts["max_points"])
            setattr(s, name, default)
    # below the hard minimum the field clamps: the artist cannot type a value the engine rejects
    s.lam = 0.0
    assert s.lam == pytest.approx(rna["lam"].hard_min)
    check_settings(transport_settings(s))


def test_apply_to_selected_waits_for_running_jobs():
    from matmorpher.operators import jobs, sources

    scene = empty_scene()
    sources.store_transport(scene, np.zeros((2, 2, 2), np.float32), direction="a2b", signature="")
    bpy.ops.mesh.primitive_plane_add()
    assert bpy.ops.matmorpher.apply_to_selected.poll()
    for idname in ("matmorpher.apply_to_selected", "matmorpher.compute_transport"):
        jobs._running[idname] = jobs._Job(idname)
        try:
            assert not bpy.ops.matmorpher.apply_to_selected.poll(), idname
        finally:
            jobs._running.pop(idname)
    assert bpy.ops.matmorpher.apply_to_selected.poll()


def test_messages_name_panel_fields_not_flags(shared_set, tmp_path):
    """Errors tell the sidebar user the field or the button, not the command-line flag."""
    from matmorpher.matmorpher_addon.errors import SETTINGS, MatMorpherError
    from matmorpher.operators import setting_names, sources

    _registered()   # the labels are the registered properties' (in Blender the add-on is always registered first)
    names = setting_names.panel_names()
    assert set(names) == set(setting_names.FIELDS) and set(names) <= set(SETTINGS)
    assert names["lambda"] == "λ Regularity (Transport panel)" and names["frames"] == "Frames (Bake panel)"
    err = MatMorpherError("raise {setting} and check {frames}", setting="lambda")
    assert setting_names.error_text(err) == "raise λ Regularity (Transport panel) and check Frames (Bake panel)"
    from matmorpher.matmorpher_addon.transport import TransportSettings, check_settings as _check_settings

    with pytest.raises(MatMorpherError) as bad:   # a transport setting: its panel field, not the engine's name
        _check_settings(TransportSettings(lam=-1.0))
    assert setting_names.error_text(bad.value).startswith("λ Regularity (Transport panel) = -1.0: must be > 0")

    a_dir, b_dir = (shared_set(n) for n in PAIR)
    scene = empty_scene()
    configure(scene.matmorpher, a_dir, b_dir)
    n = 4
    u = np.linspace(0, 1, n)
    grid = np.stack(np.meshgrid(u, u), axis=-1)
    grid[1, 1], grid[2, 2] = grid[2, 2].copy(), grid[1, 1].copy()  # folded (from α = 0.5 on)
    sources.store_transport(scene, grid, direction="a2b", signature="")   # as an earlier version saved it
    with pytest.raises(RuntimeError) as info:
        bpy.ops.matmorpher.bake_sequence(directory=str(tmp_path / "out"), frames=1, resolution=32)
    text = str(info.value)
    assert "α = 0.50" in text and "press Compute Transport in MatMorpher > Transport" in text and "--" not in text, text
    assert not (tmp_path / "out").exists()


def test_first_use_says_the_kernels_are_compiling(monkeypatch):
    """A job that will compile the kernels says so in the status bar, for the whole job."""
    from matmorpher.matmorpher_addon import jit_warmup
    from matmorpher.operators import jobs

    monkeypatch.setattr(jit_warmup, "first_use", lambda: True)
    job = jobs._Job("matmorpher.compute_transport")
    assert job.call(lambda p, progress: progress(0.4, "contours of A") and "ok", None) == "ok"
    line = jobs.status_text("MatMorpher transport", job, 12.0)
    assert line == (f"MatMorpher transport: contours of A (40%, 12 s) · {jit_warmup.FIRST_USE_MESSAGE} · "
                    "Esc to cancel")
    monkeypatch.setattr(jit_warmup, "first_use", lambda: False)
    job = jobs._Job("matmorpher.compute_transport")
    job.call(lambda p, progress: progress(0.4, "contours of A"), None)
    assert jit_warmup.FIRST_USE_MESSAGE not in jobs.status_text("MatMorpher transport", job, 1.0)


def test_contour_warnings_name_their_material_once():
    """The status bar's contour warnings say which source gives too few points, with one "Warning:"."""
    import warnings

    from matmorpher.matmorpher_addon.contours.extraction import material_contours
    from matmorpher.matmorpher_addon.material import flat_material
    from matmorpher.operators.compute_transport import contour_report, contour_warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        flat = material_contours(flat_material(64, 64), ("height",))  # no contours: the low-points warning
    report = contour_report(flat, flat, 2.0)
    assert sum("warning: only 0 contour points" in ln for ln in report.splitlines()) == 2, report
    texts = contour_warnings(report)
    assert [t.split(":", 1)[0] for t in texts] == ["Contours of A", "Contours of B"], texts
    assert all("warning" not in t.lower() and "only 0 contour points" in t for t in texts), texts


def test_a_new_solve_recomputes_the_height_transition_times_of_the_preview():
    """The warp image of a height-transition material carries τ in its third channel; after a new
    solve refresh_preview_target writes the new grid's τ there (not zeros), and leaves a uniform
    material's third channel at 0."""
    from matmorpher.matmorpher_addon.morph import transition
    from matmorpher.matmorpher_addon.morph.frame import displacement_image
    from matmorpher.node_groups.builder import ensure_float_image, image_pixels
    from matmorpher.operators import preview_grid

    scene = empty_scene()
    rng = np.random.default_rng(0)
    sig = tuple(transition.structure_signal(rng.random((24, 24)).astype(np.float32)) for _ in range(2))
    t = np.linspace(0.0, 1.0, 5)
    u, v = np.meshgrid(t, t)
    old = np.stack([u, v], -1)
    new = np.stack([u + 0.03 * np.sin(2 * np.pi * v), v + 0.03 * np.sin(2 * np.pi * u)], -1)
    ensure_float_image(preview_grid.WARP_IMAGE, displacement_image(old, (24, 24), sig))
    preview_grid.refresh_preview_target(bpy.context, new, sig)
    got = image_pixels(bpy.data.images[preview_grid.WARP_IMAGE])[..., :3]
    np.testing.assert_allclose(got, displacement_image(new, (24, 24), sig), atol=1e-5)
    assert got[..., 2].std() > 0.05
    # structures of another size (the solve's working resolution) are resampled to the image's
    big = tuple(transition.structure_signal(rng.random((48, 48)).astype(np.float32)) for _ in range(2))
    preview_grid.refresh_preview_target(bpy.context, new, big)
    assert image_pixels(bpy.data.images[preview_grid.WARP_IMAGE])[..., 2].std() > 0.05
    # a uniform-transition material (τ = 0): stays 0
    ensure_float_image(preview_grid.WARP_IMAGE, displacement_image(old, (24, 24)))
    preview_grid.refresh_preview_target(bpy.context, new, sig)
    assert not image_pixels(bpy.data.images[preview_grid.WARP_IMAGE])[..., 2].any()
    assert scene is bpy.context.scene
