# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: what a whole ``matmorpher`` command costs beyond its work.

Batch users run thousands of commands, so the interpreter start, the imports and
the loading of the compiled kernels count. For each command this times

- *whole*: the command as a user runs it (``python -m matmorpher ...`` in a new
  process, wall clock, kernels already cached on disk);
- *in-process*: the same ``cli.main(argv)`` called again inside one warm process
  (imports done, kernels loaded): the command's own work;

- *served*: the same command as a user runs it while a command server of this
  installation runs (``matmorpher server start``, :mod:`matmorpher_addon.cli.resident_server`):
  a new client process whose command runs in a warm fork of the server (wall clock);

The package's bytecode is written first, as an installation has it (:func:`installed_bytecode`).
It prints *overhead* = whole − in-process for both ways of running, against the goal
(≤ 0.5 s per command) — the ratio overhead / goal is the anchor. Medians of
``--repeats`` runs; each repeat runs the three one after the other, so that the
machine's drift touches all three alike. The machine is shared, so wall times swing
with the other users' load: CPU seconds of the plain command (all threads; the child's
from ``getrusage``) are printed beside them and are the steadier figure of what the
imports and kernel loading cost (a served command's CPU is spent in the server's child,
which ``getrusage`` of the client cannot see, so only its wall time is given).

    python tests/benchmarks/bench_command_overhead.py [--repeats 3] [--pair paving_stones_130 wood_floor_040]
        [--commands help info contours transport morph batch] [--no-server]

Uses the shared material sets (``../shared/materials``), downsampled copies at 512 px
for ``morph`` and ``batch`` so that a run takes a few minutes. The ``batch`` row runs
3 pairs in one process and prints per-pair figures, to compare with ``morph`` (one
process per pair).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
GOAL_S = 0.5
BATCH_PAIRS = 3
"""the batch row morphs this many pairs in one process; its figures are per pair, so they compare
with the morph row (a separate process per pair)."""


def _commands(a: Path, b: Path, small_a: Path, small_b: Path, out: Path) -> dict[str, list[str]]:
    pairs = out / "pairs.csv"  # the same small pair BATCH_PAIRS times, under distinct names
    pairs.write_text("a,b,name\n" + "".join(f"{small_a},{small_b},p{i}\n" for i in range(BATCH_PAIRS)))
    return {
        "help": ["--help"],
        "info": ["info", str(a)],
        "contours": ["contours", str(a), "--json", str(out / "c.json")],
        "transport": ["transport", str(a), str(b), "--out", str(out / "g.npz")],
        "morph": ["morph", str(small_a), str(small_b), "--alpha", "0.5", "--out", str(out / "m")],
        # a fresh folder each run, or the pair would be skipped as complete
        "batch": ["batch", str(pairs), "--alpha", "0.5", "--out", str(out / "b{run}")],
    }


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _whole(argv: list[str], env: dict, python: str = sys.executable) -> tuple[float, float]:
    """(wall, CPU) seconds of the command in a new process (run by ``python``); a served command's CPU
    adds the server's worker's, which it reports on stderr (``MATMORPHER_SERVER_STATS=1``)."""
    c0, t0 = _children_cpu(), time.perf_counter()
    r = subprocess.run([python, "-m", "matmorpher", *argv], env=env, capture_output=True, text=True)
    dt, dc = time.perf_counter() - t0, _children_cpu() - c0
    if r.returncode not in (0,) and argv != ["--help"]:
        raise SystemExit(f"{' '.join(argv)} failed ({r.returncode}): {r.stderr.strip()[-400:]}")
    worker = re.search(r"served by the command server's worker pid \d+: CPU ([0-9.]+) s", r.stderr)
    if env.get("MATMORPHER_SERVER") != "off" and argv != ["--help"] and not worker:
        raise SystemExit(f"{' '.join(argv)} was not run by the command server: {r.stderr.strip()[-400:]}")
    return dt, dc + (float(worker.group(1)) if worker else 0.0)


_BYTECODE_CODE = (
    "import compileall, os, matmorpher; d = os.path.dirname(matmorpher.__file__); "
    "ok = all(compileall.compile_file(os.path.join(d, f), quiet=1) for f in ('__init__.py', '__main__.py')); "
    "raise SystemExit(0 if ok and compileall.compile_dir(os.path.join(d, 'matmorpher_addon'), quiet=1) else 1)")


def installed_bytecode(env: dict, python: str = sys.executable) -> None:
    """Write the bytecode of the package that ``python`` imports, as installing it does.

    ``pip install`` compiles a package's modules (``__pycache__/*.pyc``) and Python writes them at
    the first import of an editable one, so a user's command reads bytecode. A machine that sets
    ``PYTHONDONTWRITEBYTECODE`` (this project's sandbox does) would instead make every timed command
    compile the engine's sources again: about 0.1 s that no installation pays. ``compileall``
    writes the files whatever that variable says; the timestamps keep them valid until a source
    changes.
    """
    r = subprocess.run([python, "-c", _BYTECODE_CODE], env=env, capture_output=True, text=True)
    if r.returncode:
        raise SystemExit(f"compiling the package's bytecode with {python} failed: {r.stderr.strip()[-400:]}")


def _start_server(env: dict) -> None:
    r = subprocess.run([sys.executable, "-m", "matmorpher", "server", "start"], env=env, capture_output=True,
                       text=True)
    if r.returncode:
        raise SystemExit(f"server start failed ({r.returncode}): {r.stderr.strip()[-400:]}")
    print(f"# {r.stdout.strip()}", flush=True)


def _in_process(argv: list[str]) -> tuple[float, float]:
    """(wall, CPU) seconds of ``cli.main(argv)`` in this (warm) process, all threads' CPU included."""
    from matmorpher.matmorpher_addon import cli

    sink = io.StringIO()
    c0, t0 = time.process_time(), time.perf_counter()
    with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
        try:
            cli.main(argv)
        except SystemExit:  # --help
            pass
    return time.perf_counter() - t0, time.process_time() - c0


def _median_pair(runs: list[tuple[float, float]]) -> tuple[float, float]:
    return statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs)


def _small_copy(src: Path, dst: Path, px: int = 512) -> Path:
    from matmorpher.matmorpher_addon.io.materials import load_pair
    from matmorpher.matmorpher_addon.io.saving import save_material

    if not dst.is_dir():
        m, _ = load_pair(src, src, resolution=px)
        save_material(dst, m)
    return dst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--pair", nargs=2, default=("paving_stones_130", "wood_floor_040"))
    ap.add_argument("--materials", default=str(REPO.parent / "shared" / "materials"))
    ap.add_argument("--commands", nargs="*", default=["help", "info", "contours", "transport", "morph", "batch"])
    ap.add_argument("--no-server", action="store_true", help="time the plain commands only")
    args = ap.parse_args(argv)

    root = Path(args.materials)
    a, b = root / args.pair[0], root / args.pair[1]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    with tempfile.TemporaryDirectory(prefix="matmorpher-overhead-") as tmp:
        out = Path(tmp)
        plain_env = dict(env, MATMORPHER_SERVER="off")
        served_env = dict(env, MATMORPHER_RUNTIME_DIR=str(out / "runtime"), MATMORPHER_SERVER_STATS="1")
        installed_bytecode(plain_env)
        small_a = _small_copy(a, out / "small_a")
        small_b = _small_copy(b, out / "small_b")
        table = _commands(a, b, small_a, small_b, out)
        if not args.no_server:
            _start_server(served_env)
        try:
            _table(args, table, plain_env, None if args.no_server else served_env)
        finally:
            if not args.no_server:
                subprocess.run([sys.executable, "-m", "matmorpher", "server", "stop"], env=served_env,
                               capture_output=True)
    return 0


def _table(args, table: dict, plain_env: dict, served_env: dict | None) -> None:
    print(f"{'':<10} {'plain command':^48}   {'with the command server':^31}")
    print(f"{'command':<10} {'whole s':>8} {'in-process s':>13} {'overhead s':>11} {'/ goal':>7}"
          f"   {'CPU: whole':>10} {'in-process':>10} {'overhead':>9}   {'whole s':>8} {'overhead s':>11}"
          f" {'/ goal':>7}   {'CPU overhead':>12}")
    worst = worst_served = 0.0
    for name in args.commands:
        argv_t = table[name]
        run = iter(range(10 ** 6))

        def fill():
            return [x.format(run=next(run)) for x in argv_t]
        _in_process(fill())  # warm: imports and kernels loaded in this process
        inside, whole, served = [], [], []
        for _ in range(args.repeats):
            inside.append(_in_process(fill()))
            whole.append(_whole(fill(), plain_env))
            if served_env is not None:
                served.append(_whole(fill(), served_env))
        (inside, inside_cpu), (whole, whole_cpu) = _median_pair(inside), _median_pair(whole)
        served_s, served_cpu = _median_pair(served) if served else (float("nan"), float("nan"))
        if name == "batch":  # per pair
            name = "batch/pair"
            inside, inside_cpu, whole, whole_cpu, served_s, served_cpu = (
                x / BATCH_PAIRS for x in (inside, inside_cpu, whole, whole_cpu, served_s, served_cpu))
        overhead, served_overhead = max(0.0, whole - inside), max(0.0, served_s - inside)
        worst = max(worst, overhead)
        if served:
            worst_served = max(worst_served, served_overhead)
        print(f"{name:<10} {whole:8.2f} {inside:13.2f} {overhead:11.2f} {overhead / GOAL_S:7.2f}"
              f"   {whole_cpu:10.2f} {inside_cpu:10.2f} {max(0.0, whole_cpu - inside_cpu):9.2f}"
              f"   {served_s:8.2f} {served_overhead:11.2f} {served_overhead / GOAL_S:7.2f}"
              f"   {max(0.0, served_cpu - inside_cpu):12.2f}", flush=True)
    print(f"worst overhead of a plain command {worst:.2f} s, goal {GOAL_S:.2f} s: ratio {worst / GOAL_S:.2f}")
    if served_env is not None:
        print(f"worst overhead with the command server {worst_served:.2f} s, goal {GOAL_S:.2f} s: "
              f"ratio {worst_served / GOAL_S:.2f}")


if __name__ == "__main__":
    sys.exit(main())
