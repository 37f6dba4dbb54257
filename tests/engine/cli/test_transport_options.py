# SPDX-License-Identifier: GPL-3.0-or-later
"""``morph`` takes the transport's options, defined once with ``transport``."""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from matmorpher.matmorpher_addon import cli
from matmorpher.matmorpher_addon import transport
from matmorpher.matmorpher_addon.cli import transport_options
from matmorpher.matmorpher_addon.cli.commands.demo import save_demo_material
from matmorpher.matmorpher_addon.io.procedural import demo_pair


def _sub(name: str) -> argparse.ArgumentParser:
    parser = cli.build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return action.choices[name]


def test_the_table_matches_the_solver_settings():
    fields = {f.name: f.default for f in dataclasses.fields(transport.TransportSettings)}
    for o in transport_options.OPTIONS:
        assert o.field in fields, o.flag
        assert o.default == fields[o.field], o.flag
    choices = {"boundary": transport.BOUNDARIES, "direction": transport.DIRECTIONS,
               "weighting": transport.WEIGHTINGS}
    for o in transport_options.OPTIONS:
        if o.field in choices:
            assert set(o.choices) == set(choices[o.field]), o.flag


def test_transport_and_morph_offer_the_same_transport_flags():
    def options(name):
        return {opt: (a.dest, a.type, a.choices, a.help) for a in _sub(name)._actions for opt in a.option_strings}

    t, m = options("transport"), options("morph")
    shared = ["--channels"] + [o.flag for o in transport_options.OPTIONS]
    for flag in shared:
        assert flag in t and t[flag] == m[flag], flag


@pytest.fixture
def folders(tmp_path):
    a, b = demo_pair(32, seed=3)
    save_demo_material(tmp_path / "A", a)
    save_demo_material(tmp_path / "B", b)
    return tmp_path


def test_morph_solves_with_the_given_options(folders, monkeypatch):
    seen = {}
    original = transport.transport_between

    def spy(a, b, settings=None, channels=("height",), progress=None):
        seen.update(settings=settings, channels=channels)
        return original(a, b, settings, channels=channels, progress=progress)

    monkeypatch.setattr(transport, "transport_between", spy)
    assert cli.main(["morph", str(folders / "A"), str(folders / "B"), "--alpha", "0.5", "--out",
                     str(folders / "o"), "--lambda", "75", "--grid-size", "9", "--iterations", "2",
                     "--direction", "b2a", "--channels", "albedo,height"]) == 0
    s = seen["settings"]
    assert (s.lam, s.grid_size, s.iterations, s.direction) == (75.0, 9, 2, "b2a")
    assert s.k == transport.TransportSettings().k  # not given: the solver's default
    assert seen["channels"] == ("albedo", "height")


def test_bad_options_fail_before_loading(folders, monkeypatch, capsys):
    from matmorpher.matmorpher_addon.io import materials as io_materials

    monkeypatch.setattr(io_materials, "load_pair", lambda *a, **k: pytest.fail("loaded before the check"))
    base = ["morph", str(folders / "A"), str(folders / "B"), "--alpha", "0.5", "--out", str(folders / "o")]
    # each flag's own name, not the engine's field: "--lambda = 0.0: must be > 0 (default 200)"
    for flag, value in (("--lambda", "0"), ("--stiffness", "-1"), ("--grid-size", "1"), ("--k", "0"),
                        ("--iterations", "0"), ("--s", "3")):
        assert cli.main(base + [flag, value]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith(f"matmorpher: error: {flag} = ") and len(err.splitlines()) == 1, err
    assert cli.main(base + ["--channels", "colour"]) == 2
    assert "'colour'" in capsys.readouterr().err
    import numpy as np

    u = np.linspace(0.0, 1.0, 4)
    np.savez(folders / "g.npz", target=np.stack(np.meshgrid(u, u), axis=-1))
    assert cli.main(base + ["--grid", str(folders / "g.npz"), "--lambda", "50"]) == 2
    assert "exclude each other" in capsys.readouterr().err
