# SPDX-License-Identifier: GPL-3.0-or-later
"""The per-chain walk of the smooth contour detector (§2.8) and its two drivers: the NumPy one, which
batches the pieces the walks ask for across chains, and the compiled one, which shares the chains
out among threads."""

from __future__ import annotations

import numpy as np

from ... import jit
from ...parallel import default_threads, map_bands
from . import walk_jit
from .base import SmoothContourStats, check_progress

__all__ = ["validate_chains"]

_FEW_CHAINS = 16
"""With this many blocked chains or fewer, a batch's fixed cost dominates: their next pieces are guessed
(with more, every batch holds only the asked pieces)."""
_GUESSED_PIECES = 16
"""Pieces guessed per blocked chain and batch (on the reject path and on the accept path) when few are left."""


def _walk_chain(start: int, n: int, K: list, same_end: bool, covered: bytearray, validated: bytearray, l_min: int,
                ones: bytes):
    """Generator over the pieces (global indices) one chain tests, in the order of §2.8; receives verdicts.

    ``K[g]`` is the largest end whose piece from ``g`` fits (−1: none); every end from
    ``g + l_min`` to ``K[g]`` is taken to fit (``docs/design/smooth_contours.md`` §3).
    """
    end = start + n - 1
    for g in range(start, end + 1 - l_min):
        kg = K[g]
        if kg < 0:
            continue
        cov_i = covered[g]
        k = kg
        lo = g + l_min
        while k >= lo:
            if cov_i:  # skip rule: both ends covered; jump to the largest uncovered end
                k = covered.rfind(b"\0", lo, k + 1)
                if k < 0:
                    break
            if same_end and g == start and k == end:  # a complete cycle is never one piece
                k -= 1
                continue
            if k - 2 > g + 3:
                covered[g + 3:k - 2] = ones[:k - 5 - g]
            ok = yield (g, k)
            if ok:
                covered[g:k + 1] = ones[:k + 1 - g]
                validated[g:k + 1] = ones[:k + 1 - g]
                break
            k -= 1


def validate_chains(tester, X, Y, K, starts, sizes, l_min: int, stats: SmoothContourStats, progress=None,
                    compiled: bool = False) -> np.ndarray:
    """The walks of §2.8 over all chains, each piece they ask for tested by ``tester`` (§2.9–2.11).

    Parameters
    ----------
    tester : regions.RegionTester
        The region test on the difference image, with the chains' points.
    X, Y : (M,) float64 ndarray
        The chains' points, concatenated.
    K : (M,) int64 ndarray
        For each start, the largest fitting end (:func:`.fits.longest_fits`; −1: none).
    starts, sizes : (C,) int64 ndarray
        First index and point count of each chain.
    l_min : int
        L_min of §2.7.
    stats : SmoothContourStats
        Receives the counts of pieces tested, accepted, pre-test rejections and region samples.
    progress : callable, optional
        ``progress(fraction, message) -> bool | None`` (NumPy path); returning False cancels.
    compiled : bool
        Run :func:`.walk_jit.validate` on the shared threads (the same flags); a failure raises
        :class:`..jit.KernelFailure` (the detection falls back as a whole).

    Returns
    -------
    (M,) bool ndarray
        Whether each point lies on an accepted piece.
    """
    if not compiled:
        return _validate_numpy(tester, X, Y, K, starts, sizes, l_min, stats, progress)
    val, counters = _compiled_validation(tester, X, Y, K, starts, sizes, l_min, tester.D.shape, tester.xy_size)
    stats.region_samples += int(counters[0])
    stats.pieces_pretest_rejected += int(counters[1])
    stats.pieces_evaluated += int(counters[2])
    stats.pieces_tested += int(counters[2])
    stats.pieces_accepted += int(counters[3])
    return val


def _validate_numpy(tester, X, Y, K, starts, sizes, l_min: int, stats: SmoothContourStats, progress=None):
    """The walks of §2.8 over all chains, their pieces evaluated in batches across chains (NumPy path).

    Returns the validated flag of every point.
    """
    covered = bytearray(X.size)
    validated = bytearray(X.size)
    ones = b"\x01" * (X.size + 1)
    Kl = K.tolist()
    cache: dict[tuple[int, int], bool] = {}
    blocked: dict[int, tuple[int, int]] = {}
    gens = {}
    has_piece = np.zeros(sizes.size, bool)
    np.logical_or.at(has_piece, np.repeat(np.arange(sizes.size), sizes), K >= 0)
    for c in np.nonzero(has_piece)[0].tolist():
        st, n = int(starts[c]), int(sizes[c])
        same = bool(X[st] == X[st + n - 1] and Y[st] == Y[st + n - 1])
        g = _walk_chain(st, n, Kl, same, covered, validated, l_min, ones)
        try:
            blocked[c] = next(g)
            gens[c] = g
        except StopIteration:
            pass
    n_walks = max(len(blocked), 1)
    n_tested = n_accepted = 0
    while blocked:
        check_progress(progress, 0.35 + 0.6 * (1.0 - len(blocked) / n_walks), "contours: validating pieces")
        # with few chains left, the fixed cost of a batch dominates: guess their next pieces
        spec_depth = _GUESSED_PIECES if len(blocked) <= _FEW_CHAINS else 0
        if not spec_depth:
            # Every blocked request is new and is asked once (a walk never repeats a piece),
            # so the verdicts go straight back to the walks, without the cache.
            items = list(blocked.items())
            n = len(items)
            res = tester.evaluate(np.fromiter((r[0] for _, r in items), np.int64, n),
                                  np.fromiter((r[1] for _, r in items), np.int64, n)).tolist()
            n_tested += n
            n_accepted += sum(res)
            for (c, _), verdict in zip(items, res):
                try:
                    blocked[c] = gens[c].send(verdict)
                except StopIteration:
                    del blocked[c]
                    del gens[c]
            continue
        else:
            need = []
            for c, (a, b) in blocked.items():
                need.append((a, b))
                # speculation: the next pieces on the reject path, and on the accept path
                end = int(starts[c] + sizes[c] - 1)
                for d in range(1, spec_depth + 1):
                    if b - d >= a + l_min:
                        need.append((a, b - d))
                nx_ = 0
                for ii in range(a + 1, min(end, b) + 1):
                    kk = Kl[ii]
                    if kk > b:
                        need.append((ii, kk))
                        nx_ += 1
                        if nx_ >= spec_depth:
                            break
            need = [p for p in dict.fromkeys(need) if p not in cache]
        if need:
            arr = np.array(need, np.int64)
            res = tester.evaluate(arr[:, 0], arr[:, 1]).tolist()
            cache.update(zip(need, res))
        get = cache.get
        for c, req in list(blocked.items()):
            send = gens[c].send
            try:
                verdict = get(req)
                while verdict is not None:
                    n_tested += 1
                    n_accepted += verdict
                    req = send(verdict)
                    verdict = get(req)
                blocked[c] = req
            except StopIteration:
                del blocked[c]
                del gens[c]
    stats.pieces_tested += n_tested
    stats.pieces_accepted += n_accepted
    return np.frombuffer(bytes(validated), np.uint8).astype(bool)


def _thread_split(costs: np.ndarray, parts: int) -> list[np.ndarray]:
    """Chain indices for ``parts`` workers, balanced by cost (largest first to the least loaded)."""
    order = np.argsort(-costs, kind="stable")
    loads = [0.0] * parts
    groups: list[list[int]] = [[] for _ in range(parts)]
    for c, w in zip(order.tolist(), costs[order].tolist()):
        j = loads.index(min(loads))
        groups[j].append(c)
        loads[j] += w
    return [np.sort(np.asarray(g, np.int64)) for g in groups if g]


def _compiled_validation(tester, X, Y, K, starts, sizes, l_min: int, shape, xy_size: float):
    """The walks of §2.8 with the tests of §2.9–2.11 by the compiled kernel; chains are independent, so
    they are shared out among the threads (the kernels release the GIL). Returns (validated, counters)."""
    n = np.arange(X.size)
    cost = np.add.reduceat(np.maximum(K - n - l_min + 1, 0), starts) if starts.size else np.zeros(0)
    groups = _thread_split(cost.astype(np.float64), min(default_threads(), max(1, starts.size)))

    def run(i):
        counters = np.zeros(4, np.int64)
        sel = groups[i]
        val = jit.call(walk_jit.validate, X, Y, starts[sel], sizes[sel], K, tester.Dext, tester.bins,
                       tester.vmin, tester.scale, shape[0], shape[1], xy_size, l_min, counters)
        return val, counters

    out = map_bands(run, range(len(groups)))
    val = np.zeros(X.size, bool)
    counters = np.zeros(4, np.int64)
    for v, c in out:
        val |= v.astype(bool)
        counters += c
    return val, counters
