# SPDX-License-Identifier: GPL-3.0-or-later
"""The preview grid, α painting and Apply to Selected (paper §5.3, docs/design/product.md, the Blender layer).

The preview grid is a dense plane whose mesh carries, per vertex, the rest
position p (``mm_rest``) and the transport target f(p) (``mm_target``) as float
attributes, and a vertex group ``matmorpher_alpha`` for weight-painted α. The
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
from . import node_bridge, sources
from .jobs import JobOperator, is_running
from .ops_transport import check, sub_progress
from .properties import ALPHA_VERTEX_GROUP

log = logging.getLogger(__name__)

PREVIEW_NAME = "MatMorpher Preview"
PREVIEW_MATERIAL = "MatMorpher Morph"
APPLIED_MATERIAL = "MatMorpher Morph (UV)"
ALPHA_IMAGE = "MatMorpher Alpha"
WARP_IMAGE = "MatMorpher warp"
"""The offsets f(p) − p the morph groups sample (``shaders`` image ``warp``)."""
PREVIEW_SIZE = 2.0
"""The preview plane spans [-1, 1]² in object units: 2 units per UV unit."""


# ---------------------------------------------------------------------------
# engine-side helpers (no bpy)
# ---------------------------------------------------------------------------

def grid_uv(r: int) -> np.ndarray:
    """(r*r, 2) rest UVs of an r x r vertex grid, index l*r + k, u = k/(r-1), v = l/(r-1)."""
    from ..matmorpher_addon.grid_geometry import identity_grid

    return identity_grid(r).reshape(-1, 2)


def targets_at(target: np.ndarray, uv: np.ndarray) -> np.ndarray:
    from ..matmorpher_addon.inverse_warp import evaluate_grid

    return np.asarray(evaluate_grid(target, uv), np.float64)


def offsets_map(target: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """f(p) − p at texel centres, (H, W, 2): the warp offsets the fixed-point path samples (docs/design/formulas.md)."""
    from ..matmorpher_addon.coords import texel_centres_uv

    uv = texel_centres_uv(*shape)
    return (targets_at(target, uv.reshape(-1, 2)).reshape(uv.shape) - uv).astype(np.float32)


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


# ---------------------------------------------------------------------------
# bpy helpers
# ---------------------------------------------------------------------------

def _link_to_scene(context, obj) -> None:
    if not obj.users_collection:
        context.scene.collection.objects.link(obj)


def _grid_mesh(obj, name: str, r: int, target: np.ndarray):
    """(Re)build the preview mesh in place: r x r vertices, rest/target attributes, UVs."""
    uv = grid_uv(r)
    me = obj.data if obj is not None and obj.type == 'MESH' else None
    if me is None:
        me = bpy.data.meshes.get(name)
        if me is not None and me.users:  # someone else's mesh of that name: leave it alone
            me = None
    if me is None:
        me = bpy.data.meshes.new(name)
    else:
        me.clear_geometry()
    n = r * r
    co = np.zeros((n, 3), np.float32)
    co[:, :2] = (uv - 0.5) * PREVIEW_SIZE
    k, l = np.meshgrid(np.arange(r - 1), np.arange(r - 1))
    base = (l * r + k).ravel()
    quads = np.stack([base, base + 1, base + r + 1, base + r], axis=1).astype(np.int32)
    me.vertices.add(n)
    me.vertices.foreach_set("co", co.ravel())
    me.loops.add(quads.size)
    me.loops.foreach_set("vertex_index", quads.ravel())
    me.polygons.add(len(quads))
    me.polygons.foreach_set("loop_start", np.arange(0, quads.size, 4, dtype=np.int32))
    me.update(calc_edges=True)
    me.validate(verbose=False)
    uv_layer = me.uv_layers.new(name="UVMap")
    uv_layer.data.foreach_set("uv", uv[quads.ravel()].astype(np.float32).ravel())
    for attr_name, values in ((node_bridge.ATTR_REST, uv), (node_bridge.ATTR_TARGET, targets_at(target, uv))):
        if attr_name in me.attributes:
            me.attributes.remove(me.attributes[attr_name])
        a = me.attributes.new(attr_name, 'FLOAT2', 'POINT')
        a.data.foreach_set("vector", np.asarray(values, np.float32).ravel())
    me.polygons.foreach_set("use_smooth", np.ones(len(quads), bool))
    return me


def _ensure_alpha_group(obj, old_weights: np.ndarray | None) -> None:
    vg = obj.vertex_groups.get(ALPHA_VERTEX_GROUP)
    if vg is None:
        vg = obj.vertex_groups.new(name=ALPHA_VERTEX_GROUP)
    n = len(obj.data.vertices)
    vg.add(range(n), 0.0, 'REPLACE')
    if old_weights is not None and len(old_weights) == n:
        values = np.unique(old_weights)
        if len(values) > 4096:  # smooth strokes: restore to 1/4096 (one vg.add call per level)
            old_weights = np.round(old_weights * 4096) / 4096
            values = np.unique(old_weights)
        for value in values:
            if value > 0:
                vg.add(np.flatnonzero(old_weights == value).tolist(), float(value), 'REPLACE')
    obj.vertex_groups.active_index = vg.index


def vertex_weights(obj) -> np.ndarray | None:
    """Weights of the α vertex group, one per vertex (0 where unassigned), or None."""
    vg = obj.vertex_groups.get(ALPHA_VERTEX_GROUP) if obj is not None else None
    if vg is None:
        return None
    w = np.zeros(len(obj.data.vertices), np.float32)
    gi = vg.index
    for v in obj.data.vertices:
        for g in v.groups:
            if g.group == gi:
                w[v.index] = g.weight
                break
    return w


def ensure_alpha_image(s, size: int | None = None):
    """The α image (Non-Color, packed, black = A), created when the scene has none."""
    img = s.alpha_image
    if img is None:
        img = bpy.data.images.get(ALPHA_IMAGE)
    if img is None:
        size = int(size or s.alpha_image_size)
        img = bpy.data.images.new(ALPHA_IMAGE, size, size, alpha=False)
        img.colorspace_settings.name = "Non-Color"
        black = np.zeros((size * size, 4), np.float32)
        black[:, 3] = 1.0
        img.pixels.foreach_set(black.ravel())  # a generated image packs only once it has pixels
        img.file_format = 'PNG'
        img.pack()
    s.alpha_image = img
    img.use_fake_user = True
    return img


def preview_object(s):
    obj = s.preview_object
    if obj is not None and obj.matmorpher.role == 'PREVIEW' and obj.name in bpy.data.objects:
        return obj
    obj = bpy.data.objects.get(PREVIEW_NAME)
    if obj is not None and obj.matmorpher.role == 'PREVIEW':
        return obj
    return None


def refresh_preview_target(context, target: np.ndarray) -> None:
    """After a new solve: the existing preview (if any) and the offsets image follow the new grid."""
    s = context.scene.matmorpher
    obj = preview_object(s)
    if obj is not None and node_bridge.ATTR_REST in obj.data.attributes:
        me = obj.data
        rest = np.empty(len(me.vertices) * 2, np.float32)
        me.attributes[node_bridge.ATTR_REST].data.foreach_get("vector", rest)
        tgt = targets_at(target, rest.reshape(-1, 2).astype(np.float64))
        me.attributes[node_bridge.ATTR_TARGET].data.foreach_set("vector", tgt.astype(np.float32).ravel())
        me.update()
    img = bpy.data.images.get(WARP_IMAGE)
    if img is not None:
        from ..node_groups.builder import ensure_float_image
        w, h = img.size
        d = offsets_map(target, (h, w))
        ensure_float_image(WARP_IMAGE, np.concatenate([d, np.zeros((h, w, 1), np.float32)], -1))


def _poll_transport(cls, context) -> bool:
    if not hasattr(context.scene, "matmorpher"):
        return False
    if sources.TRANSPORT_KEY not in context.scene:
        cls.poll_message_set("Compute the transport first (Transport panel)")
        return False
    return True


def _morph_arrays(pair, target, config, progress):
    """Engine side of a morph material: the programs' images, tables and config (no bpy)."""
    check(progress, 0.3, "precomputing look-up tables and normal details")
    return node_bridge.program_arrays(pair[0], pair[1], target, config, progress=sub_progress(progress, 0.3, 0.9))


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
                                     "press Compute again for a matching warp")
        return {"specs": specs, "resolution": int(s.working_resolution),
                "convention": sources.normal_convention(s), "target": target,
                "config": node_bridge.morph_config(s)}

    def work(self, p, progress):
        check(progress, 0.0, "loading sources")
        pair = sources.load_sources(*p["specs"], p["resolution"], p["convention"])
        images, luts, config = _morph_arrays(pair, p["target"], p["config"], progress)
        check(progress, 0.9, "building the preview")
        return {"pair": pair, "arrays": (images, luts), "config": config, "target": p["target"]}

    def apply(self, context, out):
        scene = context.scene
        s = scene.matmorpher
        target = out["target"]
        obj = preview_object(s)
        old_weights = vertex_weights(obj) if obj is not None else None
        me = _grid_mesh(obj, PREVIEW_NAME, int(s.preview_subdivisions), target)
        if obj is None:
            obj = bpy.data.objects.new(PREVIEW_NAME, me)
        obj.data = me
        obj.matmorpher.role = 'PREVIEW'
        _link_to_scene(context, obj)
        _ensure_alpha_group(obj, old_weights)
        alpha_image = s.alpha_image
        if s.alpha_source == 'IMAGE' and alpha_image is None:
            alpha_image = ensure_alpha_image(s)
        # Linear mode is the no-transport baseline: the grid stays flat (offsets scaled by 0).
        warp_size = 0.0 if out["config"].mode == "linear" else PREVIEW_SIZE
        node_bridge.setup_preview_modifier(obj, scene, alpha_image, ALPHA_VERTEX_GROUP, size=warp_size)
        mat = node_bridge.build_morph_material(PREVIEW_MATERIAL, 'PREVIEW', out["arrays"], out["config"],
                                               path="grid",
                                               material_size=out["pair"][0].resolution, scene=scene,
                                               uv_scale=PREVIEW_SIZE, uv_map="UVMap")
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
        check(progress, 0.0, "loading sources")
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
            ups = ip.unified_paint_settings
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
                _ensure_alpha_group(obj, None)
                vg = obj.vertex_groups[ALPHA_VERTEX_GROUP]
            obj.vertex_groups.active_index = vg.index
            bpy.ops.object.mode_set(mode='WEIGHT_PAINT')
            ups = ts.weight_paint.unified_paint_settings
            ups.use_unified_weight = True
            ups.weight = 1.0
            ups.use_unified_strength = True
            ups.strength = 1.0
            self.report({'INFO'}, "Paint weight 1 where the surface turns into B, 0 for A")
        return {'FINISHED'}


classes = (MATMORPHER_OT_create_preview, MATMORPHER_OT_apply_to_selected, MATMORPHER_OT_paint_alpha)
