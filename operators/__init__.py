# SPDX-License-Identifier: GPL-3.0-or-later
"""The artist's side of MatMorpher: properties, sidebar panels, operators and long jobs (docs/design/product.md).

Modules, each with one ``classes`` tuple registered in order here:

- :mod:`.properties`: ``Scene.matmorpher`` (sources, θ, transport settings and report,
  α, baking), ``Material.matmorpher`` / ``Object.matmorpher`` (what MatMorpher made);
- :mod:`.compute_transport`: ``matmorpher.compute_transport``, ``matmorpher.show_contours``;
- :mod:`.create_preview`: ``matmorpher.create_preview``, ``matmorpher.paint_alpha``,
  ``matmorpher.apply_to_selected``;
- :mod:`.bake_sequence`: ``matmorpher.bake_sequence``;
- :mod:`.panels`: the "MatMorpher" tab of the 3D Viewport sidebar.

Helpers without classes: :mod:`.material_source` (Blender material -> engine
material), :mod:`.sources` (sources and the stored grid), :mod:`.jobs` (worker
thread + modal timer, synchronous in background mode), :mod:`.node_bridge`
(packed images, node groups). Engine modules are imported inside the operators,
so enabling the extension stays fast.

Scripting (``blender -b``)::

    s = bpy.context.scene.matmorpher
    s.source_a_dir = "/path/to/a"; s.source_b_dir = "/path/to/b"
    bpy.ops.matmorpher.compute_transport()
    bpy.ops.matmorpher.create_preview()
    s.alpha = 0.5
    bpy.ops.matmorpher.bake_sequence(directory="/path/to/out", frames=5, resolution=512)
"""

from __future__ import annotations

import bpy
from bpy.app.handlers import persistent

from . import bake_sequence, compute_transport, create_preview, panels, properties

_modules = (properties, compute_transport, create_preview, bake_sequence, panels)


@persistent
def _repack_painted_images(_dummy=None):
    """Before saving: repack α images painted since they were packed, so the strokes are saved."""
    for scene in bpy.data.scenes:
        s = getattr(scene, "matmorpher", None)
        img = s.alpha_image if s is not None else None
        if img is not None and img.packed_file is not None and img.is_dirty:
            img.pack()


def register():
    for module in _modules:
        for cls in module.classes:
            bpy.utils.register_class(cls)
    properties.register_properties()
    if _repack_painted_images not in bpy.app.handlers.save_pre:
        bpy.app.handlers.save_pre.append(_repack_painted_images)
    if not bpy.app.background:
        # An artist's first Compute would wait on Numba's compilation: compile while they set up the sources.
        from ..matmorpher_addon import jit_warmup
        jit_warmup.warm_up_in_background()


def unregister():
    if _repack_painted_images in bpy.app.handlers.save_pre:
        bpy.app.handlers.save_pre.remove(_repack_painted_images)
    properties.unregister_properties()
    for module in reversed(_modules):
        for cls in reversed(module.classes):
            bpy.utils.unregister_class(cls)
    from . import sources
    sources.clear_cache()
