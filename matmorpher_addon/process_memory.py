# SPDX-License-Identifier: GPL-3.0-or-later
"""How a long-lived worker process of the engine keeps the memory it frees, for the next array to reuse.
Uses no bpy.

The engine's stages allocate image-sized arrays and free them one after the other (a 1024² contour
detection: some fifteen arrays of 8–20 MB per scale). glibc's allocator serves a large block with
a fresh mapping until a block of that size has been freed once (its threshold starts at 128 KiB and
follows the largest block freed, up to 32 MiB), and gives the free memory at the top of its heap back
to the system as soon as more than twice that threshold is free. So the same sizes keep being
mapped afresh, and every page of a fresh mapping costs a page fault when it is first written. With
both thresholds fixed higher (:data:`MMAP_THRESHOLD`, :data:`TRIM_THRESHOLD`) freed blocks are
reused as they are; blocks from :data:`MMAP_THRESHOLD` up (a 4K colour image) are still mapped
and given back on their own.

Where it pays: a process that runs the same work many times. Amplify's local workers (hundreds of
samples each) spent 0.65 instead of 0.85 CPU s per sample on this project's 2-core machine, for a
peak of 690 instead of 620–660 MB per worker (``tests/benchmarks/bench_amplify.py`` with and
without). A single command gains nothing measurable (its pages are faulted in once either way),
and a 4K bake held 0.2 GB more at its peak, so commands keep glibc's defaults. Never inside Blender,
nor in a Dask worker that someone else started: their allocator settings are theirs. Elsewhere
than glibc, or where the user set the allocator's own variables (``MALLOC_MMAP_THRESHOLD_``,
``MALLOC_TRIM_THRESHOLD_``, ``GLIBC_TUNABLES``), it does nothing.
"""

from __future__ import annotations

import os

__all__ = ["MMAP_THRESHOLD", "TRIM_THRESHOLD", "keep_freed_memory"]

MMAP_THRESHOLD = 64 << 20
"""Blocks from 64 MiB up get a mapping of their own (given back when freed); smaller ones come from the heap."""
TRIM_THRESHOLD = 256 << 20
"""Free memory at the heap's top is given back to the system only beyond 256 MiB."""

_M_TRIM_THRESHOLD = -1  # glibc's mallopt parameters (malloc.h)
_M_MMAP_THRESHOLD = -3
_USER_SETTINGS = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "GLIBC_TUNABLES")
_done = False


def keep_freed_memory() -> bool:
    """Fix the allocator's thresholds in this process (once; later calls do nothing).

    Returns
    -------
    bool
        Whether the thresholds were set now.
    """
    global _done
    if _done or any(os.environ.get(name) for name in _USER_SETTINGS):
        return False
    _done = True
    try:
        import ctypes

        libc = ctypes.CDLL(None)
        if not hasattr(libc, "gnu_get_libc_version"):  # musl, macOS: another allocator
            return False
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) & bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
