# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: baking a sequence, per extra frame, as a whole command and in-process.

A user who bakes a 60-frame sequence waits for the frames, not for the start-up, so the
figure is the cost of one more frame: for each size this times

- *command*: ``python -m matmorpher morph A B --grid G --resolution S --format png8 --frames 1``
  and ``--frames N`` in new processes (wall clock; CPU seconds and peak RSS of the child from
  ``wait4``); per extra frame = (T_N − T_1) / (N − 1), which leaves out the start-up, the
  loading, the precomputation and the contact sheet's header, paid once;
- *in-process*: ``bake.sequence.bake`` of 1 and of N frames called in this process on materials already
  loaded (the work of the frames, nothing else), the same difference;

and prints both beside the goal (2K ≤ 1.5 s, 4K ≤ 6 s per extra frame, 5 maps in PNG 8-bit),
with the ratio figure / goal. ``--against PYTHON`` runs the same commands with another
checkout's interpreter (e.g. a copy of the previous code at /tmp with its own virtual
environment) in the same repeats, interleaved, so that the machine's drift touches both; its
peak RSS is the memory to stay within. ``--levels`` runs this checkout at several PNG zlib
levels (``--png-compression``; the previous code always wrote level 3). The machine is
shared: the load average is printed with each repeat, and CPU seconds beside the wall clock.

    python tests/benchmarks/bench_bake_sequence.py [--sizes 2048 4096] [--frames 5] [--repeats 2]
        [--against /tmp/old/.venv/bin/python] [--levels 1,3] [--no-in-process] [--grid G.npz]

Uses paving_stones_130 → metal_plates_006 of the shared sets (1K maps, resampled to the size);
without ``--grid`` the transport grid is solved once first (``matmorpher transport``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SHARED = Path(os.environ.get("MATMORPHER_MATERIALS", REPO.parent / "shared" / "materials"))
PAIR = ("paving_stones_130", "metal_plates_006")
GOALS_S = {2048: 1.5, 4096: 6.0}


def _run(python: str, argv: list[str]) -> tuple[float, float, float]:
    """(wall s, CPU s, peak RSS GB) of ``python -m matmorpher argv`` in a new process."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([python, "-m", "matmorpher", *argv], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    _, status, ru = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    err = proc.stderr.read().decode(errors="replace")
    proc.stderr.close()
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"{python} -m matmorpher {' '.join(argv)} failed ({proc.returncode}):\n{err[-2000:]}")
    return wall, ru.ru_utime + ru.ru_stime, ru.ru_maxrss / 1024 ** 2


def _in_process(size: int, grid: Path, frames: int, level: int, out: Path) -> tuple[float, float]:
    """Per extra frame of ``bake.bake`` in this process: (wall s, CPU s)."""
    import numpy as np

    from matmorpher.matmorpher_addon.bake import sequence as bake_mod
    from matmorpher.matmorpher_addon.cli.commands.morph import load_grid
    from matmorpher.matmorpher_addon.io.materials import load_pair

    a, b = load_pair(SHARED / PAIR[0], SHARED / PAIR[1], resolution=size)
    target = np.asarray(load_grid(grid), np.float64)
    got = {}
    for n in (1, frames, 1, frames):  # the first bake also warms the kernels
        t0, c0 = time.perf_counter(), time.process_time()
        bake_mod.bake(a, b, target, bake_mod.frame_alphas(n), out / f"in{n}", fmt="png8", compression=level)
        got.setdefault(n, []).append((time.perf_counter() - t0, time.process_time() - c0))
    wall = (got[frames][-1][0] - got[1][-1][0]) / (frames - 1)
    cpu = (got[frames][-1][1] - got[1][-1][1]) / (frames - 1)
    return wall, cpu


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[2048])
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--against", metavar="PYTHON", help="another checkout's interpreter, run in the same repeats")
    ap.add_argument("--levels", default="1", help="PNG zlib levels of this checkout, comma-separated (default 1)")
    ap.add_argument("--grid", type=Path, help="a transport grid of the pair (default: solved now)")
    ap.add_argument("--no-in-process", action="store_true")
    args = ap.parse_args()
    if args.frames < 2:
        raise SystemExit("--frames: use 2 or more (the figure is the cost of the frames after the first)")
    a, b = (str(SHARED / n) for n in PAIR)
    levels = [int(x) for x in args.levels.split(",")]
    with tempfile.TemporaryDirectory(prefix="bench_bake_sequence_") as tmp:
        tmp = Path(tmp)
        grid = args.grid
        if grid is None:
            grid = tmp / "grid.npz"
            _run(sys.executable, ["transport", a, b, "--out", str(grid)])
        runs = [(f"this, level {lv}", sys.executable, ["--png-compression", str(lv)]) for lv in levels]
        if args.against:
            runs.append(("against (level 3)", args.against, []))
        for size in args.sizes:
            goal = GOALS_S.get(size)
            figures: dict[str, dict[int, list]] = {name: {1: [], args.frames: []} for name, _, _ in runs}
            for rep in range(args.repeats):
                load = os.getloadavg()[0]
                for name, python, extra in runs:
                    for n in (1, args.frames):
                        out = tmp / f"o_{size}_{n}"
                        figures[name][n].append(_run(python, [
                            "morph", a, b, "--grid", str(grid), "--resolution", str(size), "--format", "png8",
                            "--frames", str(n), "--out", str(out), *extra]))
                print(f"  {size}px repeat {rep + 1}: load average {load:.1f} -> {os.getloadavg()[0]:.1f}",
                      flush=True)
            print(f"{size}px, {args.frames} frames against 1, medians of {args.repeats}:")
            for name, _, _ in runs:
                f1, fn = figures[name][1], figures[name][args.frames]
                per = [(x[0] - y[0]) / (args.frames - 1) for x, y in zip(fn, f1)]
                per_cpu = [(x[1] - y[1]) / (args.frames - 1) for x, y in zip(fn, f1)]
                w = statistics.median(per)
                ratio = f", {w / goal:.2f}x the goal {goal} s" if goal else ""
                print(f"  command {name:18s}: per extra frame {w:.2f} s wall{ratio}, {statistics.median(per_cpu):.2f} "
                      f"CPU s; 1 frame {statistics.median(x[0] for x in f1):.1f} s, {args.frames} frames "
                      f"{statistics.median(x[0] for x in fn):.1f} s; peak RSS {max(x[2] for x in f1 + fn):.2f} GB")
            if not args.no_in_process:
                w, c = _in_process(size, grid, args.frames, levels[0], tmp)
                ratio = f", {w / goal:.2f}x the goal" if goal else ""
                print(f"  in-process bake, level {levels[0]}: per extra frame {w:.2f} s wall{ratio}, {c:.2f} CPU s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
