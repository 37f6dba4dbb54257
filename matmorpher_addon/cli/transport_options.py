# SPDX-License-Identifier: GPL-3.0-or-later
"""The transport's command-line options, defined once for ``transport``, ``morph`` and ``batch``. Uses no bpy.

Each row of :data:`OPTIONS` is one flag and the ``TransportSettings`` field it sets;
:func:`add_arguments` adds them all (plus ``--channels``, the contour channels θ)
to a parser, :func:`settings_from_args` builds the settings from what was given.
To offer a new transport setting on the command line, add one row.

The defaults shown in the help are written here (building the parser must not
import the solver: every command would pay for it); a test checks them, and the
choices, against ``transport_grid``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Any, Callable

__all__ = ["Option", "OPTIONS", "DEFAULT_CHANNELS", "add_arguments", "settings_from_args", "channels_from_args"]


@dataclass(frozen=True)
class Option:
    """One command-line flag of the transport."""

    flag: str
    """``--lambda``; its key in messages is the flag without dashes (``errors``: ``{lambda}``)."""
    field: str
    """the ``TransportSettings`` field it sets."""
    type: Callable[[str], Any]
    default: Any
    """``TransportSettings``' default (shown in the help; checked by a test)."""
    help: str
    choices: tuple[str, ...] | None = None
    metavar: str | None = None

    @property
    def dest(self) -> str:
        return "transport_" + self.field


OPTIONS: tuple[Option, ...] = (
    Option("--grid-size", "grid_size", int, 128, "N, grid vertices per side", metavar="N"),
    Option("--lambda", "lam", float, 200.0,
           "Laplacian weight λ: bending of the warp (larger: smoother, less aligned)", metavar="λ"),
    Option("--stiffness", "stiffness", float, 1000.0,
           "distortion stiffness β: resistance to squashing and shearing the texture (larger: closer to "
           "rigid, less aligned; every frame stays fold-free either way)", metavar="β"),
    Option("--energy", "energy", str, "distortion",
           "regularity energy: distortion (a barrier against crushed cells, plus λ's Laplacian) or "
           "laplacian (the paper's λ term alone)", choices=("distortion", "laplacian")),
    Option("--s", "s", float, 0.1, "L^s exponent of the fit, in (0, 2]", metavar="S"),
    Option("--k", "k", int, 10, "nearest neighbours per point", metavar="K"),
    Option("--iterations", "iterations", int, 10, "outer iterations T", metavar="T"),
    Option("--boundary", "boundary", str, "periodic",
           "boundary conditions (periodic: harmonic wrap with sliding edges)",
           choices=("periodic", "fixed", "tileable")),
    Option("--direction", "direction", str, "a2b",
           "solve A->B, B->A (inverted), or both keeping the better morph (alignment and distortion)",
           choices=("a2b", "b2a", "auto")),
    Option("--weighting", "weighting", str, "normalized",
           "fit weights: normalized (fold-free) or the authors' program (folds)",
           choices=("normalized", "authors")),
)

DEFAULT_CHANNELS = "auto"


def add_arguments(parser: argparse.ArgumentParser, title: str | None = None) -> None:
    """Add ``--channels`` and every row of :data:`OPTIONS` to ``parser`` (in a group if ``title``)."""
    target = parser.add_argument_group(title) if title else parser
    target.add_argument("--channels", default=DEFAULT_CHANNELS,
                        help="contour channels of the materials: auto (the channels whose contours carry the "
                             "structure) or a comma-separated list of albedo, roughness, metallic, normal, height "
                             f"(default: {DEFAULT_CHANNELS})")
    for o in OPTIONS:
        kwargs: dict[str, Any] = dict(dest=o.dest, type=o.type, default=None, help=f"{o.help} (default {o.default})")
        if o.choices:
            kwargs["choices"] = o.choices
        if o.metavar:
            kwargs["metavar"] = o.metavar
        target.add_argument(o.flag, **kwargs)


def given(args: argparse.Namespace) -> dict[str, Any]:
    """``TransportSettings`` field -> value, for the options given on the command line."""
    return {o.field: getattr(args, o.dest) for o in OPTIONS if getattr(args, o.dest, None) is not None}


def settings_from_args(args: argparse.Namespace, **overrides):
    """``TransportSettings`` with the given options (the rest at their defaults), checked now, before
    any work (a bad ``--lambda`` fails in milliseconds, not after the contours)."""
    from ..transport import TransportSettings, check_settings as _check_settings

    settings = TransportSettings(**{**given(args), **overrides})
    _check_settings(settings)
    return settings


def channels_from_args(args: argparse.Namespace) -> str | tuple[str, ...]:
    """"auto" or the explicit channels (``contours.parse_channel_choice``)."""
    from ..contours.extraction import parse_channel_choice

    return parse_channel_choice(getattr(args, "channels", DEFAULT_CHANNELS) or DEFAULT_CHANNELS)
