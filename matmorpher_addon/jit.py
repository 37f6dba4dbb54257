# SPDX-License-Identifier: GPL-3.0-or-later
"""The kernel policy: optional Numba compilation of the engine's few sequential loops. Uses no bpy.

The compiled twins (``pkg/name_jit.py``) decorate their functions with :func:`kernel`.
Without Numba (not installed, ``MATMORPHER_NO_JIT=1``, or a kernel that failed once in
this process) :func:`available` is False and the callers run their NumPy code. Callers
ask :func:`available`, run a kernel through :func:`call` and, on a :class:`KernelFailure`,
call :func:`fall_back` and run their NumPy code. Compiled code is cached on disk beside
the modules (or in Numba's user cache when that is not writable), so it is compiled once
per installation. Loading a kernel from that cache skips Numba's registry refresh, which
only its compiler needs (:func:`_load_without_refresh`). The rule and the calling pattern:
docs/design/compiled.md.
"""

from __future__ import annotations

import functools
import os

__all__ = ["available", "call", "disable", "fall_back", "kernel", "KernelFailure"]

try:  # pragma: no cover - exercised by whichever environment runs the tests
    if os.environ.get("MATMORPHER_NO_JIT", "").strip() not in ("", "0"):
        raise ImportError("disabled by MATMORPHER_NO_JIT")
    import numba as _nb
except Exception:  # ImportError, or a broken install
    _nb = None

_DISABLED: str | None = None


def available() -> bool:
    """Whether compiled kernels can be used in this process.

    Returns
    -------
    bool
        False without Numba, with ``MATMORPHER_NO_JIT=1``, or after :func:`disable`.
    """
    return _nb is not None and _DISABLED is None


def disable(reason: str) -> None:
    """Stop using the kernels in this process (after a compilation or runtime failure).

    Parameters
    ----------
    reason : str
        Why, kept for the log and the tests.
    """
    global _DISABLED
    _DISABLED = reason


def fall_back(log, what: str, exc: Exception) -> None:
    """After a :class:`KernelFailure` in ``what``: warn on ``log`` and switch the kernels off for this
    process, so that every caller runs its NumPy code from now on.

    Parameters
    ----------
    log : logging.Logger
        The caller's logger.
    what : str
        The stage, for the warning ("fold-free projection").
    exc : Exception
        The failure.
    """
    log.warning("%s: compiled kernel failed (%s); using the NumPy code from now on", what, exc)
    disable(str(exc))


class KernelFailure(RuntimeError):
    """A compiled kernel failed to compile or run; the caller falls back to the NumPy path."""


def call(fn, *args):
    """``fn(*args)``, any failure of the compiler or the kernel raised as :class:`KernelFailure`.

    Parameters
    ----------
    fn : callable
        A :func:`kernel`.
    *args
        Its arguments.

    Returns
    -------
    object
        What ``fn`` returns.

    Raises
    ------
    KernelFailure
        On any exception from Numba's typing, lowering or the kernel itself.
    """
    try:
        return fn(*args)
    except Exception as exc:  # numba's typing/lowering errors, LLVM failures, …
        raise KernelFailure(f"{type(exc).__name__}: {exc}") from exc


def kernel(fn):
    """``numba.njit(cache=True, nogil=True)`` (nogil: kernels run on the engine's threads), or ``fn``
    itself without Numba.

    Parameters
    ----------
    fn : function
        Plain Python over NumPy arrays and scalars (Numba's nopython subset).

    Returns
    -------
    callable
        The compiled dispatcher, or ``fn``.
    """
    if _nb is None:
        return fn
    return _load_without_refresh(_nb.njit(cache=True, nogil=True)(fn))


def _load_without_refresh(dispatcher):
    """``dispatcher`` with its on-disk cache loading the compiled code without Numba's registry refresh.

    Numba's cache refreshes the target context before each load (``Cache.load_overload``): the
    first refresh of a process imports and installs every typing and lowering registry (NumPy's
    linalg, random, typed containers, ...), 0.23-0.28 s, which only a compilation needs. Machine
    code loaded from the cache needs the runtime (NRT) alone, so this load initialises the runtime
    and loads; a miss, or a load that fails, goes through Numba's own load (refresh, then load),
    and a compilation refreshes the contexts itself (``CompilerBase``). The code run is the same.
    With another Numba layout (no ``FunctionCache`` cache) the dispatcher is left as it is.

    Parameters
    ----------
    dispatcher : numba.core.dispatcher.Dispatcher
        From ``njit(cache=True)``.

    Returns
    -------
    numba.core.dispatcher.Dispatcher
        The same dispatcher.
    """
    cls = _fast_cache_class()
    cache = getattr(dispatcher, "_cache", None)
    if cls is not None and cache is not None and type(cache) is cls.__base__:
        cache.__class__ = cls
    return dispatcher


@functools.cache
def _fast_cache_class():
    """The ``FunctionCache`` subclass of :func:`_load_without_refresh` (made once), or None."""
    try:
        from numba.core.caching import FunctionCache
        from numba.core.runtime import nrt
    except Exception:  # noqa: BLE001 - another Numba layout: its own loading
        return None

    class _NoRefreshCache(FunctionCache):
        def load_overload(self, sig, target_context):
            try:
                nrt.rtsys.initialize(target_context)
                with self._guard_against_spurious_io_errors():
                    data = self._load_overload(sig, target_context)
            except Exception:  # noqa: BLE001 - Numba's own load below says what is wrong
                data = None
            return data if data is not None else super().load_overload(sig, target_context)

    return _NoRefreshCache
