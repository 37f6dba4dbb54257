# SPDX-License-Identifier: GPL-3.0-or-later
"""The extension as a user gets it: built by Blender's CLI, validated, installed, enabled, removed.

The build goes through ``tools/build_extension.py`` (the documented command)
without downloading anything: ``--no-wheels`` for the install test (this Python
already has SciPy and scikit-image), and fake wheel files for the split-platform
test, which checks that ``--split-platforms`` puts each platform's wheels, and
only those, into that platform's zip with a manifest listing them.

Installing needs ``BLENDER_USER_RESOURCES`` set before ``import bpy``, so it runs
in a subprocess (it would fight the other bpy tests in this pytest process).
"""

from __future__ import annotations

import importlib.util
import json
import re
import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("bpy")

pytestmark = pytest.mark.blender

REPO = Path(__file__).resolve().parents[2]
BUILD = REPO / "tools" / "build_extension.py"


def _build(tmp: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(BUILD), "--output-dir", str(tmp / "dist"),
                           "--stage-dir", str(tmp / "stage"), *args],
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def plain_zip(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("ext")
    r = _build(tmp, "--no-wheels")
    assert r.returncode == 0, r.stdout + r.stderr
    zips = sorted((tmp / "dist").glob("matmorpher-*.zip"))
    assert [z.name for z in zips] == ["matmorpher-0.1.0.zip"]
    return zips[0]


def test_zip_contents_exclude_dev_files(plain_zip):
    names = zipfile.ZipFile(plain_zip).namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names
    assert any(n.startswith("node_groups/") for n in names)
    assert any(n.startswith("matmorpher_addon/") for n in names)
    bad = [n for n in names if n.startswith(("tests/", "tools/", ".ci/", ".venv/", "wheels/", "dist/", "build/"))
           or "__pycache__" in n or ".egg-info" in n or n.endswith((".pyc", "pyproject.toml"))
           or n.startswith(".")]
    assert not bad, bad
    manifest = tomllib.loads(zipfile.ZipFile(plain_zip).read("blender_manifest.toml").decode())
    assert manifest["id"] == "matmorpher" and manifest["blender_version_min"] == "4.2.0"
    assert manifest["license"] == ["SPDX:GPL-3.0-or-later"]
    assert "files" in manifest["permissions"]
    assert not manifest["tagline"].endswith((".", "!", "?"))


def test_committed_manifest_lists_no_wheels():
    """A fresh clone must build: the wheels are not in git, so the manifest must not name them."""
    manifest = tomllib.loads((REPO / "blender_manifest.toml").read_text())
    assert "wheels" not in manifest and "platforms" not in manifest


def test_split_platforms_with_cached_wheels(tmp_path, load_script):
    """Offline build from a wheel cache: one zip per platform, each with its own wheels only."""
    mod = load_script("tools/build_extension.py")
    cache = tmp_path / "cache"
    cache.mkdir()
    tags = {"linux-x64": "manylinux_2_17_x86_64.manylinux2014_x86_64", "windows-x64": "win_amd64",
            "macos-arm64": "macosx_12_0_arm64"}
    pure = {"networkx", "imageio", "tifffile", "packaging", "lazy-loader"}
    for dist, version in mod.WHEELS:
        compiled = dist not in pure
        stem = f"{dist.replace('-', '_')}-{version}"
        plats = tags.values() if compiled else ["any"]
        for p in plats:
            for abi in (("cp311-cp311", "cp313-cp313", "cp312-cp312") if compiled else ("py3-none",)):
                with zipfile.ZipFile(cache / f"{stem}-{abi}-{p}.whl", "w") as z:
                    z.writestr("fake.txt", "not a real wheel")
    # a macOS 14-only wheel must never be picked (Blender 4.2 supports macOS 11.2+)
    with zipfile.ZipFile(cache / "scipy-1.15.3-cp311-cp311-macosx_14_0_arm64.whl", "w") as z:
        z.writestr("fake.txt", "")
    r = _build(tmp_path, "--offline", "--wheel-dir", str(cache))
    assert r.returncode == 0, r.stdout + r.stderr
    zips = {z.name: z for z in (tmp_path / "dist").glob("*.zip")}
    assert sorted(zips) == sorted(f"matmorpher-0.1.0-{p.replace('-', '_')}.zip" for p in tags)
    for platform, tag in tags.items():
        z = zipfile.ZipFile(zips[f"matmorpher-0.1.0-{platform.replace('-', '_')}.zip"])
        wheels = sorted(n for n in z.namelist() if n.endswith(".whl"))
        # both Pythons' compiled wheels (Blender 4.2-5.0: 3.11, 5.1+: 3.13), one pure wheel each, no cp312
        n_compiled = sum(d not in pure for d, _v in mod.WHEELS)
        assert len(wheels) == len(mod.WHEELS) + n_compiled, wheels
        for cp in ("cp311", "cp313"):
            compiled = [w for w in wheels if f"-{cp}-" in w]
            assert len(compiled) == n_compiled and all(w.endswith(f"{tag}.whl") for w in compiled), (platform, compiled)
        assert not [w for w in wheels if "cp312" in w]
        manifest = tomllib.loads(z.read("blender_manifest.toml").decode())
        assert set(manifest["platforms"]) == set(tags)
        # Blender's build writes what this zip really holds into [build.generated]
        generated = manifest["build"]["generated"]
        assert generated["platforms"] == [platform]
        assert sorted("wheels/" + Path(w).name for w in generated["wheels"]) == wheels
    assert (REPO / "blender_manifest.toml").read_text().count("wheels =") == 0


def test_offline_build_names_missing_wheels(tmp_path):
    (tmp_path / "empty").mkdir()
    r = _build(tmp_path, "--offline", "--wheel-dir", str(tmp_path / "empty"), "--platforms", "linux-x64")
    assert r.returncode == 2
    assert "scipy==" in r.stderr and "linux-x64" in r.stderr and "Traceback" not in r.stderr


INSTALL_SCRIPT = r'''
import json, os, sys
os.environ["BLENDER_USER_RESOURCES"] = sys.argv[1]
import bpy
result = {}
prefs = bpy.context.preferences
repo_dir = os.path.join(sys.argv[1], "repo")
prefs.extensions.repos.new(name="mmtest", module="mmtest", custom_directory=repo_dir, source="USER")
bpy.ops.extensions.package_install_files(repo="mmtest", filepath=sys.argv[2], enable_on_install=False)
result["installed"] = os.path.isfile(os.path.join(repo_dir, "matmorpher", "blender_manifest.toml"))
result["files"] = sorted(os.listdir(os.path.join(repo_dir, "matmorpher"))) if result["installed"] else []
try:
    bpy.ops.preferences.addon_enable(module="bl_ext.mmtest.matmorpher")
except Exception as ex:  # the operator raises when register() fails
    result["enable_error"] = repr(ex)
result["enabled"] = "bl_ext.mmtest.matmorpher" in prefs.addons
result["ops"] = sorted(n for n in dir(bpy.ops.matmorpher)) if result["enabled"] else []
result["scene_prop"] = hasattr(bpy.types.Scene, "matmorpher")
mod = sys.modules.get("bl_ext.mmtest.matmorpher")
result["node_groups_import"] = False
if mod is not None:
    import importlib
    try:
        importlib.import_module("bl_ext.mmtest.matmorpher.node_groups.geometry").ensure_displace_group()
        result["node_groups_import"] = True
    except Exception as ex:
        result["node_groups_error"] = repr(ex)
    import OpenImageIO
    result["oiio"] = OpenImageIO.__name__
repo_index = [r.module for r in prefs.extensions.repos].index("mmtest")
bpy.ops.extensions.package_uninstall(repo_index=repo_index, pkg_id="matmorpher")
result["after_uninstall_enabled"] = "bl_ext.mmtest.matmorpher" in prefs.addons
result["after_uninstall_dir"] = os.path.exists(os.path.join(repo_dir, "matmorpher"))
result["after_uninstall_scene_prop"] = hasattr(bpy.types.Scene, "matmorpher")
result["after_uninstall_ops"] = sorted(n for n in dir(bpy.ops.matmorpher))
print("RESULT" + json.dumps(result))
'''


def test_install_enable_uninstall(plain_zip, tmp_path):
    script = tmp_path / "install.py"
    script.write_text(INSTALL_SCRIPT)
    r = subprocess.run([sys.executable, str(script), str(tmp_path / "user"), str(plain_zip)],
                       capture_output=True, text=True, timeout=180,
                       env={**os.environ, "PYTHONPATH": ""})
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT")]
    assert r.returncode == 0 and lines, r.stdout[-3000:] + r.stderr[-3000:]
    res = json.loads(lines[-1][len("RESULT"):])
    print("install result:", res)
    assert res["installed"], res
    assert "tests" not in res["files"] and "tools" not in res["files"]
    assert res["enabled"], res
    # what it registers (docs/design/product.md, the Blender layer): the operators and the scene settings
    for op in ("compute_transport", "create_preview", "bake_sequence", "apply_to_selected"):
        assert op in res["ops"], (op, res["ops"])
    assert res["scene_prop"]
    assert res["node_groups_import"], res
    assert res["oiio"] == "OpenImageIO"  # Blender's own module: nothing to bundle
    # removed cleanly
    assert not res["after_uninstall_enabled"] and not res["after_uninstall_dir"]
    assert not res["after_uninstall_scene_prop"] and not res["after_uninstall_ops"], res


def test_blender_bundles_openimageio_module(load_script):
    """The engine imports ``OpenImageIO``; Blender ships that module, so no wheel is bundled for it.

    Every supported release's own UV-layout exporter imports it (a download carries it); the 5.x
    PyPI modules carry the module itself, the 4.2 and 4.5 ones no Python packages at all (there the
    test environment's ``openimageio`` wheel stands in, see conftest.py).
    """
    import bpy

    spec = importlib.util.find_spec("bpy")
    locs = [Path(loc) for loc in spec.submodule_search_locations]
    exporters = [p for loc in locs for p in loc.glob("*/scripts/addons_core/io_mesh_uv_layout/export_uv_png.py")]
    assert exporters and "import OpenImageIO" in exporters[0].read_text(), exporters
    hits = [p for loc in locs for p in loc.glob("*/python/lib/python3.*/site-packages/OpenImageIO")]
    if bpy.app.version >= (5, 0, 0):
        assert hits, "no OpenImageIO module inside the bpy (Blender) distribution"
    mod = load_script("tools/build_extension.py")
    assert not any(d.lower() in ("openimageio", "numpy") for d, _v in mod.WHEELS)


def test_one_place_for_the_bundled_pins(load_script):
    """The build bundles pyproject's `bundled` pins, and the dev install (the tests) uses the same ones."""
    mod = load_script("tools/build_extension.py")
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]
    assert [f"{d}=={v}" for d, v in mod.WHEELS] == [r.replace(" ", "") for r in extras["bundled"]]
    assert "matmorpher[bundled]" in extras["test"] and "matmorpher[test]" in extras["dev"]
    assert {"scipy", "scikit-image", "numba"} <= {d for d, _ in mod.WHEELS}
    # every bundled library the engine needs is also a runtime dependency, in a range holding the pin
    names = {re.split(r"[<>=!~ ]", r)[0] for r in project["dependencies"]}
    assert {"scipy", "scikit-image", "numba", "openimageio", "numpy"} <= names


@pytest.mark.skipif(not os.environ.get("CI"), reason="a hand-made environment may hold other versions; "
                                                       "CI installs `.[dev]` fresh")
def test_the_tests_run_the_bundled_versions(load_script):
    from importlib.metadata import version

    mod = load_script("tools/build_extension.py")
    wrong = {d: (v, version(d)) for d, v in mod.WHEELS if version(d) != v}
    assert not wrong, f"installed versions differ from the bundled pins: {wrong}"


def test_the_oldest_blender_is_stated_once_and_refused_in_one_line():
    """``blender_version_min`` (what Blender's installer checks) and the add-on's own guard agree; an older
    Blender gets one line naming both versions, a supported one none."""
    import matmorpher

    manifest = tomllib.loads((REPO / "blender_manifest.toml").read_text())
    assert tuple(int(x) for x in manifest["blender_version_min"].split(".")) == matmorpher.MIN_BLENDER
    msg = matmorpher.too_old_message((4, 1, 1))
    assert msg and "\n" not in msg and "4.2" in msg and "4.1.1" in msg
    assert matmorpher.too_old_message((3, 6, 19)) is not None
    for ok in ((4, 2, 0), (4, 5, 18), (5, 2, 6), (6, 0, 0)):
        assert matmorpher.too_old_message(ok) is None
