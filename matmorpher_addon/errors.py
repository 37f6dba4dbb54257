# SPDX-License-Identifier: GPL-3.0-or-later
"""The one error class for user mistakes, and how messages name settings. Uses no bpy.

Raise :class:`MatMorpherError` for anything the *user* can fix: a missing or
unreadable file, an unusable setting, an input the method cannot work with. The
message names the file or setting and says what to do. The command line turns it
into one line on stderr and exit status 2; the Blender operators turn it into
``self.report({'ERROR'}, message)``. Programming errors stay ordinary exceptions.

Naming settings in the interface's words
----------------------------------------
The engine does not know whether a command-line user (``--lambda``) or a sidebar
user (*λ Regularity* in the Transport panel) reads its message, so a message
names a setting by its *key* in braces, and each interface renders it::

    raise MatMorpherError("the grid folds at α = 0.62; recompute it with a larger {setting}",
                          setting="lambda")
    raise MatMorpherError(f"{{frames}} = {n}: use 1 or more")      # any key of SETTINGS

- ``{setting}`` is the error's own setting (the ``setting=`` argument, kept on
  the exception as ``exc.setting`` for interfaces that want to point at it);
  ``{key}`` for any key of :data:`SETTINGS` names another one. In an f-string,
  double the braces: ``f"... {{lambda}} ..."``.
- ``exc.render(names)`` gives the text with ``names[key]`` (the interface's word)
  for each placeholder, and :data:`SETTINGS`' plain label where ``names`` has no
  entry; ``str(exc)`` is ``exc.render(None)`` (Python users of the engine).
- The command line's names are its long flags (``matmorpher_addon.cli.flag_names``:
  ``--alpha-map`` is the key ``alpha_map``); the sidebar's are its fields
  (``operators.setting_names``). :func:`render` does the same for warning texts
  (:mod:`.notices`).

Only the keys of :data:`SETTINGS` and ``setting`` are placeholders, so other
braces in a message (a file name) are left as they are.
"""

from __future__ import annotations

import re
from typing import Mapping

__all__ = ["MatMorpherError", "Cancelled", "SETTINGS", "render"]

SETTINGS: dict[str, str] = {
    # transport (TransportSettings; ``matmorpher transport`` / ``morph``; Transport panel)
    "lambda": "λ (regularity weight)",
    "stiffness": "distortion stiffness β",
    "energy": "regularity energy",
    "grid_size": "grid size N",
    "s": "L^s exponent s",
    "k": "k nearest neighbours",
    "iterations": "iterations T",
    "boundary": "boundary",
    "direction": "direction",
    "weighting": "fit weighting",
    # contours
    "channels": "contour channels",
    "q": "contour Q",
    "max_points": "contour max points",
    "max_size": "contour max size",
    "spacing": "contour spacing",
    # sources
    "normal_convention": "normal convention",
    "working_resolution": "working resolution",
    # morph and bake
    "alpha": "α",
    "alpha_map": "α map",
    "frames": "frames",
    "mode": "mode",
    "transition": "transition",
    "color_space": "colour space",
    "resolution": "output resolution",
    "format": "file format",
    "png_compression": "PNG compression level",
    "out": "output folder",
    "grid": "transport grid",
}
"""Setting key -> plain label (used where an interface has no name of its own)."""

_PLACEHOLDER = re.compile(r"\{([a-z][a-z0-9_]*)\}")


def render(text: str, names: Mapping[str, str] | None = None, setting: str | None = None) -> str:
    """``text`` with each ``{key}`` (and ``{setting}``) replaced by the interface's name for it.

    Parameters
    ----------
    text : str
        An engine message with placeholders for settings (keys of :data:`SETTINGS`).
    names : mapping, optional
        Key -> the interface's name (``"--lambda"`` on the command line, "λ (Transport panel)"
        in the sidebar); keys it lacks get the engine's own word from :data:`SETTINGS`.
    setting : str, optional
        The key ``{setting}`` stands for.

    Returns
    -------
    str
        Unknown placeholders are left as they are.
    """
    names = names or {}

    def name(match: re.Match) -> str:
        key = match.group(1)
        if key == "setting":
            if setting is None:
                return match.group(0)
            key = setting
        elif key not in SETTINGS:
            return match.group(0)
        return names.get(key) or SETTINGS.get(key, key)

    return _PLACEHOLDER.sub(name, str(text))


class MatMorpherError(Exception):
    """A user mistake, with a message that names the file or setting and what to do.

    ``setting``: the key (:data:`SETTINGS`) of the setting the message is about, shown
    where the message says ``{setting}``.
    """

    def __init__(self, message: str = "", *, setting: str | None = None):
        super().__init__(message)
        self.message = str(message)
        self.setting = setting

    def render(self, names: Mapping[str, str] | None = None) -> str:
        """The message in an interface's words.

        Parameters
        ----------
        names : mapping, optional
            Setting key -> its name in the interface (see :func:`render`).

        Returns
        -------
        str
        """
        return render(self.message, names, self.setting)

    def __str__(self) -> str:
        return self.render(None)


class Cancelled(MatMorpherError):
    """The user cancelled a long job (Esc in Blender, Ctrl-C, a progress callback returning False)."""
