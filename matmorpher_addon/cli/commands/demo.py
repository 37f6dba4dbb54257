# SPDX-License-Identifier: GPL-3.0-or-later
"""``matmorpher demo [--out DIR]``: the whole pipeline on two procedural materials (docs/design/product.md, "Command line"). Uses no bpy.

Generates hexagonal tiles (A) and wood planks (B) with :mod:`...io.procedural`, saves
them as material folders (so ``matmorpher morph`` can be rerun on them), computes
contours and the transport grid, bakes a 5-frame sequence and ``preview.png``, and
prints where everything is. Works offline.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path


def add_parser(subparsers) -> None:
    """Add ``matmorpher demo`` to the sub-command parsers ``subparsers`` (its ``func`` is :func:`run`)."""
    p = subparsers.add_parser(
        "demo", help="run the whole pipeline on two generated materials (tiles -> planks)",
        description="Generate two structured materials (hexagonal tiles and wood planks), compute their "
                    "transport grid, bake a 5-frame morph and a contact sheet, and print where they are. "
                    "Works offline.")
    p.add_argument("--out", default="matmorpher_demo", metavar="DIR",
                   help="output folder (default ./matmorpher_demo)")
    p.add_argument("--resolution", type=int, default=512, metavar="PX",
                   help="size of the generated materials (default 512)")
    p.add_argument("--frames", type=int, default=5, metavar="N", help="frames of the sequence (default 5)")
    p.add_argument("--format", choices=("png8", "png16", "exr"), default="png8", help="file format (default png8)")
    p.add_argument("--seed", type=int, default=0, help="seed of the generated materials (default 0)")
    from .morph import add_blend_arguments, add_png_compression_argument

    add_blend_arguments(p)
    add_png_compression_argument(p)
    p.set_defaults(func=run)


def save_demo_material(folder: Path, m) -> None:
    """Save a generated material as a folder of maps (16-bit height, so normals stay smooth).

    Parameters
    ----------
    folder : Path
        Created if needed; ``albedo.png`` ... ``height.png`` are written there.
    m : Material
    """
    from ...io.saving import save_map

    folder.mkdir(parents=True, exist_ok=True)
    for name in ("albedo", "normal", "roughness", "metallic"):
        save_map(folder / f"{name}.png", m.map(name), "png8", map_name=name)
    save_map(folder / "height.png", m.height, "png16", map_name="height")


def run(args) -> int:
    """Run ``matmorpher demo`` with the parsed ``args``; returns the exit status."""
    import numpy as np

    from ...bake.sequence import bake, frame_alphas
    from ...errors import MatMorpherError
    from ...io.materials import load_pair
    from ...morph.frame import MorphSettings
    from ...io.procedural import demo_pair
    from ...progress import sub_range
    from .morph import compute_grid, describe, progress_bar
    from ..output_paths import check_output_folder
    from .transport import save_grid

    if args.resolution < 16 or args.resolution > 8192:
        raise MatMorpherError(f"--resolution {args.resolution}: use 16 to 8192 pixels")
    alphas = frame_alphas(args.frames)  # a bad --frames fails now, not after the materials and the transport
    t0 = time.perf_counter()
    out = check_output_folder(args.out)
    with progress_bar() as bar:
        bar(0.0, "generating materials")
        a_gen, b_gen = demo_pair(args.resolution, seed=args.seed)
        dir_a, dir_b = out / "materials" / "hex_tiles", out / "materials" / "wood_planks"
        save_demo_material(dir_a, a_gen)
        save_demo_material(dir_b, b_gen)
        # Morph what was saved, exactly what `matmorpher morph` on those folders sees.
        a, b = load_pair(dir_a, dir_b)
        bar(0.1, "contours and transport")
        solve, settings = compute_grid(a, b, progress=sub_range(bar, 0.1, 0.4, "transport"))
        target = np.asarray(solve.target, np.float64)
        save_grid(out / "grid.npz", solve, settings)  # the same GRID.npz, report included, as `transport`
        result = bake(a, b, target, alphas, out / "morph",
                      settings=MorphSettings(mode="full", color_space=args.color_space, filter=args.filter,
                                             transition=args.transition),
                      fmt=args.format, compression=args.png_compression,
                      progress=sub_range(bar, 0.4, 1.0))
    print(f"materials: {dir_a} (A) and {dir_b} (B)")
    print(f"transport grid: {out / 'grid.npz'}")
    print(describe(result))
    from .. import program

    print(f"rerun the morph with: {program()} morph {dir_a} {dir_b} --grid {out / 'grid.npz'} "
          f"--frames {args.frames} --out {out / 'morph'}")
    print(f"demo done in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0
