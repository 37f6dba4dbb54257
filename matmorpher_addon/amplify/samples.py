# SPDX-License-Identifier: GPL-3.0-or-later
"""The work of ``matmorpher amplify``: prepare a material once, morph a pair into its samples. Uses no bpy.

Material-database amplification (the application the paper names in §2 and §8): the materials of a library are morphed
into each other, each pair giving several *samples* (one frame of a sequence, one
fixed α, or one random soft α map, :mod:`.alpha_maps`), each sample one folder of maps.
This module holds the two tasks a worker runs, as plain functions of plain data
(dicts, strings, numbers): the command (``commands/amplify``) sends them to a local
pool of processes or to a Dask cluster, and this module knows of neither.

- :func:`prepare_material`: hash the material's files (``library.content_hash``),
  and unless the on-disk cache (``work_cache``) already has it, load it on its working
  grid, detect its contours, precompute its gaussianisation tables, height factor,
  details and fetch bounds (``morph.frame.precompute``), and store it. Once per material and
  run; a rerun, or a second run over the same library, finds it cached.
- :func:`morph_pair`: load both prepared materials from the cache, solve (or load) the
  pair's transport once, and bake each sample that is not already complete.

A sample is atomic: it is baked into a hidden staging folder inside the data set, its
record ``sample.json`` (the manifest row) written last, and the folder renamed to its
final name only then. A worker killed mid-sample leaves only a staging folder (removed
by the next run), never a folder that looks complete; a sample whose ``sample.json``
has the same key (inputs' content hashes, settings, its α) is skipped.

Every result counts the work it did (``work``), so a run can say — and a test check —
how many times each material was prepared and each transport solved.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import socket
import tempfile
import time
import warnings
from pathlib import Path

from .. import notices
from ..errors import MatMorpherError

__all__ = ["engine_version", "prepare_material", "morph_pair", "sample_key", "is_complete", "RECORD",
           "material_key", "manifest_row", "error_text", "MAP_FILES"]

RECORD = "sample.json"
"""A sample folder's record (its manifest row), written last."""

MAP_FILES = ("albedo", "normal", "roughness", "metallic", "height")

_VERSION: str | None = None


def engine_version() -> str:
    """The package version plus a digest of the engine's source files (``0.1.0+3f2a…``).

    Workers of a cluster must run the same engine as the command that sends them work
    (their samples would not match the others'); the command compares this string with
    each worker's before any work. It also keys the on-disk cache, so a changed engine
    never reuses an older engine's results.

    Returns
    -------
    str
        ``<version>+<16 hex digits>``, computed once per process.
    """
    global _VERSION
    if _VERSION is None:
        from ... import __version__

        root = Path(__file__).resolve().parent
        h = hashlib.blake2b(digest_size=8)
        for f in sorted(root.rglob("*.py")):
            h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
        _VERSION = f"{__version__}+{h.hexdigest()}"
    return _VERSION


def _worker() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _peak_rss_mb() -> float:
    try:
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux
    except (ImportError, OSError):
        return 0.0


def error_text(exc: BaseException, names: dict | None) -> str:
    """One line for a failure: a user mistake in the interface's words, anything else named as unexpected.

    Parameters
    ----------
    exc : BaseException
        The failure.
    names : dict or None
        Setting key -> the interface's name for it (``MatMorpherError.render``).

    Returns
    -------
    str
        The message on one line (runs of white space joined).
    """
    if isinstance(exc, MatMorpherError):
        text = exc.render(names or {})
    elif isinstance(exc, OSError) and exc.strerror:
        text = (f"{exc.filename or 'the data set'}: writing failed ({exc.strerror}); check the folder and free "
                "disk space, then rerun (complete samples are kept)")
    else:
        text = f"unexpected {type(exc).__name__}: {exc}"
    return " ".join(str(text).split())


@contextlib.contextmanager
def _collected(into: list):
    """Notices and UserWarnings of the block, appended to ``into`` (each once)."""
    said = notices.Collector()
    with notices.collect(said), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        finally:
            for text in said.messages + [str(w.message) for w in caught if issubclass(w.category, UserWarning)]:
                if text not in into:
                    into.append(text)


def _cache(recipe: dict):
    from .work_cache import WorkCache

    global _CACHE
    if _CACHE is None or str(_CACHE.root) != recipe["cache"]:
        _CACHE = WorkCache(recipe["cache"])
    return _CACHE


_CACHE = None


def material_key(content: str, recipe: dict) -> str:
    """Cache key of a prepared material: its content hash, the settings its preparation reads, the engine.

    Parameters
    ----------
    content : str
        The material's ``library.content_hash``.
    recipe : dict
        The run's settings (``resolution``, ``channels``, ``mode``, ``color_space``, ``filter``).

    Returns
    -------
    str
        The key (``work_cache.digest``).
    """
    from .work_cache import digest

    return digest("material", content, recipe.get("resolution"), recipe["channels"], recipe["mode"],
                  recipe["color_space"], recipe["filter"], engine_version())


def _prepare(m, recipe: dict) -> dict:
    """Contours and precomputation of a material already on its working grid (what the cache holds)."""
    from ..contours.extraction import material_contours
    from ..morph.frame import MorphSettings, frame_bounds, precompute

    contours = material_contours(m, recipe["channels"])
    pre = precompute(m, color_spaces=(recipe["color_space"],), wrap=True)
    frame_bounds(pre, pre, MorphSettings(mode=recipe["mode"], color_space=recipe["color_space"],
                                         filter=recipe["filter"]))
    return {"material": m, "points": contours.points, "channels": list(contours.channels), "pre": pre}


def prepare_material(job: dict, recipe: dict) -> dict:
    """Prepare one material (or find it in the cache): the per-material work of a run, done once.

    Parameters
    ----------
    job : dict
        ``name`` (in the data set) and ``folder``.
    recipe : dict
        The run's settings (``commands.amplify``): ``cache``, ``resolution``, ``channels``,
        ``mode``, ``color_space``, ``filter``, ``names``.

    Returns
    -------
    dict
        ``ok``, ``error``, ``hash`` (content), ``key`` (cache), ``computed`` (True when the
        work was done here, False when the cache had it), ``shape``, ``points``, ``seconds``,
        ``warnings``, ``worker``, ``peak_rss_mb``.
    """
    from .library import content_hash

    t0, c0 = time.perf_counter(), time.process_time()
    out = {"name": job["name"], "folder": job["folder"], "ok": False, "error": None, "hash": None, "key": None,
           "computed": False, "warnings": [], "shape": None, "points": None}
    try:
        with _collected(out["warnings"]):
            cache = _cache(recipe)
            out["hash"] = content_hash(job["folder"], memo_dir=cache.hashes)
            out["key"] = key = material_key(out["hash"], recipe)
            item = cache.load_material(key)
            if item is None:
                from ..io.materials import load_material, resample_material, working_resolution

                m = load_material(job["folder"])
                res = working_resolution(m, m, recipe.get("resolution"))
                if res != m.resolution:
                    m = resample_material(m, res)
                item = _prepare(m, recipe)
                item["warnings"] = list(out["warnings"])
                cache.save_material(key, item)
                out["computed"] = True
            else:
                out["warnings"][:0] = [w for w in item.get("warnings", []) if w not in out["warnings"]]
            out["shape"] = list(item["material"].shape)
            out["points"] = int(len(item["points"]))
            out["ok"] = True
    except Exception as exc:  # one material's failure is its row; the run goes on
        out["error"] = error_text(exc, recipe.get("names"))
    out["seconds"] = time.perf_counter() - t0
    out["cpu_s"] = time.process_time() - c0  # every thread of the worker: its task runs alone there
    out["worker"] = _worker()
    out["peak_rss_mb"] = _peak_rss_mb()
    return out


def sample_key(a_hash: str, b_hash: str, spec: dict, recipe: dict) -> str:
    """The identity of a sample: both inputs' content hashes, the settings that shape it, its α.

    Parameters
    ----------
    a_hash, b_hash : str
        The content hashes of A and B.
    spec : dict
        The sample (its ``kind``, ``alpha``, ``frame``, ``seed``).
    recipe : dict
        The run's settings.

    Returns
    -------
    str
        The key (``work_cache.digest``), recorded in the sample's ``sample.json``.
    """
    from .work_cache import digest

    return digest("sample", a_hash, b_hash, {k: spec.get(k) for k in ("kind", "alpha", "frame", "seed")},
                  recipe.get("resolution"), recipe["channels"], recipe["transport"], recipe["mode"],
                  recipe["color_space"], recipe["filter"], recipe.get("transition"), recipe["format"],
                  recipe.get("png_compression"))


def is_complete(folder: Path, key: str) -> dict | None:
    """The record of a finished sample in ``folder`` made with ``key``, or None.

    Parameters
    ----------
    folder : Path
        The sample's folder.
    key : str
        Its :func:`sample_key`.

    Returns
    -------
    dict or None
        The ``sample.json`` record when it is there, has that key and says ``done``; else None.
    """
    try:
        row = json.loads((Path(folder) / RECORD).read_text())
    except (OSError, ValueError):
        return None
    return row if isinstance(row, dict) and row.get("key") == key and row.get("status") == "done" else None


def _transport(a: dict, b: dict, akey: str, bkey: str, recipe: dict, work: dict, said: list):
    """The pair's grid: from the cache, or solved now (and stored)."""
    import numpy as np

    from ..transport.grid_geometry import identity_grid
    from ..transport import TransportSettings, solve_transport
    from .work_cache import digest

    settings = TransportSettings(**recipe["transport"])
    if recipe["mode"] == "linear":  # a per-texel mix: no transport to solve
        return identity_grid(settings.grid_size), {"solved": False}
    key = digest("transport", akey, bkey, recipe["transport"], engine_version())
    cache = _cache(recipe)
    hit = cache.load_transport(key)
    if hit is not None:
        work["transport_cached"] += 1
        return hit
    t0 = time.perf_counter()
    result = solve_transport(a["points"], b["points"], settings)
    for w in getattr(result, "warnings", []) or []:
        said.append(str(w))
    info = {"solved": True, "seconds": round(time.perf_counter() - t0, 3), "folds": int(result.folds),
            "registration": float(result.registration), "direction": str(result.direction)}
    target = np.asarray(result.target, np.float64)
    cache.save_transport(key, target, info)
    work["transport_computed"] += 1
    return target, info


def _load_prepared(side: dict, recipe: dict, work: dict) -> dict:
    """A prepared material from the cache (prepared here if the cache lost it, and counted)."""
    item = _cache(recipe).load_material(side["key"])
    if item is not None:
        work["material_loaded"] += 1
        return item
    res = prepare_material({"name": side["name"], "folder": side["folder"]}, recipe)
    if not res["ok"]:
        raise MatMorpherError(res["error"])
    work["material_computed"] += int(res["computed"])
    return _cache(recipe).load_material(side["key"])


def _on_one_grid(ia: dict, ib: dict, recipe: dict, work: dict, said: list) -> tuple[dict, dict, str, str]:
    """Both prepared materials on one grid: as they are when their shapes agree; otherwise both
    brought to a common grid (``io.materials.load_pair``: tiling or resampling) and prepared again
    for this pair (counted as ``material_adapted``)."""
    from ..io.materials import load_pair
    from .work_cache import digest

    ma, mb = ia["material"], ib["material"]
    if ma.shape == mb.shape:
        return ia, ib, None, None
    with _collected(said):
        na, nb = load_pair(ma, mb, resolution=recipe.get("resolution"))
    work["material_adapted"] += 2
    tag = digest("adapted", na.shape)
    return _prepare(na, recipe), _prepare(nb, recipe), tag, tag


def _bake_sample(ia: dict, ib: dict, target, spec: dict, staging: Path, recipe: dict) -> dict:
    """Bake one sample into ``staging``; returns the α columns of its row."""
    import numpy as np

    from ..bake.sequence import bake
    from ..morph.frame import MorphSettings

    shape = ia["material"].shape
    cols = {"alpha": None, "alpha_map": None, "alpha_seed": None}
    if spec["kind"] == "alpha_map":
        from .alpha_maps import random_alpha_map
        from ..io.saving import save_map

        from ..io.images import read_image

        save_map(staging / "alpha.png", random_alpha_map(shape, spec["seed"]), "png16", map_name=None)
        img, _info = read_image(staging / "alpha.png")  # the bake uses exactly what the file holds
        alpha = np.asarray(img, np.float32).reshape(shape)
        cols.update(alpha_map=f"{spec['sample']}/alpha.png", alpha_seed=int(spec["seed"]))
    else:
        alpha = float(spec["alpha"])
        cols["alpha"] = alpha
    settings = MorphSettings(mode=recipe["mode"], color_space=recipe["color_space"], filter=recipe["filter"],
                             transition=recipe.get("transition", "height"))
    bake(ia["material"], ib["material"], target, alpha, staging, settings=settings, fmt=recipe["format"],
         contact_sheet=False, precomputed=(ia["pre"], ib["pre"]), compression=recipe.get("png_compression"))
    return cols


def manifest_row(a: dict, b: dict, spec: dict, recipe: dict) -> dict:
    """A manifest row with the pair's and the settings' columns (flat: one type per column).

    Parameters
    ----------
    a, b : dict
        The prepared materials (``name``, ``hash``).
    spec : dict
        The sample (``sample``, ``pair``, ``kind``, ``frame``, ``alpha``, ``seed``, ``key``).
    recipe : dict
        The run's settings.

    Returns
    -------
    dict
        The row, status ``failed`` and the sample's own columns None until it is made.
    """
    return {"sample": spec["sample"], "status": "failed", "error": None, "pair": spec["pair"],
            "a": a["name"], "b": b["name"], "a_hash": a.get("hash"), "b_hash": b.get("hash"),
            "kind": spec["kind"], "frame": spec.get("frame"), "alpha": spec.get("alpha"), "alpha_map": None,
            "alpha_seed": spec.get("seed"), "width_px": None, "height_px": None,
            **{m: None for m in MAP_FILES},
            "mode": recipe["mode"], "color_space": recipe["color_space"], "filter": recipe["filter"],
            "transition": recipe.get("transition"),
            "format": recipe["format"], "resolution": recipe.get("resolution"),
            "channels": json.dumps(recipe["channels"]), "transport": json.dumps(recipe["transport"], sort_keys=True),
            "seconds": None, "pair_seconds": None, "worker": None, "engine": engine_version(), "finished": None,
            "warnings": None, "key": spec["key"]}


def morph_pair(job: dict, recipe: dict) -> dict:
    """Morph one ordered pair into its samples: the transport once, then each sample atomically.

    Parameters
    ----------
    job : dict
        ``a`` and ``b`` (results of :func:`prepare_material`), ``samples`` (each ``sample``
        (folder name), ``pair``, ``kind`` ("frame", "alpha" or "alpha_map"), ``alpha`` or
        ``seed``, ``frame``, ``key``).
    recipe : dict
        The run's settings (``out``, ``cache``, the morph and transport options, ``names``,
        ``engine``).

    Returns
    -------
    dict
        ``rows`` (one manifest row per sample: done, or failed with its error), ``work``
        (counts), ``worker``, ``peak_rss_mb``, ``seconds``.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    out = Path(recipe["out"])
    work = {"material_loaded": 0, "material_computed": 0, "material_adapted": 0,
            "transport_computed": 0, "transport_cached": 0, "samples_baked": 0,
            "load_s": 0.0, "transport_s": 0.0, "bake_s": 0.0}
    a, b = job["a"], job["b"]
    rows: list[dict] = []
    said: list[str] = []
    if recipe.get("engine") and recipe["engine"] != engine_version():
        message = (f"this worker runs matmorpher engine {engine_version()}, the command {recipe['engine']}; "
                   "install the same version everywhere")
        for spec in job["samples"]:
            rows.append({**manifest_row(a, b, spec, recipe), "error": message, "worker": _worker()})
        return {"rows": rows, "work": work, "worker": _worker(), "peak_rss_mb": _peak_rss_mb(), "seconds": 0.0}
    todo = []
    for spec in job["samples"]:
        done = is_complete(out / spec["sample"], spec["key"])
        if done is not None:  # finished by an earlier attempt (a worker killed after it)
            rows.append(done)
        else:
            todo.append(spec)
    target = info = ia = ib = None
    pair_error = None
    if todo:
        try:
            with _collected(said):
                ia = _load_prepared(a, recipe, work)
                ib = _load_prepared(b, recipe, work)
                ia, ib, ta, tb = _on_one_grid(ia, ib, recipe, work, said)
                work["load_s"] += time.perf_counter() - t0
                t1 = time.perf_counter()
                target, info = _transport(ia, ib, a["key"] + (ta or ""), b["key"] + (tb or ""), recipe, work, said)
                work["transport_s"] += time.perf_counter() - t1
        except Exception as exc:
            pair_error = error_text(exc, recipe.get("names"))
    pair_s = time.perf_counter() - t0
    for spec in todo:
        row = manifest_row(a, b, spec, recipe)
        row["worker"] = _worker()
        if pair_error is not None:
            row["error"] = pair_error
            rows.append(row)
            continue
        started = time.perf_counter()
        staging = None
        sample_said = list(said)
        try:
            staging = Path(tempfile.mkdtemp(prefix=f".{spec['sample']}.", suffix=".partial", dir=out))
            with _collected(sample_said):
                row.update(_bake_sample(ia, ib, target, spec, staging, recipe))
            ext = ".exr" if recipe["format"] == "exr" else ".png"
            for m in MAP_FILES:
                if not (staging / f"{m}{ext}").is_file():
                    raise MatMorpherError(f"{spec['sample']}: the bake wrote no {m}{ext}")
                row[m] = f"{spec['sample']}/{m}{ext}"
            row["height_px"], row["width_px"] = (int(s) for s in ia["material"].shape)
            row.update(status="done", seconds=round(time.perf_counter() - started, 3),
                       pair_seconds=round(pair_s, 3), finished=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                       warnings=" | ".join(sample_said) or None)
            _publish(staging, out / spec["sample"], row)
            staging = None
            work["samples_baked"] += 1
            work["bake_s"] += time.perf_counter() - started
        except Exception as exc:
            row.update(status="failed", error=error_text(exc, recipe.get("names")),
                       seconds=round(time.perf_counter() - started, 3))
        finally:
            if staging is not None:
                shutil.rmtree(staging, ignore_errors=True)
        rows.append(row)
    work["cpu_s"] = time.process_time() - c0
    return {"rows": rows, "work": work, "worker": _worker(), "peak_rss_mb": _peak_rss_mb(),
            "seconds": time.perf_counter() - t0, "transport": info}


def _publish(staging: Path, final: Path, row: dict) -> None:
    """Write the record last, then move the finished sample to its name (replacing an older one)."""
    from ..atomic import new_file_mode, publish_folder

    (staging / RECORD).write_text(json.dumps(row, indent=1))
    os.chmod(staging / RECORD, new_file_mode())
    publish_folder(staging, final)
