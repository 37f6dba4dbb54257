# SPDX-License-Identifier: GPL-3.0-or-later
"""The contours JSON document: the compiled writer and the standard encoder give the bytes that
``json.dumps`` of Python's own ``round(x, 6)`` gives."""

import json

import numpy as np
import pytest

from matmorpher.matmorpher_addon import jit
from matmorpher.matmorpher_addon.io import curves_json as cj


@pytest.fixture(params=[True, False], ids=["compiled", "encoder"])
def compiled(request, monkeypatch):
    if request.param and not jit.available():
        pytest.skip("numba not installed: only the encoder exists")
    monkeypatch.setattr(jit, "_DISABLED", None if request.param else "switched off by the test")
    return request.param


def _reference(size, curves) -> bytes:
    doc = {"image_size": list(size), "curves": [[[round(float(x), 6), round(float(y), 6)] for x, y in c]
                                                for c in curves]}
    return json.dumps(doc, separators=(",", ":")).encode()


def _curves(values: np.ndarray, rng) -> list[np.ndarray]:
    pts = values[: values.size // 2 * 2].reshape(-1, 2)
    cuts = np.sort(rng.choice(np.arange(1, len(pts)), size=min(40, len(pts) - 1), replace=False))
    return [c for c in np.split(pts, cuts) if len(c)]


def test_same_bytes_as_python_rounding_and_repr(compiled, monkeypatch):
    rng = np.random.default_rng(5)
    x = rng.uniform(-5.0, 1030.0, 20_000)
    ties = (np.floor(x * 1e6) + 0.5) / 1e6
    near = ties + rng.integers(-4, 5, x.size) * np.spacing(ties)
    tiny = rng.integers(-120, 121, 2_000) / 1e6  # repr's exponent form below 1e-4: 5e-05, -1.2e-05, 3e-06
    edge = np.array([0.0, -0.0, -1e-7, 4e-7, 0.5, 1.5, 2.5, 99.99995, 100.0, 1e-4, 9.9e-5, 1e-6, 2.0 ** 30 + 0.5,
                     123.4565, 8191.999999, -0.000001, 7e9])
    values = np.concatenate([x, near, tiny, edge, np.round(x, 3), np.round(x)])
    curves = _curves(rng.permutation(values), rng) + [edge.reshape(-1, 1).repeat(2, 1)]
    want = _reference((1024, 768), curves)
    if compiled:  # the kernel must write these itself, not hand them to the encoder
        monkeypatch.setattr(cj.json, "dumps", lambda *a, **k: pytest.fail("the encoder was used"))
    assert cj.curves_json((1024, 768), curves) == want


def test_values_out_of_the_kernels_range_still_come_out_right(compiled):
    curves = [np.array([[1.25, 2.0], [1e17, -3.5]]), np.array([[2.0 ** 40 + 0.5, 1.0]]), np.array([[np.inf, 0.0], [2.0 ** 53 / 1e6, 1.0]])]
    assert cj.curves_json((8, 8), curves) == json.dumps(
        {"image_size": [8, 8], "curves": [[[1.25, 2.0], [1e17, -3.5]], [[2.0 ** 40 + 0.5, 1.0]], [[float("inf"), 0.0],
                                                                       [round(2.0 ** 53 / 1e6, 6), 1.0]]]},
        separators=(",", ":")).encode()


def test_no_curves(compiled):
    assert cj.curves_json((4, 5), []) == b'{"image_size":[4,5],"curves":[]}'
    assert json.loads(cj.curves_json((4, 5), [np.zeros((1, 2))])) == {"image_size": [4, 5], "curves": [[[0.0, 0.0]]]}
