# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: smooth contour detection on one 1024² map (docs/design/product.md, performance goals).

Times :func:`detect_smooth_contours` on the greyscale images D(M, θ) feeds it (the
height and the albedo luma of the shared 1024² material sets), several runs each,
and prints the median per map, the median over maps, the goal (≤ 1.0 s) and the
ratio to the authors' C implementation of the same method (0.9–1.4 s on a 1024²
photographic texture on this 2-core machine). Also times ``material_contours``
(tileable, i.e. with the wrap-around padding) on one map.

    python tests/benchmarks/bench_contours.py [--repeats 3] [--maps wood_floor_040/height ...] [--no-multiscale]
        [--timing-only]

Multi-scale part (:mod:`contours.multiscale`): on the same maps, the
multi-scale detection against the single scale — their ratio, wall and CPU (goal ≤ 1.4×),
its wall time and ratio to the C anchor (goal ≤ 1.0×), and how many of the single-scale points it still finds
within 0.05 px (goal ≥ 98 %) — then recall and precision within 1 px on the
procedural painted lines and terraces (``procedural_edges``) at several grain
levels, single scale against multi-scale.

The machine is shared: figures are medians, and CPU time is printed beside wall time.
A first call loads the compiled kernels (or compiles them once per installation,
~20 s) and is timed apart. ``--numpy`` times the NumPy path instead.

Per-map anchor: CPU seconds of the authors' C implementation (Smooth Contours v1.0,
IPOL 2016, compiled with gcc 12.2 ``-O2 -march=native``, median of 3 runs, Q = 2, the
same float64 images), measured on this 2-core machine on 2026-12-13. The C code is
AGPL and not part of this repository; it tests as many pieces as ours (e.g. 204 148
regions on wood_floor_040/height against our 213 028), so its time grows the same way
on maps with long smooth low-contrast chains.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests" / "support"))  # procedural_edges: test images with known edges
GOAL_S = 1.0
MULTI_GOAL = 1.4
"""The multi-scale pass costs at most this many times the single scale (issue 25)."""
AUTHORS_S = (0.9, 1.4)
REFERENCE_C_CPU_S = {
    "paving_stones_130/height": 1.74, "paving_stones_130/albedo": 1.36,
    "facade_005/height": 1.44, "facade_005/albedo": 1.57,
    "metal_plates_006/height": 0.90, "metal_plates_006/albedo": 9.20,
    "wood_floor_040/height": 10.17, "wood_floor_040/albedo": 8.11,
    "chainmail_004/height": 4.25, "chainmail_004/albedo": 1.43,
}
DEFAULT_SETS = ("paving_stones_130", "facade_005", "metal_plates_006", "wood_floor_040", "chainmail_004")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--maps", nargs="*", help="set/channel pairs, e.g. wood_floor_040/height (default: height and "
                                             "albedo of the 1024² shared sets)")
    ap.add_argument("--materials", default=str(REPO.parent / "shared" / "materials"))
    ap.add_argument("--numpy", action="store_true", help="time the NumPy path (no compiled kernels)")
    ap.add_argument("--no-multiscale", action="store_true", help="skip the multi-scale part")
    ap.add_argument("--timing-only", action="store_true",
                    help="only the multi-scale against single-scale timing (no single-detector table, no recall/"
                         "precision tables, no noise part)")
    args = ap.parse_args(argv)

    from matmorpher.matmorpher_addon.contours.extraction import channel_image, material_contours
    from matmorpher.matmorpher_addon.io.materials import load_material
    from matmorpher.matmorpher_addon.contours.smooth import detect_smooth_contours_ex

    root = Path(args.materials)
    if not root.is_dir():
        print(f"shared materials not found at {root}; nothing to measure")
        return 0
    maps = args.maps or [f"{s}/{c}" for s in DEFAULT_SETS for c in ("height", "albedo")]
    compiled = not args.numpy
    import numpy as np

    if args.timing_only:
        cache = {}
        for spec in maps:
            set_name = spec.split("/")[0]
            if set_name not in cache:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    cache[set_name] = load_material(root / set_name)
        detect_smooth_contours_ex(np.zeros((64, 64)), Q=2.0, compiled=not args.numpy)
        multiscale_part(maps, cache, args.repeats, not args.numpy, quality=False)
        return 0
    t = time.perf_counter()
    warm = detect_smooth_contours_ex(np.round(np.random.default_rng(0).normal(128, 30, (64, 64))), Q=1.0,
                                     compiled=compiled)
    print(f"path: {'compiled kernels' if warm.stats.compiled else 'NumPy'}; first call (kernel load or "
          f"one-time compilation) {time.perf_counter() - t:.2f} s")
    cache = {}
    rows = []
    for spec in maps:
        set_name, channel = spec.split("/")
        if set_name not in cache:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                cache[set_name] = load_material(root / set_name)
        m = cache[set_name]
        g, _ = channel_image(m, channel)
        if channel == "height":
            g = (g - g.min()) * 255.0 / max(float(g.max() - g.min()), 1e-12)
        walls, cpus = [], []
        for _ in range(args.repeats):
            t, c = time.perf_counter(), time.process_time()
            res = detect_smooth_contours_ex(g, Q=2.0, compiled=compiled)
            walls.append(time.perf_counter() - t)
            cpus.append(time.process_time() - c)
        st = res.stats
        rows.append((spec, statistics.median(walls), statistics.median(cpus)))
        ref = REFERENCE_C_CPU_S.get(spec)
        vs = f"  C {ref:5.2f} s (ratio {statistics.median(walls) / ref:4.2f})" if ref else ""
        print(f"{spec:<32} {g.shape[1]}x{g.shape[0]}  wall {statistics.median(walls):6.2f} s  "
              f"cpu {statistics.median(cpus):6.2f} s{vs}  curves {st.curves:5d}  points {st.points:7d}  "
              f"edge points {st.edge_points}  chains>=Lmin {st.chains_long}  pieces tested {st.pieces_tested}  "
              f"stages(cpu) " + " ".join(f"{k}={v:.2f}" for k, v in st.stage_s.items()
                                          if k in ("edges", "chains", "fits", "validation")), flush=True)
    med = statistics.median(r[1] for r in rows)
    med_cpu = statistics.median(r[2] for r in rows)
    print(f"\nfigure: median over {len(rows)} maps of the per-map median wall time (of {args.repeats} runs): "
          f"{med:.2f} s (cpu {med_cpu:.2f} s)")
    print(f"goal: <= {GOAL_S:.1f} s  ->  ratio figure/goal = {med / GOAL_S:.2f}; slowest map "
          f"{max(r[1] for r in rows):.2f} s (ratio {max(r[1] for r in rows) / GOAL_S:.2f})")
    known = [r for r in rows if r[0] in REFERENCE_C_CPU_S]
    if known:
        ratios = [r[1] / REFERENCE_C_CPU_S[r[0]] for r in known]
        print(f"authors' C code on the same maps (CPU s, measured here): median ratio ours/C "
              f"{statistics.median(ratios):.2f}, worst {max(ratios):.2f} over {len(known)} maps")
    print(f"authors' C code: {AUTHORS_S[0]}-{AUTHORS_S[1]} s  ->  ratio "
          f"{med / AUTHORS_S[1]:.2f}-{med / AUTHORS_S[0]:.2f} (cpu: {med_cpu / AUTHORS_S[1]:.2f}-{med_cpu / AUTHORS_S[0]:.2f})")
    # the whole D(M, θ) on one material (tileable: wrap-around padding)
    set_name = maps[0].split("/")[0]
    t = time.perf_counter()
    r = material_contours(cache[set_name], ("height",))
    print(f"material_contours({set_name}, height, tileable): {time.perf_counter() - t:.2f} s, "
          f"{r.points.shape[0]} points")
    if not args.no_multiscale:
        multiscale_part(maps, cache, args.repeats, compiled)
    return 0


def multiscale_part(maps, cache, repeats, compiled, quality: bool = True) -> None:
    """Multi-scale vs single scale on the shared maps (goal: ≤ ``MULTI_GOAL`` × the single scale), then
    recall/precision on procedural edges (``quality``)."""
    import numpy as np
    from scipy.spatial import cKDTree

    from matmorpher.matmorpher_addon.contours.extraction import channel_image, resample_polyline
    from matmorpher.matmorpher_addon.contours.multiscale import multiscale_contours
    from procedural_edges import edge_scores, painted_lines, terraces

    print("\nmulti-scale (1, 1/2, 1/4) against single scale, Q = 2, not wrapping (as above):")
    ratios, cpu_ratios, growth, wall_growth, kept_all = [], [], [], [], []
    for spec in maps:
        set_name, channel = spec.split("/")
        g, _ = channel_image(cache[set_name], channel)
        if channel == "height":
            g = (g - g.min()) * 255.0 / max(float(g.max() - g.min()), 1e-12)
        g = np.asarray(g, np.float64)
        single, multi, single_cpu, multi_cpu = [], [], [], []
        for _ in range(repeats):
            t, c = time.perf_counter(), time.process_time()
            r1 = multiscale_contours(g, Q=2.0, wrap=False, scales=(1,))
            single.append(time.perf_counter() - t)
            single_cpu.append(time.process_time() - c)
            t, c = time.perf_counter(), time.process_time()
            rm = multiscale_contours(g, Q=2.0, wrap=False)
            multi.append(time.perf_counter() - t)
            multi_cpu.append(time.process_time() - c)
        p1 = np.concatenate(r1.curves) if r1.curves else np.zeros((0, 2))
        pm = np.concatenate(rm.curves) if rm.curves else np.zeros((0, 2))
        if len(p1) and len(pm):
            d, _ = cKDTree(pm).query(p1, distance_upper_bound=1.0)
            kept = float(np.mean(d <= 0.05))
        else:
            kept = 1.0 if not len(p1) else 0.0
        kept_all.append(kept)
        ref = REFERENCE_C_CPU_S.get(spec)
        tm = statistics.median(multi)
        cm = statistics.median(multi_cpu)
        ratio = tm / ref if ref else float("nan")
        if ref:
            ratios.append(ratio)
            cpu_ratios.append(cm / ref)
        growth.append(cm / max(statistics.median(single_cpu), 1e-9))
        wall_growth.append(tm / max(statistics.median(single), 1e-9))
        print(f"{spec:<32} single {statistics.median(single):5.2f} s (cpu {statistics.median(single_cpu):5.2f}) "
              f"{len(p1):7d} pts | multi {tm:5.2f} s (x{wall_growth[-1]:.2f}; cpu {cm:5.2f}, x{growth[-1]:.2f} of single; "
              f"C {ref} s: ratio wall {ratio:.2f}, cpu {cm / ref if ref else float('nan'):.2f}) "
              + " ".join(f"1/{x.factor}:{x.curves}c/{x.points}p" for x in rm.scales)
              + f" | single-scale points found within 0.05 px: {kept:.1%}", flush=True)
    print(f"figure: multi-scale time / C: wall median {statistics.median(ratios):.2f}, worst {max(ratios):.2f}; "
          f"cpu median {statistics.median(cpu_ratios):.2f}, worst {max(cpu_ratios):.2f} (goal <= 1.00); "
          f"single-scale points kept within 0.05 px: worst {min(kept_all):.1%} (goal >= 98%)")
    print(f"figure: multi-scale / single scale, wall: median x{statistics.median(wall_growth):.2f}, worst "
          f"x{max(wall_growth):.2f}; cpu: median x{statistics.median(growth):.2f}, worst x{max(growth):.2f} "
          f"(goal <= x{MULTI_GOAL:.1f}: ratio figure/goal wall {statistics.median(wall_growth) / MULTI_GOAL:.2f}, "
          f"cpu {statistics.median(growth) / MULTI_GOAL:.2f}); load {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if not quality:
        return
    print("\nprocedural edges (512 px, tileable, 3 seeds): recall / precision within 1 px of the true edges "
          "(painted lines: the outline of the bands' union; in brackets, counting as true also the bands' borders "
          "inside the crossings; near x-ings: recall within 20 px of them)")
    for gen, kw, levels in ((painted_lines, {}, (5, 10, 20, 35, 50)), (terraces, {"step": 60.0}, (5, 10, 20, 35))):
        for noise in levels:
            row = {}
            for scales in ((1,), (1, 2, 4)):
                rec, prec, prec2, old, near_r = [], [], [], [], []
                for seed in range(3):
                    e = gen(512, noise=noise, seed=seed, **kw)
                    res = multiscale_contours(e.image, Q=2.0, wrap=True, scales=scales)
                    pts = [resample_polyline(c, 0.5) for c in res.curves]
                    sc = edge_scores(pts, e.edges, e.image.shape)
                    rec.append(sc.recall)
                    prec.append(sc.precision)
                    prec2.append(edge_scores(pts, e.edges, e.image.shape, tol=2.0).precision)
                    if len(e.hidden):
                        o = edge_scores(pts, np.concatenate([e.edges, e.hidden]), e.image.shape)
                        old.append((o.recall, o.precision))
                        near = cKDTree(e.hidden).query(e.edges)[0] < 20
                        near_r.append(edge_scores(pts, e.edges[near], e.image.shape).recall)
                extra = (f" [{np.mean([a for a, _ in old]):.3f} / {np.mean([b for _, b in old]):.3f}; near x-ings "
                         f"{np.mean(near_r):.3f}]") if old else ""
                row[scales] = (np.mean(rec), np.mean(prec), np.mean(prec2), extra)
            (r1, q1, _, x1), (rm, qm, qm2, xm) = row[(1,)], row[(1, 2, 4)]
            print(f"{e.kind:<14} contrast {e.contrast:5.1f} grain {noise:4.1f} (ratio {e.contrast / noise:4.1f}): "
                  f"single {r1:.3f} / {q1:.3f}{x1}   multi {rm:.3f} / {qm:.3f}{xm} (precision within 2 px "
                  f"{qm2:.3f})", flush=True)
    noise_part()


def noise_part(seeds: int = 5) -> None:
    """False curves on pure noise (512², grain rounded with Q = 1, white unrounded with Q = 0): the whole
    multi-scale detection, and each coarse scale alone at the method's whole ε = 1 (its share is 0.05), since
    its image went through medians and its pixels are not exactly independent under the noise model."""
    import numpy as np

    from matmorpher.matmorpher_addon.contours.multiscale import multiscale_contours
    from matmorpher.matmorpher_addon.contours.scale_pyramid import scale_images
    from procedural_edges import grain
    from matmorpher.matmorpher_addon.contours.smooth import detect_smooth_contours_ex

    full, alone = [], {2: [], 4: []}
    for seed in range(seeds):
        for img, q in ((np.round(128.0 + grain((512, 512), 30.0, seed)), 1.0),
                       (np.random.default_rng(seed).normal(128.0, 30.0, (512, 512)), 0.0)):
            full.append(len(multiscale_contours(img, Q=q, wrap=True).curves))
            images, _ = scale_images(img, (1, 2, 4), wrap=True)
            for f in (2, 4):
                alone[f].append(len(detect_smooth_contours_ex(images[f], Q=q, wrap=True, eps=1.0).curves))
    print(f"\npure noise ({len(full)} images 512², grain and white): false curves per image, multi-scale "
          f"{np.mean(full):.2f} (goal <= 1); coarse scale alone at eps = 1: 1/2 {np.mean(alone[2]):.2f}, "
          f"1/4 {np.mean(alone[4]):.2f}")


if __name__ == "__main__":
    sys.exit(main())
