# SPDX-License-Identifier: GPL-3.0-or-later
"""Where the operators meet the node groups: packed images, the preview displacement and the morph materials.

The node groups themselves (the traced ``shaders/`` programs and the geometry-nodes
displacement) belong to ``node_groups``. This module only

- turns engine maps into packed, Non-Color float images that survive a save
  (``pack_float_image``: flipped to Blender's bottom-row-first order);
- asks ``node_groups`` for the groups and wires them into objects and materials;
- while ``node_groups`` lacks a builder, builds a plain stand-in (warp + linear
  mix, labelled "fallback") so the workflow, persistence and tests still run.

Every builder replaces its own output of the same name (no ``.001`` copies).
"""

from __future__ import annotations

import logging

import bpy
import numpy as np

log = logging.getLogger(__name__)

ATTR_REST = "mm_rest"          # node_groups.geometry.REST_ATTRIBUTE
ATTR_TARGET = "mm_target"      # node_groups.geometry.TARGET_ATTRIBUTE
ATTR_ALPHA = "mm_alpha_s"      # node_groups.geometry.ALPHA_OUT_ATTRIBUTE (α used, per vertex)
MODIFIER_NAME = "MatMorpher Displace"
FALLBACK_VERSION = 1


# ---------------------------------------------------------------------------
# images
# ---------------------------------------------------------------------------

def pack_float_image(name: str, pixels: np.ndarray, *, fake_user: bool = True):
    """A packed Non-Color float image holding ``pixels`` ((H,W) or (H,W,C), row 0 top); reused by name."""
    px = np.asarray(pixels, np.float32)
    if px.ndim == 2:
        px = px[..., None]
    h, w, c = px.shape
    rgba = np.ones((h, w, 4), np.float32)
    if c == 1:
        rgba[..., :3] = px
    else:
        rgba[..., :c] = px[..., :4]
    img = bpy.data.images.get(name)
    if img is not None and (tuple(img.size) != (w, h) or not img.is_float):
        bpy.data.images.remove(img)
        img = None
    if img is None:
        img = bpy.data.images.new(name, w, h, alpha=True, float_buffer=True)
    img.colorspace_settings.name = "Non-Color"
    img.alpha_mode = 'CHANNEL_PACKED'
    img.pixels.foreach_set(np.ascontiguousarray(rgba[::-1]).ravel())
    img.pack()
    img.use_fake_user = fake_user
    return img


def material_images(prefix: str, m) -> dict[str, object]:
    """The maps of an engine material as packed images: albedo (sRGB-encoded values), normal ((n+1)/2), rmh."""
    rmh = np.stack([m.roughness, m.metallic, m.height], axis=2)
    return {
        "albedo": pack_float_image(f"{prefix} albedo", m.albedo),
        "normal": pack_float_image(f"{prefix} normal", m.normal * 0.5 + 0.5),
        "rmh": pack_float_image(f"{prefix} roughness-metallic-height", rmh),
    }


# ---------------------------------------------------------------------------
# small node helpers (for the stand-ins only)
# ---------------------------------------------------------------------------

def _node(tree, kind, x=0, y=0, **attrs):
    n = tree.nodes.new(kind)
    n.location = (x, y)
    for k, v in attrs.items():
        setattr(n, k, v)
    return n


def _link(tree, out, inp):
    tree.links.new(out, inp)


# ---------------------------------------------------------------------------
# preview displacement (geometry nodes, from node_groups.geometry)
# ---------------------------------------------------------------------------

def setup_preview_modifier(obj, scene, alpha_image, vertex_group: str, size: float = 2.0):
    """The displacement modifier on ``obj``; α and its source driven by ``scene.matmorpher`` (no recompiles)."""
    from ..node_groups import builder, geometry

    for mod in list(obj.modifiers):  # an older or foreign modifier under our name is replaced
        if mod.name == MODIFIER_NAME and mod.type != 'NODES':
            obj.modifiers.remove(mod)
    mod = geometry.add_displace_modifier(obj, MODIFIER_NAME)
    builder.set_modifier_input(mod, "Alpha Attribute", vertex_group)
    builder.set_modifier_input(mod, "Alpha Image", alpha_image)
    builder.set_modifier_input(mod, "Size", (size, size, 1.0))
    tree = mod.node_group
    alpha_id = builder.group_input_identifier(tree, "Alpha")
    add_scene_driver(obj, f'modifiers["{mod.name}"]["{alpha_id}"]', scene, "matmorpher.alpha")
    source_id = builder.group_input_identifier(tree, "Alpha Source")
    # the scene enum's items are in the group's order (VALUE 0, VERTEX_WEIGHTS 1, IMAGE 2)
    add_scene_driver(obj, f'modifiers["{mod.name}"]["{source_id}"]', scene, "matmorpher.alpha_source")
    obj.update_tag()
    return mod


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
# morph materials
# ---------------------------------------------------------------------------

def _colleague(*names):
    """The first of ``names`` that ``node_groups`` provides, or None."""
    try:
        from .. import node_groups
    except ImportError:
        return None
    for n in names:
        f = getattr(node_groups, n, None)
        if f is not None:
            return f
    return None


def _fresh_material(name: str, role: str):
    mat = bpy.data.materials.get(name)
    if mat is None or mat.matmorpher.role != role:
        mat = bpy.data.materials.new(name)
    mat.matmorpher.role = role
    mat.matmorpher.version = FALLBACK_VERSION
    tree = mat.node_tree
    tree.nodes.clear()
    return mat, tree


def _tex(tree, image, vector, x, y):
    n = _node(tree, 'ShaderNodeTexImage', x, y, image=image, extension='REPEAT', interpolation='Linear')
    _link(tree, vector, n.inputs["Vector"])
    return n


def _mix(tree, kind, fac, a, b, x, y):
    n = _node(tree, 'ShaderNodeMix', x, y, data_type=kind, clamp_factor=True)
    i = {"FLOAT": (2, 3, 0), "VECTOR": (4, 5, 1), "RGBA": (6, 7, 2)}[kind]
    _link(tree, fac, n.inputs[0])
    _link(tree, a, n.inputs[i[0]])
    _link(tree, b, n.inputs[i[1]])
    return n.outputs[i[2]]


def _shade(tree, fac, p1, p2, images_a, images_b):
    """Fetch A at p1, B at p2, mix by fac, feed a Principled BSDF (the stand-in's 'linear' blend)."""
    out = _node(tree, 'ShaderNodeOutputMaterial', 1400, 0)
    bsdf = _node(tree, 'ShaderNodeBsdfPrincipled', 1100, 0)
    _link(tree, bsdf.outputs[0], out.inputs["Surface"])
    mixed = {}
    for k, key in enumerate(("albedo", "normal", "rmh")):
        ta = _tex(tree, images_a[key], p1, 100, 300 - 300 * k)
        tb = _tex(tree, images_b[key], p2, 100, 150 - 300 * k)
        mixed[key] = _mix(tree, 'RGBA', fac, ta.outputs["Color"], tb.outputs["Color"], 400, 200 - 300 * k)
    gamma = _node(tree, 'ShaderNodeGamma', 700, 300)
    gamma.inputs["Gamma"].default_value = 2.2  # albedo images hold sRGB-encoded values
    _link(tree, mixed["albedo"], gamma.inputs["Color"])
    _link(tree, gamma.outputs[0], bsdf.inputs["Base Color"])
    nmap = _node(tree, 'ShaderNodeNormalMap', 700, 0)
    _link(tree, mixed["normal"], nmap.inputs["Color"])
    _link(tree, nmap.outputs[0], bsdf.inputs["Normal"])
    sep = _node(tree, 'ShaderNodeSeparateColor', 700, -300)
    _link(tree, mixed["rmh"], sep.inputs[0])
    _link(tree, sep.outputs[0], bsdf.inputs["Roughness"])
    _link(tree, sep.outputs[1], bsdf.inputs["Metallic"])
    return bsdf


def build_preview_material(name: str, ctx: dict):
    """Morph material of the preview grid: p1 = rest attribute (rasterised inverse), α from the attribute.

    ``ctx`` carries everything a node-group builder may need: ``a``, ``b`` (engine
    materials), ``pre_a``, ``pre_b`` (precomputations or None), ``target`` (N,N,2),
    ``images_a``, ``images_b``, ``settings`` (MorphSettings or None), ``scene``.
    """
    builder = _colleague("build_preview_material", "build_morph_material")
    if builder is not None:
        mat = builder(name=name, inverse="raster", **ctx)
        mat.matmorpher.role = 'PREVIEW'
        return mat
    mat, tree = _fresh_material(name, 'PREVIEW')
    rest = _node(tree, 'ShaderNodeAttribute', -300, 200, attribute_type='GEOMETRY', attribute_name=ATTR_REST)
    target = _node(tree, 'ShaderNodeAttribute', -300, 0, attribute_type='GEOMETRY', attribute_name=ATTR_TARGET)
    alpha = _node(tree, 'ShaderNodeAttribute', -300, -200, attribute_type='GEOMETRY', attribute_name=ATTR_ALPHA)
    _shade(tree, alpha.outputs["Fac"], rest.outputs["Vector"], target.outputs["Vector"],
           ctx["images_a"], ctx["images_b"])
    mat["matmorpher_fallback"] = True
    return mat


def build_applied_material(name: str, ctx: dict, offsets_image, alpha_image, iterations: int = 8):
    """Morph material for any UV-mapped object: fixed-point inverse p <- q - α(p)(f(p) - p)."""
    builder = _colleague("build_applied_material")
    if builder is not None:
        mat = builder(name=name, inverse="fixed_point", offsets_image=offsets_image,
                      alpha_image=alpha_image, **ctx)
        mat.matmorpher.role = 'APPLIED'
        return mat
    scene = ctx["scene"]
    mat, tree = _fresh_material(name, 'APPLIED')
    uv = _node(tree, 'ShaderNodeUVMap', -1600, 0)
    q = uv.outputs["UV"]
    alpha_value = _node(tree, 'ShaderNodeValue', -1600, -300, label="α")
    alpha_value.name = "MatMorpher Alpha"
    add_scene_driver(mat.node_tree, f'nodes["{alpha_value.name}"].outputs[0].default_value', scene,
                     "matmorpher.alpha")
    use_image = scene.matmorpher.alpha_source == 'IMAGE' and alpha_image is not None
    p = q
    fac = alpha_value.outputs[0]
    for i in range(iterations + 1):
        x = -1400 + 140 * i
        fac = alpha_value.outputs[0]
        if use_image:
            ta = _tex(tree, alpha_image, p, x, -400)
            m = _node(tree, 'ShaderNodeMath', x, -550, operation='MULTIPLY', use_clamp=True)
            _link(tree, alpha_value.outputs[0], m.inputs[0])
            _link(tree, ta.outputs["Color"], m.inputs[1])
            fac = m.outputs[0]
        if i == iterations:
            break
        d = _tex(tree, offsets_image, p, x, 300)
        step = _node(tree, 'ShaderNodeVectorMath', x, 100, operation='MULTIPLY')
        _link(tree, d.outputs["Color"], step.inputs[0])
        _link(tree, fac, step.inputs[1])
        sub = _node(tree, 'ShaderNodeVectorMath', x, -100, operation='SUBTRACT')
        _link(tree, q, sub.inputs[0])
        _link(tree, step.outputs[0], sub.inputs[1])
        p = sub.outputs[0]
    d = _tex(tree, offsets_image, p, -100, 500)
    p2 = _node(tree, 'ShaderNodeVectorMath', -100, 300, operation='ADD')
    _link(tree, p, p2.inputs[0])
    _link(tree, d.outputs["Color"], p2.inputs[1])
    _shade(tree, fac, p, p2.outputs[0], ctx["images_a"], ctx["images_b"])
    mat["matmorpher_fallback"] = True
    return mat
