# SPDX-License-Identifier: GPL-3.0-or-later
"""parallel.map_bands: parallel on ordinary threads (whatever their name), serial on engine workers."""

from __future__ import annotations

import os
import threading

import pytest

from matmorpher.matmorpher_addon import parallel


def _two_bands_meet():
    """Two bands that only finish if they run at the same time (a barrier of 2)."""
    barrier = threading.Barrier(2, timeout=5)

    def band(_start):
        barrier.wait()
        return threading.get_ident()

    return band


@pytest.mark.parametrize("name", ["matmorpher-matmorpher.compute_transport", "MainThread-like", "matmorpher"])
def test_bands_run_in_parallel_on_any_named_thread(monkeypatch, name):
    monkeypatch.setenv("MATMORPHER_THREADS", "2")
    out = {}

    def job():
        try:
            out["idents"] = parallel.map_bands(_two_bands_meet(), [0, 1])
        except BaseException as exc:  # noqa: BLE001 - checked below
            out["error"] = exc

    t = threading.Thread(target=job, name=name)
    t.start()
    t.join(20)
    assert "error" not in out, out.get("error")
    assert len(set(out["idents"])) == 2


def test_bands_are_serial_on_an_engine_worker(monkeypatch):
    monkeypatch.setenv("MATMORPHER_THREADS", "2")
    seen = []

    def nested(_):
        assert parallel.on_worker_thread()
        # on a marked worker the bands run on this very thread (no wait on the pool: no deadlock)
        return parallel.map_bands(lambda s: (seen.append(threading.get_ident()), s)[1], range(4))

    with parallel.worker_pool(2, "any-name") as pool:
        results = list(pool.map(nested, range(4)))
    assert results == [[0, 1, 2, 3]] * 4
    assert not parallel.on_worker_thread()
    # the shared pool's own threads are marked too: a band that calls map_bands again stays serial
    assert parallel.map_bands(lambda s: parallel.map_bands(lambda x: x + s, [0, 1]), [10, 20]) == [[10, 11], [20, 21]]


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
def test_bands_run_in_a_forked_child_after_the_pool_was_used(monkeypatch):
    """The command server forks a warm process: the child has none of the pool's threads, so it must
    start its own pool instead of queueing bands that nobody runs."""
    monkeypatch.setenv("MATMORPHER_THREADS", "2")
    assert parallel.map_bands(lambda s: s * 2, [1, 2, 3]) == [2, 4, 6]  # the parent's pool exists now
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child's result is its exit status
        import threading

        result: list = []
        t = threading.Thread(target=lambda: result.append(parallel.map_bands(lambda s: s + 1, [1, 2, 3])),
                             daemon=True)
        t.start()
        t.join(20)
        os._exit(0 if result == [[2, 3, 4]] else 1)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
