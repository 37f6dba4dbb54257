# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: how double do the middle frames look? (issue 23)

Run: ``python tests/benchmarks/bench_double_images.py [--size 1024] [--pairs all|demo|A:B,...] [--cache DIR]
[--temporal [--frames 30]]``

For the 15 pairs of the six shared sets and the demo pair (``procedural.demo_pair``), with their
default transport grid (``transport_between`` with default settings, cached as in
bench_sharpness.py), it prints the double-image measure of ``double_images.double_image_score``
(albedo and height together: 0 a single image, 1 fully double; a cross-fade of two unrelated
patterns scores about 0.93 at α = ½ and 0.7 at α = ¼, tests/engine/test_double_images.py) at
α = 0.25, 0.5, 0.75 for

- ``linear``: the per-texel mix (its sources are A and B);
- ``paper``: the full mode with the paper's uniform blend (``--transition uniform``);
- ``full``: the full mode's default (``MorphSettings()``);

each frame measured against its own two sources (A at p₁, B at p₂). The goal at α = ½: on every
pair where the linear mix is clearly double (≥ 0.5), the default at most a third of the linear
mix's score (its excess over a single image, 0), and no worse than the linear mix on any pair.

``--temporal`` adds, per pair, a ``--frames`` sequence of the default mode (α = 0 … 1): the largest
change of any texel between consecutive frames over its map's range (goal ≤ ¼; albedo channels,
height, roughness, metallic, normal components) and the largest share of texels whose biggest
change falls in one and the same frame (goal ≤ 10%).
"""

from __future__ import annotations

import argparse
import itertools
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_sharpness as bs  # noqa: E402  (its loader and cached default grid)

NAMES = ("paving_stones_130", "facade_005", "metal_plates_006", "mossy_bricks_075b", "wood_floor_040",
         "chainmail_004")
ALPHAS = (0.25, 0.5, 0.75)
CLEARLY_DOUBLE = 0.5
GOAL_RATIO = 1.0 / 3.0
GOAL_JUMP = 0.25
GOAL_SHARE = 0.10


def modes():
    from matmorpher.matmorpher_addon.morph import MorphSettings

    return {"linear": MorphSettings(mode="linear"), "paper": MorphSettings(transition="uniform"),
            "full": MorphSettings()}


def load_pair(name_a: str, name_b: str, size: int):
    from matmorpher.matmorpher_addon.procedural import demo_pair

    if name_a == "demo":
        return demo_pair(size)
    return bs.load(name_a, size), bs.load(name_b, size)


def pair_list(spec: str) -> list[tuple[str, str]]:
    pairs = list(itertools.combinations(NAMES, 2)) + [("demo", "demo")]
    if spec == "all":
        return pairs
    if spec == "demo":
        return [("demo", "demo")]
    return [tuple(p.split(":")) for p in spec.split(",")]


def scores(a, b, target, alpha, settings) -> dict[str, float]:
    from matmorpher.matmorpher_addon import double_images as di
    from matmorpher.matmorpher_addon.morph import morph_frame

    frame = morph_frame(a, b, target, alpha, settings)
    sa, sb = di.warped_sources(a, b, target, alpha, settings)
    return di.pair_scores(frame, sa, sb)


def temporal(a, b, target, frames: int, settings) -> tuple[float, str, float]:
    """(largest jump over its map's range, which map, largest share of texels changing most in one frame)."""
    from matmorpher.matmorpher_addon.morph import morph_frame, precompute

    pre_a, pre_b = precompute(a), precompute(b)
    prev = None
    worst, worst_map = 0.0, ""
    best = None   # per texel: the largest change so far and the frame it happened in
    lo = hi = None
    seq = []
    for i, al in enumerate(np.linspace(0.0, 1.0, frames)):
        m = morph_frame(a, b, target, float(al), settings, pre_a, pre_b)
        stack = np.concatenate([m.albedo, m.normal, np.stack([m.roughness, m.metallic, m.height], -1)], -1)
        seq.append(stack.astype(np.float32))
        lo = stack.min(axis=(0, 1)) if lo is None else np.minimum(lo, stack.min(axis=(0, 1)))
        hi = stack.max(axis=(0, 1)) if hi is None else np.maximum(hi, stack.max(axis=(0, 1)))
    names = ["albedo R", "albedo G", "albedo B", "normal x", "normal y", "normal z", "roughness", "metallic",
             "height"]
    rng = np.maximum(hi - lo, 1e-6)
    for i in range(1, frames):
        d = np.abs(seq[i] - seq[i - 1]) / rng
        j = d.max(axis=(0, 1))
        k = int(np.argmax(j))
        if j[k] > worst:
            worst, worst_map = float(j[k]), names[k]
        total = d.max(axis=2)
        if best is None:
            best, when = total, np.zeros(total.shape, np.int32)
        else:
            up = total > best
            best = np.where(up, total, best)
            when = np.where(up, i - 1, when)
        prev = d
    del prev
    share = float(np.bincount(when.ravel(), minlength=frames - 1).max() / when.size)
    return worst, worst_map, share


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--size", type=int, default=1024)
    p.add_argument("--pairs", default="all", help="all | demo | A:B,C:D (material folder names)")
    p.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "matmorpher_bench_grids")
    p.add_argument("--temporal", action="store_true", help="also the 30-frame continuity figures")
    p.add_argument("--frames", type=int, default=30)
    args = p.parse_args(argv)
    warnings.simplefilter("ignore")
    ms = modes()
    print(f"double images (0 single, 1 fully double), albedo + height, {args.size} px, default transport; "
          f"goal at α = 0.5: full ≤ {GOAL_RATIO:.2f} × linear where linear ≥ {CLEARLY_DOUBLE}, full ≤ linear on all")
    head = "".join(f"{m + ' ' + str(al):>13}" for al in ALPHAS for m in ms)
    print(f"{'pair':<42}{head}{'full/lin ½':>11}{'goal':>6}")
    fails = 0
    for name_a, name_b in pair_list(args.pairs):
        t0 = time.perf_counter()
        a, b = load_pair(name_a, name_b, args.size)
        target, _ = bs.default_grid(a, b, f"{name_a}__{name_b}_{args.size}", args.cache)
        res = {(m, al): scores(a, b, target, al, s)["all"] for al in ALPHAS for m, s in ms.items()}
        lin, full = res[("linear", 0.5)], res[("full", 0.5)]
        ratio = full / max(lin, 1e-9)
        ok = full <= lin and (lin < CLEARLY_DOUBLE or ratio <= GOAL_RATIO)
        fails += not ok
        label = "demo (hex tiles → planks)" if name_a == "demo" else f"{name_a} → {name_b}"
        cells = "".join(f"{res[(m, al)]:>13.3f}" for al in ALPHAS for m in ms)
        print(f"{label:<42}{cells}{ratio:>11.2f}{'ok' if ok else 'MISS':>6}  ({time.perf_counter() - t0:.0f} s)",
              flush=True)
        if args.temporal:
            worst, which, share = temporal(a, b, target, args.frames, ms["full"])
            tok = worst <= GOAL_JUMP and share <= GOAL_SHARE
            fails += not tok
            print(f"{'':<4}{args.frames} frames: largest jump {worst:.3f} of the range ({which}; goal ≤ {GOAL_JUMP}), "
                  f"largest share of texels changing most in one frame {share:.1%} (goal ≤ {GOAL_SHARE:.0%})"
                  f"  {'ok' if tok else 'MISS'}", flush=True)
    print(f"{'all goals met' if fails == 0 else f'{fails} goal(s) missed'}")
    return 0 if fails == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
