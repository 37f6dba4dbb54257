# SPDX-License-Identifier: GPL-3.0-or-later
"""Reading and writing image files through OpenImageIO. Uses no bpy.

OpenImageIO is bundled with Blender (module ``OpenImageIO``) and available outside
it as the ``openimageio`` wheel, so the same code reads PNG 8/16, JPEG, TIFF, TGA
and EXR everywhere, keeping 16-bit and float precision (docs/design/formulas.md, conventions).

Writes are atomic: pixels go to a temporary name in the destination folder, which
is renamed over the final name only once the file is complete, so an interrupted
write never leaves a file that looks finished.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import notices
from ..atomic import atomic_output
from ..errors import MatMorpherError

SUPPORTED_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".tga", ".exr")
SAVE_FORMATS = {"png8": ".png", "png16": ".png", "exr": ".exr"}


def _oiio():
    """The OpenImageIO module, imported on first use.

    Raises
    ------
    KeyboardInterrupt
        A Ctrl-C that landed while the module initialised: its pybind11 initialiser reports any
        exception as ``ImportError("initialization failed")`` caused by it, which is not a missing
        library.
    MatMorpherError
        OpenImageIO is not installed, or is installed but cannot be loaded.
    """
    try:
        import OpenImageIO as oiio  # Blender bundles it; outside Blender: pip install openimageio
    except ImportError as exc:
        if isinstance(exc.__cause__, KeyboardInterrupt) or isinstance(exc.__context__, KeyboardInterrupt):
            raise KeyboardInterrupt from exc
        import importlib.util

        if importlib.util.find_spec("OpenImageIO") is not None:
            raise MatMorpherError(f"OpenImageIO is installed but does not load ({exc}); reinstall it "
                                  "(in Blender: reinstall Blender; outside: `pip install --force-reinstall "
                                  "openimageio`)") from exc
        raise MatMorpherError(
            "OpenImageIO is missing: a Blender download carries it (reinstall Blender from blender.org); "
            "outside Blender run `pip install openimageio`") from exc
    return oiio


def library_message(text: str, default: str = "") -> str:
    """One line of an image library's error text (libpng gives several lines, repeated and wrapped).

    Keeps the distinct lines, drops the generic ones ("PNG library error"), and joins what is
    left with "; ", at most 160 characters.

    Parameters
    ----------
    text : str
        The library's message, any number of lines.
    default : str
        What to say when nothing specific is left.

    Returns
    -------
    str
        One line.
    """
    seen: list[str] = []
    for line in str(text or "").splitlines():
        line = " ".join(line.split())
        generic = line.lower().rstrip(".") in ("png library error", "error", "")
        if not generic and not any(line in s for s in seen):
            seen = [s for s in seen if s not in line] + [line]
    out = "; ".join(seen) or default
    return out if len(out) <= 160 else out[:157] + "..."


_QUIET_NATIVE = False
_STDERR_LOCK = threading.Lock()


def quiet_native_errors(on: bool = True) -> None:
    """Keep libraries' own prints to the process's stderr (libpng writes ``libpng error: ...``
    straight to file descriptor 2) out of the terminal while reading images; their text is in
    the :class:`MatMorpherError` already. For the command line, which owns its process: it
    swaps file descriptor 2 for the length of each read.

    Parameters
    ----------
    on : bool
        False restores the default (libraries print to stderr; Blender keeps its console).
    """
    global _QUIET_NATIVE
    _QUIET_NATIVE = bool(on)


@contextlib.contextmanager
def _native_stderr_quiet():
    if not _QUIET_NATIVE:
        yield
        return
    with _STDERR_LOCK:
        sys.stderr.flush()
        saved = os.dup(2)
        with open(os.devnull, "wb") as sink:
            os.dup2(sink.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)


@dataclass
class ImageFileInfo:
    """What a file holds, before any conversion."""

    path: str
    width: int
    height: int
    channels: int
    bit_depth: str
    """"uint8", "uint16", "half", "float", ... as OpenImageIO names the storage format."""
    is_float: bool
    nonfinite_replaced: int = 0


def read_image(path: str | os.PathLike) -> tuple[np.ndarray, ImageFileInfo]:
    """Read an image as float32 ``(H, W, C)``, row 0 at the top.

    Integer formats are scaled to [0, 1] (8-bit by 255, 16-bit by 65535, at full
    precision); float formats are returned as stored. NaN and Inf are replaced by 0
    (finite values kept) with a warning naming the file.

    Parameters
    ----------
    path : str or PathLike

    Returns
    -------
    pixels : (H, W, C) float32 ndarray
    info : ImageFileInfo
        Size, channels, storage format of the file and how many values were replaced.

    Raises
    ------
    MatMorpherError
        The file is missing, not an image OpenImageIO can read, or truncated.
    """
    oiio = _oiio()
    path = str(path)
    if not os.path.isfile(path):
        raise MatMorpherError(f"{path}: file not found; check the path")
    with _native_stderr_quiet():
        inp = oiio.ImageInput.open(path)
        if inp is None:
            raise MatMorpherError(
                f"{path}: not a readable image ({library_message(oiio.geterror(), 'unknown format')}); "
                f"re-export it as PNG, JPEG, TIFF, TGA or EXR")
        try:
            spec = inp.spec()
            pixels = inp.read_image(0, 0, 0, spec.nchannels, oiio.FLOAT)
            error = inp.geterror() if hasattr(inp, "geterror") else ""
        finally:
            inp.close()
    if pixels is None or (error and "error" in error.lower()) or (isinstance(pixels, np.ndarray) and pixels.size == 0):
        raise MatMorpherError(
            f"{path}: the image data could not be read, the file is truncated or corrupt "
            f"({library_message(error or oiio.geterror(), 'no detail')}); re-export the file")
    pixels = np.asarray(pixels, dtype=np.float32)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    fmt = str(spec.format)
    info = ImageFileInfo(path=path, width=spec.width, height=spec.height, channels=spec.nchannels,
                         bit_depth=fmt, is_float=fmt in ("half", "float", "double"))
    bad = ~np.isfinite(pixels)
    if bad.any():
        info.nonfinite_replaced = int(bad.sum())
        notices.warn(f"{path}: {info.nonfinite_replaced} NaN/Inf values replaced with 0", stacklevel=2)
        pixels = np.where(bad, np.float32(0.0), pixels)
    return pixels, info


#: zlib level of the PNG files written (0 = stored, 9 = smallest): a fast level, for files a few
#: percent larger than zlib's default (``tests/benchmarks/bench_bake_sequence.py --levels 1,3,6``
#: compares levels). The pixels are the same at every level.
PNG_COMPRESSION = 1


def check_png_compression(level) -> int:
    """A PNG zlib level checked: an int in 0..9.

    Parameters
    ----------
    level : int or None
        None gives :data:`PNG_COMPRESSION`.

    Returns
    -------
    int

    Raises
    ------
    MatMorpherError
        Not a whole number in 0..9 (named as the interface's PNG compression setting).
    """
    if level is None:
        return PNG_COMPRESSION
    if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or not 0 <= int(level) <= 9:
        raise MatMorpherError(f"{{setting}} {level!r}: use a zlib level from 0 (fastest, largest) to 9 "
                              f"(smallest, slowest); default {PNG_COMPRESSION}", setting="png_compression")
    return int(level)


def quantize(pixels: np.ndarray, fmt: str) -> np.ndarray:
    """Float pixels as the file stores them: uint8 (png8), uint16 (png16) or float16 (exr).

    PNG values are clipped to [0, 1], scaled and rounded half to even; EXR keeps the values.

    Parameters
    ----------
    pixels : (H, W) or (H, W, C) ndarray
    fmt : {"png8", "png16", "exr"}

    Returns
    -------
    (H, W, C) ndarray
        C = 1 for a 2-D input.
    """
    arr = np.asarray(pixels, dtype=np.float32)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if fmt == "png8":
        return np.round(np.clip(arr, 0.0, 1.0) * 255.0).astype(np.uint8)
    if fmt == "png16":
        return np.round(np.clip(arr, 0.0, 1.0) * 65535.0).astype(np.uint16)
    return arr.astype(np.float16)


def write_image(path: str | os.PathLike, pixels: np.ndarray, fmt: str = "png8", *,
                compression: int | None = None) -> Path:
    """Write float pixels atomically (a temporary name, then rename).

    Parameters
    ----------
    path : str or PathLike
    pixels : (H, W) or (H, W, C) ndarray
    fmt : {"png8", "png16", "exr"}
        PNG: values clipped to [0, 1] and quantised (:func:`quantize`); EXR: half float, values as given.
    compression : int, optional
        PNG zlib level 0..9 (default :data:`PNG_COMPRESSION`); EXR files are always ZIP-compressed.

    Returns
    -------
    Path
        The final path.

    Raises
    ------
    MatMorpherError
        An unknown format, or a file that cannot be written (the message names it).
    """
    if fmt not in SAVE_FORMATS:
        raise MatMorpherError(f"format {fmt!r} is not supported; use one of {', '.join(SAVE_FORMATS)}")
    return write_stored(path, quantize(pixels, fmt), fmt, compression=compression)


def write_stored(path: str | os.PathLike, data: np.ndarray, fmt: str = "png8", *,
                 compression: int | None = None) -> Path:
    """Write pixels already in the file's storage type (:func:`quantize`) atomically.

    Splitting the quantisation from the encoding lets a caller quantise a whole frame at
    once, drop its float maps, and encode the small arrays on other threads.

    Parameters
    ----------
    path : str or PathLike
    data : (H, W, C) uint8 (png8), uint16 (png16) or float16 (exr) ndarray
    fmt : {"png8", "png16", "exr"}
    compression : int, optional
        PNG zlib level 0..9 (default :data:`PNG_COMPRESSION`).

    Returns
    -------
    Path
        The final path.

    Raises
    ------
    MatMorpherError
        An unknown format, a storage type that is not the format's, or a file that cannot be written.
    """
    oiio = _oiio()
    if fmt not in SAVE_FORMATS:
        raise MatMorpherError(f"format {fmt!r} is not supported; use one of {', '.join(SAVE_FORMATS)}")
    level = check_png_compression(compression)
    path = Path(path)
    want = {"png8": np.uint8, "png16": np.uint16, "exr": np.float16}[fmt]
    if data.dtype != want or data.ndim != 3:
        raise MatMorpherError(f"{path}: {fmt} stores (H, W, C) {np.dtype(want).name} pixels, "
                              f"not {data.ndim}-D {data.dtype}; quantize them first")
    type_desc = {"png8": oiio.UINT8, "png16": oiio.UINT16, "exr": oiio.HALF}[fmt]
    h, w, c = data.shape
    with atomic_output(path) as tmp:
        spec = oiio.ImageSpec(w, h, c, type_desc)
        if fmt == "exr":
            spec.attribute("compression", "zip")
        else:
            spec.attribute("png:compressionLevel", level)
        # The temporary name ends with the real extension so OpenImageIO picks the right writer.
        out = oiio.ImageOutput.create(str(tmp))
        if out is None or not out.open(str(tmp), spec):
            raise MatMorpherError(f"{path}: cannot write ({oiio.geterror().strip()}); check the folder is writable")
        ok = out.write_image(np.ascontiguousarray(data))
        out.close()
        if not ok:
            raise MatMorpherError(f"{path}: writing failed ({out.geterror().strip()}); check free disk space")
    return path
