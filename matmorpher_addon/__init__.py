# SPDX-License-Identifier: GPL-3.0-or-later
"""The MatMorpher engine. Uses no bpy.

Everything that runs outside Blender lives here: material I/O, contour detection,
the transport grid, lookup tables and normal details, the NumPy evaluator of the
``shaders`` programs, baking and the command line. Submodules are imported on
demand so that ``import matmorpher`` stays cheap inside Blender.
"""

from .errors import Cancelled, MatMorpherError

__all__ = ["Cancelled", "MatMorpherError"]
