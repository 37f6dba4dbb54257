# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender node groups of MatMorpher (imports bpy in its submodules).

- :mod:`.builder`: idempotent, version-stamped node-tree builder and packed float images;
- :mod:`.node_backend`: the ``shaders`` op set implemented with shader nodes, so that
  tracing a ``shaders`` program builds a shader node group (docs/design/product.md, layout);
- :mod:`.geometry`: the geometry-nodes group that displaces the preview grid to f_S;
- :mod:`.morph_group`: the morph material's node groups traced from ``shaders``.

This package file imports nothing, so ``import matmorpher.node_groups`` stays
possible outside Blender; import the submodules inside Blender only.
"""

GROUP_VERSION = "0.1.0-5"
"""Stamp written on every node group; bump it whenever a builder's output changes."""
