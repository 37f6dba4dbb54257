# SPDX-License-Identifier: GPL-3.0-or-later
"""A material library on disk: its material folders, their content hashes, and pairs drawn from them. Uses no bpy.

``matmorpher amplify LIBRARY`` morphs the materials of a library into each other
(material database amplification, paper §2 and §8). Here:

- :func:`find_materials`: every folder under LIBRARY holding at least one file the
  loader recognises as a map (``io.map_names.classify_map_file``), named by its path
  relative to LIBRARY (``bricks/red_01``); hidden folders are not searched, links to
  folders are followed (a library may be a folder of links);
- :func:`content_hash`: SHA-256 over the names and bytes of a folder's map files: the
  identity of a material for the manifest and the on-disk cache (renaming or touching
  the folder changes nothing, editing a map changes it). Hashing reads every byte, so a
  small memo keyed by (path, size, mtime) in the cache folder spares a rerun the reading;
- :func:`all_pairs` (every ordered pair) and :func:`partner_pairs` (K partners per
  material, drawn with a seeded generator: the same library and seed give the same pairs).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

__all__ = ["find_materials", "content_hash", "all_pairs", "partner_pairs", "material_name"]


def _has_map(folder: Path) -> bool:
    from ..io.map_names import classify_map_file

    try:
        return any(f.is_file() and not f.name.startswith(".") and classify_map_file(f)[0] is not None
                   for f in folder.iterdir())
    except OSError:
        return False


def material_name(folder: Path, library: Path) -> str:
    """The material's name in the data set: its path relative to the library, ``/``-separated.

    Parameters
    ----------
    folder : Path
        The material folder.
    library : Path
        The library it is in.

    Returns
    -------
    str
        E.g. ``bricks/red_01``.
    """
    rel = Path(os.path.relpath(os.path.abspath(folder), os.path.abspath(library)))  # links kept as named
    if rel.parts and rel.parts[0] == "..":
        return Path(folder).name
    return rel.as_posix() if str(rel) != "." else Path(os.path.abspath(folder)).name


def find_materials(library: str | os.PathLike, *, skip: tuple[Path, ...] = ()) -> list[Path]:
    """The material folders under ``library`` (itself included), sorted by name.

    Parameters
    ----------
    library : path
    skip : paths
        Folders not to search (the data set being written, when it sits beside the materials).

    Returns
    -------
    list of Path
    """
    library = Path(library)
    skipped = {Path(s).resolve() for s in skip}
    found, seen = [], set()
    for root, dirs, _files in os.walk(library, followlinks=True):  # a library of links to materials
        here = Path(root)
        if here.resolve() in seen:  # a link back up the tree
            dirs[:] = []
            continue
        seen.add(here.resolve())
        dirs[:] = sorted(d for d in dirs if not d.startswith(".") and (here / d).resolve() not in skipped)
        if _has_map(here):
            found.append(here)
    return sorted(found, key=lambda p: material_name(p, library))


def _map_files(folder: Path) -> list[Path]:
    from ..io.map_names import classify_map_file

    return sorted(f for f in folder.iterdir()
                  if f.is_file() and not f.name.startswith(".") and classify_map_file(f)[0] is not None)


def content_hash(folder: str | os.PathLike, memo_dir: str | os.PathLike | None = None) -> str:
    """SHA-256 (hex) of the names and contents of a material folder's map files.

    Parameters
    ----------
    folder : path
    memo_dir : path, optional
        A folder where the hash of each (file list, sizes, modification times) is kept, so an
        unchanged folder is not read again.

    Returns
    -------
    str
        64 hex digits.
    """
    folder = Path(folder)
    files = _map_files(folder)
    stamp = json.dumps([str(folder.resolve())] + [[f.name, f.stat().st_size, f.stat().st_mtime_ns] for f in files])
    memo = None
    if memo_dir is not None:
        memo = Path(memo_dir) / (hashlib.blake2b(stamp.encode(), digest_size=16).hexdigest() + ".sha256")
        try:
            text = memo.read_text().strip()
            if len(text) == 64:
                return text
        except OSError:
            pass
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode() + b"\0")
        with open(f, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
        h.update(b"\0")
    digest = h.hexdigest()
    if memo is not None:
        from ..atomic import atomic_output

        try:
            with atomic_output(memo) as tmp:
                tmp.write_text(digest)
        except OSError:
            pass  # the memo only saves time
    return digest


def all_pairs(names: list[str]) -> list[tuple[str, str]]:
    """Every ordered pair of distinct materials: n(n − 1) pairs, both directions.

    Parameters
    ----------
    names : list of str
        The materials.

    Returns
    -------
    list of (str, str)
        (A, B) pairs.
    """
    return [(a, b) for a in names for b in names if a != b]


def partner_pairs(names: list[str], partners: int, seed: int) -> list[tuple[str, str]]:
    """``partners`` partners per material, drawn without repetition (seeded); each (material, partner)
    is one ordered pair, a pair drawn from both sides appears once per direction.

    Parameters
    ----------
    names : list of str
        The materials (their order does not matter: they are sorted first).
    partners : int
        K ≥ 1; at most n − 1 (every other material).
    seed : int

    Returns
    -------
    list of (str, str)
        n·K ordered pairs, no pair twice.
    """
    names = sorted(names)
    k = min(int(partners), len(names) - 1)
    rng = np.random.default_rng(int(seed))
    pairs = []
    for i, a in enumerate(names):
        others = [j for j in range(len(names)) if j != i]
        for j in rng.choice(len(others), size=k, replace=False):
            pairs.append((a, names[others[int(j)]]))
    return pairs
