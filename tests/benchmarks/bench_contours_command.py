# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: ``matmorpher contours IMAGE`` as a whole command, beside the authors' C program.

The goal (issue 25): the contours of one 1024² map as a plain command (a new process,
default settings: multi-scale 1, 1/2, 1/4) take at most the time of the authors' C program
(Smooth Contours 1.0, Grompone von Gioi & Randall, IPOL 2016) on the same image, timed in
the same run; served (``matmorpher server start``, the command then runs in a warm fork of
the server) at most 0.6 of it. For each image this times, in one repeat and one after the
other, so that the machine's drift touches all alike:

- *C*: the authors' program (``--c-program PATH``; its column is left out without it), wall
  and CPU (user + system, ``getrusage`` of the child);
- *plain*: ``python -m matmorpher contours IMAGE --json OUT`` in a new process
  (``MATMORPHER_SERVER=off``, kernels already in Numba's on-disk cache), wall and CPU;
- *served*: the same command while a command server of this installation runs, wall and CPU
  (the client's and the server's worker's, ``MATMORPHER_SERVER_STATS=1``);
- both plain and served commands read the package's bytecode, written first as an installation
  has it (``bench_command_overhead.installed_bytecode``; this sandbox sets
  ``PYTHONDONTWRITEBYTECODE``, which would otherwise make each command compile the engine's sources);
- *in-process*: ``cli.main`` of the same arguments in this warm process: the command's own work;
- *floor*: ``python -c "import numpy, scipy.ndimage, numba, gc; gc.freeze()"`` in a new process
  (with the command's ``OPENBLAS_THREAD_TIMEOUT=4``, and its exit): what any plain command of this engine pays before
  its first line of work; *floor + in-process* is then the best a plain command can do
  without faster work;
- *against*: with ``--against PYTHON``, the plain command run by another checkout's interpreter
  (e.g. a copy of the previous code), for an A/B in the same repeats;

and prints the medians of ``--repeats`` and their ratios to the C program's wall time (the
goal: plain ≤ 1.0, served ≤ 0.6). CPU seconds are the steadier figure on a shared machine.

How the image reaches both programs: the map's greyscale detection image on the 0–255 scale
(``contours.extraction.channel_image``: the albedo's luma, the height stretched to 0–255, as
``bench_contours.py``), rounded to whole grey levels, is written once as an 8-bit greyscale PNG
(what ``matmorpher contours`` reads) and as a binary PGM (what the C program reads). Both
detectors therefore see the same 1024² grey levels with Q = 2; ours adds its defaults (tileable
wrap-around, three scales), as a user's command would. A photograph is among the images: the
centre 1024² of scikit-image's ``retina.jpg`` (a fundus photograph shipped with scikit-image),
its luma.

    python tests/benchmarks/bench_contours_command.py [--c-program /path/to/smooth_contours]
        [--repeats 3] [--maps paving_stones_130/height ...] [--no-photo] [--no-server]
        [--against /tmp/old/python] [--options='--scales 1 --no-tileable']

The C program is AGPL and not part of this repository: build it from the authors' release
(``gcc -O2 -march=native -o smooth_contours smooth_contours_cmd.c io.c smooth_contours.c -lm``)
and give its path.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_command_overhead import _in_process, _start_server, _whole, installed_bytecode  # noqa: E402

PLAIN_GOAL = 1.0
SERVED_GOAL = 0.6
DEFAULT_MAPS = ("paving_stones_130/height", "paving_stones_130/albedo", "facade_005/height", "facade_005/albedo",
                "metal_plates_006/height", "chainmail_004/albedo")
"""maps of the shared sets on which the C program takes about a second (0.6–1.4 s on this machine)."""


def _write_grey(out: Path, name: str, g) -> Path:
    """Write the 0–255 image ``g`` rounded to whole levels as ``name.png`` (8-bit grey) and ``name.pgm``."""
    import numpy as np

    from matmorpher.matmorpher_addon.io.images import write_image

    g8 = np.clip(np.round(g), 0, 255).astype(np.uint8)
    png = out / f"{name}.png"
    write_image(png, g8[..., None].astype(np.float32) / np.float32(255.0), "png8")
    (out / f"{name}.pgm").write_bytes(b"P5\n%d %d\n255\n" % (g8.shape[1], g8.shape[0]) + g8.tobytes())
    return png


def _images(args, out: Path) -> list[Path]:
    """The benchmark's images as PNG (each with its PGM twin) in ``out``."""
    import numpy as np

    from matmorpher.matmorpher_addon.contours.extraction import channel_image
    from matmorpher.matmorpher_addon.io.materials import load_material

    paths = []
    for spec in args.maps:
        set_name, channel = spec.split("/")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = load_material(Path(args.materials) / set_name)
        g, _ = channel_image(m, channel)
        if channel == "height":
            g = (g - g.min()) * 255.0 / max(float(g.max() - g.min()), 1e-12)
        paths.append(_write_grey(out, f"{set_name}_{channel}", g))
    if not args.no_photo:
        import skimage.data
        import skimage.io

        rgb = skimage.io.imread(Path(skimage.data.__file__).parent / "retina.jpg").astype(np.float32)
        y0, x0 = (rgb.shape[0] - 1024) // 2, (rgb.shape[1] - 1024) // 2
        luma = rgb[y0:y0 + 1024, x0:x0 + 1024, :3] @ np.array([0.2126, 0.7152, 0.0722], np.float32)
        paths.append(_write_grey(out, "photo_retina", luma))
    return paths


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _c_run(program: str, pgm: Path, out: Path) -> tuple[float, float]:
    """(wall, CPU) seconds of the C program on ``pgm``, writing its curves as text (as ours writes JSON)."""
    c0, t0 = _children_cpu(), time.perf_counter()
    r = subprocess.run([program, str(pgm), "-t", str(out)], capture_output=True, text=True)
    dt, dc = time.perf_counter() - t0, _children_cpu() - c0
    if r.returncode:
        raise SystemExit(f"{program} {pgm} failed ({r.returncode}): {r.stderr.strip()[-400:]}")
    return dt, dc


FLOOR_CODE = "import numpy, scipy.ndimage, numba, gc; gc.freeze()"
"""the floor's exit skips the collector's last walks as the command's does (``cli.entry``)"""


def _floor(env: dict) -> tuple[float, float]:
    """(wall, CPU) seconds of a new interpreter that imports NumPy, SciPy's ndimage and Numba, and exits."""
    c0, t0 = _children_cpu(), time.perf_counter()
    subprocess.run([sys.executable, "-c", FLOOR_CODE], env=dict(env, OPENBLAS_THREAD_TIMEOUT="4"), check=True)
    return time.perf_counter() - t0, _children_cpu() - c0


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--c-program", metavar="PATH", help="the authors' smooth_contours program (else no C column)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--maps", nargs="*", default=list(DEFAULT_MAPS), help="set/channel pairs of the shared sets")
    ap.add_argument("--materials", default=os.environ.get("MATMORPHER_MATERIALS",
                                                          str(REPO.parent / "shared" / "materials")))
    ap.add_argument("--no-photo", action="store_true", help="leave out the photograph")
    ap.add_argument("--no-server", action="store_true", help="leave out the served command")
    ap.add_argument("--against", metavar="PYTHON", help="another checkout's interpreter, its plain command timed too")
    ap.add_argument("--options", default="", metavar="'FLAGS'",
                    help="more options of the contours command, e.g. --options='--scales 1 --no-tileable' (the C program's own "
                         "task: one scale, mirrored borders)")
    args = ap.parse_args(argv)
    if args.c_program and not os.access(args.c_program, os.X_OK):
        raise SystemExit(f"--c-program {args.c_program}: not an executable file")
    if not Path(args.materials).is_dir():
        args.maps = []
        print(f"shared materials not found at {args.materials}; only the photograph is measured")

    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    with tempfile.TemporaryDirectory(prefix="matmorpher-contours-cmd-") as tmp:
        out = Path(tmp)
        plain_env = dict(env, MATMORPHER_SERVER="off")
        # the other checkout's interpreter imports its own engine: not this one's path
        against_env = {k: v for k, v in plain_env.items() if k != "PYTHONPATH"}
        served_env = dict(env, MATMORPHER_RUNTIME_DIR=str(out / "runtime"), MATMORPHER_SERVER_STATS="1")
        installed_bytecode(plain_env)  # as an installation has it (pip compiles the modules)
        if args.against:
            installed_bytecode(against_env, python=args.against)
        images = _images(args, out)
        argv_of = {p: ["contours", str(p), "--json", str(out / f"{p.stem}.json"), *args.options.split()]
                   for p in images}
        for p in images:  # warm: this process's imports and kernels, and the on-disk kernel cache
            _in_process(argv_of[p])
            _whole(argv_of[p], plain_env)
            if args.against:
                _whole(argv_of[p], against_env, python=args.against)
        if not args.no_server:
            _start_server(served_env)
        runs = {p: {} for p in images}
        floor = []
        try:
            for rep in range(args.repeats):
                print(f"# repeat {rep + 1}/{args.repeats}, load {_load()}", flush=True)
                for p in images:
                    r = runs[p]
                    floor.append(_floor(plain_env))
                    if args.c_program:
                        r.setdefault("C", []).append(_c_run(args.c_program, p.with_suffix(".pgm"),
                                                            out / f"{p.stem}.txt"))
                    r.setdefault("plain", []).append(_whole(argv_of[p], plain_env))
                    if not args.no_server:
                        r.setdefault("served", []).append(_whole(argv_of[p], served_env))
                    r.setdefault("in-process", []).append(_in_process(argv_of[p]))
                    if args.against:
                        r.setdefault("against", []).append(_whole(argv_of[p], against_env, python=args.against))
        finally:
            if not args.no_server:
                subprocess.run([sys.executable, "-m", "matmorpher", "server", "stop"], env=served_env,
                               capture_output=True)
        _report(args, runs, floor)
    return 0


def _report(args, runs: dict, floor: list) -> None:
    floor_wall, floor_cpu = (statistics.median(x[i] for x in floor) for i in (0, 1))
    for r in runs.values():
        r["floor+in-process"] = [(a[0] + floor_wall, a[1] + floor_cpu) for a in r["in-process"]]
    cols = [c for c in ("C", "plain", "served", "in-process", "floor+in-process", "against")
            if any(c in r for r in runs.values())]
    print(f"\nmedians of {args.repeats} (wall s / CPU s); ratio = wall / C's wall; load now {_load()}")
    print(f"floor (`python -c \"{FLOOR_CODE}\"`, new process): wall {floor_wall:.2f} s, CPU {floor_cpu:.2f} s")
    print(f"{'image':<28}" + "".join(f"{c:>18}" for c in cols) + "".join(
        f"{c + ' / C':>21}" for c in cols if c != "C" and "C" in cols))
    worst = {}
    for p, r in runs.items():
        med = {c: (statistics.median(x[0] for x in r[c]), statistics.median(x[1] for x in r[c])) for c in cols}
        line = f"{p.stem:<28}" + "".join(f"{med[c][0]:9.2f} /{med[c][1]:6.2f}  " for c in cols)
        if "C" in cols:
            for c in cols:
                if c != "C":
                    ratio = med[c][0] / med["C"][0]
                    worst[c] = max(worst.get(c, 0.0), ratio)
                    line += f"{ratio:21.2f}"
        print(line, flush=True)
    for c, goal in (("plain", PLAIN_GOAL), ("served", SERVED_GOAL)):
        if c in worst:
            print(f"worst {c} command / C: {worst[c]:.2f} (goal <= {goal:.1f}): "
                  f"{'met on every image' if worst[c] <= goal else 'not met'}")

if __name__ == "__main__":
    sys.exit(main())
