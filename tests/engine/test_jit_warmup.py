# SPDX-License-Identifier: GPL-3.0-or-later
"""First use of the compiled kernels: detected, and compiled ahead by warm_up."""

from __future__ import annotations

import pytest

from matmorpher.matmorpher_addon import jit
from matmorpher.matmorpher_addon import jit_warmup


def test_warm_up_leaves_no_first_use_behind():
    seconds = jit_warmup.warm_up()
    assert seconds >= 0.0
    assert jit_warmup.first_use() is False  # compiled (or loaded) now, or Numba is off


@pytest.mark.skipif(not jit.available(), reason="Numba not available")
def test_first_use_is_seen_from_the_cache(monkeypatch):
    from matmorpher.matmorpher_addon.contours.smooth import edges_jit

    class Uncached:
        signatures = ()

        class _cache:
            class _cache_file:
                _index_path = "/nonexistent/edge_points.nbi"

    monkeypatch.setattr(edges_jit, "edge_points", Uncached)
    assert jit_warmup.first_use() is True
    monkeypatch.setattr(jit, "available", lambda: False)
    assert jit_warmup.first_use() is False  # NumPy path: nothing to compile
