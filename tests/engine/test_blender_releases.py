# SPDX-License-Identifier: GPL-3.0-or-later
"""tools/blender_releases.py: the release table agrees with the manifest and pyproject, and the tool
refuses what it cannot do in one line."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
TOOL = REPO / "tools" / "blender_releases.py"


def _tool():
    spec = importlib.util.spec_from_file_location("blender_releases", TOOL)
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("blender_releases", mod)  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def test_the_table_starts_at_the_manifests_minimum_and_holds_the_dev_pins():
    tool = _tool()
    manifest = tomllib.loads((REPO / "blender_manifest.toml").read_text())
    oldest = min(tool.RELEASES.values(), key=lambda r: tuple(map(int, r.bpy.split("."))))
    assert manifest["blender_version_min"].startswith(oldest.name + ".")
    assert "blender_version_max" not in manifest  # every newer release is claimed: the table ends at the newest
    dev = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["optional-dependencies"]["dev"]
    pins = {r.split(";")[0].strip() for r in dev if r.startswith("bpy")}
    assert pins <= {f"bpy=={r.bpy}" for r in tool.RELEASES.values()}, pins
    # each Python the releases embed is one the build bundles wheels for
    build = importlib.util.spec_from_file_location("build_extension", REPO / "tools" / "build_extension.py")
    bmod = importlib.util.module_from_spec(build)
    sys.modules.setdefault("build_extension", bmod)
    build.loader.exec_module(bmod)
    assert {r.python for r in tool.RELEASES.values()} == set(bmod.PYTHON_VERSIONS)


def test_unknown_release_and_missing_python_are_one_line(monkeypatch, tmp_path):
    r = subprocess.run([sys.executable, str(TOOL), "setup", "3.6"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "unknown release 3.6" in r.stderr
    tool = _tool()
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.delenv("MATMORPHER_PYTHON313", raising=False)
    try:
        tool.find_python("3.13") if not Path("/opt/python3.13/bin/python3.13").exists() else None
    except tool.SetupError as e:
        assert "no Python 3.13 found" in str(e) and "build_python313.sh" in str(e)
    else:
        assert Path("/opt/python3.13/bin/python3.13").exists(), "find_python found a Python 3.13 in an empty PATH"
