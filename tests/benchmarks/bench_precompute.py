# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark of the per-material precomputation (docs/design/product.md): gaussianisation 4K RGB, height factor + details 4K.

Run: ``.venv/bin/python tests/benchmarks/bench_precompute.py [--runs 5] [--size 4096]``.
Inputs are a shared CC0 set tiled 4 × 4 to 4K (tileable, real histograms and
normals) or, without the shared sets, a synthetic material. Prints, per stage, the
median of several runs (wall clock and this process's CPU time), the goal and the
ratio median / goal; the machine's load average is printed too, because on a
shared 2-core machine the wall clock mostly measures the neighbours.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]

from matmorpher.matmorpher_addon.morph import histogram_blend
from matmorpher.matmorpher_addon.morph import normal_details  # noqa: E402

GOALS_S = {"gaussianisation 4K RGB": 0.350, "height factor + details 4K": 0.400}


def inputs(size: int):
    root = Path(os.environ.get("MATMORPHER_MATERIALS", REPO.parent / "shared" / "materials"))
    src = root / "paving_stones_130"
    if src.is_dir():
        from matmorpher.matmorpher_addon.io import materials as io_materials

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = io_materials.load_material(src)
        reps = (max(1, size // m.shape[0]), max(1, size // m.shape[1]))
        tile = lambda a: np.ascontiguousarray(np.tile(a, reps + (1,) * (a.ndim - 2))[:size, :size])  # noqa: E731
        return tile(m.albedo), tile(m.height), tile(m.normal), f"{src.name} tiled to {size}²"
    rng = np.random.default_rng(0)
    r, c = np.mgrid[0:size, 0:size].astype(np.float32) / size
    height = (0.5 + 0.25 * np.sin(2 * np.pi * 8 * c) * np.cos(2 * np.pi * 6 * r)).astype(np.float32)
    normal = normal_details.coarse_normal(height, 0.05)
    albedo = rng.random((size, size, 3), dtype=np.float32)
    return albedo, height, normal, f"synthetic {size}²"


def measure(fn, runs: int):
    fn()  # warm-up (imports, page faults, thread pool)
    walls, cpus = [], []
    for _ in range(runs):
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return statistics.median(walls), statistics.median(cpus), min(walls)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--size", type=int, default=4096)
    args = ap.parse_args(argv)
    albedo, height, normal, what = inputs(args.size)
    from matmorpher.matmorpher_addon.parallel import default_threads

    threads = default_threads()
    print(f"inputs: {what}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs; "
          f"median of {args.runs} runs; {threads} thread(s) (MATMORPHER_THREADS); on a loaded machine the "
          f"wall clock measures the neighbours, CPU / threads is the figure for an idle one")
    stages = {
        "gaussianisation 4K RGB": lambda: histogram_blend.gaussianise(albedo, "rgb"),
        "height factor + details 4K": lambda: normal_details.compute_details(height, normal, wrap=True),
    }
    ok = True
    for name, fn in stages.items():
        wall, cpu, best = measure(fn, args.runs)
        goal = GOALS_S[name]
        ratio = wall / goal
        ok &= ratio <= 1.0
        print(f"{name:28s} median {wall * 1e3:7.0f} ms (best {best * 1e3:5.0f} ms, CPU {cpu * 1e3:5.0f} ms)  "
              f"goal {goal * 1e3:4.0f} ms  ratio {ratio:4.2f}  {'ok' if ratio <= 1 else 'OVER'}  "
              f"[CPU / threads {cpu / threads * 1e3:4.0f} ms, ratio {cpu / threads / goal:4.2f}]")
    # what a bake does per material: the above plus packing the (H, W, 9) bank (no goal of its own)
    from matmorpher.matmorpher_addon.morph import frame as morph
    from matmorpher.matmorpher_addon.material import flat_material

    m = flat_material(args.size, args.size)
    m.albedo[...] = albedo
    m.height[...] = height
    m.normal[...] = normal
    wall, cpu, best = measure(lambda: morph.precompute(m), max(1, args.runs // 2))
    print(f"{'morph.precompute (all, packed)':28s} median {wall * 1e3:7.0f} ms (best {best * 1e3:5.0f} ms, "
          f"CPU {cpu * 1e3:5.0f} ms)  (no goal: both stages + the bank)")
    r = normal_details.height_factor(height, normal)
    print(f"(height factor found: {r.factor:.4g}, mean angle {r.mean_angle_deg:.2f}°, "
          f"{r.evaluations} evaluations on a ÷{r.downsample} map)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
