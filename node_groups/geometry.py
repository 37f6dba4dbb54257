# SPDX-License-Identifier: GPL-3.0-or-later
"""The geometry-nodes group that displaces the preview grid to f_S (paper §5.3, docs/design/product.md).

The preview grid is a plane whose mesh carries, per vertex (POINT domain):

- ``mm_rest``   (FLOAT2 or FLOAT_VECTOR): the rest position p in UV space, [0, 1]²;
- ``mm_target`` (FLOAT2 or FLOAT_VECTOR): the transport target f(p) in UV space;
- optionally a vertex group (default name ``mm_alpha``) with painted α weights.

The modifier moves every vertex by ``Size · α_S(p) · (f(p) − p)`` in the plane
(so f_S(p) = (1 − α_S)p + α_S f(p), the plane spanning ``Size`` object units
per UV unit) and along z by ``Height Scale · (h_β − Midlevel)`` with
h_β = (1 − β)·H_A(p) + β·H_B(f(p)), the morphed height at the displaced vertex, β the ratio the
morph material uses there (``morph_programs.transition_ratio``): α under the "uniform" transition,
the front of the "height" transition (τ from the ``Warp`` image's third channel at p) otherwise.
There is one group per transition (:func:`group_name`), with the same interface, so a modifier
switched from one to the other keeps its input values.
Both come from tracing ``shaders.morph_programs.grid_vertex`` with
:class:`~.node_backend.GeometryNodeOps` (the math lives once, in ``shaders/``);
this module adds only the plumbing: attributes, the α source switch, Size and the
height's scale. Rasterising the displaced grid then interpolates ``mm_rest`` to
f_S⁻¹(q): the paper's exact inverse warp.

α_S(p) comes from ``Alpha Source``: 0 = the ``Alpha`` value, 1 = the vertex group
or float attribute named ``Alpha Attribute``, 2 = the red channel of
``Alpha Image`` sampled at p (α over A's domain). The α actually used is stored
as the float point attribute ``mm_alpha_s`` (:data:`ALPHA_OUT_ATTRIBUTE`), which
the morph material reads: Eevee does not see vertex groups through the
Attribute node, Cycles does (docs/design/blender.md).
"""

from __future__ import annotations

import bpy

from ..shaders import morph_programs as programs
from . import GROUP_VERSION
from .builder import TreeBuilder, ensure_node_group
from .node_backend import GeometryNodeOps

GROUP_NAME = "MatMorpher Displace Grid"
"""The group of the "uniform" transition (the paper's blend); :func:`group_name` names each."""
REST_ATTRIBUTE = "mm_rest"
TARGET_ATTRIBUTE = "mm_target"
ALPHA_WEIGHT_ATTRIBUTE = "mm_alpha"
ALPHA_OUT_ATTRIBUTE = "mm_alpha_s"
ALPHA_SOURCES = {"VALUE": 0, "VERTEX_WEIGHTS": 1, "IMAGE": 2}
"""The ``Alpha Source`` index of each source, keyed by the scene's ``alpha_source`` items: the
property numbers its items with these, so the driver that copies the enum into the modifier
input needs no translation."""


def group_name(transition: str = "uniform") -> str:
    """The displacement group of ``transition`` (one of ``morph_programs.TRANSITIONS``).

    Parameters
    ----------
    transition : {"uniform", "height"}
        "uniform": the height blends with α (:data:`GROUP_NAME`); "height": with the
        structure-aware ratio β, τ read from the ``Warp`` input.

    Returns
    -------
    str

    Raises
    ------
    ValueError
        For an unknown transition.
    """
    if transition not in programs.TRANSITIONS:
        raise ValueError(f"transition must be one of {programs.TRANSITIONS}, not {transition!r}")
    return GROUP_NAME if transition == "uniform" else f"{GROUP_NAME} ({transition})"


def transition_of(config: programs.MorphConfig) -> str:
    """The displacement group's transition for a morph material's ``config``: "height" where the
    material's ratio is structured (full mode, "height"), else "uniform"."""
    return "height" if config.structured else "uniform"


def _build(b: TreeBuilder, transition: str) -> None:
    b.tree.is_modifier = True
    geo = b.input("Geometry", "geometry")
    alpha_value = b.input("Alpha", "float", 0.5, min=0.0, max=1.0, description="morph ratio α")
    source = b.input("Alpha Source", "int", 0, min=0, max=len(ALPHA_SOURCES) - 1,
                     description=", ".join(f"{i}: {k.lower().replace('_', ' ')}" for k, i in ALPHA_SOURCES.items()))
    alpha_attr_name = b.input("Alpha Attribute", "string", ALPHA_WEIGHT_ATTRIBUTE,
                              description="vertex group or float point attribute holding α")
    alpha_image = b.input("Alpha Image", "image", description="α map over A's UV domain (red channel)")
    height_a = b.input("Height A", "image",
                       description="A's packed roughness/metallic/height image (height in blue, ``A.rmh``)")
    height_b = b.input("Height B", "image",
                       description="B's packed roughness/metallic/height image (height in blue, ``B.rmh``)")
    height_scale = b.input("Height Scale", "float", 0.0, description="object units per height unit")
    midlevel = b.input("Midlevel", "float", 0.5)
    size = b.input("Size", "vector", (1.0, 1.0, 1.0), description="object units per UV unit (x, y)")
    warp = b.input("Warp", "image", description="the morph's offsets image (``warp``); its third channel, the "
                                                "transition times τ, is read by the \"height\" group only")
    # the program's images are the group's image inputs (set on the modifier, never baked into the group)
    ops = GeometryNodeOps(b, {"A.rmh": height_a, "B.rmh": height_b, "alpha": alpha_image, "warp": warp})

    rest = b.node("GeometryNodeInputNamedAttribute", {"Name": REST_ATTRIBUTE},
                  data_type="FLOAT_VECTOR", label="rest p").outputs["Attribute"]
    target = b.node("GeometryNodeInputNamedAttribute", {"Name": TARGET_ATTRIBUTE},
                    data_type="FLOAT_VECTOR", label="target f(p)").outputs["Attribute"]
    weight = b.node("GeometryNodeInputNamedAttribute", {"Name": alpha_attr_name},
                    data_type="FLOAT", label="α weights").outputs["Attribute"]

    # α_S(p) from the source the scene's enum drives (a switch, so changing it rebuilds nothing)
    switch = b.node("GeometryNodeIndexSwitch", data_type="FLOAT", label="α source")
    while len(switch.index_switch_items) < len(ALPHA_SOURCES):
        switch.index_switch_items.new()
    b.set_input(switch.inputs[0], source)
    by_source = {"VALUE": alpha_value, "VERTEX_WEIGHTS": weight,
                 "IMAGE": ops.separate(ops.sample("alpha", rest, True))[0]}
    for key, index in ALPHA_SOURCES.items():
        b.set_input(switch.inputs[1 + index], by_source[key])

    config = programs.MorphConfig(wrap=True, transition=transition)
    vertex = programs.grid_vertex(ops, rest, target, switch.outputs[0], config)
    dx, dy, _ = ops.separate(ops.vmul(vertex.offset, size))
    z = ops.mul(ops.sub(vertex.height, midlevel), height_scale)
    moved = b.node("GeometryNodeSetPosition", {"Geometry": geo, "Offset": ops.vec3(dx, dy, z)})
    stored = b.node("GeometryNodeStoreNamedAttribute",
                    {"Geometry": moved.outputs[0], "Name": ALPHA_OUT_ATTRIBUTE,
                     "Value": ops.clamp(switch.outputs[0], 0.0, 1.0)},
                    data_type="FLOAT", domain="POINT")
    b.output("Geometry", "geometry", stored.outputs[0])


def ensure_displace_group(transition: str = "uniform") -> bpy.types.NodeTree:
    """The geometry-nodes group of ``transition`` (reused, or rebuilt when its stamp is stale).

    Parameters
    ----------
    transition : {"uniform", "height"}
        How the height blends (:func:`group_name`).

    Returns
    -------
    bpy.types.NodeTree
    """
    return ensure_node_group(group_name(transition), "GeometryNodeTree", GROUP_VERSION,
                             lambda b: _build(b, transition))


def add_displace_modifier(obj: bpy.types.Object, name: str = "MatMorpher Displace",
                          transition: str = "uniform") -> bpy.types.Modifier:
    """The displacement modifier on ``obj`` (reused by name), using the group of ``transition``.

    A modifier that used the other transition's group is switched over and keeps its input values
    (both groups have the same interface).

    Parameters
    ----------
    obj : bpy.types.Object
    name : str
        The modifier's name.
    transition : {"uniform", "height"}
        How the height blends (:func:`group_name`).

    Returns
    -------
    bpy.types.Modifier
    """
    mod = obj.modifiers.get(name)
    if mod is None or mod.type != "NODES":
        mod = obj.modifiers.new(name, "NODES")
    mod.node_group = ensure_displace_group(transition)
    return mod
