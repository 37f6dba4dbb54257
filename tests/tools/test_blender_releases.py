# SPDX-License-Identifier: GPL-3.0-or-later
"""tools/blender_releases.py: the release table agrees with the manifest and pyproject, and the tool
refuses what it cannot do in one line."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
TOOL = REPO / "tools" / "blender_releases.py"


def test_the_table_starts_at_the_manifests_minimum_and_holds_the_dev_pins(load_script):
    tool = load_script("tools/blender_releases.py")
    manifest = tomllib.loads((REPO / "blender_manifest.toml").read_text())
    oldest = min(tool.RELEASES.values(), key=lambda r: tuple(map(int, r.bpy.split("."))))
    assert manifest["blender_version_min"].startswith(oldest.name + ".")
    assert "blender_version_max" not in manifest  # every newer release is claimed: the table ends at the newest
    dev = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["optional-dependencies"]["dev"]
    pins = {r.split(";")[0].strip() for r in dev if r.startswith("bpy")}
    assert pins <= {f"bpy=={r.bpy}" for r in tool.RELEASES.values()}, pins
    # each Python the releases embed is one the build bundles wheels for
    bmod = load_script("tools/build_extension.py")
    assert {r.python for r in tool.RELEASES.values()} == set(bmod.PYTHON_VERSIONS)


def test_unknown_release_and_missing_python_are_one_line(monkeypatch, tmp_path, load_script):
    r = subprocess.run([sys.executable, str(TOOL), "setup", "3.6"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "unknown release 3.6" in r.stderr
    tool = load_script("tools/blender_releases.py")
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.delenv("MATMORPHER_PYTHON313", raising=False)
    try:
        tool.find_python("3.13") if not Path("/opt/python3.13/bin/python3.13").exists() else None
    except tool.SetupError as e:
        assert "no Python 3.13 found" in str(e) and "build_python313.sh" in str(e)
    else:
        assert Path("/opt/python3.13/bin/python3.13").exists(), "find_python found a Python 3.13 in an empty PATH"
