# SPDX-License-Identifier: GPL-3.0-or-later
"""The Blender tests run inside the PyPI ``bpy`` module; make it look like a Blender download.

A Blender download runs add-ons with its own Python, whose ``site-packages`` holds the
OpenImageIO module the add-on reads and writes images with. The PyPI ``bpy`` modules of
5.x carry that folder (``bpy/<version>/python/lib/python3.x/site-packages``) but leave it
off the host Python's ``sys.path``; it is put first here, so these tests use Blender's own
OpenImageIO as the add-on does in a download. The 4.2 and 4.5 modules carry no such folder:
there the test environment's ``openimageio`` wheel stands in (a project dependency).
"""

from __future__ import annotations

import glob
import importlib.util
import os
import sys

import pytest


def blender_site_packages() -> str | None:
    """The ``site-packages`` folder inside the installed ``bpy`` module, if it has one."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        return None
    for loc in spec.submodule_search_locations:
        pattern = os.path.join(loc, "*", "python", "lib", "python3.*", "site-packages")
        hits = sorted(glob.glob(pattern))
        if hits:
            return hits[-1]
    return None


_SITE = blender_site_packages()
if _SITE is not None and _SITE not in sys.path and "OpenImageIO" not in sys.modules:
    sys.path.insert(0, _SITE)


# What a Blender download's Python holds besides the standard library (its own packages).
DOWNLOAD_PACKAGES = ("bpy", "numpy", "numpy.libs", "requests", "urllib3", "idna", "certifi",
                     "charset_normalizer", "zstandard")


@pytest.fixture(scope="session")
def download_like_pythonpath():
    """:func:`make_download_like_pythonpath`, for tests that start a Blender process."""
    return make_download_like_pythonpath


def make_download_like_pythonpath(folder) -> str:
    """A ``PYTHONPATH`` (for ``python -S``) holding only what a Blender download's Python has.

    ``folder`` gets links to this environment's ``bpy`` module, NumPy and the few packages
    Blender bundles; OpenImageIO is Blender's own (the 5.x modules' ``site-packages``) or,
    where the module carries none (4.2, 4.5), this environment's ``openimageio`` wheel.
    Nothing else of the host environment (SciPy, scikit-image, Numba, the project) is
    importable, as in a download.
    """
    from pathlib import Path

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    bpy_dir = Path(importlib.util.find_spec("bpy").submodule_search_locations[0])
    host = bpy_dir.parent
    names = list(DOWNLOAD_PACKAGES)
    site = blender_site_packages()
    if site is None:
        names.append("OpenImageIO")
    for name in names:
        if (host / name).exists() and not (folder / name).exists():
            (folder / name).symlink_to(host / name)
    return os.pathsep.join([str(folder)] + ([site] if site else []))


def pytest_unconfigure(config):
    """Unregister the add-on before the interpreter exits: the bpy module of 4.2 crashes, and that
    of 4.5 hangs, at exit while an add-on's classes or handlers are registered (a Blender download
    unregisters add-ons itself when it quits)."""
    bpy = sys.modules.get("bpy")
    if bpy is not None and hasattr(bpy.types.Scene, "matmorpher"):
        import matmorpher

        matmorpher.unregister()
