# SPDX-License-Identifier: GPL-3.0-or-later
"""Running a ``shaders`` program over a whole output image: tiles of rows on worker threads. Uses no bpy.

:func:`evaluate` cuts the (H, W) output into tiles of rows (each with a halo row above and below),
gives each worker thread its own fork of the :class:`.numpy_ops.NumpyOps` (their caches are not
shared), reports progress from the calling thread and gathers the program's per-tile outputs
into full (H, W) or (H, W, 3) float32 images. What each op computes is :mod:`.numpy_ops`.
"""

from __future__ import annotations

from dataclasses import fields, is_dataclass
from typing import Any, Callable, Mapping

import numpy as np

from ..progress import Progress, check
from .numpy_ops import F32, NumpyOps, as_vector, is_array

__all__ = ["evaluate"]


def _outputs_to_dict(res) -> dict[str, Any]:
    if is_dataclass(res):
        return {f.name: getattr(res, f.name) for f in fields(res)}
    if isinstance(res, Mapping):
        return dict(res)
    if isinstance(res, tuple):
        return {str(i): v for i, v in enumerate(res)}
    return {"0": res}


def evaluate(program: Callable[..., Any], ops: NumpyOps, inputs: Mapping[str, Any], out_shape: tuple[int, int],
             *, wrap: bool = True, tile_rows: int | None = None, threads: int | None = None,
             progress: Progress | None = None) -> dict[str, np.ndarray]:
    """Evaluate ``program(ops, **tile_inputs)`` over an ``out_shape`` image, tile by tile.

    Each tile carries one halo row above and below (wrapped when ``wrap``, else the
    edge row repeated) for ``height_normal``. Tiles run on ``threads`` worker threads;
    results do not depend on it.

    Parameters
    ----------
    program : callable
        A ``shaders`` program ``program(ops, **inputs)``.
    ops : NumpyOps
        The backend holding the images and tables the program samples.
    inputs : mapping
        Per-texel arrays of shape ``out_shape`` (scalars) or ``out_shape + (C,)`` (vectors,
        C ≤ 3: a 2-channel UV becomes (u, v, 0)), or Python floats.
    out_shape : (int, int)
        (H, W).
    wrap : bool
        Periodic halo rows.
    tile_rows : int, optional
        Rows per tile (default: sized to stay in cache).
    threads : int, optional
        Worker threads (default min(2, CPUs)).
    progress : Progress, optional
        ``progress(fraction, message)``; returning False cancels.

    Returns
    -------
    dict
        The program's outputs (fields of a dataclass, keys of a dict, or ``"0"``, ``"1"`` …)
        as full-size float32 arrays; vectors as (H, W, 3).

    Raises
    ------
    Cancelled
        When ``progress`` returns False.
    """
    H, W = out_shape
    ops.full_height = H
    results: dict[str, np.ndarray] = {}
    prepared = {}
    for k, v in inputs.items():
        if is_array(v):
            if v.shape[:2] != (H, W):
                raise ValueError(f"input {k} has shape {v.shape}, expected {(H, W)}[+channels]")
        prepared[k] = v

    def rows_of(v, rows):
        if not is_array(v):
            return v
        r0, r1 = int(rows[0]), int(rows[-1]) + 1
        if r1 - r0 == rows.size and r0 >= 0:  # consecutive rows (interior tiles): a view, no copy
            t = v[r0:r1]
        else:
            t = np.take(v, rows, axis=0)
        if t.ndim == 3:
            return as_vector(t)  # (h, w, C) -> planar (3, h, w)
        return np.array(t, F32)  # a fresh array: programs may not alias the caller's inputs
    # ~32–64K texels a tile keeps its temporaries in cache; ≥ 32 rows keeps the two halo
    # rows (recomputed by both neighbours) under 6% of the work
    tile_rows = max(32, 65536 // max(W, 1)) if tile_rows is None else max(1, int(tile_rows))
    starts = list(range(0, H, tile_rows))

    def run_tile(r0: int, worker: NumpyOps) -> tuple[int, int, dict]:
        r1 = min(H, r0 + tile_rows)
        rows = np.arange(r0 - 1, r1 + 1)
        rows = rows % H if wrap else np.clip(rows, 0, H - 1)
        tile_in = {k: rows_of(v, rows) for k, v in prepared.items()}
        worker.begin_tile((r1 - r0 + 2, W))
        out = _outputs_to_dict(program(worker, **tile_in))
        worker.begin_tile((0, 0))
        return r0, r1, out

    def store(r0: int, r1: int, out: dict) -> None:
        h = r1 - r0 + 2
        for name, val in out.items():
            val = np.asarray(val, F32)
            if val.ndim == 3:  # planar vector (possibly a (3, 1, 1) constant)
                val = np.moveaxis(np.broadcast_to(val, (3, h, W)), 0, -1)
            else:
                val = np.broadcast_to(val, (h, W))
            dst = results.get(name)
            if dst is None:
                dst = results[name] = np.empty((H, W) + val.shape[2:], F32)
            dst[r0:r1] = val[1:-1]

    def report(done_rows: int) -> None:
        check(progress, done_rows / H, "morph", job="morph")

    # the first tile runs here (it fixes the outputs), the others on ``threads`` workers:
    # NumPy releases the GIL inside ufuncs and np.take, so two cores share the image
    store(*run_tile(starts[0], ops))
    done = min(H, tile_rows)
    report(done)
    threads = _default_threads() if threads is None else max(1, int(threads))
    rest = starts[1:]
    if threads <= 1 or len(rest) <= 1:
        for r0 in rest:
            store(*run_tile(r0, ops))
            done += min(H, r0 + tile_rows) - r0
            report(done)
        return results
    import threading
    from concurrent.futures import FIRST_COMPLETED, wait

    from ..parallel import worker_pool

    workers = [ops.fork() for _ in range(threads)]
    lock = threading.Lock()
    state = {"done": done, "stop": False}

    def work(i: int) -> None:
        # each worker takes every threads-th tile so no two threads share a NumpyOps cache, and
        # stores each tile at once (disjoint rows of the outputs the first tile allocated): keeping
        # the tiles until the worker ends held a second copy of every output (+0.6 GB at 4K)
        for r0 in rest[i::threads]:
            if state["stop"]:
                return
            r0, r1, out = run_tile(r0, workers[i])
            store(r0, r1, out)
            with lock:
                state["done"] += r1 - r0

    with worker_pool(threads, "matmorpher-eval") as pool:
        pending = {pool.submit(work, i) for i in range(threads)}
        try:
            while pending:  # progress is reported from the calling thread only
                finished, pending = wait(pending, timeout=0.25, return_when=FIRST_COMPLETED)
                for f in finished:
                    f.result()  # a worker's exception surfaces here
                report(state["done"])
        except BaseException:
            state["stop"] = True
            raise
    return results


def _default_threads() -> int:
    from ..parallel import default_threads

    return default_threads()
