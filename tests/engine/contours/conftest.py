# SPDX-License-Identifier: GPL-3.0-or-later
"""Fixtures of the contour tests."""

from __future__ import annotations

import pytest

from matmorpher.matmorpher_addon import jit


@pytest.fixture(params=[True, False], ids=["compiled", "numpy"])
def kernel_path(request, monkeypatch):
    """Run the test once with the compiled twins and once with the NumPy code (skipped without Numba);
    the value says which."""
    if request.param and not jit.available():
        pytest.skip("numba not installed: only the NumPy path exists")
    monkeypatch.setattr(jit, "_DISABLED", None if request.param else "switched off by the test")
    return request.param
