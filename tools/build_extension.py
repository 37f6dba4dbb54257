# SPDX-License-Identifier: GPL-3.0-or-later
"""Build the MatMorpher Blender extension: one zip per platform, wheels bundled.

Usage (from the repository root, with the project's virtual environment)::

    .venv/bin/python tools/build_extension.py            # all platforms -> dist/
    .venv/bin/python tools/build_extension.py --platforms linux-x64
    .venv/bin/python tools/build_extension.py --offline  # reuse wheels/ only, no network
    .venv/bin/python tools/build_extension.py --no-wheels  # one platform-free zip (development)

What it does, in order:

1. ``pip download --only-binary=:all: --no-deps --python-version <3.11|3.13> --platform <tag>``
   of SciPy, scikit-image and their dependencies (pinned once, in ``pyproject.toml``'s
   ``bundled`` extra, read into :data:`WHEELS`) into
   ``wheels/`` (gitignored; a cache, never committed), for both Python versions Blender
   uses (:data:`PYTHON_VERSIONS`: 3.11 in Blender 4.2–5.0, 3.13 from 5.1). One zip per
   platform carries both sets: Blender's installer reads the Python versions a zip
   supports from its wheels' tags and, on install, keeps only the wheels of its own. NumPy is not downloaded:
   Blender ships it. OpenImageIO is not either: Blender ships the module
   ``OpenImageIO``, the same name the ``openimageio`` wheel installs outside Blender.
2. Copies the source tree into ``build/extension/`` and writes there a copy of
   ``blender_manifest.toml`` with ``platforms`` and ``wheels`` filled in (the
   committed manifest lists neither, so a fresh clone always builds).
3. Runs Blender's own extension CLI (``blender_ext.py build --split-platforms``,
   the same as ``blender --command extension build``) and validates every zip.

Blender's extension CLI is located inside the ``bpy`` module of the running
Python (``pip install bpy``) or given with ``--blender-ext`` / ``--blender``.

The pins: SciPy 1.15 and scikit-image 0.25 still accept NumPy 1.24, the oldest
NumPy a supported Blender (4.2 LTS) may ship; newer SciPy releases require NumPy
1.26.4 or later. Numba 0.68 / llvmlite 0.50 (the contour kernels; ~45–64 MB per
platform, most of it LLVM) accept NumPy 1.22–2.5.
"""

from __future__ import annotations

import argparse
import glob
import importlib.util
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
PYTHON_VERSIONS: tuple[str, ...] = ("3.11", "3.13")
"""The Python versions of the supported Blender releases (4.2–5.0: 3.11; 5.1 and newer: 3.13)."""

# Blender platform name -> pip platform tags, most preferred first. pip picks the
# best wheel among those compatible with any listed tag.
PLATFORMS: dict[str, tuple[str, ...]] = {
    "linux-x64": ("manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"),
    "windows-x64": ("win_amd64",),
    # Blender 4.2 runs on macOS 11.2+: never accept a wheel built for macOS 14.
    "macos-arm64": ("macosx_12_0_arm64", "macosx_11_0_arm64"),
}


# Top-level paths never copied into the staging folder (the manifest's
# [build] paths_exclude_pattern filters the rest of the tree).
STAGE_SKIP = {".git", ".venv", "build", "dist", "wheels", "tools", "tests", "out", "demo_out",
              ".pytest_cache", ".ci"}


class BuildError(Exception):
    """A step of the build failed; the message says which and what to do."""


def bundled_pins(pyproject: Path = REPO_ROOT / "pyproject.toml") -> tuple[tuple[str, str], ...]:
    """(distribution, version) of every wheel the extension bundles: ``pyproject.toml``'s
    ``[project.optional-dependencies] bundled`` list, the one place for these pins (the dev install
    uses it too, so the tests run the versions artists get)."""
    import tomllib

    with open(pyproject, "rb") as fh:
        reqs = tomllib.load(fh)["project"]["optional-dependencies"]["bundled"]
    pins = []
    for req in reqs:
        m = re.fullmatch(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)\s*==\s*([A-Za-z0-9.+!-]+)\s*", req)
        if not m:
            raise BuildError(f"pyproject.toml: bundled requirement {req!r} is not an exact 'name==version' pin")
        pins.append((m.group(1), m.group(2)))
    return tuple(pins)


WHEELS: tuple[tuple[str, str], ...] = bundled_pins()
"""(distribution, version) of the bundled wheels (from ``pyproject.toml``)."""


@dataclass(frozen=True)
class WheelName:
    distribution: str
    version: str
    python_tags: tuple[str, ...]
    abi_tags: tuple[str, ...]
    platform_tags: tuple[str, ...]
    filename: str

    @classmethod
    def parse(cls, filename: str) -> "WheelName":
        parts = filename[:-len(".whl")].split("-")
        if len(parts) not in (5, 6):
            raise BuildError(f"not a wheel file name: {filename}")
        return cls(_normalise(parts[0]), parts[1], tuple(parts[-3].split(".")), tuple(parts[-2].split(".")),
                   tuple(parts[-1].split(".")), filename)

    def runs_on(self, python: str) -> bool:
        """The wheel can be imported by CPython ``python`` ("3.11"): pure, abi3 or built for it."""
        cp = "cp" + python.replace(".", "")
        if cp in self.abi_tags:
            return True
        if "abi3" in self.abi_tags:
            return any(t.startswith("cp3") and int(t[3:]) <= int(cp[3:]) for t in self.python_tags)
        return "none" in self.abi_tags and any(t in ("py3", "py2.py3", cp) for t in self.python_tags)

    def fits(self, platform: str) -> bool:
        if self.platform_tags == ("any",):
            return True
        wanted = PLATFORMS[platform]
        return any(_tag_matches(t, w) for t in self.platform_tags for w in wanted)


def _normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "_", name).lower()


def _tag_matches(have: str, wanted: str) -> bool:
    """A wheel tag is usable for a wanted tag (macOS: same arch, same or older OS)."""
    if have == wanted:
        return True
    mh = re.fullmatch(r"macosx_(\d+)_(\d+)_(\w+)", have)
    mw = re.fullmatch(r"macosx_(\d+)_(\d+)_(\w+)", wanted)
    if mh and mw:
        return (mh.group(3) in (mw.group(3), "universal2")
                and (int(mh.group(1)), int(mh.group(2))) <= (int(mw.group(1)), int(mw.group(2))))
    ml = {"manylinux2014_x86_64": "manylinux_2_17_x86_64"}
    have, wanted = ml.get(have, have), ml.get(wanted, wanted)
    mh = re.fullmatch(r"manylinux_(\d+)_(\d+)_(\w+)", have)
    mw = re.fullmatch(r"manylinux_(\d+)_(\d+)_(\w+)", wanted)
    if mh and mw:
        return (mh.group(3) == mw.group(3)
                and (int(mh.group(1)), int(mh.group(2))) <= (int(mw.group(1)), int(mw.group(2))))
    return False


def find_blender_ext() -> Path:
    """Blender's ``blender_ext.py`` inside the installed ``bpy`` module."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise BuildError("the bpy module is not installed in this Python: run "
                         "`pip install bpy==5.0.1`, or pass --blender /path/to/blender "
                         "or --blender-ext /path/to/blender_ext.py")
    for loc in spec.submodule_search_locations:
        hits = sorted(glob.glob(os.path.join(loc, "*", "scripts", "addons_core", "bl_pkg", "cli",
                                             "blender_ext.py")))
        if hits:
            return Path(hits[-1])
    raise BuildError("blender_ext.py not found inside the bpy module; pass --blender-ext")


def _platform_rank(wheel: WheelName, platform: str) -> int:
    """How preferred ``wheel`` is on ``platform``: the index of its best tag in :data:`PLATFORMS`."""
    if wheel.platform_tags == ("any",):
        return 0
    return min(i for i, t in enumerate(PLATFORMS[platform])
               if any(_tag_matches(h, t) for h in wheel.platform_tags))


def select_wheels(wheel_dir: Path, platforms: list[str],
                  pythons: tuple[str, ...] = PYTHON_VERSIONS) -> list[WheelName]:
    """The pinned wheels present in ``wheel_dir``, one per (distribution, platform, Python version)."""
    present = [WheelName.parse(p.name) for p in sorted(wheel_dir.glob("*.whl"))]
    chosen: dict[str, WheelName] = {}
    missing = []
    for dist, version in WHEELS:
        for platform in platforms:
            for python in pythons:
                fits = [w for w in present if w.distribution == _normalise(dist)
                        and w.version == version and w.fits(platform) and w.runs_on(python)]
                if not fits:
                    missing.append(f"{dist}=={version} for {platform}, Python {python}")
                    continue
                best = min(fits, key=lambda w: _platform_rank(w, platform))
                chosen[best.filename] = best
    if missing:
        raise BuildError("wheels missing from " + str(wheel_dir) + ": " + ", ".join(missing)
                         + " (run without --offline to download them)")
    return sorted(chosen.values(), key=lambda w: w.filename)


def download_wheels(wheel_dir: Path, platforms: list[str], python: str = sys.executable,
                    pythons: tuple[str, ...] = PYTHON_VERSIONS) -> None:
    """``pip download`` every pinned wheel for every platform and Python version into ``wheel_dir``."""
    wheel_dir.mkdir(parents=True, exist_ok=True)
    # Per platform and Python, all pins: pure-Python wheels ("any") are fetched once.
    reqs = [f"{d}=={v}" for d, v in WHEELS]
    for tags, py in ((PLATFORMS[p], py) for p in platforms for py in pythons):
        cmd = [python, "-m", "pip", "download", "--only-binary=:all:", "--no-deps",
               "--python-version", py, "--implementation", "cp",
               "--abi", "cp" + py.replace(".", ""), "--abi", "abi3", "--abi", "none",
               "--dest", str(wheel_dir), "--quiet"]
        for t in tags:
            cmd += ["--platform", t]
        cmd += reqs
        print("$", " ".join(cmd), flush=True)
        if subprocess.run(cmd).returncode != 0:
            raise BuildError(f"pip download failed for {', '.join(reqs)} on {tags[0]}, Python {py}: check "
                             "the network and that these versions have wheels for this platform")


def manifest_with_wheels(text: str, platforms: list[str], wheels: list[str]) -> str:
    """The manifest text with ``platforms`` and ``wheels`` keys inserted (top level)."""
    if re.search(r"^\s*(platforms|wheels)\s*=", text, re.M):
        raise BuildError("blender_manifest.toml already lists platforms or wheels; the build "
                         "script writes them: remove them from the committed manifest")
    lines = text.splitlines(keepends=True)
    first_table = next((i for i, ln in enumerate(lines) if ln.lstrip().startswith("[")), len(lines))
    block = ["# Written by tools/build_extension.py\n"]
    if platforms:
        block.append("platforms = [" + ", ".join(f'"{p}"' for p in platforms) + "]\n")
    if wheels:
        block.append("wheels = [\n" + "".join(f'  "./wheels/{w}",\n' for w in wheels) + "]\n")
    block.append("\n")
    return "".join(lines[:first_table] + block + lines[first_table:])


def stage_sources(source: Path, stage: Path) -> None:
    """Copy the extension's sources to ``stage`` (replacing what was there)."""
    if stage.exists():
        shutil.rmtree(stage)

    def ignore(directory: str, names: list[str]) -> set[str]:
        skip = {n for n in names if n == "__pycache__" or n.endswith(".egg-info")}
        if Path(directory).resolve() == source.resolve():
            # hidden entries too (.git, .venv, .venv-blender-4.2, ...): the zip excludes them anyway
            skip |= {n for n in names if n in STAGE_SKIP or n.startswith(".")}
        return skip
    shutil.copytree(source, stage, ignore=ignore)


def run_blender_ext(blender_ext: Path | None, blender: str | None, args: list[str]) -> None:
    if blender:
        cmd = [blender, "--factory-startup", "--command", "extension", *args]
    else:
        cmd = [sys.executable, str(blender_ext), *args]
    print("$", " ".join(cmd), flush=True)
    if subprocess.run(cmd).returncode != 0:
        raise BuildError(f"Blender's extension CLI failed: {' '.join(args[:1])}")


def build_extension(output_dir: Path, *, platforms: list[str] | None = None, with_wheels: bool = True,
                    download: bool = True, wheel_dir: Path | None = None, stage_dir: Path | None = None,
                    source_dir: Path = REPO_ROOT, blender_ext: Path | None = None,
                    blender: str | None = None) -> list[Path]:
    """Build (and validate) the extension zips; returns their paths.

    ``with_wheels=False`` builds one platform-independent zip without wheels
    (for development and tests, where SciPy and scikit-image are already there).
    """
    platforms = list(PLATFORMS) if platforms is None else platforms
    for p in platforms:
        if p not in PLATFORMS:
            raise BuildError(f"unknown platform {p!r}: choose from {', '.join(PLATFORMS)}")
    wheel_dir = Path(wheel_dir or source_dir / "wheels")
    stage = Path(stage_dir or source_dir / "build" / "extension")
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    if blender is None and blender_ext is None:
        blender_ext = find_blender_ext()

    stage_sources(source_dir, stage)
    manifest = (source_dir / "blender_manifest.toml").read_text(encoding="utf-8")
    chosen: list[WheelName] = []
    if with_wheels:
        if download:
            download_wheels(wheel_dir, platforms)
        chosen = select_wheels(wheel_dir, platforms)
        (stage / "wheels").mkdir()
        for w in chosen:
            shutil.copy2(wheel_dir / w.filename, stage / "wheels" / w.filename)
        manifest = manifest_with_wheels(manifest, platforms, [w.filename for w in chosen])
    (stage / "blender_manifest.toml").write_text(manifest, encoding="utf-8")

    args = ["build", "--source-dir", str(stage), "--output-dir", str(output_dir)]
    if with_wheels:
        args.append("--split-platforms")
    for old in output_dir.glob("matmorpher-*.zip"):
        old.unlink()
    run_blender_ext(blender_ext, blender, args)
    zips = sorted(output_dir.glob("matmorpher-*.zip"))
    if not zips:
        raise BuildError(f"the extension CLI wrote no zip into {output_dir}")
    for z in zips:
        run_blender_ext(blender_ext, blender, ["validate", str(z)])
    return zips


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--platforms", default=",".join(PLATFORMS),
                    help="comma-separated Blender platforms (default: %(default)s)")
    ap.add_argument("--output-dir", default=str(REPO_ROOT / "dist"))
    ap.add_argument("--wheel-dir", default=str(REPO_ROOT / "wheels"), help="wheel cache (gitignored)")
    ap.add_argument("--stage-dir", default=str(REPO_ROOT / "build" / "extension"))
    ap.add_argument("--offline", action="store_true", help="use the wheels already in --wheel-dir")
    ap.add_argument("--no-wheels", action="store_true",
                    help="one zip without wheels (needs SciPy and scikit-image already in Blender)")
    ap.add_argument("--blender-ext", help="path to Blender's blender_ext.py (default: from bpy)")
    ap.add_argument("--blender", help="a Blender executable; uses `blender --command extension`")
    a = ap.parse_args(argv)
    try:
        zips = build_extension(
            Path(a.output_dir), platforms=[p for p in a.platforms.split(",") if p],
            with_wheels=not a.no_wheels, download=not a.offline, wheel_dir=Path(a.wheel_dir),
            stage_dir=Path(a.stage_dir), blender_ext=Path(a.blender_ext) if a.blender_ext else None,
            blender=a.blender)
    except BuildError as e:
        print(f"build_extension: error: {e}", file=sys.stderr)
        return 2
    for z in zips:
        print(f"built {z} ({z.stat().st_size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
