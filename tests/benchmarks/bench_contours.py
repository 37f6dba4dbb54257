# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: smooth contour detection on one 1024² map (SPEC §6; issue 4).

Times :func:`detect_smooth_contours` on the greyscale images D(M, θ) feeds it (the
height and the albedo luma of the shared 1024² material sets), several runs each,
and prints the median per map, the median over maps, the goal (≤ 1.0 s) and the
ratio to the authors' C implementation of the same method (0.9–1.4 s on a 1024²
photographic texture on this 2-core machine). Also times ``material_contours``
(tileable, i.e. with the wrap-around padding) on one map.

    python tests/benchmarks/bench_contours.py [--repeats 3] [--maps wood_floor_040/height ...]

The machine is shared: figures are medians, and CPU time is printed beside wall time.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
GOAL_S = 1.0
AUTHORS_S = (0.9, 1.4)
DEFAULT_SETS = ("paving_stones_130", "facade_005", "metal_plates_006", "wood_floor_040", "chainmail_004")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--maps", nargs="*", help="set/channel pairs, e.g. wood_floor_040/height (default: height and "
                                             "albedo of the 1024² shared sets)")
    ap.add_argument("--materials", default=str(REPO.parent / "shared" / "materials"))
    args = ap.parse_args(argv)

    from matmorpher.matmorpher_addon.contours import channel_image, material_contours
    from matmorpher.matmorpher_addon.material_io import load_material
    from matmorpher.matmorpher_addon.smooth_contours import detect_smooth_contours_ex

    root = Path(args.materials)
    if not root.is_dir():
        print(f"shared materials not found at {root}; nothing to measure")
        return 0
    maps = args.maps or [f"{s}/{c}" for s in DEFAULT_SETS for c in ("height", "albedo")]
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
            res = detect_smooth_contours_ex(g, Q=2.0)
            walls.append(time.perf_counter() - t)
            cpus.append(time.process_time() - c)
        st = res.stats
        rows.append((spec, statistics.median(walls), statistics.median(cpus)))
        print(f"{spec:<32} {g.shape[1]}x{g.shape[0]}  wall {statistics.median(walls):6.2f} s  "
              f"cpu {statistics.median(cpus):6.2f} s  curves {st.curves:5d}  points {st.points:7d}  "
              f"edge points {st.edge_points}  chains>=Lmin {st.chains_long}  pieces tested {st.pieces_tested}  "
              f"stages(cpu) " + " ".join(f"{k}={v:.2f}" for k, v in st.stage_s.items()
                                          if k in ("edges", "chains", "fits", "validation")), flush=True)
    med = statistics.median(r[1] for r in rows)
    med_cpu = statistics.median(r[2] for r in rows)
    print(f"\nfigure: median over {len(rows)} maps of the per-map median wall time (of {args.repeats} runs): "
          f"{med:.2f} s (cpu {med_cpu:.2f} s)")
    print(f"goal: <= {GOAL_S:.1f} s  ->  ratio figure/goal = {med / GOAL_S:.2f}")
    print(f"authors' C code: {AUTHORS_S[0]}-{AUTHORS_S[1]} s  ->  ratio "
          f"{med / AUTHORS_S[1]:.2f}-{med / AUTHORS_S[0]:.2f} (cpu: {med_cpu / AUTHORS_S[1]:.2f}-{med_cpu / AUTHORS_S[0]:.2f})")
    # the whole D(M, θ) on one material (tileable: wrap-around padding)
    set_name = maps[0].split("/")[0]
    t = time.perf_counter()
    r = material_contours(cache[set_name], ("height",))
    print(f"material_contours({set_name}, height, tileable): {time.perf_counter() - t:.2f} s, "
          f"{r.points.shape[0]} points")
    return 0


if __name__ == "__main__":
    sys.exit(main())
