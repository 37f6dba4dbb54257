# SPDX-License-Identifier: GPL-3.0-or-later
"""The preview grid, α painting and Apply to Selected (paper §5.3, docs/design/product.md, the Blender layer).

The preview grid (its mesh, α vertex group and α image: ``preview_grid``) carries,
per vertex, the rest position p and the transport target f(p). The
geometry-nodes modifier (``node_groups.geometry``) moves each vertex to
f_S(p) = (1 − α_S(p))p + α_S(p)f(p); rasterising it interpolates ``mm_rest`` to
f_S⁻¹(q), the exact inverse the morph material reads. Objects that are not the
grid get the fixed-point inverse instead (Apply to Selected).
"""

from __future__ import annotations

import logging

import bpy
import numpy as np
from bpy.types import Operator
from bpy.props import EnumProperty

from ..matmorpher_addon.errors import MatMorpherError
from ..matmorpher_addon.progress import check, sub_range
from ..node_groups.blender_compat import unified_paint_settings
from . import node_bridge, sources
from .jobs import JobOperator, is_running
from .preview_grid import (ALPHA_VERTEX_GROUP, PREVIEW_NAME, PREVIEW_SIZE, ensure_alpha_group, ensure_alpha_image,
                           grid_mesh, link_to_scene, preview_object, vertex_weights)

log = logging.getLogger(__name__)

PREVIEW_MATERIAL = "MatMorpher Morph"
APPLIED_MATERIAL = "MatMorpher Morph (UV)"


# ---------------------------------------------------------------------------
# helpers of these operators
# ---------------------------------------------------------------------------

def uv_scale_of(obj) -> float:
    """World units per UV unit on ``obj`` (sqrt of surface area over UV area): the Bump distance scale."""
    me = obj.data
    uv = me.uv_layers.active
    if uv is None or not me.polygons:
        return 1.0
    n = len(uv.data)
    uvs = np.empty(n * 2, np.float32)
    uv.data.foreach_get("uv", uvs)
    uvs = uvs.reshape(-1, 2)
    starts = np.empty(len(me.polygons), np.int32)
    counts = np.empty(len(me.polygons), np.int32)
    me.polygons.foreach_get("loop_start", starts)
    me.polygons.foreach_get("loop_total", counts)
    uv_area = 0.0
    for st, ct in zip(starts, counts):  # shoelace per polygon
        p = uvs[st:st + ct]
        uv_area += 0.5 * abs(float(np.dot(p[:, 0], np.roll(p[:, 1], -1)) - np.dot(p[:, 1], np.roll(p[:, 0], -1))))
    scale = np.array(obj.matrix_world.to_scale())
    world_area = sum(poly.area for poly in me.polygons) * float(np.prod(np.abs(scale[:2])))
    if uv_area <= 1e-12 or world_area <= 0:
        return 1.0
    return float(np.sqrt(world_area / uv_area))



def _poll_transport(cls, context) -> bool:
    if not hasattr(context.scene, "matmorpher"):
        return False
    if sources.TRANSPORT_KEY not in context.scene:
        cls.poll_message_set("Compute the transport first (Transport panel)")
        return False
    return True


def _morph_arrays(pair, target, config, progress):
    """Engine side of a morph material: the programs' images, tables and config (no bpy)."""
    from ..matmorpher_addon.morph.frame import pair_program_inputs

    check(progress, 0.3, "precomputing look-up tables and normal details", job="morph material")
    return pair_program_inputs(pair[0], pair[1], config, target=target, progress=sub_range(progress, 0.3, 0.9))


# ---------------------------------------------------------------------------
# operators
# ---------------------------------------------------------------------------

class MATMORPHER_OT_create_preview(JobOperator, Operator):
    """Create (or update) the preview grid: a plane displaced by the transport, with the morph material"""

    bl_idname = "matmorpher.create_preview"
    bl_label = "Create Preview"
    bl_options = {'REGISTER', 'UNDO'}
    job_label = "MatMorpher preview"

    busy_message = "The preview is being built"

    @classmethod
    def poll(cls, context):
        return cls.poll_idle() and _poll_transport(cls, context)

    def prepare(self, context):
        s = context.scene.matmorpher
        specs = sources.source_specs(s)
        target = sources.require_transport(context.scene)
        if sources.stored_signature(context.scene) != sources.sources_signature(*specs):
            self.report({'WARNING'}, "The transport was computed for other sources (or other files): "
                                     "press Compute Transport again for a matching warp")
        return {"specs": specs, "resolution": int(s.working_resolution),
                "convention": sources.normal_convention(s), "target": target,
                "config": node_bridge.morph_config(s)}

    def work(self, p, progress):
        check(progress, 0.0, "loading sources", job="preview")
        pair = sources.load_sources(*p["specs"], p["resolution"], p["convention"])
        images, luts, config = _morph_arrays(pair, p["target"], p["config"], progress)
        check(progress, 0.9, "building the preview", job="preview")
        return {"pair": pair, "arrays": (images, luts), "config": config, "target": p["target"]}

    def apply(self, context, out):
        scene = context.scene
        s = scene.matmorpher
        target = out["target"]
        obj = preview_object(s)
        old_weights = vertex_weights(obj) if obj is not None else None
        me = grid_mesh(obj, PREVIEW_NAME, int(s.preview_subdivisions), target)
        if obj is None:
            obj = bpy.data.objects.new(PREVIEW_NAME, me)
        obj.data = me
        obj.matmorpher.role = 'PREVIEW'
        link_to_scene(context, obj)
        ensure_alpha_group(obj, old_weights)
        alpha_image = s.alpha_image
        if s.alpha_source == 'IMAGE' and alpha_image is None:
            alpha_image = ensure_alpha_image(s)
        # Linear mode is the no-transport baseline: the grid stays flat (offsets scaled by 0).
        warp_size = 0.0 if out["config"].mode == "linear" else PREVIEW_SIZE
        # the displacement's group follows the material's transition (its heights blend with the same ratio)
        node_bridge.setup_preview_modifier(obj, scene, alpha_image, ALPHA_VERTEX_GROUP, size=warp_size,
                                           config=out["config"])
        mat = node_bridge.build_morph_material(PREVIEW_MATERIAL, 'PREVIEW', out["arrays"], out["config"],
                                               path="grid",
                                               material_size=out["pair"][0].resolution, scene=scene,
                                               uv_scale=PREVIEW_SIZE, uv_map="UVMap")
        node_bridge.set_preview_images(obj)
        me.materials.clear()
        me.materials.append(mat)
        s.preview_object = obj
        s.morph_material = mat
        if s.contours_object is not None:
            s.contours_object.parent = obj
        if bpy.context.view_layer is not None and obj.name in context.view_layer.objects:
            for other in context.view_layer.objects:
                other.select_set(False)
            obj.select_set(True)
            context.view_layer.objects.active = obj
        self.report({'INFO'}, f"Preview '{obj.name}' ready: drag α in the Morph panel")
        return {'FINISHED'}


class MATMORPHER_OT_apply_to_selected(JobOperator, Operator):
    """Give the selected UV-mapped objects the morph material (fixed-point inverse warp over their UVs)"""

    bl_idname = "matmorpher.apply_to_selected"
    bl_label = "Apply to Selected"
    bl_options = {'REGISTER', 'UNDO'}
    job_label = "MatMorpher apply"

    busy_message = "Apply to Selected is running (Esc cancels it)"

    @classmethod
    def poll(cls, context):
        if not cls.poll_idle():
            return False
        if is_running("matmorpher.compute_transport"):  # it would apply the grid being replaced
            cls.poll_message_set("A transport solve is running; apply once it is done (Esc cancels it)")
            return False
        if not _poll_transport(cls, context):
            return False
        if not any(o.type == 'MESH' and o.matmorpher.role == 'NONE' for o in context.selected_objects):
            cls.poll_message_set("Select one or more mesh objects with a UV map")
            return False
        return True

    def prepare(self, context):
        s = context.scene.matmorpher
        targets = [o for o in context.selected_objects if o.type == 'MESH' and o.matmorpher.role == 'NONE']
        usable = [o for o in targets if o.data.uv_layers]
        if not usable:
            raise MatMorpherError("Apply to Selected: none of the selected meshes has a UV map; "
                                  "unwrap them first (UV > Unwrap)")
        skipped = [o.name for o in targets if not o.data.uv_layers]
        return {"specs": sources.source_specs(s), "resolution": int(s.working_resolution),
                "convention": sources.normal_convention(s), "target": sources.require_transport(context.scene),
                "config": node_bridge.morph_config(s, alpha_image=s.alpha_source == 'IMAGE' and s.alpha_image is not None),
                "uv_scale": uv_scale_of(usable[0]),
                "objects": [o.name for o in usable], "skipped": skipped}

    def work(self, p, progress):
        check(progress, 0.0, "loading sources", job="apply")
        pair = sources.load_sources(*p["specs"], p["resolution"], p["convention"])
        images, luts, config = _morph_arrays(pair, p["target"], p["config"], progress)
        return {**p, "pair": pair, "arrays": (images, luts), "config": config}

    def apply(self, context, out):
        s = context.scene.matmorpher
        alpha_image = s.alpha_image if s.alpha_source == 'IMAGE' else None
        if s.alpha_source == 'VERTEX_WEIGHTS':
            self.report({'WARNING'}, "Vertex-weight α lives on the preview grid; the objects use the α slider")
        if (alpha_image is not None) != (out["config"].alpha_source == "image"):
            raise MatMorpherError("the α image changed while the material was being built; run Apply again")
        mat = node_bridge.build_morph_material(APPLIED_MATERIAL, 'APPLIED', out["arrays"], out["config"], path="uv",
                                               material_size=out["pair"][0].resolution, scene=context.scene,
                                               uv_scale=out["uv_scale"], uv_map="", alpha_image=alpha_image)
        for name in out["objects"]:
            obj = bpy.data.objects[name]
            if "matmorpher_previous_materials" not in obj:
                obj["matmorpher_previous_materials"] = [sl.material.name if sl.material else ""
                                                        for sl in obj.material_slots]
            if not obj.material_slots:
                obj.data.materials.append(mat)
            for slot in obj.material_slots:
                slot.material = mat
        for name in out["skipped"]:
            self.report({'WARNING'}, f"'{name}' has no UV map: skipped (unwrap it first)")
        self.report({'INFO'}, f"Morph material on {len(out['objects'])} object(s)")
        return {'FINISHED'}


class MATMORPHER_OT_paint_alpha(Operator):
    """Paint α on the preview grid: texture paint on the α image, or weight paint on its α vertex group"""

    bl_idname = "matmorpher.paint_alpha"
    bl_label = "Paint α"
    bl_options = {'REGISTER', 'UNDO'}

    target: EnumProperty(
        name="Paint", default='AUTO',
        items=(('AUTO', "From α Source", "Image or vertex weights, as set in the Morph panel "
                                         "(Value switches to the image)"),
               ('IMAGE', "Image", "Texture paint the α image"),
               ('VERTEX_WEIGHTS', "Vertex Weights", f"Weight paint the '{ALPHA_VERTEX_GROUP}' vertex group")))

    @classmethod
    def poll(cls, context):
        s = getattr(context.scene, "matmorpher", None)
        if s is None or preview_object(s) is None:
            cls.poll_message_set("Create the preview grid first (Morph panel)")
            return False
        return True

    def execute(self, context):
        s = context.scene.matmorpher
        obj = preview_object(s)
        kind = self.target
        if kind == 'AUTO':
            kind = 'VERTEX_WEIGHTS' if s.alpha_source == 'VERTEX_WEIGHTS' else 'IMAGE'
        view_layer = context.view_layer
        if obj.name not in view_layer.objects:
            self.report({'ERROR'}, f"'{obj.name}' is not in the current view layer; link it to the scene to paint")
            return {'CANCELLED'}
        if context.mode != 'OBJECT':
            bpy.ops.object.mode_set(mode='OBJECT')
        for other in view_layer.objects:
            other.select_set(False)
        obj.hide_set(False)
        obj.select_set(True)
        view_layer.objects.active = obj
        ts = context.scene.tool_settings
        if kind == 'IMAGE':
            img = ensure_alpha_image(s)
            s.alpha_source = 'IMAGE'
            node_bridge.set_alpha_image(obj, img)
            bpy.ops.object.mode_set(mode='TEXTURE_PAINT')
            ip = ts.image_paint
            ip.mode = 'IMAGE'
            ip.canvas = img
            ups = unified_paint_settings(ts, ip)
            ups.use_unified_color = True
            ups.color = (1.0, 1.0, 1.0)
            ups.secondary_color = (0.0, 0.0, 0.0)
            ups.use_unified_strength = True
            ups.strength = 1.0
            self.report({'INFO'}, "Paint white where the surface turns into B, black for A (Ctrl inverts)")
        else:
            s.alpha_source = 'VERTEX_WEIGHTS'
            vg = obj.vertex_groups.get(ALPHA_VERTEX_GROUP)
            if vg is None:
                ensure_alpha_group(obj, None)
                vg = obj.vertex_groups[ALPHA_VERTEX_GROUP]
            obj.vertex_groups.active_index = vg.index
            bpy.ops.object.mode_set(mode='WEIGHT_PAINT')
            ups = unified_paint_settings(ts, ts.weight_paint)
            ups.use_unified_weight = True
            ups.weight = 1.0
            ups.use_unified_strength = True
            ups.strength = 1.0
            self.report({'INFO'}, "Paint weight 1 where the surface turns into B, 0 for A")
        return {'FINISHED'}


classes = (MATMORPHER_OT_create_preview, MATMORPHER_OT_apply_to_selected, MATMORPHER_OT_paint_alpha)
