# SPDX-License-Identifier: GPL-3.0-or-later
"""Small synthetic material folders for the io tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from matmorpher.matmorpher_addon.io.images import write_image


def _bumps(h=96, w=128):
    y, x = np.mgrid[0:h, 0:w]
    return (0.5 + 0.25 * np.sin(2 * np.pi * x / w * 3) * np.cos(2 * np.pi * y / h * 2)
            + 0.1 * np.sin(2 * np.pi * (x / w + 2 * y / h))).astype(np.float32)


def _write_set(folder: Path, h=32, w=48, **overrides):
    folder.mkdir(parents=True, exist_ok=True)
    height = _bumps(h, w)
    maps = {"albedo.png": np.dstack([height, 0.5 * height, 1 - height]), "height.png": height,
            "roughness.png": 1 - height}
    maps.update(overrides)
    for name, arr in maps.items():
        if arr is not None:
            write_image(folder / name, arr, "png16" if name.startswith("height") else "png8")
    return folder


@pytest.fixture
def bumps():
    """``bumps(h=96, w=128)``: a smooth periodic height field in [0, 1] (float32)."""
    return _bumps


@pytest.fixture
def write_set():
    """``write_set(folder, h=32, w=48, **overrides)``: albedo.png, height.png (16-bit) and roughness.png of
    :func:`_bumps` written into ``folder``; ``overrides`` maps a file name to its pixels (None: not written).
    Returns the folder."""
    return _write_set
