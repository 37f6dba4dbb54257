# SPDX-License-Identifier: GPL-3.0-or-later
"""Progress of the engine's long jobs: the callback type, the cancel check, sub-ranges. Uses no bpy.

Every long engine call (contours, transport, precomputation, morph, bake) takes
``progress``, a :data:`Progress` callable ``progress(fraction, message)`` or None
(no reports). ``fraction`` runs from 0 to 1 over the whole call; a return value of
False asks the job to stop: at its next :func:`check` it raises
:class:`~.errors.Cancelled`. Any other return (None, True) goes on, so a plain
``print`` or ``list.append`` is a valid callback.

A job made of stages hands each stage a :func:`sub_range` of its own callback:
the stage reports its own 0..1 and the parent sees ``lo..hi``. The Blender jobs
(``operators.jobs``), the command line's bar (``cli.commands.morph.ProgressBar``) and
the tests are all such callbacks; none of them needs to know how a job is split.
"""

from __future__ import annotations

from collections.abc import Callable

from .errors import Cancelled

__all__ = ["Progress", "check", "report", "sub_range"]

Progress = Callable[[float, str], "bool | None"]
"""``progress(fraction, message) -> bool | None``; returning False cancels the job."""


def report(progress: Progress | None, fraction: float, message: str) -> bool:
    """Report ``fraction`` (clamped to [0, 1]) and ``message``; never raises.

    Parameters
    ----------
    progress : Progress or None
        The callback; None reports nothing.
    fraction : float
        How far the job is, 0 to 1 (values outside are clamped).
    message : str
        What the job is doing, in the words of the interface.

    Returns
    -------
    bool
        False when the callback asked to stop, True otherwise (also when ``progress`` is None).
        For the last report of a job (everything is done, nothing left to cancel).
    """
    if progress is None:
        return True
    return progress(min(max(float(fraction), 0.0), 1.0), message) is not False


def check(progress: Progress | None, fraction: float, message: str, *, job: str = "job",
          outcome: str = "") -> None:
    """Report like :func:`report`, and stop the job when the callback returned False.

    Parameters
    ----------
    progress : Progress or None
        The callback; None reports nothing and never cancels.
    fraction, message
        As for :func:`report`.
    job : str
        The job's name in the cancel message (``"bake"`` gives "bake cancelled (...)").
    outcome : str
        What a cancel leaves behind, appended to the message ("nothing was written").

    Raises
    ------
    Cancelled
        ``"<job> cancelled (<message>)[; <outcome>]"`` when the callback returned False.
    """
    if not report(progress, fraction, message):
        raise Cancelled(f"{job} cancelled ({message})" + (f"; {outcome}" if outcome else ""))


def sub_range(progress: Progress | None, lo: float, hi: float, label: str | None = None) -> Progress | None:
    """A child callback whose fractions 0..1 land on ``lo..hi`` of ``progress``.

    Parameters
    ----------
    progress : Progress or None
        The parent callback; None gives None (the child stage reports nothing either).
    lo, hi : float
        The parent's range the child spans, ``0 <= lo <= hi <= 1``.
    label : str, optional
        Prefixed to the child's messages as ``"<label>: <message>"`` (which stage speaks).

    Returns
    -------
    Progress or None
        The child callback (it returns what the parent returns, so a cancel goes through),
        or None when ``progress`` is None.
    """
    if progress is None:
        return None
    span = float(hi) - float(lo)

    def child(fraction: float, message: str = ""):
        return progress(lo + span * float(fraction), f"{label}: {message}" if label else message)

    return child
