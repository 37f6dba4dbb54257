# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests of the detector's a-contrario statistics (contours/smooth/nfa.py: §2.7 L_min, §2.11 the tail)."""

from __future__ import annotations

import math

import numpy as np
from scipy import special

from matmorpher.matmorpher_addon.contours.smooth.nfa import log10_p_upper, minimal_length


def test_minimal_length_matches_reference_table():
    sizes = [(64, 64), (128, 128), (256, 256), (512, 512), (640, 480), (1024, 1024), (1920, 1080), (4000, 3000)]
    assert [minimal_length(*s) for s in sizes] == [10, 11, 12, 13, 13, 14, 15, 16]


def test_winitzki_tail_close_to_exact():
    z = np.array([-2.0, 0.0, 1.0, 3.0, 6.0])
    exact = np.log10(0.5 * special.erfc(z / math.sqrt(2)))
    approx = log10_p_upper(z)
    assert np.allclose(approx, exact, atol=0.02 * np.abs(exact) + 1e-3)
    # as in the reference, 1 - erf computed in double underflows to 0 for large z: log10 NFA := -307
    assert log10_p_upper(np.array([9.0]))[0] == -307.0
