# SPDX-License-Identifier: GPL-3.0-or-later
"""The transport's linear systems (``transport/system.py`` and its twin ``system_jit.py``)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from matmorpher.matmorpher_addon import jit
from matmorpher.matmorpher_addon import transport as tg


needs_jit = pytest.mark.skipif(not jit.available(), reason="numba not installed: only the NumPy path exists")


@needs_jit
def test_compiled_normal_matrix_equals_the_sparse_products(monkeypatch):
    """Σ_i W_i A_iᵀA_i + the Laplacian part, scattered point by point into the pattern, equals the
    NumPy path's (cells·16 × points) product and scatter, on every point and on a subset."""
    from matmorpher.matmorpher_addon.transport.system import Problem

    rng = np.random.default_rng(5)
    P = np.concatenate([rng.random((3000, 2)), [[0.0, 0.0], [1.0, 1.0], [1.0, 0.0]]])   # corners: last cells
    prob = Problem(P, tg.TransportSettings(grid_size=24))
    lap = prob.lap_vector(rng.random(prob.L.shape[0]))
    for rows in (None, np.arange(0, len(P), 3)):
        lev = prob.level(rows)
        W = rng.random(len(P) if rows is None else len(rows))
        monkeypatch.setattr(jit, "_DISABLED", None)
        got = prob.matrix(W, lap, lev)
        monkeypatch.setattr(jit, "_DISABLED", "switched off by the test")
        want = prob.matrix(W, lap, lev)
        np.testing.assert_array_equal(got.indices, want.indices)
        np.testing.assert_allclose(got.data, want.data, rtol=1e-13, atol=1e-13 * np.abs(want.data).max())
        dense = (lev.A.T @ sp.diags(W) @ lev.A).toarray()
        np.testing.assert_allclose(got.toarray() - sp.csr_matrix((lap, want.indices, want.indptr)).toarray(),
                                   dense, atol=1e-12)
