# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled twin of :mod:`.curves_json`'s encoder: the digits of coordinates rounded to 6 decimals.

A coordinate is given as the whole number ``k`` with value ``k / 10^6`` (and its sign bit, for
−0.0). Python's repr of that double is its shortest round-trip decimal, which for such a value
is the decimal ``k · 10^-6`` itself with its trailing zeros dropped (another decimal of fewer
digits is another multiple of 10^-6, hence another double): ``123.4565``, ``5.0``, ``-0.0``. Below
10^-4 repr switches to exponent form with two exponent digits: ``5e-05``, ``1.2e-05``, ``3e-06``.
From 10^16 on it would too, but ``k`` stays under 2^53 here (about 9·10^9 px).
"""

from __future__ import annotations

import numpy as np

from .. import jit

__all__ = ["MAX_POINT_BYTES", "write_curves"]

MAX_POINT_BYTES = 2 * 18 + 4
"""bytes of one point at most: ``[x,y],`` with each number up to a sign, 10 whole digits (k < 2^53
is under 10^16, so the value under 10^10), the point and 6 decimals."""


@jit.kernel
def _fixed(out, n, v, width):
    """Write the last ``width`` decimal digits of the whole number ``v`` ≥ 0 at ``out[n:]`` (leading
    zeros included); returns the new end."""
    for i in range(width - 1, -1, -1):
        out[n + i] = 48 + v % 10
        v //= 10
    return n + width


@jit.kernel
def _digits(out, n, v):
    """Write the decimal digits of the whole number ``v`` ≥ 0 at ``out[n:]``; returns the new end."""
    width = 1
    t = v // 10
    while t > 0:
        width += 1
        t //= 10
    return _fixed(out, n, v, width)


@jit.kernel
def _number(out, n, k, negative):
    """Write repr(k / 10^6) at ``out[n:]``; returns the new end."""
    if negative:
        out[n] = 45  # '-'
        n += 1
    a = -k if k < 0 else k
    if 0 < a < 100:  # below 1e-4: exponent form, as repr writes it
        if a < 10:
            n = _digits(out, n, a)
            exponent = 6
        else:
            n = _digits(out, n, a // 10)
            if a % 10:
                out[n] = 46  # '.'
                out[n + 1] = 48 + a % 10
                n += 2
            exponent = 5
        out[n] = 101  # 'e'
        out[n + 1] = 45
        out[n + 2] = 48
        out[n + 3] = 48 + exponent
        return n + 4
    n = _digits(out, n, a // 1000000)
    out[n] = 46
    n += 1
    frac = a % 1000000
    if frac == 0:
        out[n] = 48
        return n + 1
    width = 6
    while frac % 10 == 0:
        frac //= 10
        width -= 1
    return _fixed(out, n, frac, width)  # the decimals, their trailing zeros dropped


@jit.kernel
def write_curves(k, negative, sizes, out):
    """The curves' JSON list without its outer brackets: ``[[x,y],...],[[x,y],...]``.

    Parameters
    ----------
    k : (N, 2) int64 ndarray
        Every curve's coordinates, one curve after the other, as whole millionths.
    negative : (N, 2) bool ndarray
        Their sign bits (a rounded −0.0 is written ``-0.0``, as repr writes it).
    sizes : (C,) int64 ndarray
        Points per curve, summing to N.
    out : uint8 ndarray
        Room for ``MAX_POINT_BYTES · N + 3 · C`` bytes at least.

    Returns
    -------
    int
        Bytes written at the start of ``out``.
    """
    n = 0
    p = 0
    for c in range(sizes.size):
        if c:
            out[n] = 44  # ','
            n += 1
        out[n] = 91  # '['
        n += 1
        for j in range(sizes[c]):
            if j:
                out[n] = 44
                n += 1
            out[n] = 91
            n = _number(out, n + 1, k[p, 0], negative[p, 0])
            out[n] = 44
            n = _number(out, n + 1, k[p, 1], negative[p, 1])
            out[n] = 93  # ']'
            n += 1
            p += 1
        out[n] = 93
        n += 1
    return n
