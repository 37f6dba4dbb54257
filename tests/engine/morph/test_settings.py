# SPDX-License-Identifier: GPL-3.0-or-later
"""The settings of a morph frame (morph/settings.py): defaults and the error of each bad value."""

import pytest

from matmorpher.matmorpher_addon.errors import MatMorpherError
from matmorpher.matmorpher_addon.morph import resample
from matmorpher.matmorpher_addon.morph.settings import COLOR_SPACES, INVERSES, MODES, TRANSITIONS, MorphSettings


def test_the_defaults_are_among_the_choices():
    s = MorphSettings()
    assert (s.mode, s.transition, s.color_space, s.filter, s.inverse) == (
        "full", "height", "ycbcr", resample.DEFAULT_FILTER, "raster")
    assert s.mode in MODES and s.transition in TRANSITIONS and s.color_space in COLOR_SPACES
    assert s.inverse in INVERSES and s.filter in resample.FILTERS


@pytest.mark.parametrize("field, value, match", [
    ("mode", "fancy", "morph mode 'fancy'"),
    ("transition", "wipe", "transition 'wipe'"),
    ("transition_width", 0.0, "transition width"),
    ("transition_width", 1.5, "transition width"),
    ("color_space", "hsv", "colour space 'hsv'"),
    ("filter", "sinc", "filter 'sinc'"),
    ("inverse", "newton", "inverse warp 'newton'"),
    ("fixed_point_iterations", -1, "fixed_point_iterations"),
    ("tile_rows", 0, "tile_rows"),
])
def test_each_bad_setting_is_a_clear_error(field, value, match):
    with pytest.raises(MatMorpherError, match=match):
        MorphSettings(**{field: value})
