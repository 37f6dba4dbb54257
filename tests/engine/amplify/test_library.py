# SPDX-License-Identifier: GPL-3.0-or-later
"""A material library on disk (``amplify.library``): pairs drawn from it, its folders found, content hashes."""

from __future__ import annotations

from matmorpher.matmorpher_addon.amplify.library import all_pairs, content_hash, find_materials, partner_pairs


def test_pair_choices():
    names = ["a", "b", "c", "d", "e"]
    assert len(all_pairs(names)) == 20 and len(set(all_pairs(names))) == 20
    p = partner_pairs(names, 2, seed=3)
    assert p == partner_pairs(list(reversed(names)), 2, seed=3)      # seeded, order-independent
    assert p != partner_pairs(names, 2, seed=4)
    assert len(p) == 10 and len(set(p)) == 10 and all(a != b for a, b in p)
    assert all(sum(a == n for a, _ in p) == 2 for n in names)
    assert len(partner_pairs(names, 99, seed=0)) == 20                # capped at every other material


def test_library_search_and_content_hash(library, tmp_path):
    found = [p.relative_to(library).as_posix() for p in find_materials(library)]
    assert found == ["road", "tiles", "wood/planks"]
    h = content_hash(library / "tiles")
    copy = tmp_path / "copy"
    copy.mkdir()
    for f in (library / "tiles").iterdir():
        (copy / f.name).write_bytes(f.read_bytes())
    assert content_hash(copy) == h                                    # content, not place or time
    data = bytearray((copy / "albedo.png").read_bytes())
    data[-20] ^= 1
    (copy / "albedo.png").write_bytes(bytes(data))
    assert content_hash(copy) != h
