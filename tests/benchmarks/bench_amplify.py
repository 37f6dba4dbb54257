# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark of ``matmorpher amplify``: local pool 1 vs 2 workers, a 2-worker Dask cluster, a kill.

    .venv/bin/python tests/benchmarks/bench_amplify.py [--resolution 512] [--frames 5] [--materials 6]
        [--repeats 1] [--skip-dask] [--skip-kill] [--skip-1k] [--reverse]

On the six shared materials (``$MATMORPHER_MATERIALS``), ``--pairs all`` (30 ordered
pairs) × ``--frames 5`` at 512 px, each configuration a fresh data set and a fresh cache
(so every run does the per-material work and the transports itself), timed from the
command's start to its end (the workers' start and imports included):

1. ``--workers 1`` and ``--workers 2``: samples per minute and their ratio (goal ≥ 1.7),
   and the workers' CPU seconds per sample (equal for both: no cost from oversubscription);
2. a ``distributed.LocalCluster`` of 2 single-thread worker processes on 127.0.0.1
   (``--scheduler``): its rate against the local pool's (goal within 15 %);
   with ``--repeats R`` the three run R times, interleaved in rotating order, medians compared;
3. the same cluster, one worker SIGKILLed when half the samples are done: every sample
   present and complete, none twice (its nanny restarts it);
4. peak memory per worker at 1K (two pairs, ``--resolution 1024``; goal ≤ 1.5 GB).

``--reverse`` measures instead whether a pair's transport could be the inverse of its reverse
direction's (half the solves): on the 15 pairs at 512 px the inverted one scored 1.10–1.47×
worse (median 1.28×, lower is better), so every direction is solved.

Prints each figure with its goal, the per-material work counted (goal: 6, not 30 or 60),
and the load average before and after each run (the machine may be shared).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
KEEP = False
SETS = ("paving_stones_130", "facade_005", "metal_plates_006", "mossy_bricks_075b", "wood_floor_040", "chainmail_004")


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _materials(n: int) -> Path:
    root = Path(os.environ.get("MATMORPHER_MATERIALS", ROOT.parent / "shared" / "materials"))
    if not all((root / s).is_dir() for s in SETS[:n]):
        sys.exit(f"the shared materials are not under {root}; set MATMORPHER_MATERIALS")
    lib = Path(tempfile.mkdtemp(prefix="bench-amplify-lib-"))
    for s in SETS[:n]:
        os.symlink(root / s, lib / s)
    return lib


def _run(label: str, lib: Path, work: Path, extra: list[str], kill_at: int | None = None) -> dict:
    out = work / label
    cmd = [sys.executable, "-m", "matmorpher", "amplify", str(lib), "--out", str(out), *extra]
    before = _load()
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed = None
    while kill_at is not None and killed is None and proc.poll() is None:
        records = sorted(out.glob("*/sample.json")) if out.is_dir() else []
        if len(records) >= kill_at:
            pid = int(json.loads(records[-1].read_text())["worker"].rsplit(":", 1)[1])
            try:
                os.kill(pid, signal.SIGKILL)
                killed = pid
            except ProcessLookupError:
                pass
        time.sleep(0.2)
    _, err = proc.communicate()
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        print(err, file=sys.stderr)
        sys.exit(f"{label}: amplify exited {proc.returncode}")
    summary = json.loads((out / "summary.json").read_text())
    rows = [json.loads(x) for x in (out / "manifest.jsonl").read_text().splitlines() if x.strip()]
    names = [r["sample"] for r in rows]
    valid = all(r["status"] == "done" and all((out / r[m]).is_file() for m in
                                              ("albedo", "normal", "roughness", "metallic", "height")) for r in rows)
    result = {"label": label, "wall_s": wall, "samples": summary["done"], "per_min": summary["done"] / wall * 60.0,
              "work": summary["work"], "peak_rss_mb": max(summary["peak_rss_mb"].values() or [0.0]),
              "unique": len(names) == len(set(names)), "valid": valid, "rows": len(rows), "killed": killed,
              "restarts": summary["pool_restarts"], "load": f"{before} -> {_load()}",
              "materials_per_min": summary["work"]["material_prepared"] / wall * 60.0,
              "cpu_s": summary["work"].get("cpu_s", 0.0)}
    result["cores_used"] = result["cpu_s"] / wall
    print(f"{label:>12}: {result['samples']} samples in {wall:6.1f} s = {result['per_min']:6.2f} samples/min; "
          f"materials prepared {summary['work']['material_prepared']}, transports {summary['work']['transport_computed']}; "
          f"workers' CPU {result['cpu_s']:.0f} s ({result['cores_used']:.2f} cores busy, "
          f"{result['cpu_s'] / max(1, result['samples']):.2f} CPU s/sample); "
          f"peak RSS/worker {result['peak_rss_mb']:.0f} MB; all valid and unique: {valid and result['unique']}"
          f"{'; killed worker ' + str(killed) if killed else ''}; load {result['load']}", flush=True)
    if not KEEP:
        shutil.rmtree(out, ignore_errors=True)  # a data set and its cache: ~0.4 GB at 512 px
    w = summary["work"]
    print(f"{'':>12}  wall per unit on a worker: material {w.get('material_s', 0) / max(1, w['material_prepared']):.1f} s, "
          f"transport {w.get('transport_s', 0) / max(1, w['transport_computed']):.1f} s, "
          f"sample {w.get('bake_s', 0) / max(1, w['samples_baked']):.2f} s", flush=True)
    return result


def reverse_reuse(lib: Path, n: int, resolution: int) -> None:
    """Would B→A's solve, inverted, serve as A→B's transport (half the solves)? The quality score
    ``direction="auto"`` minimises (registration / identity's × (1 + RMS log distortion); lower is
    better) of A→B solved against A→B from the inverted B→A solve (``direction="b2a"``)."""
    import numpy as np

    from matmorpher.matmorpher_addon.amplify import samples as amplify
    from matmorpher.matmorpher_addon.amplify.work_cache import WorkCache
    from matmorpher.matmorpher_addon.transport import TransportSettings, solve_transport

    recipe = {"cache": tempfile.mkdtemp(prefix="bench-amplify-rev-"), "resolution": resolution, "channels": "auto",
              "mode": "full", "color_space": "ycbcr", "filter": "bicubic_sharp", "format": "png8", "transport": {},
              "names": {}, "engine": amplify.engine_version(), "out": tempfile.gettempdir()}
    points = {}
    for s in SETS[:n]:
        r = amplify.prepare_material({"name": s, "folder": str(lib / s)}, recipe)
        points[s] = WorkCache(recipe["cache"]).load_material(r["key"])["points"]
    ratios = []
    for i, a in enumerate(SETS[:n]):
        for b in SETS[i + 1:n]:
            q = {d: solve_transport(points[a], points[b], TransportSettings(direction=d)).quality
                 for d in ("a2b", "b2a")}
            ratios.append(q["b2a"] / q["a2b"] if q["a2b"] > 0 else float("nan"))  # 0: no contour points
            print(f"{a:>18} -> {b:<18} quality solved {q['a2b']:.3f}, from B->A inverted {q['b2a']:.3f} "
                  f"({ratios[-1]:.2f}x)", flush=True)
    r = np.array(ratios)
    r = r[np.isfinite(r)]
    print(f"reverse reuse: inverted / solved quality median {np.median(r):.2f}, within 10% on {(abs(r - 1) <= 0.1).sum()} "
          f"of {len(r)} pairs: {'reuse' if len(r) and np.median(r) <= 1.1 else 'solve every direction'}")
    shutil.rmtree(recipe["cache"], ignore_errors=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--resolution", type=int, default=512)
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--materials", type=int, default=6, help="the first N of the six shared sets")
    ap.add_argument("--repeats", type=int, default=1,
                    help="rounds of the local-1, local-2 and dask-2 runs, interleaved (medians)")
    ap.add_argument("--skip-dask", action="store_true")
    ap.add_argument("--skip-kill", action="store_true")
    ap.add_argument("--skip-1k", action="store_true")
    ap.add_argument("--keep", action="store_true", help="keep the data sets (printed path)")
    ap.add_argument("--reverse", action="store_true",
                    help="only measure whether a pair's inverted reverse transport is as good as its own")
    args = ap.parse_args()
    global KEEP
    KEEP = args.keep
    lib = _materials(args.materials)
    if args.reverse:
        try:
            reverse_reuse(lib, args.materials, args.resolution)
        finally:
            shutil.rmtree(lib, ignore_errors=True)
        return 0
    work = Path(tempfile.mkdtemp(prefix="bench-amplify-"))
    common = ["--frames", str(args.frames), "--resolution", str(args.resolution)]
    n = args.materials
    print(f"amplify benchmark: {n} materials, {n * (n - 1)} pairs x {args.frames} frames at {args.resolution} px "
          f"on {os.cpu_count()} cores; load {_load()}", flush=True)
    cluster = None
    try:
        if not args.skip_dask:
            from distributed import LocalCluster

            cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                   dashboard_address=":0", silence_logs=50)
        configs = {"local-1": ["--workers", "1"], "local-2": ["--workers", "2"]}
        if cluster is not None:
            configs["dask-2"] = ["--scheduler", cluster.scheduler_address]
        runs: dict[str, list] = {k: [] for k in configs}
        names = list(configs)
        for r in range(args.repeats):  # interleaved, the order rotated each round: the neighbours' load drifts
            for label in names[r % len(names):] + names[:r % len(names)]:
                runs[label].append(_run(f"{label}.{r + 1}", lib, work, common + configs[label]))

        def median(label):
            return sorted(runs[label], key=lambda x: x["per_min"])[len(runs[label]) // 2]

        one, two = median("local-1"), median("local-2")
        ratio = two["per_min"] / one["per_min"]
        print(f"2 workers / 1 worker (medians of {args.repeats}): {ratio:.2f}x (goal >= 1.7: "
              f"{'met' if ratio >= 1.7 else 'NOT met'}); CPU s per sample {one['cpu_s'] / one['samples']:.2f} vs "
              f"{two['cpu_s'] / two['samples']:.2f} (equal: no oversubscription cost), cores busy "
              f"{one['cores_used']:.2f} vs {two['cores_used']:.2f}")
        for label in names:
            for r in runs[label]:
                print(f"{r['label']}: per-material work {r['work']['material_prepared']} times for {n} materials "
                      f"(goal {n}, not {n * (n - 1)} or {2 * n * (n - 1)}): "
                      f"{'met' if r['work']['material_prepared'] == n else 'NOT met'}")
        if cluster is not None:
            dask = median("dask-2")
            r = dask["per_min"] / two["per_min"]
            print(f"Dask 2 workers / local 2 workers (medians): {r:.2f} (goal within 15%: "
                  f"{'met' if abs(r - 1) <= 0.15 else 'NOT met'}); CPU s per sample "
                  f"{dask['cpu_s'] / dask['samples']:.2f} vs {two['cpu_s'] / two['samples']:.2f}")
            if not args.skip_kill:
                total = n * (n - 1) * args.frames
                k = _run("dask-killed", lib, work, common + ["--scheduler", cluster.scheduler_address],
                         kill_at=total // 2)
                ok = k["valid"] and k["unique"] and k["rows"] == total and k["killed"]
                print(f"Dask, one worker killed halfway: {k['rows']}/{total} samples, all valid and none twice: "
                      f"{'met' if ok else 'NOT met'}")
        if not args.skip_1k:
            pairs = work / "pairs-1k.csv"
            pairs.write_text(f"a,b\n{lib / SETS[0]},{lib / SETS[1]}\n{lib / SETS[1]},{lib / SETS[0]}\n")
            big = _run("local-1k", lib, work, ["--pairs", str(pairs), "--frames", "2", "--resolution", "1024",
                                                "--workers", "1"])
            print(f"peak memory per worker at 1K: {big['peak_rss_mb']:.0f} MB (goal <= 1536 MB: "
                  f"{'met' if big['peak_rss_mb'] <= 1536 else 'NOT met'})")
    finally:
        if cluster is not None:
            cluster.close()
        if args.keep:
            print(f"data sets kept in {work}")
        else:
            shutil.rmtree(work, ignore_errors=True)
        shutil.rmtree(lib, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
