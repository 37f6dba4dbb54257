# SPDX-License-Identifier: GPL-3.0-or-later
"""Which file of a material folder is which map: file names classified by their tokens. Uses no bpy.

Maps are found by name, any case, any supported extension: plain names such as
``albedo``/``normal``/``roughness``, ambientCG ``*_Color``/``*_NormalGL``/``*_NormalDX``/
``*_Roughness``/``*_Metalness``/``*_Displacement``, Poly Haven ``*_diff_*``/``*_nor_gl_*``/
``*_nor_dx_*``/``*_rough_*``/``*_metal_*``/``*_disp_*``. Only names are read, never the files.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from ..errors import MatMorpherError
from .images import SUPPORTED_EXTENSIONS

__all__ = ["MAP_TOKENS", "classify_map_file", "find_maps"]

# Token (lower case, whole word of the file stem) -> map it names. "gloss" is a
# roughness map stored inverted.
MAP_TOKENS: dict[str, str] = {
    **dict.fromkeys(("albedo", "basecolor", "base_color", "color", "colour", "diffuse", "diff", "col"), "albedo"),
    **dict.fromkeys(("normal", "normals", "nor", "nrm", "norm", "normalgl", "normaldx"), "normal"),
    **dict.fromkeys(("roughness", "rough", "rgh"), "roughness"),
    **dict.fromkeys(("gloss", "glossiness"), "gloss"),
    **dict.fromkeys(("metallic", "metalness", "metal", "mtl"), "metallic"),
    **dict.fromkeys(("height", "displacement", "disp", "bump", "heightmap"), "height"),
}
# Two-word names (Poly Haven "nor_gl", "base_color") joined before lookup.
_JOINED = {("base", "color"): "basecolor", ("nor", "gl"): "normalgl", ("nor", "dx"): "normaldx",
           ("normal", "gl"): "normalgl", ("normal", "dx"): "normaldx",
           ("normal", "opengl"): "normalgl", ("normal", "directx"): "normaldx"}
# Preferred file when several carry the same map: better precision first.
_EXT_RANK = {".exr": 0, ".tif": 1, ".tiff": 1, ".png": 2, ".tga": 3, ".jpg": 4, ".jpeg": 4}


def _tokens(stem: str) -> list[str]:
    # Split camelCase too ("NormalGL" stays one token when all caps follow).
    words = [w for w in re.split(r"[^0-9A-Za-z]+", stem) if w]
    tokens = [w.lower() for w in words]
    joined: list[str] = []
    i = 0
    while i < len(tokens):
        if i + 1 < len(tokens) and (tokens[i], tokens[i + 1]) in _JOINED:
            joined.append(_JOINED[(tokens[i], tokens[i + 1])])
            i += 2
        else:
            joined.append(tokens[i])
            i += 1
    return joined


def classify_map_file(path: str | os.PathLike) -> tuple[str | None, str | None]:
    """(map kind or None, normal convention hint or None) for one file name.

    The last recognised token wins, because material sets name the asset first and
    the map last ("metal_plate_diff_1k" is an albedo).

    Parameters
    ----------
    path : str or PathLike
        A file name (only the name is read, not the file).

    Returns
    -------
    (str or None, str or None)
        The map kind (``"albedo"``, ``"normal"``, ``"roughness"``, ``"metallic"``, ``"height"``,
        ``"gloss"``) or None, and ``"opengl"``/``"directx"`` when the name says so (``_gl``, ``_dx``).
    """
    p = Path(path)
    if p.suffix.lower() not in SUPPORTED_EXTENSIONS:
        return None, None
    kind, hint = None, None
    for tok in _tokens(p.stem):
        if tok in MAP_TOKENS:
            kind = MAP_TOKENS[tok]
            hint = {"normalgl": "opengl", "normaldx": "directx"}.get(tok)
    return kind, hint


def find_maps(folder: str | os.PathLike) -> dict[str, tuple[Path, str | None]]:
    """Map kind -> (file, convention hint) for the recognisable files of ``folder``.

    Parameters
    ----------
    folder : str or PathLike
        A material folder.

    Returns
    -------
    dict
        ``{kind: (path, hint)}`` with one file per kind: OpenGL normals before DirectX ones, then
        the better file format; a gloss map only when there is no roughness map.

    Raises
    ------
    MatMorpherError
        The folder does not exist, is not a folder, or holds no recognisable map.
    """
    folder = Path(folder)
    if not folder.exists():
        raise MatMorpherError(f"{folder}: material folder not found; check the path")
    if not folder.is_dir():
        raise MatMorpherError(f"{folder}: not a folder; give a folder of maps or explicit map paths")
    found: dict[str, list[tuple[tuple, Path, str | None]]] = {}
    for f in sorted(folder.iterdir()):
        if not f.is_file() or f.name.startswith("."):
            continue
        kind, hint = classify_map_file(f)
        if kind is None:
            continue
        # OpenGL normals before DirectX ones, then better file formats.
        rank = ({"opengl": 0, None: 1, "directx": 2}[hint], _EXT_RANK.get(f.suffix.lower(), 9), f.name)
        found.setdefault(kind, []).append((rank, f, hint))
    maps = {k: (min(v)[1], min(v)[2]) for k, v in found.items()}
    if "roughness" in maps:
        maps.pop("gloss", None)
    if not maps:
        files = sorted(f.name for f in folder.iterdir() if f.is_file())
        names = ", ".join(files[:6]) + (f" and {len(files) - 6} more" if len(files) > 6 else "") if files else "no files"
        raise MatMorpherError(
            f"{folder}: no recognisable map (found: {names}); name files e.g. albedo.png, normal.png, "
            f"roughness.png, metallic.png, height.png (ambientCG's *_Color, *_NormalGL, ... and Poly Haven's "
            f"*_diff_*, *_nor_gl_*, ... names work as they are)")
    return maps
