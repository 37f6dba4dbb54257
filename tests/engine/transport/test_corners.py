# SPDX-License-Identifier: GPL-3.0-or-later
"""Corner Jacobians and the fold-free relaxation (``transport/corners.py`` and its twin ``corners_jit.py``)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from matmorpher.matmorpher_addon import jit
from matmorpher.matmorpher_addon import transport as tg
from matmorpher.matmorpher_addon.transport.corners import cell_min_jacobian, constrained_relax
from matmorpher.matmorpher_addon.transport.system import grid_operators


def _relax_case(N=17, seed=2):
    rng = np.random.default_rng(seed)
    ident = tg.identity_grid(N).reshape(-1, 2)
    target = ident + rng.normal(0, 0.6 / (N - 1), ident.shape)       # folds on many cells
    target = np.clip(target, 0, 1)
    ops = grid_operators(N, "periodic", 4000.0)
    S = (ops["L"].T @ ops["L"]).tocsr() * 200.0 + sp.identity(N * N, format="csr") * 50.0
    H = (S + ops["Bx"], S + ops["By"])
    frozen = np.zeros((N * N, 2), bool)
    for axis in (0, 1):
        frozen[ops["pins"][axis][0], axis] = True
    target[frozen] = ident[frozen]
    return ident, target, H, frozen


@pytest.mark.parametrize("omega", [1.0, 1.8])
def test_compiled_relaxation_equals_numpy(monkeypatch, omega):
    if not jit.available():
        pytest.skip("numba not installed: only the NumPy path exists")
    N = 17
    ident, target, H, frozen = _relax_case(N)
    out = {}
    for use in (True, False):
        monkeypatch.setattr(jit, "_DISABLED", None if use else "switched off by the test")
        v = ident.copy()
        for _ in range(3):
            v = constrained_relax(v, target, H, frozen, N, 0.002, sweeps=3, omega=omega)
        out[use] = v
    np.testing.assert_allclose(out[True], out[False], rtol=0, atol=1e-12)


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("omega", [1.0, 1.8])
def test_constrained_relax_stays_fold_free_and_lowers_the_energy(monkeypatch, omega, compiled):
    """From a fold-free grid towards a folding target: every sweep keeps the corner Jacobians
    above the margin, the held boundary coordinates stay put, and ‖v − target‖²_H falls."""
    monkeypatch.setattr(jit, "_DISABLED", None if compiled else "switched off by the test")
    N = 17
    ident, target, H, frozen = _relax_case(N)
    assert (cell_min_jacobian(target.reshape(N, N, 2)) <= 0).any()

    def energy(v):
        d = v - target
        return float(d[:, 0] @ (H[0] @ d[:, 0]) + d[:, 1] @ (H[1] @ d[:, 1]))

    v, margin = ident.copy(), 0.002
    for _ in range(4):
        out = constrained_relax(v, target, H, frozen, N, margin, sweeps=3, omega=omega)
        assert cell_min_jacobian(out.reshape(N, N, 2)).min() >= margin
        assert energy(out) < energy(v)
        np.testing.assert_array_equal(out[frozen], ident[frozen])
        v = out


def test_cell_min_jacobian_matches_the_corner_jacobians():
    """The fast per-cell minimum equals the minimum of grid_jacobians' four corners (folded cells included)."""
    rng = np.random.default_rng(5)
    g = tg.identity_grid(33) + rng.normal(0, 0.02, (33, 33, 2))
    ref = tg.grid_jacobians(g).min(axis=-1)
    assert (ref <= 0).any() and (ref > 0).any()
    np.testing.assert_allclose(cell_min_jacobian(g), ref, rtol=1e-12, atol=1e-12)
