# SPDX-License-Identifier: GPL-3.0-or-later
"""The per-texel morph, written once against a small backend-neutral op set. Uses no bpy.

``ops`` defines the op protocol (:class:`~.ops.Ops`) and the image/LUT naming;
``morph_programs`` holds the programs (inverse warp, fetches, histogram-aware
albedo, roughness/metallic/height blends, normal reorientation). This package
imports nothing of the project and neither NumPy nor bpy: the NumPy backend
(``matmorpher_addon.morph.numpy_ops``) evaluates the programs over whole images,
the node backend (``node_groups``) traces them into Blender shader nodes
(docs/design/product.md, "one source of truth").
"""

from .ops import Ops  # noqa: F401

__all__ = ["Ops"]
