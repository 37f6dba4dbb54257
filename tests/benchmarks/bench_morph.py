# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark of one morph frame, ``morph.morph_frame`` (5 maps, mode full), at 2K and 4K (docs/design/product.md).

Run: ``.venv/bin/python tests/benchmarks/bench_morph.py [--runs 3] [--sizes 2048,4096]``.
A real shared pair (tiled to the size; synthetic materials without the shared
sets) and a smooth non-identity 128² transport grid at α = 0.5. Prints the median
total (goal: 2K ≤ 1.5 s, 4K ≤ 6 s, including the inverse warp) and its parts:
the inverse warp (``inverse_warp``), p₂ = f(p₁) and the shading programs (this
module's part), plus this process's CPU time (per stage too) and peak resident memory. The bake
benchmark (``bench_bake.py``) adds file writing on top.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from matmorpher.matmorpher_addon.morph import frame as morph
from matmorpher.matmorpher_addon.material import Material, MaterialInfo

REPO = Path(__file__).resolve().parents[2]
GOALS_S = {2048: 1.5, 4096: 6.0}


def grid(n: int = 128, amp: float = 0.02) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)
    u, v = np.meshgrid(t, t)
    return np.stack([u + amp * np.sin(2 * np.pi * v) * np.sin(np.pi * u) ** 2,
                     v + amp * np.sin(2 * np.pi * u) * np.sin(np.pi * v) ** 2], -1)


def pair(size: int):
    root = Path(os.environ.get("MATMORPHER_MATERIALS", REPO.parent / "shared" / "materials"))
    names = ("paving_stones_130", "metal_plates_006")
    if all((root / n).is_dir() for n in names):
        from matmorpher.matmorpher_addon.io import materials as io_materials

        out = []
        for n in names:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                m = io_materials.load_material(root / n)
            reps = (max(1, -(-size // m.shape[0])), max(1, -(-size // m.shape[1])))
            t = {k: np.ascontiguousarray(np.tile(getattr(m, k), reps + (1,) * (getattr(m, k).ndim - 2))[:size, :size])
                 for k in ("albedo", "normal", "roughness", "metallic", "height")}
            out.append(Material(**t, info=MaterialInfo(name=n)))
        return out, "+".join(names)
    from matmorpher.matmorpher_addon.io import procedural

    return list(procedural.demo_pair(size)), "procedural demo pair"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--sizes", default="2048,4096")
    args = ap.parse_args(argv)
    target = grid()
    ok = True
    from matmorpher.matmorpher_addon.parallel import default_threads

    threads = default_threads()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs; median of {args.runs} runs; "
          f"{threads} thread(s) (MATMORPHER_THREADS); the wall clock on a loaded machine measures the "
          f"neighbours, CPU / threads is the figure for an idle one")
    for size in (int(s) for s in args.sizes.split(",")):
        (a, b), what = pair(size)
        t0, c0 = time.perf_counter(), time.process_time()
        pa, pb = morph.precompute(a), morph.precompute(b)
        pre_s, pre_cpu = time.perf_counter() - t0, time.process_time() - c0
        morph.morph_frame(a, b, target, 0.5, morph.MorphSettings(), pa, pb)  # warm-up
        reps, cpus = [], []
        for _ in range(args.runs):
            c0 = time.process_time()
            rep = morph.FrameReport()
            morph.morph_frame(a, b, target, 0.5, morph.MorphSettings(), pa, pb, report=rep)
            cpus.append(time.process_time() - c0)
            reps.append(dict(rep.__dict__))
        med = {k: statistics.median(r[k] for r in reps) for k in reps[0]}
        goal = GOALS_S.get(size, float("nan"))
        ratio = med["total_s"] / goal
        ok &= ratio <= 1.0
        mine = med["warp_s"] + med["shade_s"]
        peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20
        cpu = statistics.median(cpus)
        print(f"{size}² {what}: frame median {med['total_s']:.2f} s (CPU {cpu:.2f} s, {threads} thread(s))  "
              f"goal {goal:.1f} s  ratio {ratio:.2f}  {'ok' if ratio <= 1 else 'OVER'}  "
              f"[CPU / threads: {cpu / threads:.2f} s, ratio {cpu / threads / goal:.2f}]")
        c = {k: med.get(k, float("nan")) for k in ("inverse_cpu_s", "warp_cpu_s", "shade_cpu_s")}
        print(f"    wall: inverse warp {med['inverse_s']:.2f} s, p2 {med['warp_s']:.2f} s, shading {med['shade_s']:.2f} s "
              f"(morph core: {mine:.2f} s); precompute of both {pre_s:.2f} s (CPU {pre_cpu:.2f} s); "
              f"peak RSS {peak_gb:.2f} GB")
        print(f"    CPU:  inverse warp {c['inverse_cpu_s']:.2f} s, p2 {c['warp_cpu_s']:.2f} s, "
              f"shading {c['shade_cpu_s']:.2f} s")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
