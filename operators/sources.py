# SPDX-License-Identifier: GPL-3.0-or-later
"""Sources A/B as the engine sees them, and the transport grid kept in the .blend.

- :func:`source_specs` (main thread) turns the sidebar's sources into what the
  engine loads: a folder path, or an engine :class:`Material` read from a Blender
  material (pixels need bpy, so that happens here, not on the worker thread).
- :func:`load_sources` (any thread) brings both onto one working grid with
  ``io.materials.load_pair``; the last pair is cached, keyed by what it was made
  from, so Compute, Preview and Contours do not reload the files.
- :func:`store_transport` / :func:`stored_transport` keep the grid in the scene's
  ID properties (float32 array), so it is saved with the .blend and a reopened
  file bakes and previews without solving again.
"""

from __future__ import annotations

import hashlib
import os
import threading
from dataclasses import dataclass
from pathlib import Path

import bpy
import numpy as np

from ..matmorpher_addon.errors import MatMorpherError

TRANSPORT_KEY = "matmorpher_transport"

_cache_lock = threading.Lock()
_pair_cache: dict = {}


@dataclass
class SourceSpec:
    """One side, ready for the engine: ``source`` is a folder path or an engine Material."""

    side: str
    source: object
    key: tuple
    label: str


def _folder_key(path: Path) -> tuple:
    files = []
    for p in sorted(path.iterdir()):
        if p.is_file():
            st = p.stat()
            files.append((p.name, st.st_size, st.st_mtime_ns))
    return ("folder", str(path), tuple(files))


def _material_key(m) -> tuple:
    h = hashlib.blake2b(digest_size=16)
    for name in ("albedo", "normal", "roughness", "metallic", "height"):
        h.update(np.ascontiguousarray(m.map(name)).tobytes())
    return ("material", m.info.name, h.hexdigest())


def source_spec(settings, side: str) -> SourceSpec:
    """The engine-side source of one side (main thread: it reads Blender data).

    Parameters
    ----------
    settings : MatMorpherSettings
        ``Scene.matmorpher``.
    side : {"a", "b"}

    Returns
    -------
    SourceSpec
        A folder path, or the material read from a Blender material, with its cache key.

    Raises
    ------
    MatMorpherError
        No folder or material set, a missing folder, a material that cannot be read.
    """
    kind = getattr(settings, f"source_{side}_type")
    label = side.upper()
    if kind == 'FOLDER':
        raw = getattr(settings, f"source_{side}_dir")
        if not raw:
            raise MatMorpherError(f"Source {label}: no folder set; pick the folder with material {label}'s "
                                  "texture files (or choose a Blender material)")
        path = Path(bpy.path.abspath(raw)).expanduser()
        if not path.is_dir():
            raise MatMorpherError(f"Source {label}: folder '{path}' does not exist; pick the folder that holds "
                                  f"material {label}'s texture files (albedo, normal, roughness, height)")
        return SourceSpec(side, str(path), _folder_key(path), path.name)
    mat = getattr(settings, f"source_{side}_material")
    if mat is None:
        raise MatMorpherError(f"Source {label}: no material set; pick a material with a Principled BSDF "
                              "and image textures (or choose a folder)")
    from .material_source import read_material

    try:
        m = read_material(mat)
    except MatMorpherError as exc:
        raise MatMorpherError(f"Source {label}: {exc.message}", setting=exc.setting) from None
    return SourceSpec(side, m, _material_key(m), mat.name)


def source_specs(settings) -> tuple[SourceSpec, SourceSpec]:
    """:func:`source_spec` of A and B."""
    return source_spec(settings, "a"), source_spec(settings, "b")


def normal_convention(settings) -> str:
    """The engine's name of the sidebar's normal convention ("auto", "opengl", "directx")."""
    return settings.normal_convention.lower()


def load_sources(spec_a: SourceSpec, spec_b: SourceSpec, resolution: int, convention: str = "auto"):
    """A and B on one working grid; the last two pairs are cached by the sources' identity.

    Parameters
    ----------
    spec_a, spec_b : SourceSpec
    resolution : int
        Long side of the working grid, pixels.
    convention : {"auto", "opengl", "directx"}
        Normal convention of folder sources.

    Returns
    -------
    (Material, Material)

    Raises
    ------
    MatMorpherError
        As ``io.materials.load_pair``.
    """
    key = (spec_a.key, spec_b.key, int(resolution), convention)
    with _cache_lock:
        hit = _pair_cache.get(key)
    if hit is not None:
        return hit
    from ..matmorpher_addon.io.materials import load_pair

    kw = {"normal_convention": convention}
    pair = load_pair(spec_a.source, spec_b.source, resolution=int(resolution), **kw)
    with _cache_lock:
        if len(_pair_cache) >= 2:  # a 1K pair is ~100 MB: keep the last two (e.g. working and bake sizes)
            _pair_cache.pop(next(iter(_pair_cache)))
        _pair_cache[key] = pair
    return pair


def clear_cache() -> None:
    """Forget the cached pairs (on unregister)."""
    with _cache_lock:
        _pair_cache.clear()


def sources_signature(spec_a: SourceSpec, spec_b: SourceSpec) -> str:
    """Short text identifying the pair a grid was solved for (kept with the grid).

    Parameters
    ----------
    spec_a, spec_b : SourceSpec

    Returns
    -------
    str
        16 hex digits.
    """
    h = hashlib.blake2b(repr((spec_a.key, spec_b.key)).encode(), digest_size=8)
    return h.hexdigest()


# ---------------------------------------------------------------------------
# the transport grid in the .blend
# ---------------------------------------------------------------------------

def store_transport(scene, target: np.ndarray, *, direction: str, signature: str) -> None:
    """Save the (N, N, 2) grid ``target`` in ``scene`` (saved with the .blend), with its solve
    ``direction`` and the sources' ``signature``."""
    t = np.ascontiguousarray(target, np.float32)
    n = t.shape[0]
    assert t.shape == (n, n, 2), t.shape
    scene[TRANSPORT_KEY] = {
        "grid_size": n,
        "target": t.ravel(),
        "direction": direction,
        "sources": signature,
    }


def stored_transport(scene) -> np.ndarray | None:
    """The grid saved in ``scene``.

    Parameters
    ----------
    scene : bpy.types.Scene

    Returns
    -------
    (N, N, 2) float32 ndarray or None
        A copy, or None when there is none (or it is malformed).
    """
    data = scene.get(TRANSPORT_KEY)
    if data is None:
        return None
    n = int(data["grid_size"])
    t = np.asarray(data["target"], np.float32)
    if t.size != n * n * 2:
        return None
    return t.reshape(n, n, 2).copy()


def stored_signature(scene) -> str | None:
    """The :func:`sources_signature` stored with the grid of ``scene``, or None."""
    data = scene.get(TRANSPORT_KEY)
    return None if data is None else str(data.get("sources", ""))


def require_transport(scene) -> np.ndarray:
    """The grid saved in ``scene``, which must exist and be fold-free for every α.

    Parameters
    ----------
    scene : bpy.types.Scene

    Returns
    -------
    (N, N, 2) float32 ndarray

    Raises
    ------
    MatMorpherError
        No grid yet, or one that folds (saved by an older solver).
    """
    from ..matmorpher_addon.transport.grid_geometry import path_folds

    t = stored_transport(scene)
    if t is None:
        raise MatMorpherError("no transport grid yet: set sources A and B, then press Compute Transport "
                              "(MatMorpher > Transport)")
    folds, fold_alpha = path_folds(t)
    if folds:
        # a grid saved by an earlier version, whose solver kept only α = 1 fold-free
        raise MatMorpherError(f"the stored transport grid folds over from α = {fold_alpha:.2f} on ({folds} "
                              "triangles turn over): press Compute Transport in MatMorpher > Transport to recompute it")
    return t


def output_directory(raw: str) -> Path:
    """The Bake panel's folder as a path that is (or can be made) a writable folder.

    Parameters
    ----------
    raw : str
        The folder as typed (may be blend-relative, ``//...``).

    Returns
    -------
    Path

    Raises
    ------
    MatMorpherError
        No folder, a blend-relative folder of an unsaved file, a file of that name, or no write
        permission.
    """
    if not raw:
        raise MatMorpherError("Bake: no folder set; pick the folder the maps are written to")
    if raw.startswith("//") and not bpy.data.filepath:
        raise MatMorpherError(f"Bake: folder '{raw}' is relative to the .blend file, which is not saved yet; "
                              "save the file first or pick an absolute folder")
    path = Path(bpy.path.abspath(raw)).expanduser()
    if path.exists() and not path.is_dir():
        raise MatMorpherError(f"Bake: '{path}' is a file, not a folder; pick a folder")
    if not path.exists():
        parent = path.parent
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
        if not os.access(parent, os.W_OK):
            raise MatMorpherError(f"Bake: cannot create folder '{path}' (no write permission); pick another one")
    return path
