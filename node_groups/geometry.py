# SPDX-License-Identifier: GPL-3.0-or-later
"""The geometry-nodes group that displaces the preview grid to f_S (paper §5.3, docs/design/product.md).

The preview grid is a plane whose mesh carries, per vertex (POINT domain):

- ``mm_rest``   (FLOAT2 or FLOAT_VECTOR): the rest position p in UV space, [0, 1]²;
- ``mm_target`` (FLOAT2 or FLOAT_VECTOR): the transport target f(p) in UV space;
- optionally a vertex group (default name ``mm_alpha``) with painted α weights.

The modifier moves every vertex by ``Size · α_S(p) · (f(p) − p)`` in the plane
(so f_S(p) = (1 − α_S)p + α_S f(p), the plane spanning ``Size`` object units
per UV unit) and along z by ``Height Scale · (h_α − Midlevel)`` with
h_α = (1 − α)·H_A(p) + α·H_B(f(p)), the morphed height at the displaced vertex.
Rasterising the displaced grid then interpolates ``mm_rest`` to f_S⁻¹(q): the
paper's exact inverse warp.

α_S(p) comes from ``Alpha Source``: 0 = the ``Alpha`` value, 1 = the vertex group
or float attribute named ``Alpha Attribute``, 2 = the red channel of
``Alpha Image`` sampled at p (α over A's domain). The α actually used is stored
as the float point attribute ``mm_alpha_s`` (:data:`ALPHA_OUT_ATTRIBUTE`), which
the morph material reads: Eevee does not see vertex groups through the
Attribute node, Cycles does (docs/design/blender.md).
"""

from __future__ import annotations

import bpy

from . import GROUP_VERSION
from .builder import TreeBuilder, ensure_node_group

GROUP_NAME = "MatMorpher Displace Grid"
REST_ATTRIBUTE = "mm_rest"
TARGET_ATTRIBUTE = "mm_target"
ALPHA_WEIGHT_ATTRIBUTE = "mm_alpha"
ALPHA_OUT_ATTRIBUTE = "mm_alpha_s"
ALPHA_SOURCES = {"VALUE": 0, "WEIGHTS": 1, "IMAGE": 2}


def _build(b: TreeBuilder) -> None:
    b.tree.is_modifier = True
    geo = b.input("Geometry", "geometry")
    alpha_value = b.input("Alpha", "float", 0.5, min=0.0, max=1.0, description="morph ratio α")
    source = b.input("Alpha Source", "int", 0, min=0, max=2,
                     description="0: the Alpha value, 1: vertex weights / float attribute, 2: image")
    alpha_attr_name = b.input("Alpha Attribute", "string", ALPHA_WEIGHT_ATTRIBUTE,
                              description="vertex group or float point attribute holding α")
    alpha_image = b.input("Alpha Image", "image", description="α map over A's UV domain (red channel)")
    height_a = b.input("Height A", "image", description="height map of A (red channel)")
    height_b = b.input("Height B", "image", description="height map of B (red channel)")
    height_scale = b.input("Height Scale", "float", 0.0, description="object units per height unit")
    midlevel = b.input("Midlevel", "float", 0.5)
    size = b.input("Size", "vector", (1.0, 1.0, 1.0), description="object units per UV unit (x, y)")

    rest = b.node("GeometryNodeInputNamedAttribute", {"Name": REST_ATTRIBUTE},
                  data_type="FLOAT_VECTOR", label="rest p").outputs["Attribute"]
    target = b.node("GeometryNodeInputNamedAttribute", {"Name": TARGET_ATTRIBUTE},
                    data_type="FLOAT_VECTOR", label="target f(p)").outputs["Attribute"]
    weight = b.node("GeometryNodeInputNamedAttribute", {"Name": alpha_attr_name},
                    data_type="FLOAT", label="α weights").outputs["Attribute"]

    def red(image, uv):
        tex = b.node("GeometryNodeImageTexture", {"Image": image, "Vector": uv},
                     interpolation="Linear", extension="REPEAT")
        return b.node("ShaderNodeSeparateXYZ", {0: tex.outputs["Color"]}).outputs[0]

    alpha_img = red(alpha_image, rest)
    switch = b.node("GeometryNodeIndexSwitch", data_type="FLOAT", label="α source")
    switch.index_switch_items.new()
    b.set_input(switch.inputs[0], source)
    b.set_input(switch.inputs[1], alpha_value)
    b.set_input(switch.inputs[2], weight)
    b.set_input(switch.inputs[3], alpha_img)
    alpha = b.node("ShaderNodeMath", {0: switch.outputs[0], 1: 0.0}, operation="ADD",
                   use_clamp=True, label="α_S(p)").outputs[0]

    disp = b.node("ShaderNodeVectorMath", {0: target, 1: rest}, operation="SUBTRACT").outputs[0]
    disp = b.node("ShaderNodeVectorMath", {0: disp, 3: alpha}, operation="SCALE").outputs[0]
    disp = b.node("ShaderNodeVectorMath", {0: disp, 1: size}, operation="MULTIPLY").outputs[0]
    dxy = b.node("ShaderNodeSeparateXYZ", {0: disp})

    h_a = red(height_a, rest)
    h_b = red(height_b, target)
    h = b.node("ShaderNodeMix", {0: alpha, 2: h_a, 3: h_b}, data_type="FLOAT",
               clamp_factor=False, label="h_α").outputs[0]
    z = b.node("ShaderNodeMath", {0: h, 1: midlevel}, operation="SUBTRACT").outputs[0]
    z = b.node("ShaderNodeMath", {0: z, 1: height_scale}, operation="MULTIPLY").outputs[0]
    offset = b.node("ShaderNodeCombineXYZ", {0: dxy.outputs[0], 1: dxy.outputs[1], 2: z}).outputs[0]

    moved = b.node("GeometryNodeSetPosition", {"Geometry": geo, "Offset": offset})
    stored = b.node("GeometryNodeStoreNamedAttribute",
                    {"Geometry": moved.outputs[0], "Name": ALPHA_OUT_ATTRIBUTE, "Value": alpha},
                    data_type="FLOAT", domain="POINT")
    b.output("Geometry", "geometry", stored.outputs[0])


def ensure_displace_group() -> bpy.types.NodeTree:
    """The geometry-nodes group (reused, or rebuilt when its stamp is stale)."""
    return ensure_node_group(GROUP_NAME, "GeometryNodeTree", GROUP_VERSION, _build)


def add_displace_modifier(obj: bpy.types.Object, name: str = "MatMorpher Displace") -> bpy.types.Modifier:
    """The displacement modifier on ``obj`` (reused by name), using the current group."""
    mod = obj.modifiers.get(name)
    if mod is None or mod.type != "NODES":
        mod = obj.modifiers.new(name, "NODES")
    mod.node_group = ensure_displace_group()
    return mod
