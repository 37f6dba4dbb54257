# SPDX-License-Identifier: GPL-3.0-or-later
"""One small shared thread pool for the NumPy stages of the morph core. Uses no bpy.

NumPy releases the GIL inside ufuncs, ``np.take`` and ``np.einsum`` on large
arrays, so independent bands of an image can run on two threads; the product's
target machine has two cores (SPEC §6). ``MATMORPHER_THREADS`` (an integer ≥ 1)
overrides the default of min(2, CPUs). The pool is created on first use and shared
by gaussianisation, details and the NumPy backend.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Iterable, TypeVar

__all__ = ["default_threads", "pool", "map_bands"]

T = TypeVar("T")
_LOCK = threading.Lock()
_POOL: ThreadPoolExecutor | None = None


def default_threads() -> int:
    """min(2, CPUs), or ``$MATMORPHER_THREADS``."""
    env = os.environ.get("MATMORPHER_THREADS", "")
    if env.strip().isdigit() and int(env) >= 1:
        return int(env)
    return max(1, min(2, os.cpu_count() or 1))


def pool() -> ThreadPoolExecutor:
    """The shared pool of :func:`default_threads` workers."""
    global _POOL
    with _LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(default_threads(), thread_name_prefix="matmorpher")
        return _POOL


def map_bands(fn: Callable[[int], T], starts: Iterable[int]) -> list[T]:
    """``[fn(s) for s in starts]``, on the pool when there are several threads and bands.

    Must not be called from inside a pool worker (it would wait on itself).
    """
    starts = list(starts)
    if default_threads() <= 1 or len(starts) <= 1 or threading.current_thread().name.startswith("matmorpher"):
        return [fn(s) for s in starts]
    return list(pool().map(fn, starts))
