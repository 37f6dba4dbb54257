# SPDX-License-Identifier: GPL-3.0-or-later
"""MatMorpher: morph one PBR material into another while keeping structures sharp.

Installed by pip this folder is the package ``matmorpher`` (engine in
``matmorpher.matmorpher_addon``, usable without Blender); inside Blender it is the
extension. Importing it never imports bpy: only :func:`register` does.
"""

__version__ = "0.1.0"


def register():
    """Blender entry point: register operators, properties and panels."""
    from . import operators

    operators.register()


def unregister():
    """Blender exit point: undo :func:`register` in reverse order."""
    from . import operators

    operators.unregister()
