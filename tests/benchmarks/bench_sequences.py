# SPDX-License-Identifier: GPL-3.0-or-later
"""Whole-command check: ``matmorpher morph A B --frames 9`` on every pair, default settings.

Run: ``python tests/benchmarks/bench_sequences.py [--resolution 256] [--both-directions]``

Runs the command a user runs (contours, transport and nine frames from α = 0 to 1, no
``--grid``) on every pair of the six shared sets and on procedural pairs the tests do
not use (the demo's hexagonal tiles → planks, and two random Voronoi-cell / stripe
materials), each into a temporary folder, and prints per pair whether it baked, the
time and the files written. Before
the fold-free-path transport, 6 of the 15 shared pairs stopped at an intermediate
frame ("the transport grid folds over ...").
"""

from __future__ import annotations

import argparse
import contextlib
import io
import itertools
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
SHARED = REPO.parent / "shared" / "materials"
NAMES = ("paving_stones_130", "facade_005", "metal_plates_006", "mossy_bricks_075b", "wood_floor_040",
         "chainmail_004")


def procedural_sets(root: Path, size: int) -> list[tuple[str, str]]:
    """Material folders the tests never see: the demo pair, and cells against stripes."""
    from matmorpher.matmorpher_addon.cli.commands.demo import save_demo_material
    from matmorpher.matmorpher_addon.material import Material, MaterialInfo
    from matmorpher.matmorpher_addon.io.normal_maps import normals_from_height
    from matmorpher.matmorpher_addon.io.procedural import demo_pair

    a, b = demo_pair(size)
    save_demo_material(root / "demo_tiles", a)
    save_demo_material(root / "demo_planks", b)
    rng = np.random.default_rng(7)
    y, x = np.mgrid[0:size, 0:size] / size
    seeds = rng.random((40, 2))
    d = np.full((size, size), np.inf)
    d2 = np.full((size, size), np.inf)
    for sx, sy in seeds:        # periodic Voronoi: distance to the nearest and second-nearest seed
        dx = np.minimum(np.abs(x - sx), 1 - np.abs(x - sx))
        dy = np.minimum(np.abs(y - sy), 1 - np.abs(y - sy))
        r = np.hypot(dx, dy)
        d2 = np.where(r < d, d, np.minimum(d2, r))
        d = np.minimum(d, r)
    cells = np.clip((d2 - d) * 25, 0, 1).astype(np.float32)
    stripes = (0.5 + 0.5 * np.sin(2 * np.pi * (6 * x + 0.3 * np.sin(2 * np.pi * y)))).astype(np.float32)
    for name, h, tint in (("cells", cells, (0.6, 0.5, 0.4)), ("stripes", stripes, (0.3, 0.4, 0.6))):
        albedo = (np.stack([h * t + 0.2 for t in tint], -1)).clip(0, 1).astype(np.float32)
        m = Material(albedo=albedo, normal=normals_from_height(h), roughness=np.full_like(h, 0.6),
                     metallic=np.zeros_like(h), height=h, info=MaterialInfo(name=name))
        save_demo_material(root / name, m)
    return [(str(root / "demo_tiles"), str(root / "demo_planks")), (str(root / "cells"), str(root / "stripes"))]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=int, default=256)
    ap.add_argument("--both-directions", action="store_true")
    args = ap.parse_args(argv)
    from matmorpher.matmorpher_addon.cli import main as cli

    pairs = []
    if SHARED.is_dir():
        pairs = [(str(SHARED / a), str(SHARED / b)) for a, b in itertools.combinations(NAMES, 2)]
        if args.both_directions:
            pairs += [(b, a) for a, b in pairs]
    ok = 0
    with tempfile.TemporaryDirectory() as tmp:
        pairs += procedural_sets(Path(tmp) / "procedural", args.resolution)
        for i, (a, b) in enumerate(pairs):
            out = Path(tmp) / f"out{i}"
            t0 = time.perf_counter()
            err = io.StringIO()
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                rc = cli(["morph", a, b, "--frames", "9", "--resolution", str(args.resolution), "--out", str(out)])
            dt = time.perf_counter() - t0
            frames = sorted(p.name for p in out.glob("*")) if out.is_dir() else []
            good = rc == 0
            ok += good
            last = err.getvalue().strip().splitlines()[-1:] if not good else []
            print(f"  {Path(a).name:18s} -> {Path(b).name:18s}: {'baked' if good else 'FAILED'} in {dt:5.1f} s "
                  f"({len(frames)} files) {' '.join(last)}", flush=True)
    print(f"morph --frames 9 at {args.resolution}px: {ok} of {len(pairs)} pairs baked (goal: all)")
    return 0 if ok == len(pairs) else 1


if __name__ == "__main__":
    sys.exit(main())
