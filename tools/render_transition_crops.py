# SPDX-License-Identifier: GPL-3.0-or-later
"""Middle frames without double images: crops of the linear mix, the paper's blend and the default.

For each pair (three shared sets and two procedural pairs of the project's own), computes the
default transport (contours, transport: what ``matmorpher morph`` does without ``--grid``), bakes
α = 0.25, 0.5 and 0.75 with ``--mode linear``, ``--transition uniform`` (the paper's blend) and the
default full mode (the "height" transition), and writes a sheet of full-resolution crops, shaded
(albedo × a grazing light on the morphed normal, so that height and normal double images show as
well as colour ones): per pair three rows (linear, paper, MatMorpher), columns A, α = 0.25, 0.5,
0.75, B. It prints each frame's double-image score (``double_images``, 0 single, 1 fully double).

Usage (from the repository root)::

    .venv/bin/python tools/render_transition_crops.py [--pairs A:B,...] [--resolution 1024] [--crop 256]
        [--out docs/images/transition_crops.jpg]

Pairs name folders under ../shared/materials (or paths), or the procedural materials ``@hex_tiles``,
``@wood_planks`` and ``@road_markings`` (``matmorpher_addon.io.procedural``; ``@hex_tiles:@wood_planks``
is the demo pair). About a minute per pair at 1K on two cores.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("MATMORPHER_MATERIALS", REPO.parent / "shared" / "materials"))
DEFAULT_PAIRS = ("paving_stones_130:metal_plates_006,mossy_bricks_075b:facade_005,wood_floor_040:paving_stones_130,"
                 "@hex_tiles:@wood_planks,@road_markings:@hex_tiles")
ALPHAS = (0.25, 0.5, 0.75)
ROWS = (("linear", {"mode": "linear"}), ("paper", {"transition": "uniform"}), ("MatMorpher", {}))
LIGHT = np.array([-0.55, 0.45, 0.70])


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pairs", default=DEFAULT_PAIRS, help="comma-separated A:B pairs (folders or @procedural names)")
    p.add_argument("--resolution", type=int, default=1024, help="working resolution of the morph")
    p.add_argument("--crop", type=int, default=256, help="side of the full-resolution crop, in texels")
    p.add_argument("--out", type=Path, default=REPO / "docs" / "images" / "transition_crops.jpg",
                   help="the sheet (.jpg, quality 90, or .png)")
    return p.parse_args(argv)


def load(name: str, size: int):
    from matmorpher.matmorpher_addon.io import procedural
    from matmorpher.matmorpher_addon.io.materials import load_material, resample_material

    if name.startswith("@"):
        return getattr(procedural, name[1:])(size)
    path = Path(name) if Path(name).is_dir() else SHARED / name
    return resample_material(load_material(path), (size, size))


def shaded(m) -> np.ndarray:
    """albedo × (0.3 + 0.7·max(0, n·l)) / (0.3 + 0.7·l_z): a grazing light, flat surfaces unchanged."""
    light = LIGHT / np.linalg.norm(LIGHT)
    lam = np.clip(np.asarray(m.normal) @ light, 0.0, 1.0)
    return np.clip(np.asarray(m.albedo) * ((0.3 + 0.7 * lam) / (0.3 + 0.7 * light[2]))[..., None], 0.0, 1.0)


def render_pair(a_name: str, b_name: str, args) -> np.ndarray:
    from matmorpher.matmorpher_addon.morph import double_images as di
    from matmorpher.matmorpher_addon.morph import frame as morph
    from matmorpher.matmorpher_addon import transport as tg

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a, b = load(a_name, args.resolution), load(b_name, args.resolution)
        t0 = time.perf_counter()
        target = tg.transport_between(a, b).target
    print(f"{a_name} -> {b_name}: transport {time.perf_counter() - t0:.1f} s", flush=True)
    pre_a, pre_b = morph.precompute(a), morph.precompute(b)
    c = min(args.crop, args.resolution)
    rows = []
    for label, kw in ROWS:
        s = morph.MorphSettings(**kw)
        tiles = [shaded(a)[:c, :c]]
        scores = []
        for al in ALPHAS:
            m = morph.morph_frame(a, b, target, al, s, pre_a, pre_b)
            sa, sb = di.warped_sources(a, b, target, al, s)
            scores.append(di.pair_scores(m, sa, sb)["all"])
            tiles.append(shaded(m)[:c, :c])
        tiles.append(shaded(b)[:c, :c])
        print(f"  {label:<11} double images at α = {', '.join(str(x) for x in ALPHAS)}: "
              f"{', '.join(f'{x:.2f}' for x in scores)}", flush=True)
        gap = np.ones((c, 4, 3), np.float32)
        rows.append(np.concatenate(sum(([t[..., :3], gap] for t in tiles), [])[:-1], axis=1))
    hgap = np.ones((4, rows[0].shape[1], 3), np.float32)
    return np.concatenate(sum(([r, hgap] for r in rows), [])[:-1], axis=0)


def main(argv=None) -> int:
    args = parse_args(argv)
    from render_middle_frames import save_sheet  # tools/, the script's own folder

    sheets = [render_pair(*pair.split(":"), args) for pair in args.pairs.split(",")]
    save_sheet(sheets, args.out, gap=16)
    print(f"wrote {args.out} (per pair, rows: linear mix, paper's uniform blend, MatMorpher (height transition); "
          f"columns: A, α = {', '.join(str(x) for x in ALPHAS)}, B; crops {c_side(args)} texels, shaded)")
    return 0


def c_side(args) -> int:
    return min(args.crop, args.resolution)


if __name__ == "__main__":
    sys.exit(main())
