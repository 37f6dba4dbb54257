# SPDX-License-Identifier: GPL-3.0-or-later
"""Eevee cost of the morph material against a linear mix of the same maps (docs/design/product.md, "Performance goals").

    .venv/bin/python tests/benchmarks/bench_eevee.py [--res 512] [--samples 16] [--repeats 5] [--color-space ycbcr|rgb]

One scene: the preview grid (64 × 64 quads, rest/target attributes, the
geometry-nodes displacement) under an orthographic camera filling the frame, a
sun light. Three materials are rendered on it in turn, each first once to compile
its shaders, then ``--repeats`` times:

- ``linear``: the ``linear`` mode of the traced program (Mix of A's and B's albedo,
  normal, roughness/metallic/height images: what an artist wires by hand);
- ``morph grid``: the full morph on the preview-grid path (p1 = the rasterised
  ``mm_rest`` attribute, the paper's pipeline);
- ``morph uv``: the full morph on the UV path (Newton inverse, 6 steps: what "apply to
  selected" gives other objects); ``morph uv fixed`` (with ``--kinds``): the same with the
  16-step fixed-point inverse it replaced;
- ``warp grid`` (with ``--kinds``): the transport alone, plain blends of the warped
  fetches, to see what the histogram blend and the coarse normal cost;
- the full morphs use ``--transition`` (default ``height``, the sidebar's default: τ from the
  warp image's third channel, a per-texel ratio); ``morph grid uniform`` / ``morph uv uniform``
  (with ``--kinds``) the paper's uniform blend.

Each timed round renders twice, with 1 and with 1 + ``--extra-samples`` samples:
an Eevee render carries a large fixed cost (scene sync, shadow and light setup;
several seconds on a software renderer), so the cost of *shading* is measured as
the time per additional sample, (t(1 + k) − t(1)) / k. Prints, per material, the
median per-sample time, wall clock and CPU time of this process (all threads:
on llvmpipe the renderer's threads are in-process, so CPU time is far less
disturbed by other jobs on shared cores; on a GPU only wall time means anything),
the median 1-sample render time, their ratios to ``linear`` (goal ≤ 1.5× per
sample; the paper's implementation costs 1.92×), the
shader compile time (the first render minus a warm one) and the node and image
counts of the groups. On this machine Eevee runs on Mesa's llvmpipe (software);
with a GPU, Eevee uses it and the same command measures that. Timings are noisy on
shared cores: compare ratios, rerun, report medians.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def build_scene(pair_res: int, grid_n: int):
    import bpy

    from matmorpher.matmorpher_addon.morph import frame as morph
    from matmorpher.matmorpher_addon.io import procedural
    from matmorpher.node_groups import geometry
    from matmorpher.node_groups.builder import set_modifier_input

    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    a, b = procedural.demo_pair(pair_res)
    t = np.linspace(0, 1, 17)
    u, v = np.meshgrid(t, t)
    target = np.stack([u + 0.04 * np.sin(2 * np.pi * v) * np.sin(np.pi * u) ** 2,
                       v + 0.04 * np.sin(2 * np.pi * u) * np.sin(np.pi * v) ** 2], -1)
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=grid_n, y_subdivisions=grid_n, size=1.0)
    ob = bpy.context.object
    me = ob.data
    co = np.empty(len(me.vertices) * 3, np.float32)
    me.vertices.foreach_get("co", co)
    rest = co.reshape(-1, 3)[:, :2] + 0.5
    from matmorpher.matmorpher_addon.transport.grid_geometry import evaluate_grid
    tgt = evaluate_grid(target, rest)
    for name, arr in ((geometry.REST_ATTRIBUTE, rest), (geometry.TARGET_ATTRIBUTE, tgt)):
        at = me.attributes.new(name, "FLOAT2", "POINT")
        at.data.foreach_set("vector", np.asarray(arr, np.float32).ravel())
    mod = geometry.add_displace_modifier(ob)
    set_modifier_input(mod, "Alpha", 0.5)
    bpy.ops.object.light_add(type="SUN", rotation=(0.6, 0.3, 0.0))
    bpy.ops.object.camera_add(location=(0, 0, 2))
    cam = bpy.context.object
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = 1.0
    bpy.context.scene.camera = cam
    pre = morph.precompute(a), morph.precompute(b)
    return ob, a, b, target, pre


def material_for(kind: str, a, b, target, pre, pair_res: int, color_space: str = "ycbcr",
                 transition: str = "height"):
    import bpy
    from matmorpher.node_groups.blender_compat import new_node_material

    from matmorpher.matmorpher_addon.morph import frame as morph
    from matmorpher.node_groups import morph_group
    from matmorpher.node_groups.builder import ensure_float_image
    from matmorpher.shaders import morph_programs as programs

    mode = {"linear": "linear", "warp grid": "warp"}.get(kind, "full")
    path = "uv" if kind in ("linear", "morph uv", "morph uv fixed", "morph uv uniform") else "grid"
    # "morph uv": the UV path's default inverse (Newton); "morph uv fixed": the 16-step fixed point;
    # "... uniform": the paper's uniform blend whatever --transition says
    cfg = programs.MorphConfig(mode=mode, color_space=color_space, fixed_point_iterations=16,
                               uv_inverse="fixed_point" if kind == "morph uv fixed" else "newton",
                               transition="uniform" if kind.endswith("uniform") else transition)
    images, luts, cfg = morph.program_inputs(*pre, cfg, target=target)
    for name, m in (("A", a), ("B", b)):
        images.setdefault(f"{name}.albedo", m.albedo)
        images.setdefault(f"{name}.normal", m.normal)
    bl = {k: ensure_float_image(f"bench {k}", images[k]) for k in cfg.images()}
    for k in cfg.luts():
        tab = luts[k] if luts[k].ndim == 2 else luts[k][:, None]
        bl[k] = ensure_float_image(f"bench {k}", tab[None])
    group = morph_group.ensure_morph_group(f"bench {kind}", bl, cfg, path=path,
                                           material_size=(pair_res, pair_res), uv_map="UVMap")
    mat = new_node_material(f"bench {kind}")
    node = morph_group.add_group_node(mat, group)
    node.inputs["Alpha"].default_value = 0.5
    morph_group.wire_principled(mat, node)
    return mat, group


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=512)
    ap.add_argument("--extra-samples", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--pair-res", type=int, default=512)
    ap.add_argument("--grid", type=int, default=64)
    ap.add_argument("--kinds", default="linear,morph grid,morph uv",
                    help="comma-separated: linear (first, the baseline), morph grid, morph uv (Newton inverse), "
                         "morph uv fixed (the 16-step fixed-point inverse), warp grid "
                         "(transport only: plain blends of the warped fetches), morph grid uniform, morph uv "
                         "uniform (the paper's uniform blend)")
    ap.add_argument("--transition", choices=("height", "uniform"), default="height",
                    help="the full mode's transition (default height, the sidebar's default)")
    ap.add_argument("--color-space", choices=("ycbcr", "rgb"), default="ycbcr",
                    help="colour space of the histogram blend (default ycbcr, the sidebar's default)")
    args = ap.parse_args(argv)

    import bpy
    from matmorpher.node_groups.blender_compat import eevee_engine

    from matmorpher.node_groups import morph_group

    ob, a, b, target, pre = build_scene(args.pair_res, args.grid)
    sc = bpy.context.scene
    sc.render.engine = eevee_engine()
    sc.render.resolution_x = sc.render.resolution_y = args.res
    sc.render.resolution_percentage = 100
    k = max(1, args.extra_samples)
    print(f"Eevee {args.res}x{args.res}, 1 and {1 + k} samples, materials {args.pair_res} px, "
          f"grid {args.grid}x{args.grid} quads, {args.repeats} rounds each (medians)")

    def render(samples: int) -> tuple[float, float]:
        """(wall seconds, CPU seconds of this process, all threads) of one render."""
        sc.eevee.taa_render_samples = samples
        t0, c0 = time.perf_counter(), time.process_time()
        bpy.ops.render.render()
        return time.perf_counter() - t0, time.process_time() - c0

    results = {}
    kinds = ["linear"] + [k for k in args.kinds.split(",") if k and k != "linear"]
    for kind in kinds:
        mat, group = material_for(kind, a, b, target, pre, args.pair_res, args.color_space, args.transition)
        ob.data.materials.clear()
        ob.data.materials.append(mat)
        first, _ = render(1)
        ones, per_sample, cpu_per_sample = [], [], []
        for _ in range(args.repeats):
            t1, c1 = render(1)
            tk, ck = render(1 + k)
            ones.append(t1)
            per_sample.append((tk - t1) / k)
            cpu_per_sample.append((ck - c1) / k)
        ps, one, cps = (statistics.median(x) for x in (per_sample, ones, cpu_per_sample))
        results[kind] = (ps, one, cps)
        counts = morph_group.count_nodes(group)
        line = (f"{kind:11s} per sample: wall {ps * 1000:7.0f} ms (rounds {', '.join(f'{t:.2f}' for t in per_sample)}"
                f" s), CPU {cps * 1000:7.0f} ms;  1-sample render {one:5.2f} s;  compile ~{max(first - one, 0):5.2f} s;"
                f"  nodes {counts['total']:3d}, images {counts['images']:2d}")
        if kind != "linear":
            base_s, base_1, base_c = results["linear"]
            line += (f"\n{'':11s} ratio to linear: {ps / base_s:.2f}x wall and {cps / base_c:.2f}x CPU per sample,"
                     f" {one / base_1:.2f}x per 1-sample render (goal <= 1.5x; paper 1.92x)")
        print(line, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
