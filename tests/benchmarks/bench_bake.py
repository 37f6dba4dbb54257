# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: one full bake frame (5 maps, mode full) at 2K and 4K, with peak memory (docs/design/product.md).

Run: ``python tests/benchmarks/bench_bake.py [--sizes 2048,4096] [--repeats 3]``

For each size it prints the median seconds of
- ``inverse``: the rasterised inverse warp alone (N = 128 grid);
- ``frame``: ``morph.frame.morph_frame`` in ``full`` mode at α = 0.5 (inverse warp,
  fetches, histogram blend, normal reorientation) — the figure the goal is about;
- ``write``: saving the five maps (png8 and exr) through ``io.saving.save_map``;
plus the precomputation of one material and the sharp fetch's bounds of both (done once
per bake, not per frame) and
the peak memory of one frame (tracemalloc, NumPy allocations) and the process's
maximum resident size. Materials: the shared CC0 sets wood_floor_040 and
paving_stones_130 resampled to the size (the procedural demo pair when the sets
are absent); grid: a smooth random periodic deformation (|∇d| = 0.4), as the
transport solver produces.
"""

from __future__ import annotations

import argparse
import gc
import os
import resource
import statistics
import sys
import tempfile
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
GOALS = {2048: 1.5, 4096: 6.0}


def smooth_grid(n=128, grad=0.4, seed=0):
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, n)
    u, v = np.meshgrid(s, s)
    d = np.zeros((n, n, 2))
    for c in range(2):
        for _ in range(6):
            kx, ky = rng.integers(-3, 4, 2)
            if kx == 0 and ky == 0:
                continue
            d[..., c] += rng.normal() * np.sin(2 * np.pi * (kx * u + ky * v) + rng.uniform(0, 6.3))
    g = max(np.abs(np.diff(d, axis=0)).max(), np.abs(np.diff(d, axis=1)).max()) * (n - 1)
    return np.stack([u, v], -1) + d * (grad / g)


def materials(size):
    from matmorpher.matmorpher_addon.io.materials import load_pair, resample_material

    shared = ROOT.parent / "shared" / "materials"
    a, b = shared / "wood_floor_040", shared / "paving_stones_130"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if a.is_dir() and b.is_dir():
            return load_pair(a, b, resolution=size), "wood_floor_040 -> paving_stones_130"
        from matmorpher.matmorpher_addon.io.procedural import demo_pair

        pa, pb = demo_pair(1024)
        return (resample_material(pa, (size, size)), resample_material(pb, (size, size))), "procedural pair"


def median_time(fn, repeats):
    """(median wall s, median CPU s of this process, wall times). On a shared machine the CPU
    time is the steadier figure: single-threaded NumPy code runs at wall = CPU when alone."""
    times, cpus = [], []
    for _ in range(repeats):
        gc.collect()
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return statistics.median(times), statistics.median(cpus), times


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="2048,4096")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--sequence", type=int, default=4,
                   help="also bake an N-frame exr sequence (no preview) and report seconds per frame (0: skip)")
    args = p.parse_args(argv)
    from matmorpher.matmorpher_addon.morph import inverse_warp as iw
    from matmorpher.matmorpher_addon.morph import frame as morph
    from matmorpher.matmorpher_addon.io.saving import save_map

    target = smooth_grid()
    rows = []
    for size in [int(s) for s in args.sizes.split(",")]:
        (a, b), what = materials(size)
        settings = morph.MorphSettings(mode="full")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t0 = time.perf_counter()
            pre_a = morph.precompute(a)
            pre_time = time.perf_counter() - t0
            pre_b = morph.precompute(b)
            # the sharp fetch's dering bounds: once per material, as bake() computes them before its frames
            t0 = time.perf_counter()
            morph.frame_bounds(pre_a, pre_b, settings)
            bounds_time = time.perf_counter() - t0
            inv, inv_cpu, _ = median_time(lambda: iw.rasterized_inverse(target, 0.5, a.shape), args.repeats)
            frame, frame_cpu, frames = median_time(lambda: morph.morph_frame(a, b, target, 0.5, settings, pre_a, pre_b),
                                        args.repeats)
            rep = morph.FrameReport()
            m = morph.morph_frame(a, b, target, 0.5, settings, pre_a, pre_b, report=rep)
            writes = {}
            with tempfile.TemporaryDirectory() as d:
                for fmt, ext in (("png8", "png"), ("exr", "exr")):
                    def write():
                        for name in ("albedo", "normal", "roughness", "metallic", "height"):
                            save_map(Path(d) / f"{name}.{ext}", m.map(name), fmt, map_name=name)
                    writes[fmt] = median_time(write, max(1, args.repeats - 1))[:2]
            del m
            gc.collect()
            tracemalloc.start()
            base = tracemalloc.get_traced_memory()[0]
            morph.morph_frame(a, b, target, 0.5, settings, pre_a, pre_b)
            peak = (tracemalloc.get_traced_memory()[1] - base) / 2 ** 20
            tracemalloc.stop()
        if args.sequence:
            from matmorpher.matmorpher_addon.bake.sequence import bake

            with tempfile.TemporaryDirectory() as d, warnings.catch_warnings():
                warnings.simplefilter("ignore")
                gc.collect()
                t0, c0 = time.perf_counter(), time.process_time()
                bake(a, b, target, list(np.linspace(0, 1, args.sequence)), d, settings=settings, fmt="exr",
                     contact_sheet=False)
                seq_wall = (time.perf_counter() - t0) / args.sequence
                seq_cpu = (time.process_time() - c0) / args.sequence
        maxrss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        goal = GOALS.get(size)
        rows.append((size, frame, frame_cpu, goal))
        ratio = (lambda x: f"   ratio {x / goal:.2f}") if goal else (lambda x: "")
        print(f"bake frame {size}x{size} ({what}), mode full, alpha 0.5, median of {args.repeats} "
              f"(wall / CPU seconds):")
        # The goal is wall time on the machine's two cores (docs/design/product.md); CPU time sums both threads and
        # is shown for loaded machines, where the wall clock measures the neighbours.
        print(f"  frame (morph_frame)   {frame:7.3f} / {frame_cpu:7.3f} s   goal <= {goal} s{ratio(frame)} (wall; "
              f"load average {os.getloadavg()[0]:.1f})")
        print(f"    last run: inverse warp {rep.inverse_s:.3f} s, p2 {rep.warp_s:.3f} s, programs "
              f"{rep.shade_s:.3f} s (wall)   runs: {', '.join(f'{t:.2f}' for t in frames)}")
        print(f"  rasterised inverse    {inv:7.3f} / {inv_cpu:7.3f} s   (alone)")
        print(f"  write 5 maps          png8 {writes['png8'][0]:.3f} / {writes['png8'][1]:.3f} s, "
              f"exr {writes['exr'][0]:.3f} / {writes['exr'][1]:.3f} s")
        print(f"  frame + exr write     {frame_cpu + writes['exr'][1]:7.3f} s CPU{ratio(frame_cpu + writes['exr'][1])}")
        if args.sequence:
            print(f"  bake of a {args.sequence}-frame exr sequence: {seq_wall:.3f} s wall, {seq_cpu:.3f} s CPU "
                  f"per frame (frames and file encoding overlap on both cores){ratio(seq_wall)} (wall)")
        print(f"  precompute (once per material) {pre_time:.3f} s; fetch bounds of both materials "
              f"{bounds_time:.3f} s (once per bake)")
        print(f"  peak memory of one frame {peak:7.0f} MiB (tracemalloc); process max RSS {maxrss:.0f} MiB"
              f"   goal well under 4096 MiB")
        del a, b, pre_a, pre_b
        gc.collect()
    ok = all(goal is None or w <= goal for _, w, _, goal in rows)
    print("all goals met" if ok else "GOAL MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT.parent))
    sys.exit(main())
