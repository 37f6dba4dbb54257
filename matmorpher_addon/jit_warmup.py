# SPDX-License-Identifier: GPL-3.0-or-later
"""First use of the compiled kernels, and the warm-up that compiles them ahead. Uses no bpy.

Numba compiles the contour, transport and inverse-warp kernels the first time a process
of a new installation calls them, then loads them from its on-disk cache
(docs/design/compiled.md). :func:`first_use` tells whether a job will have to compile
first (the sidebar then shows :data:`FIRST_USE_MESSAGE`); :func:`warm_up` compiles them
by running a tiny job, and :func:`warm_up_in_background` does so on a thread when the
extension is enabled in an interactive Blender.
"""

from __future__ import annotations

import logging
import threading

from . import jit

log = logging.getLogger(__name__)

__all__ = ["FIRST_USE_MESSAGE", "first_use", "warm_up", "warm_up_in_background"]

FIRST_USE_MESSAGE = "compiling the contour and transport kernels, once (about a minute)"

# One kernel that every default run of each module calls: its cache index tells whether the
# module was compiled in this installation (rarely used kernels may stay uncompiled).
_REPRESENTATIVES = (("contours.smooth.edges_jit", "edge_points"), ("contours.relocation_jit", "separable_filter"),
                    ("transport.weighting_jit", "data_term"), ("morph.rasterizer_jit", "draw"))

_warm_thread: threading.Thread | None = None


def _cached(dispatcher) -> bool:
    """Whether a kernel is compiled in this process or has an index in Numba's on-disk cache."""
    if getattr(dispatcher, "signatures", ()):  # already compiled or loaded in this process
        return True
    try:  # Numba's on-disk cache: an index file per kernel (numba.core.caching.FunctionCache)
        import os

        return os.path.exists(dispatcher._cache._cache_file._index_path)
    except Exception:  # another Numba layout: assume cached rather than cry wolf
        return True


def first_use() -> bool:
    """True when a job will have to compile kernels first (Numba on, no cache found for them).

    Returns
    -------
    bool
        The sidebar then shows :data:`FIRST_USE_MESSAGE` while the job waits.
    """
    if not jit.available():
        return False
    import importlib

    for module, name in _REPRESENTATIVES:
        try:
            fn = getattr(importlib.import_module(f".{module}", __package__), name)
        except Exception:  # noqa: BLE001 - a broken kernel module falls back to NumPy later anyway
            continue
        if not _cached(fn):
            return True
    return False


def warm_up() -> float:
    """Compile (or load from the cache) the kernels by running a tiny contour detection, transport
    and inverse warp.

    Returns
    -------
    float
        The seconds it took.
    """
    import time

    import numpy as np

    from .contours.extension import track_edge
    from .contours.extraction import image_contours
    from .morph.inverse_warp import rasterize_inverse
    from .transport import TransportSettings, solve_transport

    t0 = time.perf_counter()
    # 192 px: the coarse scales of the multi-scale detection run too (their short side keeps 48 px)
    yy, xx = np.mgrid[0:192, 0:192] / 192.0
    disc = ((xx - 0.5) ** 2 + (yy - 0.5) ** 2 < 0.09).astype(np.float32)
    points = image_contours(disc, max_size=192).points
    # a closed curve has no end to prolong: the prolongations' tracker is warmed up on its own
    track_edge(np.zeros((8, 8)), False, np.full((1, 2), 4.0), np.array([[1.0, 0.0]]), np.ones(1), 1, 2, 2, 1.0,
               np.zeros(1))
    if len(points) >= 2:
        result = solve_transport(points, np.clip(points * 0.9 + 0.05, 0.0, 1.0),
                                 TransportSettings(grid_size=8, iterations=2))
        rasterize_inverse(result.target, 0.5, (16, 16))
    return time.perf_counter() - t0


def warm_up_in_background() -> threading.Thread | None:
    """Start a daemon thread that runs :func:`warm_up` if this is the kernels' first use, once per
    process. The check, which imports Numba, runs on the thread too, so enabling the extension
    does not wait for it.

    Returns
    -------
    threading.Thread or None
        The thread, or None when one was started before.
    """
    global _warm_thread
    if _warm_thread is not None:
        return None

    def run():
        try:
            if first_use():
                log.info("MatMorpher: compiled the kernels in the background in %.0f s", warm_up())
        except Exception as exc:  # noqa: BLE001 - the jobs compile (or fall back) on their own
            log.warning("MatMorpher: compiling the kernels in the background failed (%s)", exc)

    _warm_thread = threading.Thread(target=run, name="matmorpher-warm-up", daemon=True)
    _warm_thread.start()
    return _warm_thread
