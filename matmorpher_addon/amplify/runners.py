# SPDX-License-Identifier: GPL-3.0-or-later
"""Where ``matmorpher amplify`` runs its tasks: a local pool of processes, or a Dask cluster. Uses no bpy.

Both runners take plain tasks (a module-level function and its plain-data arguments,
``matmorpher_addon.amplify.samples``) and hand back ``(tag, ok, value)`` as they finish; the
command decides what to run next. Neither is a scheduler of its own:

- :class:`LocalRunner`: ``concurrent.futures.ProcessPoolExecutor`` with ``spawn``ed
  workers (a fork of a process that already runs threads can deadlock). A worker that
  dies (SIGKILL, out of memory) breaks the whole pool, as ``concurrent.futures`` does;
  the runner then starts a new pool and submits again the tasks that were in flight:
  the samples those tasks had finished are on disk and skipped, so what is lost is the
  time of the samples then in progress, and nothing is made twice. A task that breaks
  the pool :data:`MAX_ATTEMPTS` times is reported as failed.
- :class:`DaskRunner`: a ``distributed.Client`` on an existing scheduler and its
  ``concurrent.futures`` executor (``Client.get_executor``). Dask reschedules the task
  of a worker that dies on another worker (its nanny restarts it). Dask is imported only
  here, inside the functions that need it: the engine never imports it, and ``matmorpher``
  without the ``cluster`` extra works in every other way.

Threads: each task runs on one worker process; inside it the engine's NumPy bands and
Numba kernels use ``MATMORPHER_THREADS`` threads and BLAS/OpenMP their own. With N
workers on C cores both are set to max(1, C // N) in the workers (unless already set),
so N workers do not start N × C threads that fight over the cores.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import FIRST_COMPLETED, wait

from ..errors import MatMorpherError

__all__ = ["LocalRunner", "DaskRunner", "thread_env", "MAX_ATTEMPTS"]

MAX_ATTEMPTS = 3
"""Times a task may lose its worker (local pool) before it is reported as failed."""

_THREAD_VARS = ("MATMORPHER_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                "NUMBA_NUM_THREADS")


def thread_env(threads: int) -> dict[str, str]:
    """The thread-count variables for a worker that may use ``threads`` cores.

    Parameters
    ----------
    threads : int
        The worker's share of the cores (at least 1 is used).

    Returns
    -------
    dict
        Variable -> value, for each of ``MATMORPHER_THREADS``, ``OMP_NUM_THREADS``, ... that
        the user has not set.
    """
    return {k: str(max(1, int(threads))) for k in _THREAD_VARS if not os.environ.get(k)}


def _init_worker(env: dict[str, str]) -> None:
    """A local worker's start: thread counts first (before NumPy loads), then the engine's imports, so the
    first task does not pay them."""
    os.environ.update(env)
    from . import samples as amplify
    from ..bake import sequence as bake
    from ..contours import extraction as contours
    from ..morph import frame as morph  # noqa: F401
    from ..io.images import quiet_native_errors
    from ..transport import solve_transport  # noqa: F401

    quiet_native_errors()  # libpng's own lines: the failed material's row has the message


class _InFlight:
    """What both runners share: the tasks in flight, keyed by their future."""

    _pending: dict

    @property
    def busy(self) -> int:
        return len(self._pending)

    def _finished(self, timeout: float) -> list:
        """The futures that finished within ``timeout`` seconds (none in flight: a short sleep)."""
        if not self._pending:
            time.sleep(min(timeout, 0.05))
            return []
        done, _ = wait(list(self._pending), timeout=timeout, return_when=FIRST_COMPLETED)
        return list(done)


class LocalRunner(_InFlight):
    """A pool of ``workers`` local processes (see the module docstring).

    Parameters
    ----------
    workers : int
    threads : int, optional
        Cores per worker (default: the machine's cores divided among the workers).
    """

    kind = "local"

    def __init__(self, workers: int, threads: int | None = None):
        self.workers = max(1, int(workers))
        cores = os.cpu_count() or 1
        self.threads = max(1, int(threads) if threads else cores // self.workers)
        self.restarts = 0
        self._pending: dict = {}
        self._pool = self._new_pool()
        self.description = f"{self.workers} local worker process{'es' * (self.workers > 1)}, " \
                           f"{self.threads} thread{'s' * (self.threads > 1)} each"

    def _new_pool(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        return ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_init_worker, initargs=(thread_env(self.threads),))

    def submit(self, tag, fn, *args, attempts: int = 0) -> None:
        """Run ``fn(*args)`` on a worker; ``tag`` comes back with its result from :meth:`poll`
        (``attempts``: how many pools the task has broken already)."""
        fut = self._pool.submit(fn, *args)
        self._pending[fut] = (tag, fn, args, attempts)

    def poll(self, timeout: float) -> list[tuple]:
        """The tasks finished within ``timeout`` seconds.

        A task whose worker died is submitted again to a new pool, up to :data:`MAX_ATTEMPTS` times.

        Parameters
        ----------
        timeout : float
            Seconds to wait for the first one.

        Returns
        -------
        list of (tag, bool, object)
            ``(tag, ok, result or exception)`` per finished task.
        """
        from concurrent.futures.process import BrokenProcessPool

        out, broken = [], []
        for fut in self._finished(timeout):
            tag, fn, args, attempts = self._pending.pop(fut)
            exc = fut.exception()
            if isinstance(exc, BrokenProcessPool):
                broken.append((tag, fn, args, attempts))
            elif exc is not None:
                out.append((tag, False, exc))
            else:
                out.append((tag, True, fut.result()))
        if broken:
            # The pool is unusable: every task still in it is lost with it; start a new pool.
            broken.extend(self._pending.values())
            self._pending.clear()
            self._pool.shutdown(wait=True, cancel_futures=True)
            self.restarts += 1
            self._pool = self._new_pool()
            for tag, fn, args, attempts in broken:
                if attempts + 1 >= MAX_ATTEMPTS:
                    out.append((tag, False, RuntimeError(f"its worker process died {attempts + 1} times")))
                else:
                    self.submit(tag, fn, *args, attempts=attempts + 1)
        return out

    def close(self, cancel: bool = False) -> None:
        """Wait for the workers to end, or end them now.

        Parameters
        ----------
        cancel : bool
            End them now (Ctrl-C): a sample in progress leaves only its staging folder, which the
            command removes.
        """
        procs = list((getattr(self._pool, "_processes", None) or {}).values())
        self._pool.shutdown(wait=not cancel, cancel_futures=cancel)
        if cancel:
            for proc in procs:
                if proc.is_alive():
                    proc.terminate()
            for proc in procs:
                proc.join(timeout=10)


def _dask_task(fn, args, threads_env: dict):
    """A task on a Dask worker: thread counts first (its share of the host's cores, unless the worker's
    environment sets them), then the task."""
    for k, v in threads_env.items():
        os.environ.setdefault(k, v)
    from ..io.images import quiet_native_errors

    quiet_native_errors()
    return fn(*args)


def _probe() -> dict:
    from . import samples as amplify

    return {"engine": amplify.engine_version(), "cores": os.cpu_count() or 1}


class DaskRunner(_InFlight):
    """Tasks on an existing Dask scheduler (``--scheduler ADDRESS``), checked before any work.

    Parameters
    ----------
    address : str
        ``tcp://host:8786`` (or any address ``distributed.Client`` takes).
    timeout : float
        Seconds to wait for the scheduler to answer, and then for a first worker.
    engine : str
        This command's ``amplify.engine_version()``; a worker with another one is refused.

    Raises
    ------
    MatMorpherError
        ``dask[distributed]`` not installed, no scheduler answering, no worker, a worker that
        cannot import matmorpher or runs another engine version (one line, before any work).
    """

    kind = "dask"

    def __init__(self, address: str, timeout: float, engine: str):
        try:
            from distributed import Client
        except ImportError:
            raise MatMorpherError('--scheduler needs Dask: pip install "matmorpher[cluster]" '
                                  "(dask[distributed]) on this machine and on the workers") from None
        import logging

        for name in ("distributed", "distributed.client", "distributed.comm"):
            logging.getLogger(name).setLevel(logging.CRITICAL)  # the error line below says it all
        try:
            self.client = Client(address, timeout=f"{timeout}s", set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise MatMorpherError(f"--scheduler {address}: no Dask scheduler answered within {timeout:g} s "
                                  f"({type(exc).__name__}); start one with `dask scheduler` and its workers with "
                                  "`dask worker ADDRESS`, or check the address") from None
        try:
            try:
                self.client.wait_for_workers(1, timeout=timeout)
            except (TimeoutError, OSError):
                raise MatMorpherError(f"--scheduler {address}: the scheduler has no worker (waited {timeout:g} s); "
                                      "start some with `dask worker ADDRESS`") from None
            try:
                probes = self.client.run(_probe)
            except Exception as exc:
                raise MatMorpherError(f"--scheduler {address}: a worker cannot run matmorpher ({type(exc).__name__}: "
                                      f"{exc}); install the same matmorpher on every worker") from None
            other = {w: p["engine"] for w, p in probes.items() if p["engine"] != engine}
            if other:
                w, v = sorted(other.items())[0]
                raise MatMorpherError(f"--scheduler {address}: worker {w} runs matmorpher engine {v}, this command "
                                      f"{engine} ({len(other)} of {len(probes)} workers differ); install the same "
                                      "version on every worker")
        except BaseException:
            self.client.close()
            raise
        info = self.client.scheduler_info()
        workers = info.get("workers", {})
        self.workers = max(1, sum(int(w.get("nthreads", 1)) for w in workers.values()))
        # Cores per task slot on the most crowded host: every task's engine threads (set in the task,
        # before the engine starts its pools) share the host's cores with the other slots there.
        slots: dict[str, int] = {}
        for w in workers.values():
            slots[w.get("host", "")] = slots.get(w.get("host", ""), 0) + int(w.get("nthreads", 1))
        cores = {workers[w].get("host", "") if w in workers else "": p["cores"] for w, p in probes.items()}
        self.threads = max(1, min((cores.get(h, 1) // n) for h, n in slots.items()) if slots else 1)
        self.restarts = 0
        self._executor = self.client.get_executor(pure=False)
        self._pending: dict = {}
        self.description = f"Dask scheduler {address}: {len(probes)} worker{'s' * (len(probes) > 1)}, " \
                           f"{self.workers} task slot{'s' * (self.workers > 1)}, {self.threads} thread" \
                           f"{'s' * (self.threads > 1)} each"

    def submit(self, tag, fn, *args) -> None:
        """Run ``fn(*args)`` on a Dask worker; ``tag`` comes back with its result from :meth:`poll`."""
        fut = self._executor.submit(_dask_task, fn, args, thread_env(self.threads))
        self._pending[fut] = tag

    def poll(self, timeout: float) -> list[tuple]:
        """The tasks finished within ``timeout`` seconds.

        Parameters
        ----------
        timeout : float
            Seconds to wait for the first one.

        Returns
        -------
        list of (tag, bool, object)
            ``(tag, ok, result or exception)`` per finished task.
        """
        out = []
        for fut in self._finished(timeout):
            tag = self._pending.pop(fut)
            exc = fut.exception()
            out.append((tag, exc is None, exc if exc is not None else fut.result()))
        return out

    def close(self, cancel: bool = False) -> None:
        """Close the client; with ``cancel`` (Ctrl-C), cancel the tasks not finished first."""
        try:
            if cancel:
                for fut in list(self._pending):
                    fut.cancel()
            self.client.close()
        except Exception:
            pass
