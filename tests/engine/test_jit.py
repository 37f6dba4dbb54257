# SPDX-License-Identifier: GPL-3.0-or-later
"""The kernel policy's cache loading (matmorpher_addon/jit.py): a kernel compiled by one process is
loaded by the next from Numba's on-disk cache without the registry refresh, and computes the same."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from matmorpher.matmorpher_addon import jit

pytestmark = pytest.mark.skipif(not jit.available(), reason="Numba not available")

KERNEL = '''
from matmorpher.matmorpher_addon import jit


@jit.kernel
def weighted_sum(a, w):
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * w
    return s


@jit.kernel
def scaled(a, w):
    out = a.copy()  # an array made by the kernel: needs Numba's runtime (NRT)
    for i in range(out.shape[0]):
        out[i] *= w
    return out
'''

PROBE = '''
import sys
import numpy as np
sys.path.insert(0, sys.argv[1])
import cached_kernel as k
a = np.arange(7.0)
print(type(k.weighted_sum._cache).__name__, k.weighted_sum(a, 0.5), k.scaled(a, 3.0).tolist(),
      sum(k.weighted_sum.stats.cache_hits.values()) + sum(k.scaled.stats.cache_hits.values()),
      "numba.np.linalg" in sys.modules, sep="|")
'''


def _probe(folder) -> list[str]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    env.pop("MATMORPHER_NO_JIT", None)
    r = subprocess.run([sys.executable, "-c", PROBE, str(folder)], env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip().split("|")


def test_a_cached_kernel_loads_without_the_registry_refresh_and_computes_the_same(tmp_path):
    (tmp_path / "cached_kernel.py").write_text(textwrap.dedent(KERNEL))
    expected = ["10.5", "[0.0, 3.0, 6.0, 9.0, 12.0, 15.0, 18.0]"]
    # first process: nothing cached, Numba's own load misses and the compiler (which refreshes) runs
    cls, total, arr, hits, refreshed = _probe(tmp_path)
    assert cls == "_NoRefreshCache" and [total, arr] == expected and (hits, refreshed) == ("0", "True")
    assert list((tmp_path / "__pycache__").glob("cached_kernel.*.nbi"))
    # second process: both loaded from the cache; the refresh (which imports numba.np.linalg) never ran
    cls, total, arr, hits, refreshed = _probe(tmp_path)
    assert [total, arr] == expected and (hits, refreshed) == ("2", "False")


def test_the_dispatcher_is_left_alone_without_numbas_function_cache():
    class Other:
        _cache = object()

    d = Other()
    assert jit._load_without_refresh(d) is d and type(d._cache) is object
