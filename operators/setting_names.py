# SPDX-License-Identifier: GPL-3.0-or-later
"""The sidebar's names for the engine's settings: what ``{lambda}`` in a message reads as in Blender.

The engine names settings by key (``matmorpher_addon.errors``); the command line
renders a key as its flag, the sidebar as the field the artist sees, e.g.
``"λ Regularity (Transport panel)"``. The field's label is read from the
property itself, so renaming a field in ``properties.py`` renames it in messages.
A key with no field here (``weighting``, ``grid``: command-line only) falls back
to the engine's plain label.
"""

from __future__ import annotations

from ..matmorpher_addon.errors import MatMorpherError, render

__all__ = ["FIELDS", "panel_names", "render_for_panel", "error_text"]

FIELDS: dict[str, tuple[str, str]] = {
    # key: (Scene.matmorpher property, panel)
    "lambda": ("lam", "Transport"),
    "stiffness": ("stiffness", "Transport"),
    "grid_size": ("grid_size", "Transport"),
    "s": ("s_exponent", "Transport"),
    "k": ("neighbours", "Transport"),
    "iterations": ("iterations", "Transport"),
    "boundary": ("boundary", "Transport"),
    "direction": ("direction", "Transport"),
    "channels": ("contour_channels", "Contours"),
    "q": ("contour_q", "Contours"),
    "max_points": ("contour_max_points", "Contours"),
    "normal_convention": ("normal_convention", "Sources"),
    "working_resolution": ("working_resolution", "Sources"),
    "alpha": ("alpha", "Morph"),
    "alpha_map": ("alpha_image", "Morph"),
    "mode": ("mode", "Morph"),
    "transition": ("transition", "Morph"),
    "color_space": ("color_space", "Morph"),
    "frames": ("bake_frames", "Bake"),
    "resolution": ("bake_resolution", "Bake"),
    "format": ("bake_format", "Bake"),
    "out": ("bake_directory", "Bake"),
}

_cache: dict[str, str] | None = None


def panel_names() -> dict[str, str]:
    """Setting key -> "<field label> (<panel> panel)", from the registered properties."""
    global _cache
    if _cache is None:
        from .properties import MATMORPHER_PG_scene

        props = MATMORPHER_PG_scene.bl_rna.properties
        names = {key: f"{props[prop].name} ({panel} panel)" for key, (prop, panel) in FIELDS.items()
                 if prop in props}
        if len(names) < len(FIELDS):
            # asked before the add-on registered its properties: their labels are not there yet, so
            # the plain labels serve this once and the next call looks again (never cache a partial map)
            return names
        _cache = names
    return _cache


def render_for_panel(text: str, setting: str | None = None) -> str:
    """A message or warning with its ``{key}`` placeholders named as sidebar fields.

    Parameters
    ----------
    text : str
        The engine's text (``errors.render``).
    setting : str, optional
        The key ``{setting}`` stands for.

    Returns
    -------
    str
    """
    return render(text, panel_names(), setting)


def error_text(exc: BaseException) -> str:
    """The sidebar's text of an exception: a :class:`MatMorpherError` in the panel's words.

    Parameters
    ----------
    exc : BaseException

    Returns
    -------
    str
    """
    if isinstance(exc, MatMorpherError):
        return exc.render(panel_names())
    return str(exc)
