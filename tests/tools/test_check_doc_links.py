# SPDX-License-Identifier: GPL-3.0-or-later
"""tools/check_doc_links.py: the README's and docs/' relative links and anchors resolve, and the checker sees a broken one."""

from __future__ import annotations


def test_every_link_and_anchor_of_the_docs_resolves(load_script, capsys):
    check = load_script("tools/check_doc_links.py")
    assert check.main(check_anchors=True) == 0, capsys.readouterr().out


def test_a_broken_link_and_a_broken_anchor_are_reported(load_script, tmp_path, monkeypatch, capsys):
    check = load_script("tools/check_doc_links.py")
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "a.md").write_text("# Title here\n\n[ok](a.md#title-here) [gone](b.md) [no](a.md#nope)\n")
    (tmp_path / "README.md").write_text("[docs](docs/a.md)\n")
    monkeypatch.setattr(check, "ROOT", tmp_path)
    assert check.main(check_anchors=True) == 1
    out = capsys.readouterr().out
    assert "b.md (no such file)" in out and "a.md#nope (no such heading)" in out and "title-here" not in out
