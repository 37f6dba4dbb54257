# SPDX-License-Identifier: GPL-3.0-or-later
"""The registration floor the transport benchmark reports (``bench_transport.forward_floor``), against
the closed form of a target made of parallel lines."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def bench(load_script):
    """The benchmark script, loaded once (it is a script, not a package module)."""
    return load_script("tests/benchmarks/bench_transport.py")


def _lines(spacing: float, n: int = 2000) -> np.ndarray:
    x = np.linspace(0, 1, n, endpoint=False)
    return np.concatenate([np.stack([x, np.full_like(x, y)], 1) for y in np.arange(spacing / 2, 1, spacing)])


@pytest.mark.parametrize("c", [4.0, 3.6, 2.0])
def test_forward_floor_equals_the_bathtub_closed_form_on_parallel_lines(bench, c):
    # Lines 0.1 apart: the distance D to them is uniform on [0, h/2]. The least mean distance with the
    # moved density in [1/c, c] puts c on the nearest 1/(c + 1) of the area (mean D there: q h/4) and 1/c
    # on the rest (mean D: (1 + q) h/4).
    h = 0.1
    Q = _lines(h)
    P = np.random.default_rng(0).random((100_000, 2))   # an even source
    q = 1.0 / (c + 1.0)
    exact = c * q * (q * h / 4) + (1.0 - q) / c * ((1.0 + q) * h / 4)
    floor = bench.forward_floor(P, Q, area_bound=c, crushed=0.0, samples=512)
    assert floor == pytest.approx(exact, rel=0.01)
    # the identity map's forward term (h/4) is above it, and sparing area for crushing only lowers it
    assert floor < h / 4
    assert bench.forward_floor(P, Q, area_bound=c, crushed=0.03, samples=512) < floor
