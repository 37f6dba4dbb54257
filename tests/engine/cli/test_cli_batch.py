# SPDX-License-Identifier: GPL-3.0-or-later
"""``matmorpher batch``: many pairs in one process, atomic, failures skipped, resumable."""

from __future__ import annotations

import json
import os

import pytest

from matmorpher.matmorpher_addon import cli
from matmorpher.matmorpher_addon.cli.commands import batch

MAPS = ("albedo", "normal", "roughness", "metallic", "height")


@pytest.fixture(scope="module")
def library(demo_folders):
    root = demo_folders("library", 32, seed=5)
    (root / "broken").mkdir()
    (root / "broken" / "albedo.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"x" * 40)  # not an image
    return root


def _csv(root, text):
    path = root / "pairs.csv"
    path.write_text(text)
    return path


def _batch(root, csv_path, out, *extra):
    return cli.main(["batch", str(csv_path), "--alpha", "0.5", "--grid-size", "8", "--iterations", "2",
                     "--out", str(out), *extra])


def test_batch_morphs_skips_failures_and_resumes(library, tmp_path, capsys):
    pairs = _csv(library, "a,b,name\n# a comment\ntiles,planks,t2p\nbroken,planks,bad\nplanks,tiles,\n")
    out = tmp_path / "out"
    assert _batch(library, pairs, out) == 1  # one pair failed
    table = capsys.readouterr().out
    lines = {ln.split()[0]: ln for ln in table.splitlines() if ln.split() and ln.split()[0] in
             ("t2p", "bad", "planks__tiles")}
    assert " done " in lines["t2p"] and " done " in lines["planks__tiles"]
    assert " failed " in lines["bad"] and "broken" in lines["bad"] and "albedo.png" in lines["bad"]
    assert "3 pairs: 2 done, 0 skipped (complete), 1 failed" in table
    for name in ("t2p", "planks__tiles"):
        files = sorted(p.name for p in (out / name).iterdir())
        assert files == sorted([f"{m}.png" for m in MAPS] + ["preview.png", "grid.npz", batch.RECORD])
    assert sorted(p.name for p in out.iterdir()) == ["planks__tiles", "t2p"]  # nothing of the failed pair
    # a rerun skips what is complete, and tries the failed pair again
    mtime = (out / "t2p" / "albedo.png").stat().st_mtime_ns
    assert _batch(library, pairs, out) == 1
    table = capsys.readouterr().out
    assert "3 pairs: 0 done, 2 skipped (complete), 1 failed" in table
    assert (out / "t2p" / "albedo.png").stat().st_mtime_ns == mtime
    # other options: the pair is recomputed and replaced (the record says what it was made from)
    pairs_one = _csv(library, "a,b,name\ntiles,planks,t2p\n")
    assert cli.main(["batch", str(pairs_one), "--frames", "2", "--grid-size", "8", "--iterations", "2",
                     "--out", str(out)]) == 0
    assert "replaced" in capsys.readouterr().out
    assert (out / "t2p" / "albedo_0002.png").is_file() and not (out / "t2p" / "albedo.png").exists()
    assert json.loads((out / "t2p" / batch.RECORD).read_text())["options"]["frames"] == 2


def test_an_interrupted_batch_keeps_finished_pairs_only(library, tmp_path, monkeypatch, capsys):
    from matmorpher.matmorpher_addon.cli.commands import morph

    pairs = _csv(library, "a,b\ntiles,planks\nplanks,tiles\n")
    original, calls = morph.morph_pair, []

    def interrupt_second(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return original(*args, **kwargs)

    monkeypatch.setattr(morph, "morph_pair", interrupt_second)
    out = tmp_path / "out"
    assert _batch(library, pairs, out) == 130
    assert sorted(p.name for p in out.iterdir()) == ["tiles__planks"]  # no hidden half-made folder
    assert "interrupted" in capsys.readouterr().err


@pytest.mark.parametrize("text, words", [
    ("x,y\ntiles,planks\n", "must name the columns a and b"),
    ("a,b\n", "no pairs"),
    ("a,b\ntiles,\n", "both a and b are needed"),
    ("a,b,name\ntiles,planks,n\nplanks,tiles,n\n", "repeats line 2"),
])
def test_bad_pairs_file_is_one_line_before_any_work(library, tmp_path, capsys, text, words):
    assert _batch(library, _csv(library, text), tmp_path / "o") == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and words in err, err
    assert not (tmp_path / "o").exists()


def test_bad_resolution_is_one_line_before_the_first_pair(library, tmp_path, capsys):
    # it used to fail in every pair in turn, after loading each, naming no flag
    pairs = _csv(library, "a,b\ntiles,planks\nplanks,tiles\n")
    assert _batch(library, pairs, tmp_path / "o", "--resolution", "0") == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and "--resolution 0" in err[0] and "8 pixels" in err[0], err
    assert "pairs:" not in captured.out and not (tmp_path / "o").exists()


def test_batch_outputs_have_normal_permissions(library, tmp_path):
    old = os.umask(0o022)
    try:
        assert _batch(library, _csv(library, "a,b\ntiles,planks\n"), tmp_path / "o") == 0
    finally:
        os.umask(old)
    folder = tmp_path / "o" / "tiles__planks"
    assert oct(folder.stat().st_mode & 0o777) == oct(0o755)
    assert {oct(p.stat().st_mode & 0o777) for p in folder.iterdir()} == {oct(0o644)}
