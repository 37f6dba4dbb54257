# SPDX-License-Identifier: GPL-3.0-or-later
"""The data term's weightings (``transport/weighting.py`` and its twin ``weighting_jit.py``)."""

from __future__ import annotations

import numpy as np
import pytest

from matmorpher.matmorpher_addon import jit
from matmorpher.matmorpher_addon import transport as tg
from matmorpher.matmorpher_addon.transport import weighting_jit
from matmorpher.matmorpher_addon.transport.weighting import pair_weights


needs_jit = pytest.mark.skipif(not jit.available(), reason="numba not installed: only the NumPy path exists")


@needs_jit
def test_compiled_data_term_matches_the_numpy_weights():
    rng = np.random.default_rng(13)
    Q = rng.random((2000, 2))
    d = np.sort(rng.uniform(0, 0.03, (800, 10)), axis=1)
    d[:5] = 0.0  # points exactly on a target
    j = rng.integers(0, len(Q), d.shape).astype(np.int32)
    s = tg.TransportSettings()
    Qx, Qy = np.ascontiguousarray(Q[:, 0]), np.ascontiguousarray(Q[:, 1])
    W, Cx, Cy, const = weighting_jit.data_term(d, j, Qx, Qy, Qx * Qx + Qy * Qy, s.kernel, s.s, s.eps, s.confidence_scale,
                                    2.0 * s.data_weight)
    w = pair_weights(d, s, 2.0)
    np.testing.assert_allclose(W, w.sum(1), rtol=2e-6)
    np.testing.assert_allclose(Cx, (w * Qx[j]).sum(1) / w.sum(1), rtol=2e-6)
    np.testing.assert_allclose(Cy, (w * Qy[j]).sum(1) / w.sum(1), rtol=2e-6)
    assert const == pytest.approx(float((w * (Qx * Qx + Qy * Qy)[j]).sum()), rel=2e-6)


def test_weighting_strategies_say_what_differs():
    """The solve asks the weighting's strategy: the authors' integer step, unchanged-system reuse and no
    projection; the normalised weighting's fractional steps, reverse pairs and projection."""
    from matmorpher.matmorpher_addon.transport.weighting import Authors, Normalized, weighting

    auth = weighting(tg.TransportSettings(weighting="authors"))
    norm = weighting(tg.TransportSettings())
    assert isinstance(auth, Authors) and isinstance(norm, Normalized)
    assert [auth.delta(t, 10) for t in (1, 9, 10)] == [0, 0, 1]
    assert [norm.delta(t, 10) for t in (1, 10)] == [0.1, 1.0]
    fp = np.random.default_rng(0).random((50, 2))
    assert not auth.unchanged(fp) and auth.unchanged(fp.copy()) and not auth.unchanged(fp + 1e-9)
    assert not norm.unchanged(fp) and not norm.unchanged(fp)
    assert (auth.projects, auth.reverse_pairs, auth.coarse_to_fine) == (False, False, False)
    assert (norm.projects, norm.reverse_pairs, norm.coarse_to_fine) == (True, True, True)
    assert auth.solve_options(3, 10, True, 0, 8) == (0.0, True)
    assert norm.solve_options(10, 10, False, 0, 8) == (0.0, True)
    d = np.sort(np.random.default_rng(1).random((40, 5)) * 0.02, axis=1)
    j = np.random.default_rng(2).integers(0, 30, (40, 5))
    Qx, Qy = np.random.default_rng(3).random((2, 30))
    W, C, const = Normalized.data_term(norm, d, j, Qx, Qy, Qx ** 2 + Qy ** 2, 1.0)   # compiled when available
    W0, C0, const0 = super(Normalized, norm).data_term(d, j, Qx, Qy, Qx ** 2 + Qy ** 2, 1.0)  # NumPy
    np.testing.assert_allclose(W, W0, rtol=1e-5)
    np.testing.assert_allclose(C, C0, rtol=1e-5, atol=1e-12)
