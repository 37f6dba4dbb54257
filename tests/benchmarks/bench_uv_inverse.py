# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark of the UV path's inverse (Apply to Selected) against the exact rasterised inverse.

Run: ``python tests/benchmarks/bench_uv_inverse.py [--resolution 1024] [--pairs A:B,...]``

For shared pairs with their default transport grids (contours + transport, default
settings, as the sidebar's Compute makes them), evaluates the ``shaders`` program that
the UV-mapped objects' material runs (``morph_programs.inverse_uv``, through the NumPy
backend with the same ``warp`` displacement image the node group samples) at every
texel centre, for α = 0.25, 0.5, 0.75 and 1, and compares p1 with
``inverse_warp.rasterized_inverse`` (the exact inverse of the triangulated grid). Prints
the mean, 99th percentile and maximum error in texels for the Newton inverse (the
default) and for the 16-step fixed point it replaces, and the goals (mean ≤ 0.5, p99 ≤ 2
texels at 1K).
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
SHARED = REPO.parent / "shared" / "materials"
PAIRS = "paving_stones_130:metal_plates_006,facade_005:mossy_bricks_075b,wood_floor_040:chainmail_004"
GOAL_MEAN, GOAL_P99 = 0.5, 2.0


def errors_texels(p: np.ndarray, exact: np.ndarray, shape) -> np.ndarray:
    d = p[..., :2] - exact
    d -= np.round(d)                       # periodic: a texel and its wrapped copy are the same
    return np.hypot(d[..., 0] * shape[1], d[..., 1] * shape[0]).ravel()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=int, default=1024)
    ap.add_argument("--pairs", default=PAIRS)
    args = ap.parse_args(argv)
    from matmorpher.matmorpher_addon.morph import inverse_warp
    from matmorpher.matmorpher_addon.morph import frame as morph
    from matmorpher.matmorpher_addon import transport as tg
    from matmorpher.matmorpher_addon.coords import texel_centres_uv
    from matmorpher.matmorpher_addon.io.materials import load_pair
    from matmorpher.matmorpher_addon.morph.numpy_ops import NumpyOps
    from matmorpher.matmorpher_addon.morph.evaluate_program import evaluate
    from matmorpher.shaders import morph_programs as mp

    if not SHARED.is_dir():
        print(f"shared materials not found under {SHARED}: nothing to measure")
        return 0
    worst = {"newton": [0.0, 0.0], "fixed_point": [0.0, 0.0]}
    for pair in args.pairs.split(","):
        a_name, b_name = pair.split(":")
        a, b = load_pair(SHARED / a_name, SHARED / b_name, resolution=args.resolution)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            grid = tg.transport_between(a, b).target
        H, W = a.shape
        ops = NumpyOps({"warp": morph.displacement_image(grid, (H, W))})
        q = texel_centres_uv(H, W).astype(np.float32)
        print(f"{a_name} -> {b_name} ({W}x{H}, default grid):")
        for alpha in (0.25, 0.5, 0.75, 1.0):
            exact = inverse_warp.rasterized_inverse(grid, alpha, (H, W))
            cells = []
            for kind, cfg in (("newton", mp.MorphConfig()), ("fixed_point", mp.MorphConfig(uv_inverse="fixed_point"))):
                t0 = time.perf_counter()
                p = evaluate(lambda o, q: {"p": mp.inverse_uv(o, q, alpha, cfg)}, ops, {"q": q}, (H, W))["p"]
                e = errors_texels(p, exact, (H, W))
                mean, p99 = float(e.mean()), float(np.percentile(e, 99))
                worst[kind][0] = max(worst[kind][0], mean)
                worst[kind][1] = max(worst[kind][1], p99)
                cells.append(f"{kind} mean {mean:.3f} p99 {p99:.2f} max {e.max():.1f} ({time.perf_counter() - t0:.1f} s)")
            print(f"  α = {alpha:.2f}: " + " | ".join(cells), flush=True)
    for kind, (mean, p99) in worst.items():
        print(f"worst over pairs and α, {kind}: mean {mean:.3f} texel (goal {GOAL_MEAN}: ratio {mean / GOAL_MEAN:.2f}), "
              f"p99 {p99:.2f} texel (goal {GOAL_P99}: ratio {p99 / GOAL_P99:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
