# SPDX-License-Identifier: GPL-3.0-or-later
"""Contour curves as a JSON document, the ``contours --json`` file. Uses no bpy.

The document is ``{"image_size":[W,H],"curves":[[[x,y],...],...]}``, each coordinate rounded
to 6 decimals (``round(x, 6)``) and written as Python writes a float (its shortest repr), with
no spaces: exactly what ``json.dumps(doc, separators=(",", ":"))`` of the rounded lists gives.

Two ways to the same bytes: the standard library's encoder, and a compiled kernel
(:mod:`.curves_json_jit`) that writes the digits of the rounded values from whole numbers
``k = x · 10^6``. The encoder spends about half a microsecond per coordinate in ``float.__repr__``
(60 ms for a 1024² map's 60,000 points); the kernel a small fraction of that. The kernel is used
when Numba is and every coordinate is finite and under 2^53 / 10^6 in size; otherwise the encoder.
"""

from __future__ import annotations

import json
import logging

import numpy as np

from .. import jit

__all__ = ["curves_json", "rounded_values"]

log = logging.getLogger(__name__)

_SCALE = 1e6
"""10^decimals: coordinates are rounded to 6 decimals (a millionth of a pixel)."""


def rounded_values(x: np.ndarray) -> np.ndarray:
    """``round(v, 6)`` of each value, bit for bit, as a float64 array of the same shape.

    Python's ``round(v, 6)`` is the double nearest the correctly rounded 6-decimal value of ``v``:
    that is ``k / 1e6`` with ``k`` the nearest whole number to ``v · 10^6`` (a whole ``k`` below
    2^53 and 1e6 are exact doubles, and the division rounds correctly). Computing ``v · 1e6``
    rounds once, which can only move ``k`` when the product lies within a few units in the last
    place of a half; those values (and any beyond 2^52) get ``round`` itself.

    Parameters
    ----------
    x : ndarray

    Returns
    -------
    ndarray of float64
    """
    x = np.asarray(x, np.float64)
    scaled = x * _SCALE
    out = np.rint(scaled) / _SCALE
    with np.errstate(invalid="ignore"):  # an infinite coordinate: round below keeps it
        near_half = np.abs(scaled - np.floor(scaled) - 0.5) <= 8.0 * np.spacing(np.abs(scaled))
    odd = np.nonzero(near_half | ~(np.abs(scaled) < 2.0 ** 52))
    if odd[0].size:
        out[odd] = [round(float(v), 6) for v in x[odd]]
    return out


def curves_json(image_size: tuple[int, int], curves: list[np.ndarray]) -> bytes:
    """The JSON document of ``curves`` on an image of ``image_size`` = (W, H), UTF-8.

    Parameters
    ----------
    image_size : (int, int)
        Columns and rows of the detection image.
    curves : list of (n, 2) ndarray
        Points (x = column, y = row) of each curve.

    Returns
    -------
    bytes
        What ``json.dumps({"image_size": [W, H], "curves": [rounded_values(c).tolist() ...]},
        separators=(",", ":"))`` gives, encoded.
    """
    W, H = (int(v) for v in image_size)
    sizes = np.array([len(c) for c in curves], np.int64)
    points = (np.concatenate([np.asarray(c, np.float64).reshape(-1, 2) for c in curves]) if len(curves)
              else np.zeros((0, 2)))
    rounded = rounded_values(points)
    body = _compiled_body(rounded, sizes) if jit.available() else None
    if body is None:
        lists = rounded.tolist()
        starts = np.concatenate([[0], np.cumsum(sizes)]).tolist()
        doc = {"image_size": [W, H], "curves": [lists[a:b] for a, b in zip(starts[:-1], starts[1:])]}
        return json.dumps(doc, separators=(",", ":")).encode()
    return b'{"image_size":[%d,%d],"curves":[' % (W, H) + body + b"]}"


def _compiled_body(rounded: np.ndarray, sizes: np.ndarray) -> bytes | None:
    """The curves' list without its brackets, by the kernel; None when a value is outside its range
    (not finite, or ``k`` of 2^53 or more) or the kernel failed (then the encoder writes it)."""
    with np.errstate(invalid="ignore", over="ignore"):
        scaled = rounded * _SCALE
        ok = bool(np.all(np.abs(scaled) < 2.0 ** 53))  # False for NaN and infinities too
    if not ok:
        return None
    k = np.rint(scaled).astype(np.int64)
    if not np.array_equal(k / _SCALE, rounded):  # each value is exactly k / 10^6 (a rounded one is)
        return None
    from .curves_json_jit import MAX_POINT_BYTES, write_curves

    out = np.empty(MAX_POINT_BYTES * rounded.shape[0] + 3 * sizes.size + 1, np.uint8)
    try:
        n = jit.call(write_curves, k, np.signbit(rounded), sizes, out)
    except jit.KernelFailure as exc:
        jit.fall_back(log, "contours JSON", exc)
        return None
    return out[:n].tobytes()
