# SPDX-License-Identifier: GPL-3.0-or-later
"""The transport's settings and their check (``transport/settings.py``)."""

from __future__ import annotations

import pytest

from matmorpher.matmorpher_addon import transport as tg
from matmorpher.matmorpher_addon.errors import MatMorpherError
from transport_cases import line_network


@pytest.mark.parametrize("kw, word", [
    (dict(grid_size=1), "grid size"), (dict(grid_size=0), "grid size"),
    (dict(lam=0.0), "λ"), (dict(lam=-1.0), "λ"),
    (dict(k=0), "k nearest neighbours ="), (dict(s=0.0), "s ="), (dict(s=2.5), "s ="),
    (dict(iterations=0), "iterations"), (dict(boundary="open"), "boundary"),
    (dict(direction="up"), "direction"), (dict(weighting="x"), "weighting"),
    (dict(relax_sweeps=-1), "relax_sweeps"), (dict(relax_iterations=0), "relax_iterations"),
    (dict(relax_omega=2.0), "relax_omega"),
])
def test_bad_settings_name_the_setting(kw, word):
    P = line_network(1 / 4, 1 / 64)
    with pytest.raises(MatMorpherError, match=word):
        tg.solve_transport(P, P, tg.TransportSettings(**kw))
