# SPDX-License-Identifier: GPL-3.0-or-later
"""``matmorpher morph A B ...``: bake the morph of A into B to texture files (docs/design/product.md, "Command line"). Uses no bpy.

::

    matmorpher morph A B [--grid GRID.npz] (--alpha A | --frames N | --alpha-map MAP)
            [--mode full|warp|linear] [--transition height|uniform] [--color-space ycbcr|rgb]
            [--filter FILTER] [--resolution PX]
            [--format png8|png16|exr] [--png-compression 0-9] --out DIR
            [--channels C] [--lambda λ] [--grid-size N] [--direction D] ...   (without --grid)

Without ``--grid`` the contours of both materials and the transport grid are
computed (``transport.transport_between``), with the options of
``matmorpher transport`` (``transport_options``: the same flags, defined once).
Writes ``DIR/<map>.<ext>`` for one α (``--alpha`` or ``--alpha-map``),
``DIR/<map>_<frame:04d>.<ext>`` for ``--frames N`` (α from 0 to 1), and
``DIR/preview.png``.
"""

from __future__ import annotations

import contextlib
import sys
import time
import warnings
from pathlib import Path

from ... import notices
from ...errors import MatMorpherError
from ...progress import sub_range
from .. import transport_options
from ..output_paths import check_output_folder


def add_parser(subparsers) -> None:
    """Add ``matmorpher morph`` to the sub-command parsers ``subparsers`` (its ``func`` is :func:`run`)."""
    p = subparsers.add_parser(
        "morph", help="bake the morph of material A into material B (one α, an α map or a sequence)",
        description="Bake the morph of material A into material B to texture files: DIR/<map>.<ext> for one "
                    "α, DIR/<map>_<frame:04d>.<ext> for a sequence, and DIR/preview.png.")
    p.add_argument("a", metavar="A", help="material A: a folder of maps")
    p.add_argument("b", metavar="B", help="material B: a folder of maps")
    p.add_argument("--grid", metavar="GRID.npz", help="transport grid from `matmorpher transport` "
                                                      "(default: compute contours and transport now)")
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--alpha", type=float, metavar="A", help="one morph ratio in [0, 1] (0 = A, 1 = B)")
    which.add_argument("--frames", type=int, metavar="N",
                       help="a sequence of N frames, α from 0 to 1 (N = 1: one frame, at α = 0.5)")
    which.add_argument("--alpha-map", metavar="MAP", help="a greyscale image of α over A (spatially varying morph)")
    p.add_argument("--mode", choices=("full", "warp", "linear"), default="full",
                   help="full: transport + histogram blend + normals (default); warp: transport only; "
                        "linear: plain per-texel mix")
    add_blend_arguments(p)
    p.add_argument("--resolution", type=int, metavar="PX", help="long side of the output (default: the "
                                                                "larger input)")
    p.add_argument("--format", choices=("png8", "png16", "exr"), default="png8", help="file format (default png8)")
    add_png_compression_argument(p)
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    transport_options.add_arguments(p, "transport (without --grid; the options of `matmorpher transport`)")
    p.set_defaults(func=run)


# ----------------------------------------------------------------------------- helpers shared with demo

#: The blend flags' choices and defaults, written here: building the parser must not import
#: the engine (every command, ``--help`` included, would pay for NumPy and Numba). A test checks
#: them against ``MorphSettings``, ``morph.frame.COLOR_SPACES`` and ``morph.resample.FILTERS``.
COLOR_SPACE_CHOICES = ("ycbcr", "rgb")
FILTER_CHOICES = ("bilinear", "catmull_rom", "bicubic", "bicubic_sharp", "lanczos3")
TRANSITION_CHOICES = ("height", "uniform")
BLEND_DEFAULTS = {"color_space": "ycbcr", "filter": "bicubic_sharp", "transition": "height"}


def add_blend_arguments(p) -> None:
    """Add ``--color-space``, ``--filter`` and ``--transition`` to the parser ``p`` (``morph``, ``batch``, ``demo``)."""
    cs, filt, tr = BLEND_DEFAULTS["color_space"], BLEND_DEFAULTS["filter"], BLEND_DEFAULTS["transition"]
    p.add_argument("--transition", choices=TRANSITION_CHOICES, default=tr,
                   help=f"how the full mode changes A into B over the surface (default {tr}: each texel at its "
                        f"own time, B's raised structures emerging out of A, a front instead of a double image; "
                        f"uniform: the paper's blend, the same ratio everywhere)")
    p.add_argument("--color-space", choices=COLOR_SPACE_CHOICES, default=cs,
                   help=f"space of the histogram-aware albedo blend (default {cs}: luma histogram-"
                        f"blended, chroma mixed, no invented colours; rgb: each channel on its own)")
    p.add_argument("--filter", choices=FILTER_CHOICES, default=filt,
                   help=f"reconstruction filter of the fetches of A and B between texels (default {filt}: "
                        f"sharp, clamped to the range of the texels it reads; bilinear: what the live Blender "
                        f"material does, softer in-between frames)")


#: ``io.images.PNG_COMPRESSION``, written here for the same reason (a test checks they agree).
PNG_COMPRESSION_DEFAULT = 1


def add_png_compression_argument(p) -> None:
    """Add ``--png-compression`` to the parser ``p`` (``morph``, ``batch`` and ``demo``)."""
    p.add_argument("--png-compression", type=int, choices=range(10), default=PNG_COMPRESSION_DEFAULT,
                   metavar="0-9",
                   help=f"zlib level of PNG files: 0 fastest and largest, 9 smallest and slowest (default "
                        f"{PNG_COMPRESSION_DEFAULT}: 30%% less encoding time than 3 for files 6%% larger; the "
                        f"pixels are the same at every level)")


class ProgressBar:
    """One monotone text progress bar on stderr for a whole command.

    The percentage never goes back: stages report their own fractions (a bake starts
    frame 4 while frame 3 is written), the bar shows the furthest point reached and
    the latest message. Drawn only on a terminal unless ``enabled`` forces it (a log
    file gets no carriage returns).
    """

    def __init__(self, stream=None, width: int = 30, enabled: bool | None = None):
        self.stream = stream or sys.stderr
        self.width = width
        if enabled is None:
            enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.enabled = enabled
        self.fraction = 0.0
        self._last = ""
        self._drawn = False

    def __call__(self, fraction: float, message: str) -> bool:
        self.fraction = max(self.fraction, min(1.0, float(fraction)))
        if not self.enabled:
            return True
        done = int(round(self.width * self.fraction))
        line = f"[{'#' * done}{'.' * (self.width - done)}] {100 * self.fraction:3.0f}% {message}"
        if line != self._last:
            pad = max(0, len(self._last) - len(line))
            self.stream.write("\r" + line + " " * pad)
            self.stream.flush()
            self._last = line
            self._drawn = True
        return True

    def close(self) -> None:
        """End the bar's line (if one was drawn)."""
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False


@contextlib.contextmanager
def progress_bar(enabled: bool = True):
    """A :class:`ProgressBar` whose line is not broken by warnings: they are shown after it closes.

    The engine's notices (:mod:`...notices`) are collected for the command; Python warnings
    from code that does not use them yet are caught too (the command line runs one job
    per process, on the main thread).

    Parameters
    ----------
    enabled : bool
        Draw the bar (on a terminal only); False: no bar, the warnings still collected.

    Yields
    ------
    ProgressBar
        A :data:`...progress.Progress` callback.
    """
    bar = ProgressBar(enabled=None if enabled else False)
    collected = notices.Collector()
    caught: list = []
    try:
        with warnings.catch_warnings(record=True) as caught, notices.collect(collected):
            warnings.simplefilter("always")
            yield bar
    finally:
        bar.close()
        seen = set()
        from .. import show_warning

        for text in collected.messages:
            seen.add((text, UserWarning))
            show_warning(text)
        for w in caught:
            key = (str(w.message), w.category)
            if key not in seen:
                seen.add(key)
                warnings.showwarning(w.message, w.category, w.filename, w.lineno)


def load_grid(path) -> np.ndarray:
    """The ``target`` array of a GRID.npz, checked.

    Parameters
    ----------
    path : str or PathLike
        The ``--grid`` file.

    Returns
    -------
    (N, N, 2) float64 ndarray
        Finite, roughly in [0, 1], fold-free for every α.

    Raises
    ------
    MatMorpherError
        A missing or unreadable file, no ``target`` array, a malformed or folding grid (``--grid``).
    """
    import numpy as np

    from ...transport.grid_geometry import path_folds
    from ...transport.grid_geometry import validate_grid

    path = Path(path)
    if not path.is_file():
        raise MatMorpherError(f"--grid {path}: file not found; create it with `matmorpher transport A B --out {path}`")
    try:
        with np.load(path, allow_pickle=False) as z:
            if "target" not in z.files:
                raise MatMorpherError(f"--grid {path}: no 'target' array in the file (it has: "
                                      f"{', '.join(z.files) or 'nothing'}); create it with `matmorpher transport`")
            target = np.array(z["target"])
    except MatMorpherError:
        raise
    except Exception as exc:  # zip errors, pickled objects, truncated files
        raise MatMorpherError(f"--grid {path}: not a readable .npz file ({exc}); create it with "
                              "`matmorpher transport`") from exc
    target = validate_grid(target, name=f"--grid {path}")
    folds, fold_alpha = path_folds(target)
    if folds:
        raise MatMorpherError(
            f"--grid {path}: the grid folds over from α = {fold_alpha:.2f} on ({folds} triangles turn over), so "
            f"those frames have no inverse; recompute it with `matmorpher transport A B --out {path}` (its "
            "default energy keeps every α fold-free)")
    return target


def compute_grid(a, b, progress=None, settings=None, channels=transport_options.DEFAULT_CHANNELS):
    """Contours and transport between two materials; the solve's warnings become notices.

    Parameters
    ----------
    a, b : Material
        On one working grid.
    progress : Progress, optional
    settings : TransportSettings, optional
        Default: the solver's defaults.
    channels : str or tuple of str
        The contour channels (``"auto"`` or a list).

    Returns
    -------
    (TransportResult, TransportSettings)
    """
    from ...transport import TransportSettings, transport_between

    settings = settings if settings is not None else TransportSettings()
    result = transport_between(a, b, settings, channels=channels, progress=progress)
    for w in getattr(result, "warnings", []) or []:
        notices.warn(str(w), stacklevel=2)
    return result, settings


def load_alpha_map(path, shape) -> np.ndarray:
    """A greyscale α map from an image file.

    A colour image gives the mean of its red, green and blue (with a warning), values outside
    [0, 1] are clamped and another size is resampled, each with a warning.

    Parameters
    ----------
    path : str or PathLike
        The ``--alpha-map`` image.
    shape : (int, int)
        (H, W) of the working grid.

    Returns
    -------
    (H, W) float32 ndarray
        α in [0, 1].

    Raises
    ------
    MatMorpherError
        A missing file, or NaN / infinite values.
    """
    import numpy as np

    from ...io.images import read_image

    path = Path(path)
    if not path.is_file():
        raise MatMorpherError(f"--alpha-map {path}: file not found; give a greyscale image of α")
    img, _info = read_image(path)
    img = np.asarray(img, np.float32)
    if img.ndim == 3:
        if img.shape[2] >= 3:
            rgb = img[..., :3]
            if float(np.ptp(rgb, axis=2).max()) > 1.0 / 255.0:  # really coloured, not grey stored as RGB
                notices.warn(f"--alpha-map {path}: a colour image; α is the mean of its red, green and blue "
                             "channels (save it as a greyscale image to choose α exactly)", stacklevel=2)
            img = rgb.mean(axis=2)
        else:
            img = img[..., 0]  # grey, or grey + alpha: the grey channel
    if not np.all(np.isfinite(img)):
        raise MatMorpherError(f"--alpha-map {path}: contains NaN or infinite values; re-export the map")
    if img.min() < 0.0 or img.max() > 1.0:
        notices.warn(f"--alpha-map {path}: values range over [{img.min():.3g}, {img.max():.3g}], "
                     "outside [0, 1]; clamped", stacklevel=2)
        img = np.clip(img, 0.0, 1.0)
    if img.shape != tuple(shape):
        from ...io.materials import resample_image

        notices.warn(f"--alpha-map {path}: {img.shape[1]}x{img.shape[0]} differs from the working grid "
                     f"{shape[1]}x{shape[0]}; resampled", stacklevel=2)
        img = np.clip(resample_image(img, tuple(shape)), 0.0, 1.0)
    return img.astype(np.float32)


def describe(result) -> str:
    """Where a bake put its files, for the terminal.

    Parameters
    ----------
    result : BakeResult

    Returns
    -------
    str
        One line (two with the contact sheet).
    """
    frames = [k for k in result.files]
    first = result.files[frames[0]]
    if frames == [None]:
        names = ", ".join(p.name for p in first.values())
        text = f"wrote {names} to {result.out_dir}"
    else:
        last = result.files[frames[-1]]
        text = (f"wrote {len(frames)} frames x 5 maps to {result.out_dir} "
                f"({first['albedo'].name} ... {last['height'].name})")
    if result.contact_sheet is not None:
        text += f"\npreview: {result.contact_sheet}"
    return text


# ----------------------------------------------------------------------------- command

def check_options(args) -> dict:
    """The morph options of ``args`` checked before any work (``morph`` and ``batch``).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    dict
        ``target`` (the ``--grid`` loaded, or None), ``transport`` (TransportSettings, or None
        with a grid) and ``channels`` (None with a grid).

    Raises
    ------
    MatMorpherError
        A bad α, frame count, resolution or α map, a bad grid, a grid given with transport
        options, bad transport options.
    """
    import numpy as np

    from ...io.materials import MIN_RESOLUTION

    if args.alpha is not None and not np.isfinite(args.alpha):
        raise MatMorpherError(f"--alpha {args.alpha}: not a number; use a value in [0, 1]")
    if args.frames is not None and args.frames < 1:
        raise MatMorpherError(f"--frames {args.frames}: use 1 or more frames")
    if args.resolution is not None and args.resolution < MIN_RESOLUTION:  # before loading (batch: before every pair)
        raise MatMorpherError(f"--resolution {args.resolution} is too small; use {MIN_RESOLUTION} pixels or more")
    if args.alpha_map and not Path(args.alpha_map).is_file():
        raise MatMorpherError(f"--alpha-map {args.alpha_map}: file not found; give a greyscale image of α")
    grid = getattr(args, "grid", None)
    target = load_grid(grid) if grid else None
    if target is not None and (transport_options.given(args) or args.channels != transport_options.DEFAULT_CHANNELS):
        raise MatMorpherError("--grid and the transport options (--lambda, --channels, ...) exclude each other: the "
                              "grid is already solved; drop --grid to solve with the options, or drop the options")
    return {"target": target,
            "transport": transport_options.settings_from_args(args) if target is None else None,
            "channels": transport_options.channels_from_args(args) if target is None else None}


def morph_pair(path_a, path_b, out_dir, args, plan: dict, progress):
    """Load A and B, solve the transport unless ``plan`` has a grid, and bake into ``out_dir``.

    Parameters
    ----------
    path_a, path_b : path
        The material folders.
    out_dir : path
        The ``--out`` folder.
    args : argparse.Namespace
        The parsed arguments (α, frames or α map; mode, blend, format, resolution).
    plan : dict
        What :func:`check_options` returned.
    progress : Progress
        Goes from 0 to 1 over loading, solving and baking.

    Returns
    -------
    (BakeResult, TransportResult or None, TransportSettings or None)
        The bake, and the solve when one was made.

    Raises
    ------
    MatMorpherError
        From loading, solving or baking.
    Cancelled
        When ``progress`` returns False.
    """
    import numpy as np

    from ...bake.sequence import bake, frame_alphas
    from ...io.materials import load_pair
    from ...morph.frame import MorphSettings

    # Even `--mode linear` computes the grid: the contact sheet shows the `full` morph beside it.
    target = plan["target"]
    solve = target is None
    load_end = 0.05
    solve_end = 0.35 if solve else load_end
    progress(0.0, "loading A and B")
    a, b = load_pair(path_a, path_b, resolution=args.resolution)
    if args.alpha_map:
        alpha = load_alpha_map(args.alpha_map, a.shape)
    elif args.frames is not None:
        alpha = frame_alphas(args.frames)
    else:
        alpha = float(args.alpha)
        if not 0.0 <= alpha <= 1.0:
            notices.warn(f"--alpha {alpha:g} is outside [0, 1]; clamped", stacklevel=1)
            alpha = min(max(alpha, 0.0), 1.0)
    solve_result = settings_used = None
    if solve:
        solve_result, settings_used = compute_grid(
            a, b, progress=sub_range(progress, load_end, solve_end, "transport"),
            settings=plan["transport"], channels=plan["channels"])
        target = np.asarray(solve_result.target, np.float64)
    settings = MorphSettings(mode=args.mode, color_space=args.color_space, filter=args.filter,
                             transition=args.transition)
    result = bake(a, b, target, alpha, out_dir, settings=settings, fmt=args.format,
                  compression=getattr(args, "png_compression", None), progress=sub_range(progress, solve_end, 1.0))
    return result, solve_result, settings_used


def run(args) -> int:
    """Run ``matmorpher morph`` with the parsed ``args``; returns the exit status."""
    t0 = time.perf_counter()
    for name, path in (("A", args.a), ("B", args.b)):
        if not Path(path).exists():
            raise MatMorpherError(f"material {name} {path}: not found; give a folder of maps (albedo, normal, ...)")
    check_output_folder(args.out)
    from ...bake.sequence import check_not_a_source

    check_not_a_source(args.out, (("A", args.a), ("B", args.b)))  # before the transport, not only in the bake
    plan = check_options(args)
    # One bar for the whole command: loading, then the transport (when no --grid), then the bake.
    with progress_bar() as bar:
        result, _, _ = morph_pair(args.a, args.b, args.out, args, plan, bar)
    print(describe(result))
    print(f"done in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0
