# SPDX-License-Identifier: GPL-3.0-or-later
"""Run the Blender tests in every supported Blender release, each in its own environment.

Usage (from the repository root)::

    python3.11 tools/blender_releases.py test 4.2 5.2     # set up what is missing, then test
    python3.11 tools/blender_releases.py test all
    python3.11 tools/blender_releases.py setup 4.5        # only create .venv-blender-4.5
    python3.11 tools/blender_releases.py list

Each release gets ``.venv-blender-<release>`` (gitignored) with the Python that release
embeds, its ``bpy`` module from PyPI, the NumPy series it ships, and the project's ``test``
extra (``pip install -e ".[test]"``). ``test`` builds the linux-x64 extension zip once
(``tools/build_extension.py``, wheels for both Pythons) and runs ``pytest tests/blender``
in each environment with ``MATMORPHER_TEST_ZIP`` pointing at it, so every release installs
and uses the same zip an artist downloads (``tests/blender/test_release_workflow.py``).

Python 3.13 (Blender 5.1 and newer) is looked for as ``$MATMORPHER_PYTHON313``,
``python3.13`` on ``PATH``, ``~/.pyenv/versions/3.13.*`` and ``/opt/python3.13``; where
none exists, ``tools/ci/build_python313.sh`` builds one into ``/opt/python3.13``.
"""

from __future__ import annotations

import argparse
import glob
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Release:
    """One Blender release as the tests see it: its Python and the PyPI packages standing in for it."""

    name: str
    python: str
    bpy: str
    numpy: str | None  # the NumPy series the download ships; None: what bpy requires
    lts: bool = False

    @property
    def venv(self) -> Path:
        return REPO_ROOT / f".venv-blender-{self.name}"


RELEASES: dict[str, Release] = {r.name: r for r in (
    Release("4.2", "3.11", "4.2.23", "numpy==1.26.4", lts=True),
    Release("4.5", "3.11", "4.5.18", "numpy==1.26.4", lts=True),
    Release("5.0", "3.11", "5.0.1", "numpy==1.26.4"),
    Release("5.2", "3.13", "5.2.6", None, lts=True),
    Release("5.3", "3.13", "5.3.1", None),
)}
"""The releases the manifest claims (``blender_version_min`` 4.2.0, no maximum) that have a bpy module."""


class SetupError(Exception):
    """An environment could not be made; the message says what to do."""


def _python_version(exe: str) -> str | None:
    try:
        out = subprocess.run([exe, "-c", "import sys; print('%d.%d' % sys.version_info[:2])"],
                             capture_output=True, text=True, timeout=30)
    except OSError:
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def find_python(version: str) -> str:
    """An interpreter of CPython ``version`` ("3.11", "3.13"), or :class:`SetupError` saying how to get one."""
    env = os.environ.get("MATMORPHER_PYTHON" + version.replace(".", ""))
    candidates = [env] if env else []
    on_path = shutil.which(f"python{version}")
    candidates += [on_path] if on_path else []
    candidates += sorted(glob.glob(os.path.expanduser(f"~/.pyenv/versions/{version}.*/bin/python{version}")),
                         reverse=True)
    candidates.append(f"/opt/python{version}/bin/python{version}")
    for exe in candidates:
        if exe and os.path.exists(exe) and _python_version(exe) == version:
            return exe
    hint = (" (bash tools/ci/build_python313.sh builds one into /opt/python3.13)" if version == "3.13" else "")
    raise SetupError(f"no Python {version} found: install it or set MATMORPHER_PYTHON{version.replace('.', '')}"
                     + hint)


def _ready(release: Release) -> bool:
    py = release.venv / "bin" / "python"
    if not py.exists():
        return False
    check = subprocess.run([str(py), "-c", "import bpy, matmorpher, pytest; print(bpy.app.version_string)"],
                           capture_output=True, text=True, timeout=120)
    return check.returncode == 0 and check.stdout.strip().split()[0] == release.bpy


def setup(release: Release) -> Path:
    """``.venv-blender-<release>`` with that release's bpy and the project's test extra (reused when ready)."""
    if _ready(release):
        return release.venv
    python = find_python(release.python)
    print(f"[{release.name}] creating {release.venv.name} with {python}", flush=True)
    if release.venv.exists():
        shutil.rmtree(release.venv)
    subprocess.run([python, "-m", "venv", str(release.venv)], check=True)
    pip = [str(release.venv / "bin" / "python"), "-m", "pip"]
    subprocess.run([*pip, "install", "-q", "--upgrade", "pip"], check=True)
    reqs = [f"bpy=={release.bpy}", "-e", f"{REPO_ROOT}[test]"] + ([release.numpy] if release.numpy else [])
    if subprocess.run([*pip, "install", "-q", *reqs]).returncode != 0:
        raise SetupError(f"[{release.name}] pip install {' '.join(reqs)} failed (see above)")
    return release.venv


def build_zip(out_dir: Path, release: Release) -> Path:
    """The linux-x64 extension zip (both Pythons' wheels), built once for all releases with the
    extension CLI of ``release``'s Blender."""
    cmd = [str(release.venv / "bin" / "python"), str(REPO_ROOT / "tools" / "build_extension.py"),
           "--platforms", "linux-x64",
           "--output-dir", str(out_dir), "--stage-dir", str(out_dir / "stage")]
    if subprocess.run(cmd, stdout=subprocess.DEVNULL).returncode != 0:
        raise SetupError("tools/build_extension.py failed (see above)")
    return next(out_dir.glob("matmorpher-*-linux_x64.zip"))


def run_tests(release: Release, zip_path: Path | None, pytest_args: list[str]) -> int:
    env = dict(os.environ, MATMORPHER_TEST_ZIP=str(zip_path)) if zip_path else dict(os.environ)
    cmd = [str(release.venv / "bin" / "python"), "-m", "pytest", "tests/blender", "-p", "no:cacheprovider",
           *pytest_args]
    print(f"[{release.name}] $ {' '.join(cmd)}", flush=True)
    t0 = time.monotonic()
    rc = subprocess.run(cmd, cwd=REPO_ROOT, env=env).returncode
    print(f"[{release.name}] Blender {release.bpy}: {'passed' if rc == 0 else f'FAILED (exit {rc})'} "
          f"in {time.monotonic() - t0:.0f} s", flush=True)
    return rc


def _pick(names: list[str]) -> list[Release]:
    if names == ["all"]:
        return list(RELEASES.values())
    unknown = [n for n in names if n not in RELEASES]
    if unknown:
        raise SetupError(f"unknown release {', '.join(unknown)}: choose from {', '.join(RELEASES)} or all")
    return [RELEASES[n] for n in names]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("command", choices=("list", "setup", "test"))
    ap.add_argument("releases", nargs="*", default=["all"], help="e.g. 4.2 5.2, or all (default)")
    ap.add_argument("--zip", help="test this linux-x64 zip instead of building one")
    ap.add_argument("--pytest-args", default="-q", help="extra pytest arguments (default: %(default)s)")
    a = ap.parse_args(argv)
    try:
        releases = _pick(a.releases)
        if a.command == "list":
            for r in RELEASES.values():
                print(f"{r.name}{' LTS' if r.lts else ''}: Python {r.python}, bpy {r.bpy}, "
                      f"{r.numpy or 'numpy as bpy requires'}; {'ready' if _ready(r) else 'not set up'}")
            return 0
        for r in releases:
            setup(r)
        if a.command == "setup":
            return 0
        zip_path = Path(a.zip) if a.zip else build_zip(REPO_ROOT / "build" / "release-zip", releases[0])
        failed = [r.name for r in releases if run_tests(r, zip_path, a.pytest_args.split()) != 0]
    except (SetupError, subprocess.CalledProcessError) as e:
        print(f"blender_releases: error: {e}", file=sys.stderr)
        return 2
    print("Blender releases: " + ", ".join(f"{r.name} {'FAILED' if r.name in failed else 'passed'}"
                                           for r in releases))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
