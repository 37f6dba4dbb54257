# SPDX-License-Identifier: GPL-3.0-or-later
"""All MatMorpher state kept in the .blend: ``Scene.matmorpher``, ``Material.matmorpher``, ``Object.matmorpher``.

The scene group holds what the artist sets in the sidebar (sources, contour
channels θ, transport settings, α, baking) and the report of the last solve.
The material and object groups only tag what MatMorpher created, so that a
rerun finds and replaces its own outputs instead of piling up ``.001`` copies,
and so that source materials are never mistaken for outputs.
"""

from __future__ import annotations

import bpy
from bpy.props import (
    BoolProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)
from bpy.types import PropertyGroup

from ..node_groups.geometry import ALPHA_SOURCES
from . import node_bridge
from .preview_grid import ALPHA_VERTEX_GROUP, preview_object

CONTOUR_CHANNEL_ITEMS = (
    ("AUTO", "Auto", "Choose the maps whose contours carry the material's structure (the report says which)"),
    ("ALBEDO", "Albedo", "Contours of the albedo's luminance"),
    ("ROUGHNESS", "Roughness", "Contours of the roughness map"),
    ("METALLIC", "Metallic", "Contours of the metallic map"),
    ("NORMAL", "Normal", "Contours of the normal map's z component"),
    ("HEIGHT", "Height", "Contours of the height map (the authors' default)"),
)

def _is_source_candidate(_self, material) -> bool:
    """Materials MatMorpher created are not offered as sources."""
    return material.matmorpher.role == 'NONE'


def _source_updater(side: str, kind: str):
    def update(self, _context):
        # Setting a material or a folder from Python or the UI also picks it as the
        # source kind, so the scripting contract needs no extra line.
        value = getattr(self, f"source_{side}_{'material' if kind == 'MATERIAL' else 'dir'}")
        if value:
            setattr(self, f"source_{side}_type", kind)
    return update


def _tag_scene(self, _context):
    # Drivers that read Scene.matmorpher (the preview's α and α source) re-evaluate only
    # when the scene is tagged; an RNA update of an add-on property does not tag it.
    self.id_data.update_tag()


def _alpha_image_changed(self, context):
    obj = preview_object(self)
    if obj is not None:
        node_bridge.set_alpha_image(obj, self.alpha_image)
    self.id_data.update_tag()


def _source_type_items(side: str):
    return (
        ('MATERIAL', "Material", f"Material {side.upper()} is a Blender material read through its Principled BSDF"),
        ('FOLDER', "Folder", f"Material {side.upper()} is a folder of texture files (albedo, normal, roughness, ...)"),
    )


class MATMORPHER_PG_scene(PropertyGroup):
    """MatMorpher settings of one scene (sidebar tab "MatMorpher")."""

    # --- Sources -------------------------------------------------------------
    source_a_type: EnumProperty(name="Source A", items=_source_type_items("a"), default='MATERIAL')
    source_a_material: PointerProperty(
        name="Material A", type=bpy.types.Material, poll=_is_source_candidate,
        update=_source_updater("a", 'MATERIAL'),
        description="Blender material to morph from (its Principled BSDF's image textures are read, never changed)")
    source_a_dir: StringProperty(
        name="Folder A", subtype='DIR_PATH', update=_source_updater("a", 'FOLDER'),
        description="Folder with the texture files of material A (albedo, normal, roughness, metallic, height)")
    source_b_type: EnumProperty(name="Source B", items=_source_type_items("b"), default='MATERIAL')
    source_b_material: PointerProperty(
        name="Material B", type=bpy.types.Material, poll=_is_source_candidate,
        update=_source_updater("b", 'MATERIAL'),
        description="Blender material to morph into (its Principled BSDF's image textures are read, never changed)")
    source_b_dir: StringProperty(
        name="Folder B", subtype='DIR_PATH', update=_source_updater("b", 'FOLDER'),
        description="Folder with the texture files of material B (albedo, normal, roughness, metallic, height)")
    normal_convention: EnumProperty(
        name="Normal Maps", default='AUTO',
        items=(('AUTO', "Auto", "Detect OpenGL or DirectX normal files by comparing them with the height map"),
               ('OPENGL', "OpenGL (+Y)", "Normal files use Blender's OpenGL convention"),
               ('DIRECTX', "DirectX (-Y)", "Normal files use the DirectX convention (green flipped)")),
        description="Convention of the normal map files in source folders (Blender materials are always OpenGL)")
    working_resolution: IntProperty(
        name="Working Resolution", default=1024, min=16, soft_max=4096, subtype='PIXEL',
        description="Longer side of the texel grid both sources are resampled to for the solve and the preview")

    # --- Contours (θ) ----------------------------------------------------------
    contour_channels: EnumProperty(
        name="Channels", items=CONTOUR_CHANNEL_ITEMS, options={'ENUM_FLAG'}, default={'AUTO'},
        description="Maps whose structures (contours) the transport aligns; Auto chooses them")
    contour_q: FloatProperty(
        name="Q", default=2.0, min=0.1, soft_max=10.0,
        description="Noise parameter of the smooth contour detector (higher: fewer, stronger contours)")
    contour_max_points: IntProperty(
        name="Max Points", default=0, min=0,
        description="Cap on contour points per material (0: no cap)")

    # --- Transport -------------------------------------------------------------
    grid_size: IntProperty(name="Grid Size N", default=128, min=2, soft_max=256,
                           description="The transport grid has N x N vertices")
    lam: FloatProperty(name="λ Regularity", default=200.0, min=0.001, soft_min=1.0, soft_max=5000.0,
                       description="Weight of the Laplacian smoothness term (higher: smoother, stiffer warp)")
    stiffness: FloatProperty(name="Stiffness β", default=1000.0, min=0.001, soft_max=100000.0,
                             description="Resistance to squashing and shearing the texture (higher: closer "
                                         "to rigid, less aligned). Every frame stays fold-free either way")
    s_exponent: FloatProperty(name="s (L^s Norm)", default=0.1, min=0.01, max=2.0,
                              description="Exponent of the robust L^s reweighting of the fit (2: least squares)")
    neighbours: IntProperty(name="k Neighbours", default=10, min=1, soft_max=64,
                            description="Nearest contour points of B matched to each point of A")
    iterations: IntProperty(name="T Iterations", default=10, min=1, soft_max=50,
                            description="Outer iterations (matching recomputed after each solve)")
    boundary: EnumProperty(
        name="Boundary", default='PERIODIC',
        items=(('PERIODIC', "Periodic", "Laplacian wraps around, edges slide (tileable materials)"),
               ('FIXED', "Fixed", "Border vertices stay where they are"),
               ('TILEABLE', "Tileable", "Periodic, and opposite edges are coupled so the warp tiles")))
    direction: EnumProperty(
        name="Direction", default='A2B',
        items=(('A2B', "A → B", "Warp A's contours onto B's"),
               ('B2A', "B → A", "Warp B's contours onto A's, then invert the roles"),
               ('AUTO', "Auto", "Solve both and keep the better morph (alignment and distortion)")))

    # --- Report of the last solve (read-only in the UI) ------------------------
    has_transport: BoolProperty(name="Has Transport", default=False)
    report_points_a: IntProperty(name="Points A", default=0)
    report_points_b: IntProperty(name="Points B", default=0)
    report_energy: FloatProperty(name="Energy", default=0.0)
    report_time: FloatProperty(name="Time", default=0.0, unit='TIME_ABSOLUTE')
    report_min_jacobian: FloatProperty(name="Min Jacobian", default=1.0)
    report_folds: IntProperty(name="Fold-overs", default=0)
    report_direction: StringProperty(name="Direction Used", default="")
    report_status: StringProperty(name="Status", default="Not computed")
    report_contours: StringProperty(
        name="Contours Found", default="",
        description="What the last contour detection found: channels used, curves and points per channel and "
                    "scale (one line each)")

    # --- Morph -------------------------------------------------------------------
    alpha: FloatProperty(
        name="α", default=0.0, min=0.0, max=1.0, subtype='FACTOR', options={'ANIMATABLE'}, update=_tag_scene,
        description="Morph ratio: 0 shows material A, 1 material B (keyframe it to animate the morph)")
    alpha_source: EnumProperty(
        name="α Source", default='VALUE', update=_tag_scene,
        # Item numbers = the displacement group's "Alpha Source" index (a driver passes the number on).
        items=(('VALUE', "Value", "One α for the whole surface (the slider)", ALPHA_SOURCES['VALUE']),
               ('VERTEX_WEIGHTS', "Vertex Weights",
                f"α weight-painted on the preview grid's '{ALPHA_VERTEX_GROUP}' vertex group",
                ALPHA_SOURCES['VERTEX_WEIGHTS']),
               ('IMAGE', "Painted Image", "α painted in an image over A's texture space (white: B)",
                ALPHA_SOURCES['IMAGE'])),
        description="Where the per-texel morph ratio comes from")
    alpha_image: PointerProperty(
        name="α Image", type=bpy.types.Image, update=_alpha_image_changed,
        description="Greyscale image with the painted α (white: fully B), in A's texture space")
    alpha_image_size: IntProperty(name="α Image Size", default=1024, min=8, soft_max=4096, subtype='PIXEL',
                                  description="Size of the α image Paint creates when there is none")
    color_space: EnumProperty(
        name="Colour Space", default='YCBCR',
        items=(('YCBCR', "YCbCr", "Histogram-blend the luma, mix the chroma linearly: no invented colours "
                                  "(the default)"),
               ('RGB', "RGB", "Histogram-blend the three albedo channels each on its own (more colour "
                              "contrast, but can invent hues, e.g. yellow on white road markings)")),
        description="Where the histogram-aware albedo blend runs (Full mode)")
    mode: EnumProperty(
        name="Mode", default='FULL',
        items=(('FULL', "Full", "Transport, histogram-aware colours and reoriented normals (MatMorpher)"),
               ('WARP', "Warp", "Transport only, maps mixed linearly"),
               ('LINEAR', "Linear", "Plain per-texel mix, no transport (the usual mix, for comparison)")),
        description="How A and B are blended (press Create Preview again to update the preview)")
    transition: EnumProperty(
        name="Transition", default='HEIGHT',
        items=(('HEIGHT', "Height", "Each texel changes from A to B at its own time: B's raised structures emerge "
                                    "out of A's low ones, a front instead of a double image (the default)"),
               ('UNIFORM', "Uniform", "The paper's blend: the same ratio α at every texel (where the transport "
                                      "found no counterpart, both materials show at once)")),
        description="How Full mode changes A into B over the surface (press Create Preview again to update "
                    "the preview)")
    preview_subdivisions: IntProperty(
        name="Preview Density", default=256, min=2, soft_max=1024,
        description="Vertices per side of the preview grid (denser: more exact inverse warp)")

    # --- Bake --------------------------------------------------------------------
    bake_frames: IntProperty(name="Frames", default=5, min=1, soft_max=100,
                             description="Number of α steps from 0 to 1 (1: bake the current α only)")
    bake_resolution: IntProperty(name="Resolution", default=1024, min=8, soft_max=8192, subtype='PIXEL',
                                 description="Longer side of the baked maps")
    bake_filter: EnumProperty(
        name="Filter", default='BICUBIC_SHARP',
        items=(('BICUBIC_SHARP', "Sharp Bicubic", "4×4 cubic (Keys a = −1), clamped to the range of the texels "
                                                  "it reads (2-texel lines may keep their true peak): in-between "
                                                  "frames as crisp as the endpoints, no halos (the default)"),
               ('BICUBIC', "Bicubic", "4×4 cubic (Keys a = −0.75), clamped the same way: a little softer"),
               ('CATMULL_ROM', "Catmull-Rom", "4×4 cubic (a = −0.5): softer than Bicubic"),
               ('LANCZOS3', "Lanczos-3", "6×6 windowed sinc: the sharpest, about 2× the time of Bicubic"),
               ('BILINEAR', "Bilinear", "2×2, what the live material's Image Texture nodes do (Linear); "
                                        "softer in-between frames")),
        description="How the baked maps fetch A and B between texels (the live material always uses Linear)")
    bake_format: EnumProperty(
        name="Format", default='PNG8',
        items=(('PNG8', "PNG 8-bit", ""), ('PNG16', "PNG 16-bit", ""), ('EXR', "OpenEXR (float)", "")))
    bake_directory: StringProperty(name="Folder", subtype='DIR_PATH', default="//matmorpher_bake/",
                                   description="Folder the maps are written to (created if missing)")

    # --- Outputs MatMorpher owns (found again on rerun) ----------------------
    preview_object: PointerProperty(name="Preview Grid", type=bpy.types.Object)
    contours_object: PointerProperty(name="Contours", type=bpy.types.Object)
    morph_material: PointerProperty(name="Morph Material", type=bpy.types.Material)


class MATMORPHER_PG_material(PropertyGroup):
    """Marks materials MatMorpher generated (they are replaced on rerun, never read as sources)."""

    role: EnumProperty(
        name="Role", default='NONE',
        items=(('NONE', "None", "Not made by MatMorpher"),
               ('PREVIEW', "Preview", "Morph material of the preview grid (rasterised inverse warp)"),
               ('APPLIED', "Applied", "Morph material for UV-mapped objects (fixed-point inverse warp)")))


class MATMORPHER_PG_object(PropertyGroup):
    """Marks objects MatMorpher generated."""

    role: EnumProperty(
        name="Role", default='NONE',
        items=(('NONE', "None", ""), ('PREVIEW', "Preview Grid", ""), ('CONTOURS', "Contours", "")))


classes = (MATMORPHER_PG_scene, MATMORPHER_PG_material, MATMORPHER_PG_object)


def register_properties():
    bpy.types.Scene.matmorpher = PointerProperty(type=MATMORPHER_PG_scene)
    bpy.types.Material.matmorpher = PointerProperty(type=MATMORPHER_PG_material)
    bpy.types.Object.matmorpher = PointerProperty(type=MATMORPHER_PG_object)


def unregister_properties():
    del bpy.types.Object.matmorpher
    del bpy.types.Material.matmorpher
    del bpy.types.Scene.matmorpher
