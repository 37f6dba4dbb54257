# SPDX-License-Identifier: GPL-3.0-or-later
"""The preview grid in the scene: its object, mesh, α vertex group and α image (the Blender layer).

Shared by the operators (``create_preview``, ``compute_transport``, ``bake_sequence``) and the
properties' update callbacks; it holds no operator, and imports none of those
modules, so they all import it and not each other. The grid's geometry itself
(rest vertices, bilinear f, f(q) − q) is the engine's (``grid_geometry``,
``transport.grid_geometry.evaluate_grid``, ``morph.frame.displacement_image``).

The preview grid is a dense plane whose mesh carries, per vertex, the rest
position p (``mm_rest``) and the transport target f(p) (``mm_target``) as float
attributes, and a vertex group ``matmorpher_alpha`` for weight-painted α.
"""

from __future__ import annotations

import bpy
import numpy as np

from ..matmorpher_addon.transport.grid_geometry import evaluate_grid, identity_grid
from . import node_bridge

PREVIEW_NAME = "MatMorpher Preview"
ALPHA_IMAGE = "MatMorpher Alpha"
ALPHA_VERTEX_GROUP = "matmorpher_alpha"
"""Vertex group of the preview grid that holds painted α weights."""
WARP_IMAGE = node_bridge.image_name("warp")
"""The offsets f(p) − p the morph groups sample (``shaders`` image ``warp``)."""
PREVIEW_SIZE = 2.0
"""The preview plane spans [-1, 1]² in object units: 2 units per UV unit."""


def link_to_scene(context, obj) -> None:
    """Link ``obj`` to the scene's collection unless it is in one already."""
    if not obj.users_collection:
        context.scene.collection.objects.link(obj)


def grid_mesh(obj, name: str, r: int, target: np.ndarray):
    """(Re)build the preview mesh in place: r × r vertices, rest/target attributes, UVs.

    Parameters
    ----------
    obj : bpy.types.Object or None
        The preview object whose mesh is rebuilt (None: a mesh named ``name``, new if needed).
    name : str
        The mesh's name.
    r : int
        Vertices per side.
    target : (N, N, 2) ndarray
        The transport grid; vertex p gets the attribute f(p).

    Returns
    -------
    bpy.types.Mesh
    """
    uv = identity_grid(r).reshape(-1, 2)   # vertex l*r + k at (k/(r-1), l/(r-1))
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
    for attr_name, values in ((node_bridge.ATTR_REST, uv), (node_bridge.ATTR_TARGET, evaluate_grid(target, uv))):
        if attr_name in me.attributes:
            me.attributes.remove(me.attributes[attr_name])
        a = me.attributes.new(attr_name, 'FLOAT2', 'POINT')
        a.data.foreach_set("vector", np.asarray(values, np.float32).ravel())
    me.polygons.foreach_set("use_smooth", np.ones(len(quads), bool))
    return me


def ensure_alpha_group(obj, old_weights: np.ndarray | None) -> None:
    """Make the α vertex group on ``obj``, every vertex in it.

    Parameters
    ----------
    obj : bpy.types.Object
    old_weights : (n,) ndarray or None
        Weights to restore, one per vertex (ignored when the count differs).
    """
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
    """Weights of the α vertex group of ``obj``.

    Parameters
    ----------
    obj : bpy.types.Object or None

    Returns
    -------
    (n,) float32 ndarray or None
        One per vertex (0 where unassigned); None without an object or a group.
    """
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
    """The α image (Non-Color, packed, black = A), created when the scene has none.

    Parameters
    ----------
    s : MatMorpherSettings
        ``Scene.matmorpher``; its ``alpha_image`` is set.
    size : int, optional
        Side of a new image (default ``s.alpha_image_size``).

    Returns
    -------
    bpy.types.Image
    """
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
    """The scene's preview grid.

    Parameters
    ----------
    s : MatMorpherSettings
        ``Scene.matmorpher``.

    Returns
    -------
    bpy.types.Object or None
    """
    obj = s.preview_object
    if obj is not None and obj.matmorpher.role == 'PREVIEW' and obj.name in bpy.data.objects:
        return obj
    obj = bpy.data.objects.get(PREVIEW_NAME)
    if obj is not None and obj.matmorpher.role == 'PREVIEW':
        return obj
    return None


def warp_image_has_transition_times() -> bool:
    """Whether the offsets image holds the "height" transition's times τ (a morph material made with it).

    A new solve must then recompute them, from both sources' structure signals.

    Returns
    -------
    bool
    """
    from ..node_groups.builder import image_pixels

    img = bpy.data.images.get(WARP_IMAGE)
    return img is not None and bool(np.any(image_pixels(img)[..., 2] != 0.0))


def refresh_preview_target(context, target: np.ndarray, structures=None) -> None:
    """After a new solve: the existing preview (if any) and the offsets image follow the new grid.

    Parameters
    ----------
    context : bpy.types.Context
    target : (N, N, 2) ndarray
        The new transport grid.
    structures : (ndarray, ndarray), optional
        A's and B's structure signals (``morph.transition.structure_signal``) of the solve's
        sources, computed by the operator only when :func:`warp_image_has_transition_times`: a
        morph material made with the "height" transition reads its times τ from the offsets
        image's third channel, which is recomputed for the new grid (else it would go stale); a
        uniform material's stays 0.
    """
    s = context.scene.matmorpher
    obj = preview_object(s)
    if obj is not None and node_bridge.ATTR_REST in obj.data.attributes:
        me = obj.data
        rest = np.empty(len(me.vertices) * 2, np.float32)
        me.attributes[node_bridge.ATTR_REST].data.foreach_get("vector", rest)
        tgt = evaluate_grid(target, rest.reshape(-1, 2).astype(np.float64))
        me.attributes[node_bridge.ATTR_TARGET].data.foreach_set("vector", tgt.astype(np.float32).ravel())
        me.update()
    img = bpy.data.images.get(WARP_IMAGE)
    if img is not None:
        from ..matmorpher_addon.morph.frame import displacement_image
        from ..node_groups.builder import ensure_float_image

        w, h = img.size
        # displacement_image resamples signals of another size (they live on a capped grid) itself
        sig = structures if structures is not None and warp_image_has_transition_times() else None
        ensure_float_image(WARP_IMAGE, displacement_image(target, (h, w), sig))
