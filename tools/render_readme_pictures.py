# SPDX-License-Identifier: GPL-3.0-or-later
"""Render the README's workflow pictures with the bpy module (background mode, Cycles).

Runs the artist's workflow through the operators, exactly as the sidebar buttons
do (Compute, Show Contours, Create Preview, Paint α, Bake), on two shared
material sets, and writes small PNGs into ``docs/images/``:

- ``workflow_alpha_strip.png``     the preview grid at α = 0, 0.25, 0.5, 0.75, 1;
- ``workflow_linear_vs_morph.png`` α = 0.5: a plain linear mix (left) and MatMorpher (right);
- ``workflow_contours.png``        the contours of A (orange) and B (blue) over the preview at α = 0;
- ``workflow_painted_alpha.png``   α painted in the α image (a soft disc turns into B);
- ``workflow_bake_preview.png``    the contact sheet ``Bake Sequence`` writes (``preview.png``).

Usage (from the repository root)::

    .venv/bin/python tools/render_readme_pictures.py [--a DIR] [--b DIR] [--out docs/images]
        [--size 200] [--samples 16] [--resolution 512]

About three minutes on two CPU cores with Cycles (CPU), the default: on a machine
without a GPU, Eevee runs in software and takes several times longer per picture.
``--engine eevee`` renders with Eevee.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "materials"


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--a", type=Path, default=SHARED / "paving_stones_130", help="folder of material A")
    p.add_argument("--b", type=Path, default=SHARED / "wood_floor_040", help="folder of material B")
    p.add_argument("--out", type=Path, default=REPO / "docs" / "images", help="output folder")
    p.add_argument("--size", type=int, default=200, help="pixels per rendered tile")
    p.add_argument("--samples", type=int, default=16, help="samples per render")
    p.add_argument("--engine", choices=("cycles", "eevee"), default="cycles", help="render engine")
    p.add_argument("--resolution", type=int, default=512, help="working resolution of the morph")
    return p.parse_args(argv)


def setup_render(scene, size: int, samples: int, engine: str = "cycles"):
    import bpy
    from matmorpher.node_groups.blender_compat import eevee_engine

    cam = bpy.data.objects.new("README camera", bpy.data.cameras.new("README camera"))
    scene.collection.objects.link(cam)
    cam.location = (0.0, -0.75, 1.5)  # looks at the centre, 27° from the vertical: only the plane in view
    cam.rotation_euler = (0.4636, 0.0, 0.0)
    cam.data.lens = 50
    scene.camera = cam
    sun = bpy.data.objects.new("README sun", bpy.data.lights.new("README sun", 'SUN'))
    sun.data.energy = 3.0
    sun.data.angle = 0.05
    sun.rotation_euler = (0.9, 0.35, 0.6)  # grazing light shows the relief
    scene.collection.objects.link(sun)
    world = bpy.data.worlds.new("README world")
    world.color = (0.05, 0.05, 0.06)
    bg = world.node_tree.nodes.get("Background")
    if bg is not None:
        bg.inputs["Color"].default_value = (0.06, 0.06, 0.07, 1.0)
        bg.inputs["Strength"].default_value = 1.0
    scene.world = world
    if engine == "eevee":
        scene.render.engine = eevee_engine()
        scene.eevee.taa_render_samples = samples
    else:
        scene.render.engine = 'CYCLES'
        scene.cycles.device = 'CPU'
        scene.cycles.samples = samples
        scene.cycles.use_denoising = False
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.image_settings.file_format = 'PNG'
    scene.view_settings.view_transform = 'AgX'


def render(scene, path: Path) -> np.ndarray:
    import bpy

    from matmorpher.matmorpher_addon.io.images import read_image

    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    px, _ = read_image(path)
    return px[..., :3]


def save_strip(tiles, path: Path, gap: int = 4) -> None:
    from matmorpher.matmorpher_addon.io.images import write_image

    h = tiles[0].shape[0]
    parts = []
    for i, t in enumerate(tiles):
        if i:
            parts.append(np.ones((h, gap, 3), np.float32))
        parts.append(t)
    write_image(path, np.concatenate(parts, axis=1), "png8")


def shrink(src: Path, dst: Path, max_width: int) -> None:
    """Copy an image, downsampled (area average) to at most ``max_width`` pixels wide."""
    from matmorpher.matmorpher_addon.io.images import read_image, write_image
    from matmorpher.matmorpher_addon.io.materials import resample_image

    px, _ = read_image(src)
    h, w = px.shape[:2]
    if w > max_width:
        px = resample_image(px, (round(h * max_width / w), max_width), wrap=False)
    write_image(dst, np.clip(px, 0, 1), "png8")


def contours_for_render(obj):
    """A renderable copy of the contour edges: a curve with a small bevel and an emission colour per side."""
    import bpy
    from matmorpher.node_groups.blender_compat import new_node_material

    me = obj.data
    side = np.empty(len(me.vertices), np.int32)
    me.attributes["matmorpher_source"].data.foreach_get("value", side)
    made = []
    for k, colour in ((0, (1.0, 0.35, 0.05, 1.0)), (1, (0.1, 0.45, 1.0, 1.0))):
        curve = bpy.data.curves.new(f"README contours {k}", 'CURVE')
        curve.dimensions = '3D'
        curve.bevel_depth = 0.004
        verts = me.vertices
        for e in me.edges:
            a, b = e.vertices
            if side[a] != k:
                continue
            spl = curve.splines.new('POLY')
            spl.points.add(1)
            spl.points[0].co = (*verts[a].co, 1.0)
            spl.points[1].co = (*verts[b].co, 1.0)
        mat = new_node_material(f"README contour colour {k}")
        nt = mat.node_tree
        nt.nodes.clear()
        em = nt.nodes.new("ShaderNodeEmission")
        em.inputs["Color"].default_value = colour
        em.inputs["Strength"].default_value = 3.0
        out = nt.nodes.new("ShaderNodeOutputMaterial")
        nt.links.new(em.outputs[0], out.inputs["Surface"])
        curve.materials.append(mat)
        ob = bpy.data.objects.new(f"README contours {k}", curve)
        ob.location.z = 0.01 * (k + 1)
        bpy.context.scene.collection.objects.link(ob)
        made.append(ob)
    return made


def main(argv=None) -> int:
    args = parse_args(argv)
    for d in (args.a, args.b):
        if not d.is_dir():
            print(f"render_readme_pictures: material folder {d} not found; pass --a/--b", file=sys.stderr)
            return 2
    import bpy

    import matmorpher

    t0 = time.perf_counter()
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    matmorpher.register()
    scene = bpy.context.scene
    s = scene.matmorpher
    s.working_resolution = args.resolution
    s.preview_subdivisions = 256
    s.source_a_dir = str(args.a)
    s.source_b_dir = str(args.b)
    assert bpy.ops.matmorpher.compute_transport() == {'FINISHED'}
    assert bpy.ops.matmorpher.create_preview() == {'FINISHED'}
    setup_render(scene, args.size, args.samples, args.engine)
    args.out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="matmorpher-readme-"))
    try:
        tiles = {}
        for a in (0.0, 0.25, 0.5, 0.75, 1.0):
            s.alpha = a
            tiles[a] = render(scene, tmp / f"alpha_{a}.png")
        save_strip([tiles[a] for a in sorted(tiles)], args.out / "workflow_alpha_strip.png")

        s.mode = 'LINEAR'
        assert bpy.ops.matmorpher.create_preview() == {'FINISHED'}
        s.alpha = 0.5
        linear = render(scene, tmp / "linear.png")
        s.mode = 'FULL'
        assert bpy.ops.matmorpher.create_preview() == {'FINISHED'}
        save_strip([linear, tiles[0.5]], args.out / "workflow_linear_vs_morph.png")

        s.alpha = 0.0
        assert bpy.ops.matmorpher.show_contours() == {'FINISHED'}
        s.contours_object.hide_render = True
        curves = contours_for_render(s.contours_object)
        save_strip([render(scene, tmp / "contours.png")], args.out / "workflow_contours.png")
        for ob in curves:
            bpy.data.objects.remove(ob)

        assert bpy.ops.matmorpher.paint_alpha(target='IMAGE') == {'FINISHED'}
        bpy.ops.object.mode_set(mode='OBJECT')
        img = s.alpha_image
        w, h = img.size
        yy, xx = np.mgrid[0:h, 0:w]
        r = np.hypot((xx + 0.5) / w - 0.5, (yy + 0.5) / h - 0.55)
        disc = np.clip((0.33 - r) / 0.08, 0.0, 1.0).astype(np.float32)  # a soft disc "painted" in B
        px = np.ones((h, w, 4), np.float32)
        px[..., :3] = disc[..., None]
        img.pixels.foreach_set(px.ravel())
        img.pack()
        s.preview_object.update_tag()
        s.alpha = 1.0  # unused with a painted α, kept for the record
        save_strip([render(scene, tmp / "painted.png")], args.out / "workflow_painted_alpha.png")

        s.alpha_source = 'VALUE'
        bake_dir = tmp / "bake"
        assert bpy.ops.matmorpher.bake_sequence(directory=str(bake_dir), frames=3, resolution=256) == {'FINISHED'}
        shrink(bake_dir / "preview.png", args.out / "workflow_bake_preview.png", max_width=720)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"render_readme_pictures: wrote {sorted(p.name for p in args.out.glob('workflow_*.png'))} "
          f"to {args.out} in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
