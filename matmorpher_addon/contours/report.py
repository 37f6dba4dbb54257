# SPDX-License-Identifier: GPL-3.0-or-later
"""The report of a contour detection, and what to try when it found too few points. Uses no bpy.

The command line and the Contours panel print the same lines; each passes its own
words for the settings the advice names (``--q 1`` on the command line, "Q: 1" in
the sidebar), so the engine never spells an interface.
"""

from __future__ import annotations

from typing import Callable

from .extraction import AUTO, LOW_POINTS, ContourResult

__all__ = ["low_points_advice", "report_lines"]


def low_points_advice(result: ContourResult, *, Q: float = 2.0, max_size: int | None = None) -> list[tuple[str, object]]:
    """What to try when a material gives fewer than ``LOW_POINTS`` points.

    Settings: ``"channels"`` (a tuple of channel names: for ``auto``, the ones used plus
    the unused one with most points; for an explicit choice, ``("auto",)``), ``"q"``
    (half the Q used, not below 0.5), ``"max_size"`` (half the detection size, where
    that still leaves 256 px).

    Parameters
    ----------
    result : ContourResult
    Q : float
        The Q the detection ran with.
    max_size : int, optional
        The detection size it ran with.

    Returns
    -------
    list of (str, object)
        (setting, value) pairs; empty when there are enough points.
    """
    n = int(sum(c.shape[0] for c in result.curves_px))
    if n >= LOW_POINTS:
        return []
    out: list[tuple[str, object]] = []
    used = tuple(result.channels) if result.channel_of_curve or result.choice is None else ()
    if result.choice is not None:
        spare = sorted((c for c, p in result.choice.points.items() if p and c not in result.choice.chosen),
                       key=lambda c: -result.choice.points[c])
        used = tuple(result.choice.chosen)
    elif tuple(result.channels) == ("image",):
        spare = []  # one image file: there is no other channel to try
    else:
        spare = None  # an explicit choice: let auto compare the channels
        out.append(("channels", (AUTO,)))
    if spare:
        out.append(("channels", tuple(used) + (spare[0],)))
    if Q > 0.5:
        out.append(("q", max(0.5, Q / 2)))
    size = max(result.image_size) if result.image_size else 0
    if size >= 512:
        out.append(("max_size", size // 2))
    return out


def report_lines(result: ContourResult, *, words: dict[str, Callable[[object], str]] | None = None,
                 Q: float = 2.0) -> list[str]:
    """The report of one detection: channels used (and why, for ``auto``), curves and points per channel and
    scale, and a warning with what to try when there are fewer than ``LOW_POINTS`` points.

    Parameters
    ----------
    result : ContourResult
    words : dict, optional
        Maps the settings of :func:`low_points_advice` to the interface's words
        (e.g. ``{"q": lambda v: f"--q {v:g}"}`` on the command line); a setting without
        words is not suggested.
    Q : float
        The Q the detection ran with.

    Returns
    -------
    list of str
        One line each; the line starting ``"total: "`` sums the channels.
    """
    lines = []
    if result.choice is not None:
        ch = result.choice
        ranked = sorted(ch.scores.items(), key=lambda kv: -kv[1])
        lines.append(f"channels (auto): {', '.join(ch.chosen) or 'none'} — explained gradient energy "
                     + ", ".join(f"{k} {v:.0%}" for k, v in ranked if k in ch.points and (ch.points[k] or v)))
        for k, why in ch.reasons.items():
            if why not in ("constant",):
                lines.append(f"  not used: {k}: {why}")
    for name in result.channels:
        reps = result.scales.get(name, [])
        parts = [f"1/{r.factor}: {r.curves} curves, {r.points} points" for r in reps]
        lines.append(f"  {name}: {result.per_channel.get(name, 0)} points — " + "; ".join(parts))
    n = int(sum(c.shape[0] for c in result.curves_px))
    lines.append(f"total: {len(result.curves_px)} curves, {n} points")
    advice = low_points_advice(result, Q=Q)
    if advice:
        words = words or {}
        tips = [words[k](v) for k, v in advice if k in words]
        lines.append(f"warning: only {n} contour points (a transport needs a few thousand)"
                     + (f"; try {', or '.join(tips)}" if tips else ""))
    return lines
