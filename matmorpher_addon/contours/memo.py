# SPDX-License-Identifier: GPL-3.0-or-later
"""Contour results kept for unchanged materials and settings (the sidebar detects once). Uses no bpy.

The sidebar's *Show Contours* and *Compute Transport* each load the sources and detect
their contours; with ``auto`` channels that is a survey of five channels plus the full
detection (about 2–2.5× one channel). :class:`ContourMemo` hands back the earlier result
when the maps (by :func:`material_digest`) and the settings are the same.
"""

from __future__ import annotations

import numpy as np

from .extraction import CONTOUR_CHANNELS, ContourResult, material_contours, parse_channel_choice
from ..progress import report

__all__ = ["material_digest", "ContourMemo"]


def material_digest(m) -> str:
    """A digest of a material's maps (values, shapes, types): equal digests, equal contours for equal settings.

    Parameters
    ----------
    m : Material

    Returns
    -------
    str
        32 hex digits (BLAKE2b of every contour channel's bytes, shape and type, and the bit depths).
    """
    import hashlib

    h = hashlib.blake2b(digest_size=16)
    for name in CONTOUR_CHANNELS:
        a = np.ascontiguousarray(m.map(name))
        h.update(f"{name}:{a.shape}:{a.dtype};".encode())
        h.update(memoryview(a).cast("B"))
    h.update(str(getattr(getattr(m, "info", None), "bit_depth", "")).encode())  # Q follows the maps' bit depths
    return h.hexdigest()


class ContourMemo:
    """The last few :func:`material_contours` results, by the material's content and the settings.

    Why: the sidebar's *Show Contours* and *Compute Transport* each load the sources and
    detect their contours; with ``auto`` that is a survey of five channels plus the full
    detection. Asked again for the same maps and settings, the memo hands back the same
    result (a digest of the maps is far cheaper than a detection). Thread-safe: jobs run
    off Blender's main thread.

    Parameters
    ----------
    size : int
        Results kept (least recently used dropped first).
    """

    def __init__(self, size: int = 4):
        import threading
        from collections import OrderedDict

        self.size = int(size)
        self._items: "OrderedDict[tuple, ContourResult]" = OrderedDict()
        self._lock = threading.Lock()
        self.hits = 0

    def get(self, m, channels="auto", **settings) -> ContourResult:
        """``material_contours(m, channels, **settings)``, or the stored result for the same maps and settings.

        Parameters
        ----------
        m : Material
        channels : str or names
            As for ``contours.material_contours``.
        **settings
            Its keyword arguments; ``progress`` is passed on but is not part of the key.

        Returns
        -------
        ContourResult
            The very object stored (results are not modified by their users).
        """
        progress = settings.pop("progress", None)
        ch = parse_channel_choice(channels)
        key = (material_digest(m), ch, tuple(sorted((k, repr(v)) for k, v in settings.items())))
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                self.hits += 1
                report(progress, 1.0, "contours: unchanged, reused")
                return self._items[key]
        res = material_contours(m, ch, progress=progress, **settings)
        with self._lock:
            self._items[key] = res
            while len(self._items) > self.size:
                self._items.popitem(last=False)
        return res
