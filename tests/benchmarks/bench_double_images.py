# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: how double do the middle frames look?

Run: ``python tests/benchmarks/bench_double_images.py [--size 1024] [--pairs all|demo|A:B,...] [--cache DIR]
[--temporal [--frames 30]]``

For the 15 pairs of the six shared sets and the demo pair (``procedural.demo_pair``), with their
default transport grid (``transport_between`` with default settings, cached as in
bench_sharpness.py), it prints the double-image measure of ``double_images.double_image_score``
(albedo and height together: 0 a single image, 1 fully double; a cross-fade of two unrelated
patterns scores about 0.93 at α = ½ and 0.7 at α = ¼, tests/engine/morph/test_double_images.py) at
α = 0.25, 0.5, 0.75 for

- ``linear``: the per-texel mix (its sources are A and B);
- ``paper``: the full mode with the paper's uniform blend (``--transition uniform``);
- ``full``: the full mode's default (``MorphSettings()``);

each frame measured against its own two sources (A at p₁, B at p₂). The goal at α = ½: on every
pair where the linear mix is clearly double (≥ 0.5), the default at most a third of the linear
mix's score (its excess over a single image, 0), and no worse than the linear mix on any pair.

``--temporal`` adds, per pair, ``--frames``-frame sequences (α = 0 … 1) of the paper's blend and of
the default, along the default transport and along the identity (no motion: every change is the
blend's): per map the largest change of a texel between consecutive frames over the map's range (the
channel's range over both inputs; goal ≤ ¼) and the largest share of texels whose biggest change
falls in one and the same frame (goal ≤ 10%). Along a transport, an edge the warp carries across a
texel in one frame moves that texel by the edge's contrast in either blend; the bound the transition
itself keeps is printed beside (a texel's blend ratio changes by at most 1.5/((frames − 1)·w)).
``--no-double`` skips the double-image table (with ``--temporal``: the continuity figures only).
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
    from matmorpher.matmorpher_addon.morph.frame import MorphSettings

    return {"linear": MorphSettings(mode="linear"), "paper": MorphSettings(transition="uniform"),
            "full": MorphSettings()}


def load_pair(name_a: str, name_b: str, size: int):
    from matmorpher.matmorpher_addon.io.procedural import demo_pair

    if name_a == "demo":
        return demo_pair(size)
    return bs.load(name_a, size), bs.load(name_b, size)


def pair_list(spec: str) -> list[tuple[str, str]]:
    pairs = list(itertools.combinations(NAMES, 2)) + [("demo", "demo")]
    if spec == "all":
        return pairs
    if spec == "demo":
        return [("demo", "demo")]
    return [("demo", "demo") if p == "demo" else tuple(p.split(":")) for p in spec.split(",")]


def scores(a, b, target, alpha, settings) -> dict[str, float]:
    from matmorpher.matmorpher_addon.morph import double_images as di
    from matmorpher.matmorpher_addon.morph.frame import morph_frame

    frame = morph_frame(a, b, target, alpha, settings)
    sa, sb = di.warped_sources(a, b, target, alpha, settings)
    return di.pair_scores(frame, sa, sb)


def _stack(m) -> np.ndarray:
    return np.concatenate([m.albedo, m.normal, np.stack([m.roughness, m.metallic, m.height], -1)], -1).astype(np.float32)


GROUPS = {"albedo": slice(0, 3), "normal": slice(3, 6), "roughness": slice(6, 7), "metallic": slice(7, 8),
          "height": slice(8, 9)}


def temporal(a, b, target, frames: int, settings) -> tuple[dict[str, float], float]:
    """Per map, the largest change of a texel between consecutive frames over the map's range (that
    channel's range over both inputs; the largest over a map's channels), and the largest share of
    texels whose biggest change falls in one and the same frame. Streams the frames."""
    from matmorpher.matmorpher_addon.morph.frame import morph_frame, precompute

    ends = [_stack(a), _stack(b)]
    rng = np.maximum(np.maximum(ends[0].max(axis=(0, 1)), ends[1].max(axis=(0, 1)))
                     - np.minimum(ends[0].min(axis=(0, 1)), ends[1].min(axis=(0, 1))), 1e-6)
    pre_a, pre_b = precompute(a), precompute(b)
    prev = best = when = None
    worst = np.zeros(rng.shape)
    for i, al in enumerate(np.linspace(0.0, 1.0, frames)):
        cur = _stack(morph_frame(a, b, target, float(al), settings, pre_a, pre_b))
        if prev is not None:
            d = np.abs(cur - prev) / rng
            worst = np.maximum(worst, d.max(axis=(0, 1)))
            total = d.max(axis=2)
            if best is None:
                best, when = total, np.zeros(total.shape, np.int32)
            else:
                up = total > best
                best = np.where(up, total, best)
                when = np.where(up, i - 1, when)
        prev = cur
    share = float(np.bincount(when.ravel(), minlength=frames - 1).max() / when.size)
    return {k: float(worst[sl].max()) for k, sl in GROUPS.items()}, share


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--size", type=int, default=1024)
    p.add_argument("--pairs", default="all", help="all | demo | A:B,C:D,demo (material folder names)")
    p.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "matmorpher_bench_grids")
    p.add_argument("--temporal", action="store_true", help="also the 30-frame continuity figures")
    p.add_argument("--frames", type=int, default=30)
    p.add_argument("--no-double", action="store_true", help="skip the double-image figures")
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
        label = "demo (hex tiles → planks)" if name_a == "demo" else f"{name_a} → {name_b}"
        if not args.no_double:
            res = {(m, al): scores(a, b, target, al, s)["all"] for al in ALPHAS for m, s in ms.items()}
            lin, full = res[("linear", 0.5)], res[("full", 0.5)]
            ratio = full / max(lin, 1e-9)
            ok = full <= lin and (lin < CLEARLY_DOUBLE or ratio <= GOAL_RATIO)
            fails += not ok
            cells = "".join(f"{res[(m, al)]:>13.3f}" for al in ALPHAS for m in ms)
            print(f"{label:<42}{cells}{ratio:>11.2f}{'ok' if ok else 'MISS':>6}  "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
        else:
            print(label, flush=True)
        if args.temporal:
            from matmorpher.matmorpher_addon.transport import identity_grid

            width = ms["full"].transition_width
            bound = 1.5 / ((args.frames - 1) * width)
            for grid_name, grid in (("default transport", target), ("identity (no motion)", identity_grid(17))):
                for m in ("paper", "full"):
                    jumps, share = temporal(a, b, grid, args.frames, ms[m])
                    line = ", ".join(f"{k} {v:.2f}" for k, v in jumps.items())
                    tok = share <= GOAL_SHARE
                    if m == "full":
                        fails += not tok
                    print(f"{'':<4}{args.frames} frames, {grid_name}, {m}: largest jump over the map's range: {line}; "
                          f"most texels changing most in one frame: {share:.1%}"
                          f"{(' (goal ≤ 10%: ' + ('ok' if tok else 'MISS') + ')') if m == 'full' else ''}",
                          flush=True)
            print(f"{'':<4}a texel's blend ratio changes by at most {bound:.3f} between two of {args.frames} frames "
                  f"(smoothstep slope 1.5/w, w = {width}; goal ≤ {GOAL_JUMP}): the maps linear in it (roughness², "
                  f"metallic, height) follow it without motion; albedo passes through the histogram blend, the "
                  f"normal through the coarse normal of the fronts", flush=True)
    print(f"{'all goals met' if fails == 0 else f'{fails} goal(s) missed'}")
    return 0 if fails == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
