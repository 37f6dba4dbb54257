# SPDX-License-Identifier: GPL-3.0-or-later
"""The linux zip in the Blender release this ``bpy`` module is, used as an artist would.

Run in each supported release (``tools/blender_releases.py test``): the zip that
``tools/build_extension.py`` makes (wheels for Python 3.11 and 3.13) is installed through
Blender's own installer and enabled in a fresh process whose ``sys.path`` holds only what
a Blender download has (``bpy``, NumPy, OpenImageIO, Blender's own Python packages), so
SciPy, scikit-image and Numba must come from the zip's wheels. Then Compute Transport,
Create Preview, renders at α = 0.25 and 0.75 in Cycles and Eevee, Bake Sequence, save;
a second process reopens the .blend, renders the same pixels and bakes again.

The zip is ``$MATMORPHER_TEST_ZIP`` when set (the release matrix builds it once), else
built here for linux-x64 (downloading the pinned wheels into ``wheels/`` if missing).
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("bpy")

pytestmark = [pytest.mark.blender, pytest.mark.slow,
              pytest.mark.skipif(sys.platform != "linux" or platform.machine() != "x86_64",
                                 reason="the workflow installs the linux-x64 zip")]

REPO = Path(__file__).resolve().parents[2]
SCRIPT = Path(__file__).with_name("release_workflow_script.py")


@pytest.fixture(scope="module")
def linux_zip(tmp_path_factory) -> Path:
    given = os.environ.get("MATMORPHER_TEST_ZIP")
    if given:
        return Path(given)
    tmp = tmp_path_factory.mktemp("zip")
    r = subprocess.run([sys.executable, str(REPO / "tools" / "build_extension.py"), "--platforms", "linux-x64",
                        "--output-dir", str(tmp / "dist"), "--stage-dir", str(tmp / "stage")],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    return next((tmp / "dist").glob("matmorpher-*-linux_x64.zip"))


@pytest.fixture(scope="module")
def session(linux_zip, demo_folders, download_like_pythonpath, tmp_path_factory):
    """Both phases' results: (first, reopened, work folder)."""
    materials = demo_folders("release_pair", 128, 3)
    tmp = tmp_path_factory.mktemp("release")
    work = tmp / "work"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    env["PYTHONPATH"] = download_like_pythonpath(tmp / "download")
    env["PYTHONNOUSERSITE"] = "1"

    def run(phase: str) -> dict:
        r = subprocess.run([sys.executable, "-S", str(SCRIPT), phase, str(tmp / "user"), str(linux_zip),
                            str(materials / "tiles"), str(materials / "planks"), str(work)],
                           capture_output=True, text=True, timeout=600, env=env)
        lines = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")]
        assert r.returncode == 0 and lines, f"{phase}: exit {r.returncode}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
        res = json.loads(lines[-1][len("RESULT "):])
        print(phase, json.dumps(res))
        assert "error" not in res, (phase, res["error"], r.stdout[-3000:])
        return res

    first = run("first")
    return first, run("reopen"), work


def _image(path: str) -> np.ndarray:
    from matmorpher.matmorpher_addon.io.images import read_image

    px, _ = read_image(Path(path))
    return px[..., :3]


def test_installs_from_the_zip_with_its_own_wheels(session):
    first, _, _ = session
    assert first["enabled"], first
    assert first["scipy_from_zip"], "SciPy must come from the zip's wheels, not from the host Python"


def test_buttons_in_order(session):
    first, _, _ = session
    assert first["compute"] == ["FINISHED"] and first["preview"] == ["FINISHED"], first
    assert first["preview_object"] == "MatMorpher Preview"


@pytest.mark.parametrize("engine", ["cycles", "eevee"])
def test_renders_follow_alpha(session, engine):
    first, _, _ = session
    lo, hi = (_image(first["renders"][f"{engine} {a}"]) for a in (0.25, 0.75))
    assert np.isfinite(lo).all() and np.isfinite(hi).all()
    assert lo.mean() > 0.02 and hi.mean() > 0.02, "the preview plane should fill the frame, lit"
    assert np.abs(hi - lo).mean() > 0.01, f"{engine}: α = 0.25 and 0.75 render alike"


def test_bake_sequence_writes_every_map_of_every_frame(session):
    first, reopened, _ = session
    assert first["bake_bake"] == ["FINISHED"]
    maps = ("albedo", "normal", "roughness", "metallic", "height")
    names = {Path(f).name for f in first["baked_files"]}
    for m in maps:
        assert {f"{m}_0001.png", f"{m}_0002.png"} <= names, (m, sorted(names))
    assert reopened["bake_rebake"] == ["FINISHED"] and len(reopened["baked_files"]) >= len(maps)


def test_saved_file_reopens_and_renders_the_same(session):
    first, reopened, _ = session
    assert reopened["enabled"] and reopened["alpha"] == pytest.approx(0.75)
    here = _image(first["renders"]["cycles 0.75"])
    there = _image(reopened["renders"]["cycles 0.75"])
    assert np.abs(here - there).mean() < 1e-3, np.abs(here - there).mean()


def test_zip_carries_wheels_for_both_pythons(linux_zip):
    """One zip for every release: each compiled library as a cp311 (Blender 4.2-5.0) and a cp313 (5.1+) wheel."""
    import zipfile

    wheels = [Path(n).name for n in zipfile.ZipFile(linux_zip).namelist() if n.endswith(".whl")]
    for lib in ("scipy", "scikit_image", "numba", "llvmlite", "pillow"):
        for cp in ("cp311", "cp313"):
            assert any(w.startswith(lib + "-") and f"-{cp}-{cp}-" in w for w in wheels), (lib, cp, wheels)
