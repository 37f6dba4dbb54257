# SPDX-License-Identifier: GPL-3.0-or-later
"""The "MatMorpher" tab of the 3D Viewport sidebar: Sources, Contours, Transport, Morph, Paint, Bake."""

from __future__ import annotations

from bpy.types import Panel

from . import sources


class MatMorpherPanel:
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "MatMorpher"


class VIEW3D_PT_matmorpher(MatMorpherPanel, Panel):
    bl_label = "MatMorpher"

    def draw(self, context):
        s = context.scene.matmorpher
        col = self.layout.column(align=True)
        col.label(text="A → B morph, structures kept sharp", icon='MATERIAL')
        if s.preview_object is not None:
            col.prop(s, "alpha", slider=True)


class VIEW3D_PT_matmorpher_sources(MatMorpherPanel, Panel):
    bl_label = "Sources"
    bl_parent_id = "VIEW3D_PT_matmorpher"

    def draw(self, context):
        s = context.scene.matmorpher
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        for side in "ab":
            box = layout.box()
            box.row().prop(s, f"source_{side}_type", expand=True)
            if getattr(s, f"source_{side}_type") == 'MATERIAL':
                box.prop(s, f"source_{side}_material")
            else:
                box.prop(s, f"source_{side}_dir")
        layout.prop(s, "normal_convention")
        layout.prop(s, "working_resolution")


class VIEW3D_PT_matmorpher_contours(MatMorpherPanel, Panel):
    bl_label = "Contours"
    bl_parent_id = "VIEW3D_PT_matmorpher"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        s = context.scene.matmorpher
        layout = self.layout
        col = layout.column(align=True)
        col.prop(s, "contour_channels")
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.prop(s, "contour_q")
        layout.prop(s, "contour_max_points")
        layout.operator("matmorpher.show_contours", icon='IPO_BEZIER')
        if s.report_contours:
            box = layout.box().column(align=True)
            for line in s.report_contours.splitlines():
                box.label(text=line, icon='ERROR' if "warning" in line else 'NONE')


class VIEW3D_PT_matmorpher_transport(MatMorpherPanel, Panel):
    bl_label = "Transport"
    bl_parent_id = "VIEW3D_PT_matmorpher"

    def draw(self, context):
        s = context.scene.matmorpher
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        col = layout.column(align=True)
        for name in ("grid_size", "lam", "stiffness", "s_exponent", "neighbours", "iterations"):
            col.prop(s, name)
        layout.prop(s, "boundary")
        layout.prop(s, "direction")
        layout.operator("matmorpher.compute_transport", icon='PLAY')
        if sources.TRANSPORT_KEY in context.scene:
            box = layout.box()
            box.use_property_split = False
            col = box.column(align=True)
            col.label(text=f"Points: {s.report_points_a} (A) + {s.report_points_b} (B)")
            col.label(text=f"Energy: {s.report_energy:.4g}   Time: {s.report_time:.1f} s")
            col.label(text=f"Direction: {s.report_direction or '-'}")
            icon = 'CHECKMARK' if s.report_folds == 0 else 'ERROR'
            col.label(text=s.report_status, icon=icon)
        else:
            layout.label(text="No transport computed yet", icon='INFO')


class VIEW3D_PT_matmorpher_morph(MatMorpherPanel, Panel):
    bl_label = "Morph"
    bl_parent_id = "VIEW3D_PT_matmorpher"

    def draw(self, context):
        s = context.scene.matmorpher
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = True  # the keyframe dot: α is animatable
        layout.prop(s, "alpha", slider=True)
        layout.use_property_decorate = False
        layout.prop(s, "alpha_source")
        if s.alpha_source == 'IMAGE':
            layout.prop(s, "alpha_image")
        layout.prop(s, "color_space")
        layout.prop(s, "mode")
        if s.mode == 'FULL':
            layout.prop(s, "transition")
        layout.prop(s, "preview_subdivisions")
        row = layout.row(align=True)
        row.operator("matmorpher.create_preview", icon='MESH_GRID')
        row.operator("matmorpher.apply_to_selected", icon='MATERIAL_DATA')


class VIEW3D_PT_matmorpher_paint(MatMorpherPanel, Panel):
    bl_label = "Paint α"
    bl_parent_id = "VIEW3D_PT_matmorpher"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        s = context.scene.matmorpher
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.prop(s, "alpha_image_size")
        row = layout.row(align=True)
        row.operator("matmorpher.paint_alpha", text="Paint Image", icon='TPAINT_HLT').target = 'IMAGE'
        row.operator("matmorpher.paint_alpha", text="Paint Weights", icon='WPAINT_HLT').target = 'VERTEX_WEIGHTS'
        if context.mode in {'PAINT_TEXTURE', 'PAINT_WEIGHT'}:
            layout.operator("object.mode_set", text="Done Painting", icon='CHECKMARK').mode = 'OBJECT'


class VIEW3D_PT_matmorpher_bake(MatMorpherPanel, Panel):
    bl_label = "Bake"
    bl_parent_id = "VIEW3D_PT_matmorpher"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        s = context.scene.matmorpher
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.prop(s, "bake_frames")
        layout.prop(s, "bake_resolution")
        layout.prop(s, "bake_format")
        layout.prop(s, "bake_filter")
        layout.prop(s, "bake_directory")
        op = layout.operator("matmorpher.bake_sequence", icon='RENDER_STILL')
        op.directory = s.bake_directory
        op.frames = s.bake_frames
        op.resolution = s.bake_resolution
        op.format = s.bake_format


classes = (
    VIEW3D_PT_matmorpher,
    VIEW3D_PT_matmorpher_sources,
    VIEW3D_PT_matmorpher_contours,
    VIEW3D_PT_matmorpher_transport,
    VIEW3D_PT_matmorpher_morph,
    VIEW3D_PT_matmorpher_paint,
    VIEW3D_PT_matmorpher_bake,
)
