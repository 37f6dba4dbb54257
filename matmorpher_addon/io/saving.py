# SPDX-License-Identifier: GPL-3.0-or-later
"""Saving engine maps to files: encoding (normals as (n + 1)/2, albedo linear in EXR), quantising, writing atomically. Uses no bpy."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import MatMorpherError
from ..material import MAP_NAMES, Material
from .images import SAVE_FORMATS, quantize, write_stored
from .materials import srgb_to_linear

__all__ = ["encode_map", "save_map", "save_material", "stored_map"]


def encode_map(array: np.ndarray, map_name: str | None, fmt: str) -> np.ndarray:
    """Engine values to stored values.

    Parameters
    ----------
    array : ndarray
        An engine map.
    map_name : str or None
        Which map: normals are stored as (n + 1) / 2, albedo as linear values in EXR
        files (sRGB-encoded otherwise), other maps (and None) as they are.
    fmt : str
        The file format (``"png8"``, ``"png16"``, ``"exr"``).

    Returns
    -------
    float32 ndarray
        The values to write.
    """
    if map_name == "normal":
        return (np.asarray(array, np.float32) * 0.5 + 0.5).astype(np.float32)
    if map_name == "albedo" and fmt == "exr":
        return srgb_to_linear(np.clip(array, 0, 1))
    return np.asarray(array, np.float32)


def _map_name_of(path: Path) -> str | None:
    stem = path.stem.lower()
    for name in MAP_NAMES:
        if stem == name or stem.startswith(name + "_"):
            return name
    return None


def stored_map(array: np.ndarray, map_name: str | None, fmt: str, *, rows: int = 64) -> np.ndarray:
    """An engine map as the file stores it: :func:`encode_map`, then ``io.images.quantize``.

    Both are per texel, so they run on bands of ``rows`` rows into the one output array:
    the float temporaries of a 4K map (clip, scale, round: 200 MB each for a colour map)
    shrink to a band's.

    Parameters
    ----------
    array : ndarray
        The engine map, (H, W) or (H, W, C).
    map_name : str or None
        As for :func:`encode_map`.
    fmt : {"png8", "png16", "exr"}
    rows : int
        Band height.

    Returns
    -------
    (H, W, C) ndarray
        uint8 (png8), uint16 (png16) or float16 (exr), the same values as quantising the whole map.
    """
    arr = np.asarray(array)
    out = None
    for r0 in range(0, arr.shape[0], rows):
        band = quantize(encode_map(arr[r0:r0 + rows], map_name, fmt), fmt)
        if out is None:
            out = np.empty((arr.shape[0],) + band.shape[1:], band.dtype)
        out[r0:r0 + band.shape[0]] = band
    return out


def save_map(path: str | os.PathLike, array: np.ndarray, fmt: str = "png8", *, map_name: str | None = None,
             compression: int | None = None) -> Path:
    """Save one engine map atomically (temporary name, then rename).

    Parameters
    ----------
    path : str or PathLike
        The file to write.
    array : ndarray
        The engine map.
    fmt : {"png8", "png16", "exr"}
    map_name : str, optional
        Selects the encoding (:func:`encode_map`); default: taken from the file name,
        e.g. ``normal_0003.png``.
    compression : int, optional
        PNG zlib level (``io.images.PNG_COMPRESSION`` by default).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    MatMorpherError
        The file cannot be written (the message names it).
    """
    path = Path(path)
    name = map_name or _map_name_of(path)
    return write_stored(path, stored_map(array, name, fmt), fmt, compression=compression)


def save_material(folder: str | os.PathLike, m: Material, fmt: str = "png8", suffix: str = "") -> dict[str, Path]:
    """Save the five maps of ``m`` as ``folder/<map><suffix>.<ext>``.

    Parameters
    ----------
    folder : str or PathLike
    m : Material
    fmt : {"png8", "png16", "exr"}
    suffix : str
        Appended to each map's name (``"_0003"`` for a sequence frame).

    Returns
    -------
    dict
        Map name -> the file written.

    Raises
    ------
    MatMorpherError
        Unknown format, or a file that cannot be written.
    """
    if fmt not in SAVE_FORMATS:
        raise MatMorpherError(f"format {fmt!r} is not supported; use one of {', '.join(SAVE_FORMATS)}")
    ext = SAVE_FORMATS[fmt]
    return {n: save_map(Path(folder) / f"{n}{suffix}{ext}", m.map(n), fmt, map_name=n) for n in MAP_NAMES}
