# SPDX-License-Identifier: GPL-3.0-or-later
"""Calls into the transport's compiled kernels (``transport_jit``) under the engine's one kernel policy. Uses no bpy."""

from __future__ import annotations

import logging

from .. import jit as _jit

log = logging.getLogger(__name__)


def _use_kernels() -> bool:
    """The one kernel policy (``jit.available``): compiled where Numba works, else the NumPy code."""
    return _jit.available()


def _try_kernel(fn, *args):
    """``fn(*args)`` (True where it returns nothing), or False after a kernel failure, which is
    logged and switches the kernels off for this process: the caller then runs its NumPy code."""
    try:
        out = _jit.call(fn, *args)
    except _jit.KernelFailure as exc:
        _jit.fall_back(log, "transport", exc)
        return False
    return True if out is None else out
