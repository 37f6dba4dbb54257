# SPDX-License-Identifier: GPL-3.0-or-later
"""The ``matmorpher`` program itself (``cli/__init__``): ``--version``, the program name in hints, a parser that imports no engine."""

from __future__ import annotations

import pytest

from matmorpher.matmorpher_addon.cli import main


def test_version_and_one_frame_alpha(capsys):
    from matmorpher import __version__
    from matmorpher.matmorpher_addon.bake.sequence import frame_alphas

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and capsys.readouterr().out.strip() == f"matmorpher {__version__}"
    assert frame_alphas(1) == [0.5]  # documented in --frames' help and the README


def test_rerun_hint_names_the_program_as_it_was_run(tmp_path, monkeypatch):
    """The demo's "rerun with" hint works when pasted: the venv's script path, or `python -m`."""
    import os
    import sys

    from matmorpher.matmorpher_addon.cli import program

    script = tmp_path / ".venv" / "bin" / "matmorpher"
    script.parent.mkdir(parents=True)
    script.write_text("#!/bin/sh\n")
    script.chmod(0o755)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("PATH", "/nonexistent")
    monkeypatch.setattr(sys, "argv", [str(script), "demo"])
    assert program() == os.path.join(".venv", "bin", "matmorpher")
    monkeypatch.setenv("PATH", str(script.parent))  # an activated virtual environment
    assert program() == "matmorpher"
    monkeypatch.setattr(sys, "argv", ["/somewhere/matmorpher_addon/cli/__init__.py", "demo"])
    assert program().endswith(" -m matmorpher") and "python" in os.path.basename(program().split(" -m")[0])


def test_building_the_parser_imports_neither_numpy_nor_the_engine():
    """``--help``, ``--version`` and every command's argument parsing start without NumPy or Numba."""
    import subprocess
    import sys

    code = ("import sys; from matmorpher.matmorpher_addon import cli; cli.build_parser(); "
            "print(sorted(m for m in ('numpy', 'numba', 'scipy', 'matmorpher.matmorpher_addon.morph.frame') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out
