# SPDX-License-Identifier: GPL-3.0-or-later
"""A library's error is one line naming the file and what to do."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from matmorpher.matmorpher_addon.errors import MatMorpherError
from matmorpher.matmorpher_addon.io.images import library_message, read_image, write_image


def test_library_text_becomes_one_line():
    libpng = ("Read error: hit end of file in png reader\nPNG read error: IDAT: Read error: hit end of file in "
              "png reader\nPNG library error\n")
    assert library_message(libpng) == "PNG read error: IDAT: Read error: hit end of file in png reader"
    assert library_message("a\n\n  b  c\n", "x") == "a; b c"
    assert library_message("", "unknown format") == "unknown format"
    assert len(library_message("y" * 500)) == 160


def _truncated_png(path):
    write_image(path, np.random.default_rng(0).random((128, 128, 3), dtype=np.float32), "png8")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def test_truncated_png_error_names_the_file(tmp_path):
    _truncated_png(tmp_path / "albedo.png")
    with pytest.raises(MatMorpherError) as info:
        read_image(tmp_path / "albedo.png")
    text = str(info.value)
    assert "\n" not in text and str(tmp_path / "albedo.png") in text and "re-export" in text


def test_command_line_prints_one_line_for_a_truncated_png(tmp_path):
    """In a real process: libpng's own stderr print is kept out too."""
    _truncated_png(tmp_path / "albedo.png")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    r = subprocess.run([sys.executable, "-m", "matmorpher.matmorpher_addon.cli", "info", str(tmp_path)],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("matmorpher: error: ") and "albedo.png" in lines[0] and "truncated" in lines[0]


def _failing_import(monkeypatch, error: BaseException):
    """``import OpenImageIO`` raises ``error`` (the module is dropped from sys.modules first)."""
    import builtins

    real_import = builtins.__import__

    def fake(name, *args, **kwargs):
        if name == "OpenImageIO":
            raise error
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "OpenImageIO", raising=False)
    monkeypatch.setattr(builtins, "__import__", fake)


def test_a_ctrl_c_while_openimageio_initialises_stays_a_ctrl_c(monkeypatch, tmp_path):
    # what OpenImageIO's pybind11 initialiser raises when SIGINT lands during its first import
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as cause:
            raise ImportError("initialization failed") from cause
    except ImportError as exc:
        error = exc
    _failing_import(monkeypatch, error)
    with pytest.raises(KeyboardInterrupt):
        read_image(str(tmp_path / "x.png"))


def test_openimageio_that_does_not_load_is_not_called_missing(monkeypatch, tmp_path):
    _failing_import(monkeypatch, ImportError("libOpenImageIO.so.3.0: cannot open shared object file"))
    with pytest.raises(MatMorpherError, match="installed but does not load .*cannot open shared object"):
        read_image(str(tmp_path / "x.png"))
