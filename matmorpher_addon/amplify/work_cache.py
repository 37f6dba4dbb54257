# SPDX-License-Identifier: GPL-3.0-or-later
"""A content-addressed on-disk cache of per-material and per-pair work (``matmorpher amplify``). Uses no bpy.

Amplifying a library of n materials with K partners each makes n·K pairs, but the
work that depends on one material only (loading and resampling its maps, detecting
its contours, its gaussianisation tables, height factor, detail map and the sharp
fetch's bounds: ``morph.frame.precompute``) is the same in every pair it is part of. It is
done once and kept here, under a key that hashes the material's *content* (the bytes
of its map files, ``library.content_hash``), the settings it depends on and the
engine's version, so a rerun, a second run over the same library, and every worker
of a cluster that shares the folder reuse it. The transport of a pair is kept the
same way, under the keys of its two materials and the transport settings.

Layout: ``<root>/materials/<key>.pkl`` (a pickle of the prepared material: this
cache is written and read only by the engine itself), ``<root>/transport/<key>.npz``
(the grid, no pickles), ``<root>/hashes/`` (``library.content_hash``'s memo). Every
entry is written to a temporary name and renamed when complete
(``atomic.atomic_output``): two workers that compute the same entry at once both
write a whole file and one wins; a reader never sees half a file.
"""

from __future__ import annotations

import hashlib
import json
import pickle
from collections import OrderedDict
from pathlib import Path

import numpy as np

from ..atomic import atomic_output

__all__ = ["WorkCache", "digest"]


def digest(*parts) -> str:
    """A 32-hex-digit key of JSON-able parts (sorted keys: dict order does not matter).

    Parameters
    ----------
    *parts
        Strings, numbers, lists and dicts (anything else by its ``str``).

    Returns
    -------
    str
        BLAKE2b digest of their JSON text, 32 hex digits.
    """
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.blake2b(text.encode(), digest_size=16).hexdigest()


class WorkCache:
    """The cache folder, plus a small in-process memo of the materials last loaded from it.

    Parameters
    ----------
    root : path
        The cache folder (created on first write).
    memo_size : int
        Prepared materials kept in memory by this process (a worker that morphs A→B then
        A→C loads A once). Each is a few times the size of the material's maps.
    """

    def __init__(self, root, memo_size: int = 3):
        self.root = Path(root)
        self.memo_size = int(memo_size)
        self._memo: "OrderedDict[str, object]" = OrderedDict()

    @property
    def hashes(self) -> Path:
        """The folder of ``library.content_hash``'s memo."""
        return self.root / "hashes"

    def _material_path(self, key: str) -> Path:
        return self.root / "materials" / f"{key}.pkl"

    def _transport_path(self, key: str) -> Path:
        return self.root / "transport" / f"{key}.npz"

    def has_material(self, key: str) -> bool:
        """Whether a prepared material is stored (or remembered) under ``key``."""
        return key in self._memo or self._material_path(key).is_file()

    def load_material(self, key: str):
        """The prepared material stored under ``key``.

        Parameters
        ----------
        key : str
            Its ``samples.material_key``.

        Returns
        -------
        object or None
            What :meth:`save_material` stored, or None when it is missing or unreadable.
        """
        if key in self._memo:
            self._memo.move_to_end(key)
            return self._memo[key]
        try:
            with open(self._material_path(key), "rb") as f:
                item = pickle.load(f)
        except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ImportError, ValueError):
            return None
        self._remember(key, item)
        return item

    def save_material(self, key: str, item) -> None:
        """Store a prepared material under ``key`` (atomically; a concurrent writer of the same key
        writes a whole file too, and one wins)."""
        with atomic_output(self._material_path(key)) as tmp:
            with open(tmp, "wb") as f:
                pickle.dump(item, f, protocol=pickle.HIGHEST_PROTOCOL)
        self._remember(key, item)

    def _remember(self, key: str, item) -> None:
        if self.memo_size <= 0:
            return
        self._memo[key] = item
        self._memo.move_to_end(key)
        while len(self._memo) > self.memo_size:
            self._memo.popitem(last=False)

    def load_transport(self, key: str) -> tuple[np.ndarray, dict] | None:
        """A stored transport grid.

        Parameters
        ----------
        key : str
            The pair's key.

        Returns
        -------
        ((N, N, 2) float64 ndarray, dict) or None
            ``(target, info)``, or None when it is missing or unreadable.
        """
        try:
            with np.load(self._transport_path(key), allow_pickle=False) as z:
                return np.array(z["target"]), json.loads(str(z["info"]))
        except (OSError, KeyError, ValueError):
            return None

    def save_transport(self, key: str, target: np.ndarray, info: dict) -> None:
        """Store a transport grid ``target`` (N, N, 2) and its JSON-able ``info`` under ``key``, atomically."""
        with atomic_output(self._transport_path(key)) as tmp:
            with open(tmp, "wb") as f:
                np.savez(f, target=np.asarray(target, np.float64), info=np.array(json.dumps(info, default=str)))
