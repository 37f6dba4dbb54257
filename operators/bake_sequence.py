# SPDX-License-Identifier: GPL-3.0-or-later
"""Bake Sequence: the morphed maps written as files, the same ones ``matmorpher morph`` writes (docs/design/product.md, "Command line").

A sequence of ``frames`` steps writes ``<map>_<frame:04d>.<ext>`` (frames from
1) with α going from 0 to 1; a single frame writes ``<map>.<ext>`` at the current
α. With a painted α (image or vertex weights) the painted map is α and one frame
is baked. The engine's bake (``matmorpher_addon.bake.sequence``) stages every file in a
hidden folder and renames at the end, so a cancelled bake leaves no partial files.
"""

from __future__ import annotations

import logging

from bpy.props import EnumProperty, IntProperty, StringProperty
from bpy.types import Operator

from ..matmorpher_addon.errors import MatMorpherError
from ..matmorpher_addon.progress import check, sub_range
from . import sources
from .jobs import JobOperator
from .preview_grid import preview_object, vertex_weights

log = logging.getLogger(__name__)


class MATMORPHER_OT_bake_sequence(JobOperator, Operator):
    """Bake the morph to texture files (albedo, normal, roughness, metallic, height) for α from 0 to 1"""

    bl_idname = "matmorpher.bake_sequence"
    bl_label = "Bake Sequence"
    bl_options = {'REGISTER'}
    job_label = "MatMorpher bake"

    directory: StringProperty(name="Folder", subtype='DIR_PATH',
                              description="Output folder (default: the Bake panel's folder)")
    frames: IntProperty(name="Frames", default=5, min=1, description="α steps from 0 to 1 (1: current α)")
    resolution: IntProperty(name="Resolution", default=1024, min=8, subtype='PIXEL',
                            description="Longer side of the baked maps")
    format: EnumProperty(name="Format", default='PNG8',
                         items=(('PNG8', "PNG 8-bit", ""), ('PNG16', "PNG 16-bit", ""), ('EXR', "OpenEXR", "")))

    busy_message = "A bake is running (Esc cancels it)"

    @classmethod
    def poll(cls, context):
        if not cls.poll_idle():
            return False
        if not hasattr(context.scene, "matmorpher"):
            return False
        if sources.TRANSPORT_KEY not in context.scene and context.scene.matmorpher.mode != 'LINEAR':
            cls.poll_message_set("Compute the transport first (Transport panel)")
            return False
        return True

    def _setting(self, name: str, scene_name: str):
        """The operator's value when the caller set it, else the Bake panel's."""
        if self.properties.is_property_set(name):
            return getattr(self, name)
        return getattr(self._scene_settings, scene_name)

    def prepare(self, context):
        s = context.scene.matmorpher
        self._scene_settings = s
        directory = sources.output_directory(self._setting("directory", "bake_directory"))
        frames = int(self._setting("frames", "bake_frames"))
        resolution = int(self._setting("resolution", "bake_resolution"))
        fmt = self._setting("format", "bake_format").lower()
        target = None
        if s.mode != 'LINEAR':
            target = sources.require_transport(context.scene)   # one line when missing or folding
        elif sources.stored_transport(context.scene) is not None:
            target = sources.stored_transport(context.scene)
        alpha_map = None
        if s.alpha_source == 'IMAGE':
            if s.alpha_image is None:
                raise MatMorpherError("α Source is Painted Image but there is no α image: press Paint α first "
                                      "or set α Source to Value")
            from .material_source import image_pixels
            alpha_map = image_pixels(s.alpha_image)[..., 0].copy()
        elif s.alpha_source == 'VERTEX_WEIGHTS':
            from ..matmorpher_addon.transport.grid_geometry import vertex_values_image
            w = vertex_weights(preview_object(s))
            if w is None:
                raise MatMorpherError("α Source is Vertex Weights but the preview grid has no α vertex group: "
                                      "press Create Preview, then Paint α")
            alpha_map = vertex_values_image(w, "the preview grid's α weights (press Create Preview again)")
        if alpha_map is not None:
            if frames > 1:
                self.report({'WARNING'}, "A painted α bakes one frame (the painted α); Frames ignored")
            alphas, sequence = alpha_map, False
        elif frames == 1:
            alphas, sequence = float(s.alpha), False
        else:
            from ..matmorpher_addon.bake.sequence import frame_alphas
            alphas, sequence = frame_alphas(frames), True
        return {"specs": sources.source_specs(s), "resolution": resolution,
                "convention": sources.normal_convention(s), "target": target, "alphas": alphas,
                "sequence": sequence, "directory": directory, "format": fmt,
                "mode": s.mode.lower(), "color_space": s.color_space.lower(), "filter": s.bake_filter.lower(),
                "transition": s.transition.lower()}

    def work(self, p, progress):
        from ..matmorpher_addon.bake import sequence as bake
        from ..matmorpher_addon.morph.frame import MorphSettings

        check(progress, 0.0, "loading sources", job="bake", outcome="nothing was written")
        a, b = sources.load_sources(*p["specs"], p["resolution"], p["convention"])
        target = p["target"]
        if target is None:  # linear mode needs no transport
            from ..matmorpher_addon.transport.grid_geometry import identity_grid
            target = identity_grid(2)
        settings = MorphSettings(mode=p["mode"], color_space=p["color_space"], filter=p["filter"],
                                 transition=p["transition"])
        return bake.bake(a, b, target, p["alphas"], p["directory"], settings=settings, fmt=p["format"],
                         sequence=p["sequence"], progress=sub_range(progress, 0.05, 1.0))

    def apply(self, context, out):
        n = sum(len(maps) for maps in out.files.values())
        for w in out.warnings:
            self.warn(str(w))
        self.report({'INFO'}, f"Baked {len(out.files)} frame(s), {n} maps, to {out.out_dir} in {out.time_s:.1f} s")
        return {'FINISHED'}


classes = (MATMORPHER_OT_bake_sequence,)
