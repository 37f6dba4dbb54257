# SPDX-License-Identifier: GPL-3.0-or-later
"""Where the operators meet the node groups: packed images, the preview displacement and the morph materials.

The node groups themselves (the traced ``shaders/`` programs and the geometry-nodes
displacement) belong to ``node_groups``. This module only

- turns the arrays the programs sample (``morph.frame.pair_program_inputs``, computed by the
  engine on a worker thread) into packed Non-Color float images;
- wires the displacement group onto the preview grid and the morph group into a
  material, with α driven by ``Scene.matmorpher.alpha`` (a simple driver: no Python
  needed, animatable, and α never changes the node graph, so Eevee never recompiles).

Every builder replaces its own output of the same name (no ``.001`` copies).
"""

from __future__ import annotations

import logging

import bpy

log = logging.getLogger(__name__)

ATTR_REST = "mm_rest"          # node_groups.geometry.REST_ATTRIBUTE
ATTR_TARGET = "mm_target"      # node_groups.geometry.TARGET_ATTRIBUTE
ATTR_ALPHA = "mm_alpha_s"      # node_groups.geometry.ALPHA_OUT_ATTRIBUTE (α used, per vertex)
MODIFIER_NAME = "MatMorpher Displace"


# ---------------------------------------------------------------------------
# preview displacement (geometry nodes, from node_groups.geometry)
# ---------------------------------------------------------------------------

def setup_preview_modifier(obj, scene, alpha_image, vertex_group: str, size: float = 2.0, config=None):
    """The displacement modifier on ``obj``; α and its source driven by ``scene.matmorpher`` (no recompiles).

    ``size``: object units per UV unit of the offsets (0 keeps the grid flat: the linear baseline).
    ``config``: the morph material's :class:`~shaders.morph_programs.MorphConfig`; the modifier uses
    the displacement group of its transition (``node_groups.geometry.transition_of``), so the
    displaced heights blend with the ratio the material shades with (None: uniform). Its images
    are set by :func:`set_preview_images` once the material's images exist.
    """
    from ..node_groups import builder, geometry

    for mod in list(obj.modifiers):  # an older or foreign modifier under our name is replaced
        if mod.name == MODIFIER_NAME and mod.type != 'NODES':
            obj.modifiers.remove(mod)
    transition = "uniform" if config is None else geometry.transition_of(config)
    mod = geometry.add_displace_modifier(obj, MODIFIER_NAME, transition=transition)
    builder.set_modifier_input(mod, "Alpha Attribute", vertex_group)
    builder.set_modifier_input(mod, "Alpha Image", alpha_image)
    builder.set_modifier_input(mod, "Size", (size, size, 1.0))
    add_scene_driver(obj, builder.modifier_input_path(mod, "Alpha"), scene, "matmorpher.alpha")
    # the scene enum's items are numbered with the group's indices (node_groups.geometry.ALPHA_SOURCES)
    add_scene_driver(obj, builder.modifier_input_path(mod, "Alpha Source"), scene, "matmorpher.alpha_source")
    obj.update_tag()
    return mod


def set_preview_images(obj) -> None:
    """Point the preview's displacement modifier at the morph material's images: A's and B's packed
    roughness/metallic/height (``Height A``/``Height B``) and the offsets image (``Warp``, whose third
    channel holds the "height" transition's times τ), where :func:`build_morph_material` made them.

    Parameters
    ----------
    obj : bpy.types.Object
        The preview grid (nothing happens without its modifier).
    """
    from ..node_groups import builder

    mod = obj.modifiers.get(MODIFIER_NAME)
    if mod is None or mod.type != 'NODES' or mod.node_group is None:
        return
    for socket, key in (("Height A", "A.rmh"), ("Height B", "B.rmh"), ("Warp", "warp")):
        img = bpy.data.images.get(image_name(key))
        if img is not None:
            builder.set_modifier_input(mod, socket, img)
    obj.update_tag()


def set_alpha_image(obj, image) -> None:
    """Point the preview's displacement modifier at the α image."""
    from ..node_groups import builder

    mod = obj.modifiers.get(MODIFIER_NAME)
    if mod is not None and mod.type == 'NODES' and mod.node_group is not None:
        builder.set_modifier_input(mod, "Alpha Image", image)
        obj.update_tag()


def add_scene_driver(id_data, data_path: str, scene, scene_path: str, expression: str = "var"):
    """Drive ``id_data.<data_path>`` by ``scene.<scene_path>`` (a simple expression: no Python needed)."""
    try:
        id_data.driver_remove(data_path)
    except TypeError:
        pass
    fc = id_data.driver_add(data_path)
    drv = fc.driver
    drv.type = 'SCRIPTED'
    drv.expression = expression
    var = drv.variables.new()
    var.name = "var"
    var.type = 'SINGLE_PROP'
    var.targets[0].id_type = 'SCENE'
    var.targets[0].id = scene
    var.targets[0].data_path = scene_path
    return fc


# ---------------------------------------------------------------------------
# morph materials (node_groups.morph_group, traced from shaders/)
# ---------------------------------------------------------------------------

def morph_config(s, *, alpha_image: bool = False):
    """The shaders' static configuration from the scene settings (height factors come with the arrays)."""
    from ..shaders.morph_programs import MorphConfig

    return MorphConfig(mode=s.mode.lower(), color_space=s.color_space.lower(), wrap=True,
                       alpha_source="image" if alpha_image else "value", transition=s.transition.lower())


def image_name(key: str) -> str:
    """The Blender image holding the programs' image or table ``key`` (``"warp"``, ``"lut_A"``, ...)."""
    return f"MatMorpher {key}"


def _blender_images(images: dict, luts: dict, needed) -> dict:
    from ..node_groups.builder import ensure_float_image

    out = {}
    for k in needed:
        if k in images:
            out[k] = ensure_float_image(image_name(k), images[k])
        elif k in luts:
            t = luts[k]
            t = t if t.ndim == 2 else t[:, None]
            out[k] = ensure_float_image(image_name(k), t[None])
    return out


def _own_material(name: str, role: str):
    """The material ``name`` MatMorpher made with ``role`` (reused, emptied), or a new one."""
    mat = bpy.data.materials.get(name)
    if mat is None or mat.matmorpher.role != role:
        from ..node_groups.blender_compat import new_node_material

        mat = new_node_material(name)
    mat.matmorpher.role = role
    mat.node_tree.nodes.clear()
    return mat


def build_morph_material(name: str, role: str, arrays, config, *, path: str, material_size, scene,
                         uv_scale: float = 1.0, uv_map: str = "UVMap", alpha_image=None):
    """A material whose traced morph group (``path`` "grid" or "uv") feeds a Principled BSDF.

    On the grid path α comes from the ``mm_alpha_s`` attribute the displacement writes;
    on the UV path from the group's Alpha input, driven by ``scene.matmorpher.alpha``
    (or from the α image when ``config.alpha_source`` is "image").

    Parameters
    ----------
    name : str
        The material's name.
    role : str
        What MatMorpher made it for (``Material.matmorpher.role``).
    arrays : (dict, dict)
        The programs' images and lookup tables (``morph.frame.pair_program_inputs``).
    config : MorphConfig
        The programs' static configuration (:func:`morph_config`).
    path : {"grid", "uv"}
    material_size : (int, int)
        (W, H) of the materials' grid (the height normals' texel size).
    scene : bpy.types.Scene
        Drives the α input.
    uv_scale : float
        World units per UV unit of the surface.
    uv_map : str
        The UV map the UV path reads.
    alpha_image : bpy.types.Image, optional
        The painted α image, when ``config`` reads one.

    Returns
    -------
    bpy.types.Material
    """
    from ..node_groups import morph_group

    images, luts = arrays
    needed = tuple(config.images()) + tuple(config.luts())
    bl_images = _blender_images(images, luts, [k for k in needed if k != "alpha"])
    if "alpha" in needed:
        bl_images["alpha"] = alpha_image
    group_name = "MatMorpher Morph (preview grid)" if path == "grid" else "MatMorpher Morph (UV)"
    tree = morph_group.ensure_morph_group(group_name, bl_images, config, path=path,
                                          material_size=tuple(material_size), uv_map=uv_map)
    mat = _own_material(name, role)
    node = morph_group.add_group_node(mat, tree)
    morph_group.wire_principled(mat, node)
    node.inputs["UV Scale"].default_value = float(uv_scale)
    add_scene_driver(mat.node_tree, f'nodes["{node.name}"].inputs["Alpha"].default_value', scene,
                     "matmorpher.alpha")
    return mat
