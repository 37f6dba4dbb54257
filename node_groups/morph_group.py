# SPDX-License-Identifier: GPL-3.0-or-later
"""The morph material's shader node group, traced from the ``shaders`` programs (paper §5).

:func:`ensure_morph_group` runs :func:`shaders.morph_programs.morph_grid` (the
preview grid: p1 = the rasterised ``mm_rest`` attribute, the paper's exact
inverse) or :func:`shaders.morph_programs.morph_uv` (any UV-mapped object: the
fixed-point inverse on the UV map) with a :class:`~.node_backend.NodeOps`, so the
group computes exactly what the NumPy bake computes.

Group interface (names are the contract with the operators):

inputs
    ``Alpha`` (float): α when the configuration's α source is "value" (the grid
    path can read it from the ``mm_alpha_s`` attribute instead, see
    ``alpha_from_attribute``); ``UV Scale`` (float): world units per UV unit along
    u on the surface, scales the coarse-normal Bump distance.
outputs
    ``Base Color`` (colour, scene-linear, for the Principled BSDF), ``Albedo``
    (the sRGB-encoded values the engine bakes), ``Roughness``, ``Metallic``,
    ``Height``, ``Normal`` (world-space, for the BSDF's Normal input),
    ``Normal Color`` (tangent-space normal encoded as a normal-map colour,
    0.5·n + 0.5, for baking).

α never changes the graph (it is a socket value or an attribute), so dragging it
never recompiles Eevee (docs/design/product.md, the Blender layer). The configuration (mode, colour space, path,
iterations, height factors) is part of the stamp: changing it rebuilds the group
in place.

Accuracy (tests/blender/test_parity.py, paving_stones_130 → metal_plates_006 at
128 px, smooth non-identity grid, Cycles emission bakes): against the NumPy backend
on the same program, maps ≤ 1.5/255 mean error and normals ≤ 0.6° mean at α = 0,
0.5, 1 and with an α map. The UV path's fixed-point inverse (16 iterations)
against the exact rasterised inverse at α = 1: maps ≤ 1.3/255, normals ≤ 0.4°.
The grid path, rendered on the displaced preview grid, against the rasterised
NumPy inverse at α = 0.7: ≤ 1.0/255. The coarse normal is a Bump node here and a
Sobel filter in NumPy (shaders/ops.py): they agree closely for the height factors
real materials get (≈ 10–20 at 128 px) and drift apart (4–7° mean) for steep
coarse normals (factor ≈ 1).

Size and cost: the full morph is ~170 nodes on the grid path and ~220 on the UV
path (16 fixed-point iterations), 10 distinct images (≤ 16 for Eevee), 2 geometry
attributes on the grid path (``mm_rest``, ``mm_alpha_s``) plus the UV map. The
node backend precomposes T with both inverse CDFs (``NodeOps.fuse_luts``), one
lookup instead of two (tests/benchmarks/bench_eevee.py prints the render cost
against a linear mix).
"""

from __future__ import annotations

from collections.abc import Mapping

import bpy

from ..shaders import morph_programs as programs
from . import GROUP_VERSION
from .builder import TreeBuilder, ensure_node_group
from .geometry import ALPHA_OUT_ATTRIBUTE, REST_ATTRIBUTE
from .node_backend import NodeOps

PATHS = ("grid", "uv")


def group_version(config: programs.MorphConfig, path: str, material_size, uv_map: str,
                  alpha_from_attribute: bool) -> str:
    return (f"{GROUP_VERSION}|{path}|{config!r}|{tuple(material_size)}|uv={uv_map}"
            f"|alpha_attr={alpha_from_attribute}")


def ensure_morph_group(name: str, images: Mapping[str, bpy.types.Image], config: programs.MorphConfig,
                       *, path: str = "grid", material_size: tuple[int, int], uv_map: str = "",
                       alpha_from_attribute: bool | None = None) -> bpy.types.NodeTree:
    """The morph shader group ``name`` for ``config`` (reused, rebuilt or created).

    Parameters
    ----------
    name : str
    images : mapping
        The op protocol's image and table names (``config.images()`` and ``config.luts()``)
        -> Blender images (:func:`~.builder.ensure_float_image`).
    config : MorphConfig
        The programs' static configuration.
    path : {"grid", "uv"}
        The preview grid's exact inverse, or the UV path's fixed-point inverse.
    material_size : (int, int)
        (W_m, H_m) of the ``A.*`` / ``B.*`` images.
    uv_map : str
        The UV map the UV path reads ("" the active one).
    alpha_from_attribute : bool, optional
        Read α from the ``mm_alpha_s`` attribute the geometry-nodes group writes, so shading
        uses exactly the α that displaced the grid (default: True on the grid path).

    Returns
    -------
    bpy.types.NodeTree
    """
    if path not in PATHS:
        raise ValueError(f"path must be one of {PATHS}, not {path!r}")
    if alpha_from_attribute is None:
        alpha_from_attribute = path == "grid"
    needed = set(config.images()) | set(config.luts())
    missing = sorted(needed - set(images))
    if missing:
        raise KeyError(f"morph group {name!r} needs images {', '.join(missing)}")
    stats: dict[str, int] = {}

    def build(b: TreeBuilder) -> None:
        ops = NodeOps(b, images, material_size=material_size, uv_map=uv_map)
        alpha_in = b.input("Alpha", "float", 0.5, min=0.0, max=1.0, description="morph ratio α")
        ops.uv_scale = b.input("UV Scale", "float", 1.0, min=0.0,
                               description="world units per UV unit along u (coarse-normal strength)")
        alpha = ops.attribute(ALPHA_OUT_ATTRIBUTE, "fac") if alpha_from_attribute else alpha_in
        if path == "grid" and config.mode != "linear":
            out = programs.morph_grid(ops, ops.attribute(REST_ATTRIBUTE, "vector"), alpha, config)
        elif path == "grid":
            out = programs.morph_grid(ops, ops.uv(), alpha, config)
        else:
            out = programs.morph_uv(ops, ops.uv(), alpha, config)
        b.output("Base Color", "color", programs.srgb_to_linear(ops, out.albedo))
        b.output("Albedo", "color", out.albedo)
        b.output("Roughness", "float", out.roughness)
        b.output("Metallic", "float", out.metallic)
        b.output("Height", "float", out.height)
        color = ops.vadd(ops.scale(out.normal, 0.5), ops.vec3(0.5, 0.5, 0.5))
        nmap = b.node("ShaderNodeNormalMap", {"Strength": 1.0, "Color": color}, space="TANGENT")
        nmap.uv_map = uv_map
        b.output("Normal", "vector", nmap.outputs[0])
        b.output("Normal Color", "color", color)
        stats["nodes"] = len(b.tree.nodes)

    tree = ensure_node_group(name, "ShaderNodeTree",
                             group_version(config, path, material_size, uv_map, alpha_from_attribute), build)
    assign_images(tree, images)
    return tree


def assign_images(tree: bpy.types.NodeTree, images: Mapping[str, bpy.types.Image]) -> None:
    """Point every Image Texture node (labelled with its op-protocol name) at ``images``.

    Images replaced under the same name (another size) are new datablocks; this keeps
    a reused group pointing at the current ones without rebuilding it.
    """
    from .node_backend import fused_table_images

    texs = [n for n in tree.nodes if n.bl_idname == "ShaderNodeTexImage"]
    images = {**images, **fused_table_images(images, {n.label for n in texs})}
    for node in texs:
        if node.label in images and node.image != images[node.label]:
            node.image = images[node.label]


def count_nodes(tree: bpy.types.NodeTree) -> dict[str, int]:
    """Node count per type and the number of distinct images sampled (Eevee ≤ 16)."""
    counts: dict[str, int] = {}
    imgs = set()
    for n in tree.nodes:
        counts[n.bl_idname] = counts.get(n.bl_idname, 0) + 1
        if n.bl_idname == "ShaderNodeTexImage" and n.image is not None:
            imgs.add(n.image.name)
    counts["total"] = len(tree.nodes)
    counts["images"] = len(imgs)
    return counts


def add_group_node(material: bpy.types.Material, tree: bpy.types.NodeTree,
                   name: str = "MatMorpher Morph") -> bpy.types.Node:
    """The group node of ``tree`` in ``material`` (reused by node name)."""
    nodes = material.node_tree.nodes
    node = nodes.get(name)
    if node is None or node.bl_idname != "ShaderNodeGroup":
        node = nodes.new("ShaderNodeGroup")
        node.name = name
    node.node_tree = tree
    return node


def wire_principled(material: bpy.types.Material, group_node: bpy.types.Node) -> bpy.types.Node:
    """Feed the group's outputs into the material's Principled BSDF (created if absent)."""
    nt = material.node_tree
    bsdf = next((n for n in nt.nodes if n.bl_idname == "ShaderNodeBsdfPrincipled"), None)
    if bsdf is None:
        bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    out = next((n for n in nt.nodes if n.bl_idname == "ShaderNodeOutputMaterial"), None)
    if out is None:
        out = nt.nodes.new("ShaderNodeOutputMaterial")
    links = nt.links
    links.new(group_node.outputs["Base Color"], bsdf.inputs["Base Color"])
    links.new(group_node.outputs["Roughness"], bsdf.inputs["Roughness"])
    links.new(group_node.outputs["Metallic"], bsdf.inputs["Metallic"])
    links.new(group_node.outputs["Normal"], bsdf.inputs["Normal"])
    links.new(bsdf.outputs[0], out.inputs["Surface"])
    group_node.location = (bsdf.location[0] - 300, bsdf.location[1])
    return bsdf
