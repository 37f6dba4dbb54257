# SPDX-License-Identifier: GPL-3.0-or-later
"""Baking morphs to texture files: one α or a sequence, with a contact sheet. Uses no bpy.

Paper §5.3 and §8 (the morph of A into B at α, and its use to grow material data
sets); the command line's interface (docs/design/product.md) gives the file names, which other tools script against:

- one α (a number or an α map): ``DIR/<map>.<ext>``;
- a sequence: ``DIR/<map>_<frame:04d>.<ext>`` (Blender's image-sequence naming,
  frames numbered from ``first_frame`` = 1);
- ``DIR/preview.png``: the contact sheet of :mod:`.contact_sheet`;

with maps albedo, normal, roughness, metallic, height and formats png8, png16,
exr (albedo sRGB-encoded in PNG, linear in EXR, normals as (n + 1)/2; see
``io.saving.save_map``).

Nothing half-done is left looking complete (docs/design/product.md, bad input): every file is first written
into a hidden temporary folder beside the outputs, and only once every frame and
the contact sheet are written are they renamed into ``DIR``; a cancel (the progress
callback returns False: :class:`Cancelled`) or an error removes the temporary
folder and leaves ``DIR`` as it was. Sequence files of an earlier bake in ``DIR``
that the new sequence does not overwrite (e.g. frames 6-10 of a longer run) are
removed when the new one is moved in, so an image-sequence reader never mixes the
two runs.
"""

from __future__ import annotations

import logging
import os
import re
import shutil
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from .. import notices
from ..errors import MatMorpherError
from ..material import MAP_NAMES, Material
from ..parallel import worker_pool
from ..progress import Progress, check, report

log = logging.getLogger(__name__)

__all__ = ["BakeResult", "bake", "compare_modes", "frame_alphas", "output_names", "FORMATS"]

FORMATS = {"png8": ".png", "png16": ".png", "exr": ".exr"}
_SEQUENCE_FILE = re.compile(r"^(albedo|normal|roughness|metallic|height)_\d{4}\.(png|exr)$")



@dataclass
class BakeResult:
    """What a bake wrote and how long it took."""

    files: dict[int | None, dict[str, Path]]
    """frame number (None for a single α) -> map name -> final path."""
    contact_sheet: Path | None
    """the contact sheet written (``DIR/preview.png``), or None."""
    alphas: list[float | None]
    """α of each frame (None where an α map drove it)."""
    out_dir: Path
    time_s: float = 0.0
    morph_s: list[float] = field(default_factory=list)
    """seconds spent in morph_frame, per frame."""
    write_s: list[float] = field(default_factory=list)
    """seconds the bake spent on each frame's files outside the frame workers: quantising its five
    maps to the files' storage type, and waiting for them to be written (they are encoded on
    writer threads while the next frame is morphed)."""
    contact_sheet_s: float = 0.0
    """seconds spent on the contact sheet: its thumbnails' morphs and the sheet itself."""
    removed_stale: list[Path] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    files_moved: bool = False
    """True once the finished files were moved from the staging folder into ``out_dir``."""


def frame_alphas(frames: int) -> list[float]:
    """α of an N-frame sequence: evenly spaced from 0 (A) to 1 (B), both included.

    Parameters
    ----------
    frames : int
        Number of frames, 1 or more.

    Returns
    -------
    list of float
        ``frames`` values; one frame is the half-way morph, ``[0.5]``.

    Raises
    ------
    MatMorpherError
        Fewer than one frame (named as the interface's frames setting).
    """
    frames = int(frames)
    if frames < 1:
        raise MatMorpherError(f"{{setting}} {frames}: use 1 or more frames", setting="frames")
    if frames == 1:
        return [0.5]
    return [float(a) for a in np.linspace(0.0, 1.0, frames)]


def compare_modes(mode: str) -> list[str]:
    """Modes the contact sheet shows beside the baked one: ``linear`` and ``full`` always appear.

    Parameters
    ----------
    mode : str
        The baked mode.

    Returns
    -------
    list of str
        The other rows of the contact sheet.
    """
    return [m for m in ("full", "linear") if m != mode]


def output_names(fmt: str, frame: int | None) -> dict[str, str]:
    """Map name -> file name for one frame.

    Parameters
    ----------
    fmt : {"png8", "png16", "exr"}
    frame : int or None
        The frame number (``albedo_0003.png``), or None for the single-α names (``albedo.png``).

    Returns
    -------
    dict
        One file name per map of ``MAP_NAMES``.

    Raises
    ------
    MatMorpherError
        An unknown format (named as the interface's format setting).
    """
    if fmt not in FORMATS:
        raise MatMorpherError(f"{{setting}} {fmt!r} is not supported; use one of {', '.join(FORMATS)}", setting="format")
    ext = FORMATS[fmt]
    if frame is None:
        return {m: f"{m}{ext}" for m in MAP_NAMES}
    return {m: f"{m}_{int(frame):04d}{ext}" for m in MAP_NAMES}


def _write(path: Path, data: np.ndarray, fmt: str, compression: int) -> None:
    from ..io.images import write_stored

    write_stored(path, data, fmt, compression=compression)


def reduced_map(alpha: np.ndarray, factor: int, shape) -> np.ndarray:
    """An α map reduced like ``contact_sheet.reduced`` reduces the materials (block mean).

    Parameters
    ----------
    alpha : (H, W) ndarray
    factor : int
        The block size.
    shape : (int, int)
        (H', W') of the reduced materials: the result is cropped to it.

    Returns
    -------
    (H', W') float32 ndarray
    """
    from .contact_sheet import block_mean

    out = block_mean(np.asarray(alpha, np.float32), factor)
    return np.ascontiguousarray(out[:shape[0], :shape[1]])


def _check(progress: Progress | None, fraction: float, message: str) -> None:
    # a cancel removes the staging folder before anything reaches ``out_dir``
    check(progress, fraction, message, job="bake", outcome="nothing was written")


def check_not_a_source(out_dir, folders) -> None:
    """Refuse an output folder that holds a source's maps: the bake writes ``albedo.png`` ... there,
    over the material's own files (sources are only ever read).

    Parameters
    ----------
    out_dir : path
        The folder the maps would be written to.
    folders : iterable of (str, path)
        (material label, the folder of one of its map files).

    Raises
    ------
    MatMorpherError
        ``out_dir`` is one of ``folders``; names ``{out}`` (``--out``, the Bake panel's Folder).
    """
    out = Path(out_dir).resolve()
    for label, folder in folders:
        if folder and Path(folder).resolve() == out:
            raise MatMorpherError(f"{{setting}} {out_dir} is the folder of material {label}'s maps: the bake would "
                                  "write over them; choose another folder", setting="out")


def _source_folders(a: Material, b: Material) -> list[tuple[str, Path]]:
    """(label, folder) of every map file A and B were loaded from that exists as a file (none for
    generated materials; a Blender image's "<image name>" or blend-relative "//..." is not a path here)."""
    out = []
    for label, m in (("A", a), ("B", b)):
        maps = getattr(getattr(m, "info", None), "maps", None) or {}
        out.extend((label, Path(str(p)).parent) for p in maps.values() if p and os.path.isfile(str(p)))
    return out


def bake(a: Material, b: Material, target, alpha: float | np.ndarray | Sequence[float], out_dir, *,
         settings=None, fmt: str = "png8", sequence: bool | None = None, first_frame: int = 1,
         contact_sheet: bool = True, thumbnail_size: int = 160, writer_threads: int | None = None,
         frame_workers: int | None = None, contact_sheet_max: int = 512, compression: int | None = None,
         precomputed: tuple | None = None, progress: Progress | None = None) -> BakeResult:
    """Bake the morph of ``a`` into ``b`` along the transport grid ``target``.

    Parameters
    ----------
    a, b : Material
        On one working grid (``io.materials.load_pair``).
    target : (N, N, 2) float ndarray
        The transport grid, ``target[l, k] = f(k/(N-1), l/(N-1))`` (docs/design/formulas.md).
    alpha : float, (H, W) ndarray or sequence of float
        A number (one frame), an α map on the working grid (one frame, a spatially varying
        morph) or a sequence of numbers (one frame each); α in [0, 1].
    out_dir : path
        The destination folder (created if needed).
    settings : MorphSettings, optional
        Mode, colour space, filter, transition, wrap (``morph.frame.MorphSettings``; default: its defaults).
    fmt : {"png8", "png16", "exr"}
    sequence : bool, optional
        Force sequence naming even for one α (default: a list is a sequence).
    first_frame : int
        Number of the first frame's files.
    contact_sheet : bool
        Also write the contact sheet ``preview.png`` (maps and a shaded render; the baked mode's
        rows beside ``linear`` and ``full``).
    thumbnail_size : int
        Thumbnail size in the contact sheet, pixels.
    writer_threads : int, optional
        Threads encoding files while the next frame is morphed (default: one per core,
        ``parallel.default_threads``).
    frame_workers : int, optional
        Frames morphed at once (default 2 up to 2K, else 1).
    contact_sheet_max : int
        The contact sheet's rows are morphed on the output grid up to this size, pixels; above
        it on the materials reduced to it.
    compression : int, optional
        PNG zlib level 0..9 (default ``io.images.PNG_COMPRESSION``); the same pixels at every
        level, and at one level the same bytes.
    precomputed : (MaterialPrecomputation, MaterialPrecomputation), optional
        ``morph.frame.precompute`` of ``a`` and ``b`` with ``settings.wrap`` (``matmorpher amplify``
        computes them once per material, not once per bake); default: computed here.
    progress : Progress, optional
        ``progress(fraction, message) -> bool | None``; False cancels.

    Returns
    -------
    BakeResult
        The files written per frame, the contact sheet, the α of each frame, the stale files of
        an earlier sequence that were removed, the warnings and the time of each stage.

    Raises
    ------
    MatMorpherError
        Bad format, materials of different sizes, a folded grid, a bad α map, an
        unwritable folder.
    Cancelled
        When the callback returns False; nothing is written then.
    """
    from ..morph import frame as morph_mod

    t_start = time.perf_counter()
    settings = settings if settings is not None else morph_mod.MorphSettings()
    if fmt not in FORMATS:
        raise MatMorpherError(f"{{setting}} {fmt!r} is not supported; use one of {', '.join(FORMATS)}", setting="format")
    from ..io.images import check_png_compression
    from ..io.saving import stored_map
    from ..parallel import default_threads

    compression = check_png_compression(compression)
    check_not_a_source(out_dir, _source_folders(a, b))
    if a.shape != b.shape:
        raise MatMorpherError(
            f"materials A ({a.resolution[0]}x{a.resolution[1]}) and B ({b.resolution[0]}x{b.resolution[1]}) "
            "are not on one grid; load them with io.materials.load_pair")

    from ..transport.grid_geometry import path_folds
    from ..transport.grid_geometry import validate_grid

    target = validate_grid(target)
    is_map = isinstance(alpha, np.ndarray) and alpha.ndim >= 2
    # The frame at α uses id + α (f − id): checked for every α baked, before any work.
    folds, fold_alpha = path_folds(target) if settings.mode != "linear" else (0, np.inf)
    if folds:
        reach = 1.0 if is_map else float(np.max(np.atleast_1d(np.asarray(alpha, np.float64)), initial=0.0))
        if reach >= fold_alpha:
            raise MatMorpherError(
                f"the {{setting}} folds between the endpoints: {folds} triangles turn over from "
                f"α = {fold_alpha:.2f} on, so frames from there have no inverse; recompute the transport "
                "(its default energy keeps every α fold-free)", setting="grid")
    if is_map:
        # Checked (NaN, range, size) before anything is written.
        frames: list = [morph_mod.prepare_alpha(alpha, a.shape, wrap=settings.wrap)]
        seq = bool(sequence)
    elif np.ndim(alpha) == 0:
        frames = [float(alpha)]
        seq = bool(sequence)
    else:
        frames = [float(x) for x in alpha]
        if not frames:
            raise MatMorpherError("no α values to bake; give {alpha}, {frames} or {alpha_map}", setting="alpha")
        seq = True if sequence is None else bool(sequence)
    if len(frames) > 1 and not seq:
        raise MatMorpherError("several α values need sequence naming (sequence=True)")
    numbers = [first_frame + i for i in range(len(frames))] if seq else [None]

    out_dir = Path(out_dir)
    created = not out_dir.exists()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MatMorpherError(f"{out_dir}: cannot create the output folder ({exc.strerror}); "
                              "choose a writable {setting}", setting="out") from exc
    if not os.access(out_dir, os.W_OK):
        raise MatMorpherError(f"{out_dir}: the output folder is not writable; choose another {{setting}}",
                              setting="out")
    if not seq:
        earlier = sorted(p.name for p in out_dir.iterdir() if _SEQUENCE_FILE.match(p.name))
        if earlier:
            notices.warn(f"{out_dir}: holds {len(earlier)} files of an earlier sequence ({earlier[0]} ... "
                         f"{earlier[-1]}), left as they are beside the new single-α maps; bake into an "
                         "empty {out} to keep the two apart")
    staging = Path(tempfile.mkdtemp(prefix=".matmorpher-bake-", dir=out_dir))
    result = BakeResult(files={}, contact_sheet=None, alphas=[None if is_map else f for f in frames], out_dir=out_dir)
    # A finished frame is quantised to the files' storage type at once (a 4K frame: 604 MB of
    # float maps become 151 MB of png8 pixels) and its float maps dropped; the files are then
    # encoded on writer threads (OpenImageIO releases the GIL) while the next frame is morphed.
    # At most two frames' stored pixels are held: one being written, one waiting for it.
    big = a.shape[0] * a.shape[1] > 2048 * 2048
    writers = default_threads() if writer_threads is None else max(1, int(writer_threads))
    pool = worker_pool(writers, "matmorpher-write")
    pending: list = []

    def drain():
        t0 = time.perf_counter()
        for fut in pending:
            fut.result()  # re-raises a writer's error here
        pending.clear()
        return time.perf_counter() - t0

    try:
        _check(progress, 0.0, "precomputing materials")
        spaces = (settings.color_space,)
        if precomputed is not None:
            pre_a, pre_b = precomputed
            for label, pre, m in (("A", pre_a, a), ("B", pre_b, b)):
                if pre.shape != m.shape or pre.wrap != settings.wrap:
                    raise MatMorpherError(f"the precomputation given for material {label} is of another grid "
                                          f"({pre.shape} wrap={pre.wrap}, not {m.shape} wrap={settings.wrap})")
        else:
            pre_a = morph_mod.precompute(a, color_spaces=spaces, wrap=settings.wrap)
            pre_b = morph_mod.precompute(b, color_spaces=spaces, wrap=settings.wrap)
        morph_mod.frame_bounds(pre_a, pre_b, settings)  # the sharp fetch's bounds, once, on all cores
        rows: list = []
        n = len(frames)
        if frame_workers is None:
            # Two frames at once keep both cores busy (NumPy releases the GIL); 4K frames
            # one at a time so the peak memory stays near 2 GB.
            frame_workers = 1 if big else 2
        workers = max(1, min(int(frame_workers), n))
        if workers > 1 and getattr(settings, "threads", 0) is None:
            # Frames in parallel instead of tiles in parallel: the whole frame (inverse warp,
            # p2, thumbnails) overlaps, not only the programs.
            settings = replace(settings, threads=1)
        if contact_sheet:
            from .contact_sheet import thumbnail

        def label(j):
            return f"frame {j + 1}/{n}" if seq else "morph"

        # The contact sheet compares modes on the same grid: the output's own grid up to
        # ``contact_sheet_max`` px, above that the materials reduced to it (a 4K linear/full
        # comparison at full size would double the bake's time and memory for thumbnails).
        small = None
        if contact_sheet and max(a.shape) > contact_sheet_max:
            from .contact_sheet import reduced

            factor = -(-max(a.shape) // contact_sheet_max)
            sa, sb = reduced(a, factor), reduced(b, factor)
            small = (sa, sb, factor, morph_mod.precompute(sa, color_spaces=spaces, wrap=settings.wrap),
                     morph_mod.precompute(sb, color_spaces=spaces, wrap=settings.wrap))

        def sheet_rows(al, m):
            what = "alpha map" if is_map else f"a={al:.3g}"
            modes = [settings.mode] + compare_modes(settings.mode)
            out = []
            for k, mode in enumerate(modes):
                st = replace(settings, mode=mode)
                if small is None:
                    mo = m if k == 0 else morph_mod.morph_frame(a, b, target, al, st, pre_a, pre_b)
                else:
                    sa, sb, factor, psa, psb = small
                    als = al if not is_map else reduced_map(al, factor, sa.shape)
                    mo = morph_mod.morph_frame(sa, sb, target, als, st, psa, psb)
                out.append((f"{mode}\n{what}", thumbnail(mo, thumbnail_size)))
                del mo
            return out

        def compute(al):
            t0 = time.perf_counter()
            m = morph_mod.morph_frame(a, b, target, al, settings, pre_a, pre_b)
            morph_s = time.perf_counter() - t0
            thumbs = sheet_rows(al, m) if contact_sheet else []
            return m, morph_s, thumbs, time.perf_counter() - t0 - morph_s

        frame_pool = worker_pool(workers, "matmorpher-frame")
        futures: dict = {}

        def submit(j):
            # The bar advances by frames finished, not frames started: frame j starts while
            # earlier ones are still being written, and progress must never go back.
            _check(progress, 0.05 + 0.85 * len(result.morph_s) / n, f"{label(j)}: morphing")
            futures[j] = frame_pool.submit(compute, frames[j])

        try:
            for j in range(workers):
                submit(j)
            for i, number in enumerate(numbers):
                m, morph_s, thumbs, sheet_s = futures.pop(i).result()
                result.morph_s.append(morph_s)
                result.contact_sheet_s += sheet_s
                _check(progress, 0.05 + 0.85 * (i + 0.9) / n, f"{label(i)}: writing")
                t0 = time.perf_counter()
                stored = {name: stored_map(m.map(name), name, fmt) for name in MAP_NAMES}
                del m  # the float maps; above 2K the next frame starts only now, to bound memory
                if i + workers < n:
                    submit(i + workers)  # morph the next frame while this one is encoded
                quantize_s = time.perf_counter() - t0
                waited = drain()  # the previous frame's files
                if result.write_s:
                    result.write_s[-1] += waited
                names = output_names(fmt, number)
                for map_name, file_name in names.items():  # albedo, the largest, first
                    pending.append(pool.submit(_write, staging / file_name, stored.pop(map_name), fmt, compression))
                result.write_s.append(quantize_s)
                result.files[number] = {k: out_dir / v for k, v in names.items()}
                rows.extend(thumbs)
        finally:
            frame_pool.shutdown(wait=True, cancel_futures=True)
        waited = drain()
        if result.write_s:
            result.write_s[-1] += waited
        if contact_sheet:
            _check(progress, 0.95, "preview")
            from .contact_sheet import contact_sheet as draw_contact_sheet

            t0 = time.perf_counter()
            draw_contact_sheet(rows, staging / "preview.png", compression=compression)
            result.contact_sheet_s += time.perf_counter() - t0
            result.contact_sheet = out_dir / "preview.png"
        _check(progress, 0.99, "finishing")
        # Everything is written: move it in, then drop an older run's extra sequence frames.
        moved = set()
        for p in sorted(staging.iterdir()):
            os.replace(p, out_dir / p.name)
            moved.add(p.name)
        result.files_moved = True
        if seq:
            for p in out_dir.iterdir():
                if _SEQUENCE_FILE.match(p.name) and p.name not in moved:
                    p.unlink()
                    result.removed_stale.append(p)
            if result.removed_stale:
                log.info("removed %d files of an earlier sequence in %s", len(result.removed_stale), out_dir)
    except OSError as exc:
        raise MatMorpherError(f"{out_dir}: writing failed ({exc}); check the folder and free disk space") from exc
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        shutil.rmtree(staging, ignore_errors=True)
        if created and not result.files_moved:
            try:
                out_dir.rmdir()  # only if empty: a folder this bake made and never filled
            except OSError:
                pass
    result.time_s = time.perf_counter() - t_start
    report(progress, 1.0, "done")  # everything is written: too late to cancel
    return result
