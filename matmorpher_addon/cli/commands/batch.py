# SPDX-License-Identifier: GPL-3.0-or-later
"""``matmorpher batch PAIRS.csv --out DIR``: morph many pairs of a material library in one process. Uses no bpy.

One process pays the imports and the loading of the compiled kernels once for the
whole list, not once per pair (``tests/benchmarks/bench_command_overhead.py`` prints
both). PAIRS.csv
has a header naming at least the columns ``a`` and ``b`` (material folders; relative
paths are relative to the CSV file) and optionally ``name`` (the pair's output folder
under DIR; default ``<a>__<b>``); blank lines and lines starting with ``#`` are
skipped. The morph options are those of ``matmorpher morph`` (one α, a sequence or an
α map; mode, format, transport options) and apply to every pair.

- Each pair's result is atomic: it is computed into a hidden folder inside DIR and
  renamed to ``DIR/<name>/`` only when complete (maps, ``preview.png``, the
  transport grid ``grid.npz`` and ``batch.json``, the record of what was made).
- A pair that fails (unreadable material, bad map, ...) is reported and skipped; the
  others go on. Ctrl-C stops the batch, keeps the finished pairs and removes the
  unfinished one.
- Resumable: a pair whose ``DIR/<name>/batch.json`` records the same inputs (files,
  sizes, modification times) and options is skipped as complete; a pair whose record
  differs is recomputed and replaced.

At the end a table gives each pair's status, time and what went wrong; exit status 0
when every pair is done or skipped, 1 when some failed, 2 for an unusable CSV or option.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from ... import notices
from ...errors import MatMorpherError
from ...progress import sub_range
from .. import transport_options
from ..output_paths import check_output_folder

RECORD = "batch.json"
"""The file that marks a pair's folder complete (written last, inside the staging folder)."""


def add_parser(subparsers) -> None:
    """Add ``matmorpher batch`` to the sub-command parsers ``subparsers`` (its ``func`` is :func:`run`)."""
    p = subparsers.add_parser(
        "batch", help="morph many pairs listed in a CSV file in one process (atomic, resumable)",
        description="Morph every pair of PAIRS.csv (columns a, b and optionally name) into DIR/<name>/, in one "
                    "process: each pair atomic, failed pairs reported and skipped, completed pairs skipped on a "
                    "rerun, a summary table at the end.")
    p.add_argument("pairs", metavar="PAIRS.csv", help="CSV with a header: a, b[, name]")
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--alpha", type=float, metavar="A", help="one morph ratio in [0, 1] for every pair")
    which.add_argument("--frames", type=int, metavar="N",
                       help="a sequence of N frames per pair, α from 0 to 1 (N = 1: α = 0.5)")
    which.add_argument("--alpha-map", metavar="MAP", help="a greyscale image of α, resampled to each pair")
    p.add_argument("--mode", choices=("full", "warp", "linear"), default="full", help="as for morph (default full)")
    from .morph import add_blend_arguments

    add_blend_arguments(p)  # --color-space, --filter and --transition, as for morph
    p.add_argument("--resolution", type=int, metavar="PX", help="long side of the outputs (default: the larger input)")
    p.add_argument("--format", choices=("png8", "png16", "exr"), default="png8", help="file format (default png8)")
    from .morph import add_png_compression_argument

    add_png_compression_argument(p)
    p.add_argument("--out", required=True, metavar="DIR", help="output folder; one sub-folder per pair")
    transport_options.add_arguments(p, "transport (the options of `matmorpher transport`, for every pair)")
    p.set_defaults(func=run, grid=None)


@dataclass
class Pair:
    line: int
    a: Path
    b: Path
    name: str


@dataclass
class Outcome:
    pair: Pair
    status: str = "failed"
    """"done", "skipped" (complete from an earlier run) or "failed"."""
    seconds: float = 0.0
    note: str = ""
    warnings: list[str] = field(default_factory=list)


def _safe_name(text: str) -> str:
    keep = "".join(c if c.isalnum() or c in "-_." else "_" for c in text).strip("._")
    return keep or "pair"


def read_pairs(path: str | os.PathLike) -> list[Pair]:
    """The pairs of a CSV file (header with ``a``, ``b`` and optionally ``name``), checked.

    Parameters
    ----------
    path : str or PathLike
        PAIRS.csv; relative material paths are relative to its folder.

    Returns
    -------
    list of Pair

    Raises
    ------
    MatMorpherError
        A missing or unreadable file, no pairs, a header without ``a`` and ``b``, a line
        without both, or two pairs with one output name.
    """
    path = Path(path)
    if not path.is_file():
        raise MatMorpherError(f"{path}: pairs file not found; give a CSV file with columns a,b[,name]")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise MatMorpherError(f"{path}: cannot be read ({exc}); save it as UTF-8 text") from None
    rows = [(n, r) for n, r in enumerate(csv.reader(text.splitlines()), start=1)
            if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    if not rows:
        raise MatMorpherError(f"{path}: no pairs; write a header 'a,b' and one pair of material folders per line")
    header = [c.strip().lower() for c in rows[0][1]]
    if "a" not in header or "b" not in header:
        raise MatMorpherError(f"{path}, line {rows[0][0]}: the header must name the columns a and b "
                              f"(and optionally name); got {', '.join(header) or 'nothing'}")
    ia, ib = header.index("a"), header.index("b")
    iname = header.index("name") if "name" in header else None
    pairs, names = [], {}
    for number, row in rows[1:]:
        cells = [c.strip() for c in row] + [""] * len(header)
        if not cells[ia] or not cells[ib]:
            raise MatMorpherError(f"{path}, line {number}: both a and b are needed (got {','.join(row)!r})")
        a, b = (Path(cells[i]) if Path(cells[i]).is_absolute() else path.parent / cells[i] for i in (ia, ib))
        name = _safe_name(cells[iname] if iname is not None and cells[iname] else f"{a.name}__{b.name}")
        if name in names:
            raise MatMorpherError(f"{path}, line {number}: output name {name!r} repeats line {names[name]}; give "
                                  f"the pairs distinct names in a 'name' column")
        names[name] = number
        pairs.append(Pair(number, a, b, name))
    if not pairs:
        raise MatMorpherError(f"{path}: a header but no pairs; add one line 'A,B' per pair")
    return pairs


def _fingerprint(folder: Path) -> list:
    """What a material folder holds: file names, sizes and modification times (changes mean recompute)."""
    if not folder.is_dir():
        return [str(folder), "missing"]
    return [str(folder.resolve())] + sorted([f.name, f.stat().st_size, f.stat().st_mtime_ns]
                                            for f in folder.iterdir() if f.is_file())


def _options(args) -> dict:
    keys = ("alpha", "frames", "alpha_map", "mode", "transition", "color_space", "filter", "resolution", "format",
            "channels")
    opts = {k: getattr(args, k) for k in keys}
    if args.alpha_map:
        opts["alpha_map"] = _fingerprint(Path(args.alpha_map).parent) + [str(Path(args.alpha_map).resolve())]
    opts["transport"] = transport_options.given(args)
    return opts


def _record(pair: Pair, args) -> dict:
    doc = {"a": _fingerprint(pair.a), "b": _fingerprint(pair.b), "options": _options(args)}
    doc["key"] = hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()
    return doc


def is_complete(folder: Path, record: dict) -> bool:
    """Whether ``folder`` holds a finished pair made from the same inputs and options.

    Parameters
    ----------
    folder : Path
        The pair's output folder.
    record : dict
        The pair's record as this run would write it (its ``key``).

    Returns
    -------
    bool
    """
    try:
        return json.loads((folder / RECORD).read_text())["key"] == record["key"]
    except (OSError, ValueError, KeyError, TypeError):
        return False


def _run_pair(pair: Pair, out: Path, args, plan: dict, progress, outcome: Outcome) -> None:
    from ...atomic import new_file_mode, publish_folder
    from .morph import morph_pair
    from .transport import save_grid

    final = out / pair.name
    record = _record(pair, args)
    if final.exists() and is_complete(final, record):
        outcome.status, outcome.note = "skipped", "complete from an earlier run"
        return
    if final.exists() and not (final / RECORD).is_file():
        raise MatMorpherError(f"{final}: exists and is not a batch result; remove it or name the pair otherwise")
    for name, folder in (("a", pair.a), ("b", pair.b)):
        if not folder.exists():
            raise MatMorpherError(f"material {name} {folder}: not found; check line {pair.line} of the pairs file")
    staging = Path(tempfile.mkdtemp(prefix=f".{pair.name}.", suffix=".partial", dir=out))
    try:
        result, solve, settings = morph_pair(pair.a, pair.b, staging, args, plan, progress)
        if solve is not None:
            save_grid(staging / "grid.npz", solve, settings)
        (staging / RECORD).write_text(json.dumps(record, indent=1, default=str))
        os.chmod(staging / RECORD, new_file_mode())
        if publish_folder(staging, final):  # an earlier result made from other inputs or options: replaced
            outcome.note = "replaced an earlier result made from other inputs or options"
        frames = len(result.files)
        outcome.status = "done"
        outcome.note = outcome.note or (f"{frames} frame{'s' * (frames > 1)}, {len(result.files[next(iter(result.files))])} "
                                        f"maps each" + (", grid.npz" if solve is not None else ""))
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def summary(outcomes: list[Outcome]) -> str:
    """The table printed at the end: one line per pair, then the counts.

    Parameters
    ----------
    outcomes : list of Outcome

    Returns
    -------
    str
    """
    width = max([len("pair")] + [len(o.pair.name) for o in outcomes])
    lines = [f"{'pair':<{width}}  {'status':<8} {'time s':>7}  note"]
    for o in outcomes:
        lines.append(f"{o.pair.name:<{width}}  {o.status:<8} {o.seconds:7.1f}  {o.note}")
    counts = {s: sum(o.status == s for o in outcomes) for s in ("done", "skipped", "failed")}
    lines.append(f"{len(outcomes)} pairs: {counts['done']} done, {counts['skipped']} skipped (complete), "
                 f"{counts['failed']} failed")
    return "\n".join(lines)


def run(args) -> int:
    """Run ``matmorpher batch`` with the parsed ``args``; returns the exit status."""
    import warnings

    from .. import one_line, show_warning
    from .morph import ProgressBar, check_options

    t0 = time.perf_counter()
    pairs = read_pairs(args.pairs)
    out = check_output_folder(args.out)
    plan = check_options(args)  # bad options fail before the first pair
    out.mkdir(parents=True, exist_ok=True)
    bar = ProgressBar()
    outcomes: list[Outcome] = []
    interrupted = False
    try:
        for i, pair in enumerate(pairs):
            outcome = Outcome(pair)
            outcomes.append(outcome)
            started = time.perf_counter()
            said = notices.Collector()
            label = f"pair {i + 1}/{len(pairs)} {pair.name}"
            try:
                with notices.collect(said), warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    _run_pair(pair, out, args, plan, sub_range(bar, i / len(pairs), (i + 1) / len(pairs), label),
                              outcome)
                    said.messages.extend(str(w.message) for w in caught
                                         if issubclass(w.category, UserWarning) and str(w.message) not in said.messages)
            except MatMorpherError as exc:
                outcome.status, outcome.note = "failed", one_line(exc.render(_names()))
            except KeyboardInterrupt:
                outcome.status, outcome.note = "failed", "interrupted (Ctrl-C); nothing of this pair was kept"
                interrupted = True
                break
            except Exception as exc:  # a bug on one pair must not lose the others; the table names it
                import logging
                import traceback

                logging.getLogger(__name__).info("%s failed:\n%s", pair.name, traceback.format_exc())
                outcome.status, outcome.note = "failed", one_line(f"unexpected {type(exc).__name__}: {exc} "
                                                                  "(rerun with -v for the traceback)")
            outcome.seconds = time.perf_counter() - started
            outcome.warnings = said.messages
        bar(1.0, "done")
    finally:
        bar.close()
    for o in outcomes:
        for text in o.warnings:
            show_warning(f"{o.pair.name}: {text}")
    print(summary(outcomes))
    print(f"batch done in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    if interrupted:
        print("matmorpher: interrupted; finished pairs are kept, rerun the same command to go on", file=sys.stderr)
        return 130
    return 1 if any(o.status == "failed" for o in outcomes) else 0


def _names() -> dict:
    from .. import FLAG_NAMES

    return FLAG_NAMES
