# SPDX-License-Identifier: GPL-3.0-or-later
"""One small shared thread pool for the NumPy stages of the morph core. Uses no bpy.

NumPy releases the GIL inside ufuncs, ``np.take`` and ``np.einsum`` on large
arrays, so independent bands of an image can run on two threads; the product's
target machine has two cores (docs/design/product.md, performance goals). ``MATMORPHER_THREADS`` (an integer ≥ 1)
overrides the default of min(2, CPUs). The pool is created on first use and shared
by gaussianisation, details and the NumPy backend.

Nesting: a band running on a pool worker must not wait on the pool (it would wait
on itself), and the engine's other worker pools (frames of a bake, tiles of the
NumPy backend) already keep the cores busy. Such threads are *marked* when they
start (:func:`worker_pool`), and :func:`map_bands` runs serially on a marked
thread. The mark is a thread-local flag, not the thread's name: callers name their
own threads as they like (the sidebar's job thread is "matmorpher-<operator>" and
must get the parallel bands).
"""

from __future__ import annotations

import contextvars
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Iterable, TypeVar

__all__ = ["default_threads", "pool", "map_bands", "worker_pool", "on_worker_thread"]

T = TypeVar("T")
_LOCK = threading.Lock()
_POOL: ThreadPoolExecutor | None = None
_LOCAL = threading.local()


def default_threads() -> int:
    """min(2, CPUs), or ``$MATMORPHER_THREADS``.

    Returns
    -------
    int
        At least 1.
    """
    env = os.environ.get("MATMORPHER_THREADS", "")
    if env.strip().isdigit() and int(env) >= 1:
        return int(env)
    return max(1, min(2, os.cpu_count() or 1))


def _mark_worker() -> None:
    _LOCAL.worker = True


def on_worker_thread() -> bool:
    """True on a thread of :func:`pool` or of a :func:`worker_pool` (bands run serially there).

    Returns
    -------
    bool
    """
    return getattr(_LOCAL, "worker", False)


class _WorkerPool(ThreadPoolExecutor):
    """Runs each task in a copy of the submitter's ``contextvars`` context, so that what the
    caller set there (the job's notice sink, :mod:`.notices`) holds on the worker too."""

    def submit(self, fn, /, *args, **kwargs):
        return super().submit(contextvars.copy_context().run, fn, *args, **kwargs)


def worker_pool(max_workers: int, name: str) -> ThreadPoolExecutor:
    """A thread pool whose threads are marked as engine workers (see the module docstring) and whose
    tasks run in the submitter's context.

    Parameters
    ----------
    max_workers : int
    name : str
        Prefix of the threads' names.

    Returns
    -------
    ThreadPoolExecutor
    """
    return _WorkerPool(max_workers, thread_name_prefix=name, initializer=_mark_worker)


def pool() -> ThreadPoolExecutor:
    """The shared pool of :func:`default_threads` workers.

    Returns
    -------
    ThreadPoolExecutor
        Created on first use, shared by the whole process (its threads are marked workers).
    """
    global _POOL
    with _LOCK:
        if _POOL is None:
            _POOL = worker_pool(default_threads(), "matmorpher-band")
        return _POOL


def _forget_pool_after_fork() -> None:
    # A forked child (the command server's, cli.resident_server) has none of the parent's
    # threads: the parent's pool object would queue bands that nobody runs.
    global _POOL, _LOCK
    _POOL = None
    _LOCK = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool_after_fork)


def map_bands(fn: Callable[[int], T], starts: Iterable[int]) -> list[T]:
    """``[fn(s) for s in starts]``, on the pool when there are several threads and bands.

    Serial on a marked worker thread (:func:`on_worker_thread`), where waiting on the
    pool could deadlock or oversubscribe the cores.

    Parameters
    ----------
    fn : callable
        ``fn(start)`` for one band.
    starts : iterable of int
        The bands' first rows.

    Returns
    -------
    list
        The results in the order of ``starts``; a band's exception is raised here.
    """
    starts = list(starts)
    if default_threads() <= 1 or len(starts) <= 1 or on_worker_thread():
        return [fn(s) for s in starts]
    return list(pool().map(fn, starts))
