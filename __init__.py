# SPDX-License-Identifier: GPL-3.0-or-later
"""MatMorpher: morph one PBR material into another while keeping structures sharp.

Installed by pip this folder is the package ``matmorpher`` (engine in
``matmorpher.matmorpher_addon``, usable without Blender); inside Blender it is the
extension. Importing it never imports bpy: only :func:`register` does.
"""

__version__ = "0.1.0"

MIN_BLENDER = (4, 2, 0)
"""The oldest Blender the extension runs in (``blender_version_min`` of the manifest)."""


def too_old_message(version: tuple[int, int, int]) -> str | None:
    """The one-line refusal for a Blender older than :data:`MIN_BLENDER`, or None when it is recent enough."""
    if tuple(version) >= MIN_BLENDER:
        return None
    have = ".".join(map(str, version))
    need = ".".join(map(str, MIN_BLENDER[:2]))
    return f"MatMorpher needs Blender {need} LTS or newer; this is Blender {have}: install a current Blender"


def register():
    """Blender entry point: register operators, properties and panels."""
    import bpy

    message = too_old_message(bpy.app.version)
    if message:  # Blender shows the exception's text in its add-on list and status bar
        raise RuntimeError(message)
    from . import operators

    operators.register()


def unregister():
    """Blender exit point: undo :func:`register` in reverse order."""
    from . import operators

    operators.unregister()
