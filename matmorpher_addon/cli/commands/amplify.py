# SPDX-License-Identifier: GPL-3.0-or-later
"""``matmorpher amplify LIBRARY --out DATASET``: grow a data set by morphing a library's materials into each other. Uses no bpy.

Material database amplification (paper §2 and §8). Every material folder under LIBRARY
(``amplify.library.find_materials``); ordered pairs chosen by ``--pairs all`` (both directions),
``--partners K --seed S`` (K partners per material) or ``--pairs PAIRS.csv`` (the
CSV of ``matmorpher batch``); per pair a sequence (``--frames N``: one sample per frame),
fixed values (``--alpha 0.25 0.5``) or ``--alpha-maps M`` seeded random soft α maps
(``amplify.alpha_maps``); the morph and transport options of ``matmorpher morph``.

Output: ``DATASET/<a>__<b>__<f0001|a0.5000|m001>/`` per sample (the five maps; ``alpha.png``
for an α map; ``sample.json``, its record), ``DATASET/manifest.jsonl`` (one JSON row per
sample, flat columns: ``pandas.read_json(path, lines=True)`` and Hugging Face
``datasets.load_dataset("json", data_files=path)`` read it as it is) and
``DATASET/summary.json`` (done / total, rates, the work done and reused, peak memory per
worker). Per-material work runs once per run and is kept in a content-hashed cache
(``amplify.work_cache``; ``--cache``, default ``DATASET/.cache``); per pair the transport is
solved once. Tasks run on ``--workers N`` local processes (default: all cores) or on a
Dask cluster (``--scheduler ADDRESS``; ``pip install "matmorpher[cluster]"``), see
``amplify.runners``.

Nothing lost, nothing twice: samples are atomic (``amplify.samples``), a rerun skips the complete
ones, a killed worker's task is run again (its finished samples skipped), Ctrl-C keeps
what is done and writes the manifest, a material that fails is one row and the others go
on. Bad setup (options, an output inside the library, no scheduler, workers of another
engine version) fails in one line before any work. Exit status 0 when every sample is
done, 1 when some failed, 2 for a bad setup, 130 when interrupted.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from pathlib import Path

from ...errors import MatMorpherError
from .. import transport_options
from ..output_paths import check_output_folder

MANIFEST = "manifest.jsonl"
SUMMARY = "summary.json"


def add_parser(subparsers) -> None:
    """Add ``matmorpher amplify`` to the sub-command parsers ``subparsers`` (its ``func`` is :func:`run`)."""
    p = subparsers.add_parser(
        "amplify", help="grow a data set: morph the materials of a library into each other (all cores or a Dask "
                        "cluster; atomic, resumable)",
        description="Morph the materials under LIBRARY into each other: one folder per sample in DATASET, a "
                    "manifest.jsonl with one row per sample and a summary.json. Per-material work is done once "
                    "and cached by content; each pair's transport is solved once.")
    p.add_argument("library", metavar="LIBRARY", help="folder of material folders (searched recursively)")
    p.add_argument("--out", required=True, metavar="DATASET", help="output folder (not inside LIBRARY)")
    choose = p.add_mutually_exclusive_group()
    choose.add_argument("--pairs", default="all", metavar="all|PAIRS.csv",
                        help="all: every ordered pair (default); or a CSV with columns a, b[, name] as for batch")
    choose.add_argument("--partners", type=int, metavar="K", help="K partners per material, drawn with --seed")
    p.add_argument("--seed", type=int, default=0, help="seed of --partners and --alpha-maps (default 0)")
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--frames", type=int, metavar="N", help="N samples per pair, α from 0 to 1 (N = 1: α = 0.5)")
    which.add_argument("--alpha", type=float, nargs="+", metavar="A", help="one sample per value of α in [0, 1]")
    which.add_argument("--alpha-maps", type=int, metavar="M",
                       help="M samples per pair, each driven by a seeded, tileable, soft random α map")
    p.add_argument("--mode", choices=("full", "warp", "linear"), default="full", help="as for morph (default full)")
    from .morph import add_blend_arguments

    add_blend_arguments(p)
    p.add_argument("--resolution", type=int, metavar="PX",
                   help="long side of every material's working grid (default: each material's own)")
    p.add_argument("--format", choices=("png8", "png16", "exr"), default="png8", help="file format (default png8)")
    from .morph import add_png_compression_argument

    add_png_compression_argument(p)
    run_on = p.add_argument_group("where it runs")
    run_on.add_argument("--workers", type=int, metavar="N",
                        help=f"local worker processes (default: all cores, here {os.cpu_count() or 1})")
    run_on.add_argument("--scheduler", metavar="ADDRESS",
                        help='a Dask scheduler (tcp://host:8786) whose workers share DATASET and the cache '
                             '(pip install "matmorpher[cluster]")')
    run_on.add_argument("--connect-timeout", type=float, default=10.0, metavar="S",
                        help="seconds to wait for the scheduler and a first worker (default 10)")
    run_on.add_argument("--cache", metavar="DIR",
                        help="cache of per-material and per-pair work, by content (default DATASET/.cache)")
    transport_options.add_arguments(p, "transport (the options of `matmorpher transport`, for every pair)")
    p.set_defaults(func=run)


# ----------------------------------------------------------------------------- the plan

def _safe(name: str) -> str:
    keep = "".join(c if c.isalnum() or c in "-_." else "+" if c == "/" else "_" for c in name).strip("._")
    return keep or "material"


def _materials_and_pairs(args, library: Path, out: Path) -> tuple[dict[str, Path], list[tuple[str, str, str]]]:
    """{name: folder} and [(pair name, a, b)] from --pairs / --partners."""
    from ...amplify.library import all_pairs, find_materials, material_name, partner_pairs

    if args.pairs not in (None, "all"):
        from .batch import read_pairs

        folders: dict[str, Path] = {}
        pairs = []
        for pair in read_pairs(args.pairs):
            names = []
            for folder in (pair.a, pair.b):
                name = material_name(folder, library)
                if name in folders and folders[name].resolve() != folder.resolve():
                    raise MatMorpherError(f"--pairs {args.pairs}, line {pair.line}: two folders are named {name!r} "
                                          f"({folders[name]} and {folder}); put them under LIBRARY or rename one")
                folders[name] = folder
                names.append(name)
            pairs.append((pair.name, names[0], names[1]))
        return folders, pairs
    found = find_materials(library, skip=(out,))
    folders = {material_name(f, library): f for f in found}
    if len(folders) < 2:
        raise MatMorpherError(f"LIBRARY {library}: {len(folders)} material folder{'s' * (len(folders) != 1)} found; "
                              "amplify needs two or more (folders holding albedo, normal, height ... files)")
    names = sorted(folders)
    chosen = partner_pairs(names, args.partners, args.seed) if args.partners else all_pairs(names)
    return folders, [(f"{_safe(a)}__{_safe(b)}", a, b) for a, b in chosen]


def _sample_specs(args, pair: str, a: str, b: str) -> list[dict]:
    """The samples of one pair (without their keys, which need the materials' content hashes)."""
    from ...amplify.work_cache import digest

    if args.frames is not None:
        from ...bake.sequence import frame_alphas

        return [{"sample": f"{pair}__f{i + 1:04d}", "pair": pair, "kind": "frame", "frame": i + 1, "alpha": al}
                for i, al in enumerate(frame_alphas(args.frames))]
    if args.alpha is not None:
        return [{"sample": f"{pair}__a{al:.4f}", "pair": pair, "kind": "alpha", "frame": None, "alpha": float(al)}
                for al in args.alpha]
    return [{"sample": f"{pair}__m{i + 1:03d}", "pair": pair, "kind": "alpha_map", "frame": None, "alpha": None,
             "seed": int(digest("alpha-map", args.seed, a, b, i)[:8], 16)} for i in range(args.alpha_maps)]


def _check(args, library: Path, out: Path) -> None:
    """Every setting checked before any work (one line each)."""
    import math

    from ...io.materials import MIN_RESOLUTION

    if not library.is_dir():
        raise MatMorpherError(f"LIBRARY {library}: not a folder; give the folder that holds the material folders")
    lib, dst = library.resolve(), out.resolve()
    if dst == lib or lib in dst.parents:
        raise MatMorpherError(f"--out {out} is inside the library {library}: its samples would be read as materials "
                              "by the next run; choose a folder outside it")
    if args.frames is not None and args.frames < 1:
        raise MatMorpherError(f"--frames {args.frames}: use 1 or more frames")
    if args.alpha is not None:
        bad = [a for a in args.alpha if not (math.isfinite(a) and 0.0 <= a <= 1.0)]
        if bad:
            raise MatMorpherError(f"--alpha {bad[0]:g}: use values in [0, 1]")
        if len({f"{a:.4f}" for a in args.alpha}) != len(args.alpha):
            raise MatMorpherError("--alpha: two values are equal to 4 decimals; give distinct values")
    if args.alpha_maps is not None and args.alpha_maps < 1:
        raise MatMorpherError(f"--alpha-maps {args.alpha_maps}: use 1 or more maps per pair")
    if args.partners is not None and args.partners < 1:
        raise MatMorpherError(f"--partners {args.partners}: use 1 or more partners per material")
    if args.resolution is not None and args.resolution < MIN_RESOLUTION:
        raise MatMorpherError(f"--resolution {args.resolution} is too small; use {MIN_RESOLUTION} pixels or more")
    if args.workers is not None and args.workers < 1:
        raise MatMorpherError(f"--workers {args.workers}: use 1 or more worker processes")
    if args.workers is not None and args.scheduler:
        raise MatMorpherError("--workers and --scheduler exclude each other: the cluster's workers do the work; "
                              "drop --workers")
    if not args.connect_timeout > 0:
        raise MatMorpherError(f"--connect-timeout {args.connect_timeout:g}: use a number of seconds > 0")
    transport_options.settings_from_args(args)  # a bad --lambda fails now, not on every worker
    if args.cache:
        check_output_folder(args.cache, "--cache")


# ----------------------------------------------------------------------------- progress and manifest

class ProgressLine:
    """The command line's progress line: done / total samples, rate, time left (stderr).

    On a terminal one line redrawn in place; elsewhere (a log file, CI) a line every
    ``every`` seconds.
    """

    def __init__(self, total: int, stream=None, every: float = 15.0):
        self.total = total
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every = every
        self.t0 = time.perf_counter()
        self._last = 0.0
        self._width = 0

    def numbers(self, done: int, skipped: int, failed: int) -> dict:
        """The counts with the elapsed time, the rate (samples per minute) and the time left (None: unknown)."""
        elapsed = time.perf_counter() - self.t0
        rate = done / elapsed * 60.0 if elapsed > 0 and done else 0.0
        left = self.total - done - skipped - failed
        eta = 0.0 if left <= 0 else left / rate * 60.0 if rate > 0 else None
        return {"done": done, "skipped": skipped, "failed": failed, "total": self.total,
                "elapsed_s": round(elapsed, 1), "samples_per_min": round(rate, 3),
                "eta_s": None if eta is None else round(eta, 1)}

    def line(self, n: dict, extra: str = "") -> str:
        """The progress line of :meth:`numbers`' ``n``, with ``extra`` appended."""
        finished = n["done"] + n["skipped"] + n["failed"]
        pct = 100.0 * finished / max(1, self.total)
        eta = "?" if n["eta_s"] is None else _duration(n["eta_s"])
        text = (f"amplify: {finished}/{self.total} samples ({pct:.0f}%): {n['done']} made, {n['skipped']} "
                f"already there, {n['failed']} failed; {n['samples_per_min']:.1f} samples/min, {eta} left")
        return text + (f"; {extra}" if extra else "")

    def show(self, n: dict, extra: str = "", force: bool = False) -> None:
        """Draw the line: in place on a terminal; elsewhere every ``every`` seconds, or now with ``force``."""
        now = time.perf_counter()
        if self.tty:
            text = self.line(n, extra)
            self.stream.write("\r" + text + " " * max(0, self._width - len(text)))
            self._width = len(text)
            self.stream.flush()
        elif force or now - self._last >= self.every:
            self._last = now
            print(self.line(n, extra), file=self.stream, flush=True)

    def close(self) -> None:
        """End the line on a terminal."""
        if self.tty and self._width:
            self.stream.write("\n")
            self.stream.flush()


def _duration(s: float) -> str:
    s = int(round(s))
    if s < 120:
        return f"{s} s"
    if s < 7200:
        return f"{s // 60} min"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


def _write_json(path: Path, text: str) -> None:
    from ...atomic import atomic_output

    try:
        with atomic_output(path) as tmp:
            tmp.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise MatMorpherError(f"{path}: cannot be written ({exc.strerror}); free disk space and rerun the same "
                              "command: the complete samples are kept and skipped") from None


def _material_row(template: dict, name: str, error: str, worker: str | None) -> dict:
    row = {k: None for k in template}
    row.update(sample=f"material:{name}", status="failed", error=error, a=name, kind="material", worker=worker)
    return row


# ----------------------------------------------------------------------------- the run

def run(args) -> int:
    """Run ``matmorpher amplify`` with the parsed ``args``; returns the exit status."""
    from ...amplify import samples as amplify
    from .. import FLAG_NAMES, show_warning

    t_start = time.perf_counter()
    library, out = Path(args.library), check_output_folder(args.out)
    _check(args, library, out)
    folders, pairs = _materials_and_pairs(args, library, out)
    specs = {name: _sample_specs(args, name, a, b) for name, a, b in pairs}
    total = sum(len(s) for s in specs.values())
    recipe = {"out": str(out.resolve()), "cache": str(Path(args.cache or out / ".cache").resolve()),
              "resolution": args.resolution, "channels": transport_options.channels_from_args(args),
              "transport": transport_options.given(args), "mode": args.mode, "color_space": args.color_space,
              "filter": args.filter, "transition": args.transition, "format": args.format,
              "png_compression": args.png_compression, "names": dict(FLAG_NAMES), "engine": amplify.engine_version()}
    if isinstance(recipe["channels"], tuple):
        recipe["channels"] = list(recipe["channels"])
    from ...amplify.runners import DaskRunner, LocalRunner

    if args.scheduler:
        runner = DaskRunner(args.scheduler, args.connect_timeout, recipe["engine"])
    else:
        runner = LocalRunner(args.workers or os.cpu_count() or 1)
    out.mkdir(parents=True, exist_ok=True)
    for stale in list(out.glob(".*.partial")) + list(out.glob(".*.old")):  # of a run that was killed
        shutil.rmtree(stale, ignore_errors=True)
    print(f"amplify: {len(folders)} materials, {len(pairs)} pairs, {total} samples on {runner.description}",
          file=sys.stderr)

    order = {spec["sample"]: i for i, spec in enumerate(s for p in specs.values() for s in p)}
    rows: dict[str, dict] = {}
    material_rows: dict[str, dict] = {}
    prepared: dict[str, dict] = {}
    waiting = {name: (a, b) for name, a, b in pairs}
    work = {"material_prepared": 0, "material_cached": 0, "material_failed": 0, "material_loaded": 0,
            "material_computed": 0, "material_adapted": 0, "transport_computed": 0, "transport_cached": 0,
            "samples_baked": 0, "material_s": 0.0, "load_s": 0.0, "transport_s": 0.0, "bake_s": 0.0,
            "cpu_s": 0.0}
    peak: dict[str, float] = {}
    counts = {"done": 0, "skipped": 0, "failed": 0}
    template = amplify.manifest_row({"name": ""}, {"name": ""}, {"sample": "", "pair": "", "kind": "", "key": ""}, recipe)
    progress = ProgressLine(total)
    interrupted = False
    last_manifest = time.perf_counter()

    def write_manifest(final: bool = False) -> dict:
        if final:  # samples finished by tasks whose results never came back (Ctrl-C, a lost worker)
            for pair_specs in specs.values():
                for spec in pair_specs:
                    if "key" in spec and rows.get(spec["sample"], {}).get("status") != "done":
                        row = amplify.is_complete(out / spec["sample"], spec["key"])
                        if row is not None:
                            if spec["sample"] in rows:
                                counts["failed"] -= 1
                            add_rows([row])
        ordered = list(material_rows.values()) + sorted(rows.values(), key=lambda r: order.get(r["sample"], 1 << 60))
        _write_json(out / MANIFEST, "".join(json.dumps(r, sort_keys=False) + "\n" for r in ordered))
        n = progress.numbers(counts["done"], counts["skipped"], counts["failed"])
        elapsed = time.perf_counter() - t_start
        summary = {**n, "complete": counts["done"] + counts["skipped"], "interrupted": interrupted,
                   "finished": final and not interrupted,
                   "materials": len(folders), "materials_failed": len(material_rows), "pairs": len(pairs),
                   "materials_per_min": round(work["material_prepared"] / elapsed * 60.0, 3) if elapsed else 0.0,
                   "work": {k: round(v, 2) if isinstance(v, float) else v for k, v in work.items()},
                   "runner": runner.kind, "where": runner.description,
                   "pool_restarts": runner.restarts, "peak_rss_mb": {w: round(v, 1) for w, v in sorted(peak.items())},
                   "engine": recipe["engine"], "command": sys.argv[1:] if sys.argv else [],
                   "manifest": MANIFEST}
        _write_json(out / SUMMARY, json.dumps(summary, indent=1))
        return summary

    def add_rows(new_rows, skipped=False):
        for row in new_rows:
            if row["sample"] in rows and rows[row["sample"]].get("status") == "done":
                continue  # never counted twice
            rows[row["sample"]] = row
            if row["status"] == "done":
                counts["skipped" if skipped else "done"] += 1
            else:
                counts["failed"] += 1

    def submit_ready():
        for name in [n for n, (a, b) in waiting.items() if a in prepared and b in prepared]:
            a, b = waiting.pop(name)
            todo = []
            done_rows = []
            for spec in specs[name]:
                spec["key"] = amplify.sample_key(prepared[a]["hash"], prepared[b]["hash"], spec, recipe)
                row = amplify.is_complete(out / spec["sample"], spec["key"])
                (done_rows.append(row) if row is not None else todo.append(spec))
            add_rows(done_rows, skipped=True)
            if todo:
                runner.submit(("pair", name), amplify.morph_pair, {"a": prepared[a], "b": prepared[b],
                                                                   "samples": todo}, recipe)

    def fail_pairs_of(material: str):
        for name in [n for n, (a, b) in waiting.items() if material in (a, b)]:
            waiting.pop(name)
            counts["failed"] += len(specs[name])  # counted, not rowed: the material's row says why

    try:
        used = sorted({m for _, a, b in pairs for m in (a, b)})
        for name in used:
            runner.submit(("material", name), amplify.prepare_material, {"name": name, "folder": str(folders[name])},
                          recipe)
        while runner.busy:
            for (kind, name), ok, value in runner.poll(0.5):
                if kind == "material":
                    if ok and value["ok"]:
                        prepared[name] = value
                        work["material_prepared" if value["computed"] else "material_cached"] += 1
                        work["material_s"] += value["seconds"]
                        work["cpu_s"] += value.get("cpu_s", 0.0)
                        for w in value["warnings"]:
                            show_warning(f"{name}: {w}")
                    else:
                        error = value["error"] if ok else amplify.error_text(value, FLAG_NAMES)
                        work["material_failed"] += 1
                        material_rows[name] = _material_row(template, name, error,
                                                            value.get("worker") if ok else None)
                        fail_pairs_of(name)
                    if ok:
                        peak[value["worker"]] = max(peak.get(value["worker"], 0.0), value["peak_rss_mb"])
                    submit_ready()
                else:
                    if ok:
                        add_rows(value["rows"])
                        for k, v in value["work"].items():
                            work[k] = work.get(k, 0) + v
                        peak[value["worker"]] = max(peak.get(value["worker"], 0.0), value["peak_rss_mb"])
                    else:
                        message = amplify.error_text(value, FLAG_NAMES)
                        pair_specs = [s for s in specs[name] if s["sample"] not in rows]
                        failed = []
                        for spec in pair_specs:
                            a, b = next((x, y) for n, x, y in pairs if n == name)
                            row = amplify.manifest_row(prepared[a], prepared[b], spec, recipe)
                            row["error"] = f"the task failed: {message}"
                            failed.append(row)
                        add_rows(failed)
            if time.perf_counter() - last_manifest > 10.0:
                try:
                    write_manifest()
                except MatMorpherError as exc:  # the samples are safe; the final write tries again
                    show_warning(str(exc))
                last_manifest = time.perf_counter()
            progress.show(progress.numbers(counts["done"], counts["skipped"], counts["failed"]),
                          f"materials {len(prepared) + len(material_rows)}/{len(used)}")
    except KeyboardInterrupt:
        interrupted = True
        runner.close(cancel=True)
    except BaseException:
        runner.close(cancel=True)
        raise
    else:
        runner.close()
    finally:
        progress.close()
    for stale in list(out.glob(".*.partial")):
        shutil.rmtree(stale, ignore_errors=True)
    summary = write_manifest(final=True)
    print(progress.line(progress.numbers(counts["done"], counts["skipped"], counts["failed"])), file=sys.stderr)
    w = summary["work"]
    print(f"amplify: materials prepared {w['material_prepared']}, from the cache {w['material_cached']}, failed "
          f"{w['material_failed']}; transports solved {w['transport_computed']}, from the cache "
          f"{w['transport_cached']}; manifest {out / MANIFEST}", file=sys.stderr)
    for row in material_rows.values():
        print(f"amplify: material {row['a']} failed: {row['error']}", file=sys.stderr)
    failed_rows = [r for r in rows.values() if r["status"] != "done"]
    for row in failed_rows[:5]:
        print(f"amplify: sample {row['sample']} failed: {row['error']}", file=sys.stderr)
    if len(failed_rows) > 5:
        print(f"amplify: ... and {len(failed_rows) - 5} more failed samples (see {out / MANIFEST})", file=sys.stderr)
    if interrupted:
        print("matmorpher: interrupted; finished samples are kept, rerun the same command to go on", file=sys.stderr)
        return 130
    return 1 if counts["failed"] else 0
