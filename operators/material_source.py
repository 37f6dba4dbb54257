# SPDX-License-Identifier: GPL-3.0-or-later
"""Read a Blender material into an engine :class:`Material` by following its Principled BSDF links.

Conventions (docs/design/formulas.md, materials): Base Color, Roughness, Metallic, Normal (through a Normal Map node) and
height (through a Displacement node on the output, or a Bump node on the
Normal input) are traced back to Image Texture nodes, passing through Reroute
and Separate Color nodes. Pixels are read with ``image.pixels.foreach_get``;
nothing in the material or its images is changed.

Conversions done here, once:

- Blender stores pixels bottom row first; the engine's row 0 is the top, so rows
  are flipped.
- Byte images give their stored (encoded) values; float images in a colour-managed
  space give scene-linear values. Albedo stays sRGB-encoded in the engine, so a
  linear albedo is encoded; the other maps are data and are read as stored.
- Normal maps are tangent-space OpenGL (Blender's own convention).
- Unlinked inputs become constant maps from the socket's value; a material with
  no map at all, or without a Principled BSDF, is a :class:`MatMorpherError`.
"""

from __future__ import annotations

import logging

import numpy as np

from ..matmorpher_addon.io.materials import resample_image
from ..matmorpher_addon.io import normal_maps
from ..matmorpher_addon.errors import MatMorpherError
from ..matmorpher_addon.material import Material, MaterialInfo

log = logging.getLogger(__name__)

_SEPARATE_CHANNEL = {"Red": 0, "R": 0, "Green": 1, "G": 1, "Blue": 2, "B": 2}


# ---------------------------------------------------------------------------
# graph walking
# ---------------------------------------------------------------------------

def _linked_from(socket):
    """The output socket feeding ``socket`` through Reroutes, or None."""
    seen = 0
    while socket.is_linked and seen < 64:
        link = socket.links[0]
        if not link.is_valid or link.is_muted:
            return None
        out = link.from_socket
        node = out.node
        if node.type == 'REROUTE':
            socket = node.inputs[0]
            seen += 1
            continue
        return out
    return None


def _trace_image(socket):
    """(image node, channel or None) feeding ``socket``; channel set through a Separate Color node.

    Returns None if the socket is unlinked; raises if it is linked to something
    MatMorpher cannot read (a procedural texture, a colour ramp, ...).
    """
    out = _linked_from(socket)
    if out is None:
        return None
    node = out.node
    channel = None
    if node.type in {'SEPARATE_COLOR', 'SEPRGB', 'SEPARATE_RGB'}:
        channel = _SEPARATE_CHANNEL.get(out.name)
        if channel is None:
            raise MatMorpherError(
                f"node '{node.name}' splits colours in a mode MatMorpher cannot read; use RGB mode")
        out = _linked_from(node.inputs[0])
        if out is None:
            return None
        node = out.node
    if node.type != 'TEX_IMAGE':
        raise MatMorpherError(
            f"input '{socket.name}' of node '{socket.node.name}' comes from node '{node.name}' ({node.bl_label}), "
            "not from an Image Texture: bake it to an image first, or use a folder of texture files as source")
    if node.image is None:
        raise MatMorpherError(f"Image Texture node '{node.name}' has no image: pick one or unlink it")
    return node, channel


def find_principled(material):
    """The Principled BSDF that reaches the active Material Output (or the only one in the tree).

    Parameters
    ----------
    material : bpy.types.Material

    Returns
    -------
    (bpy.types.Node, bpy.types.Node or None)
        The Principled BSDF and the Material Output (None when the tree has none).

    Raises
    ------
    MatMorpherError
        No node tree, or no single Principled BSDF to read.
    """
    tree = material.node_tree
    if tree is None:
        raise MatMorpherError(f"material '{material.name}' has no node tree: give it a Principled BSDF")
    outputs = [n for n in tree.nodes if n.type == 'OUTPUT_MATERIAL']
    output = next((n for n in outputs if n.is_active_output), outputs[0] if outputs else None)
    if output is not None:
        out = _linked_from(output.inputs["Surface"])
        if out is not None and out.node.type == 'BSDF_PRINCIPLED':
            return out.node, output
    principled = [n for n in tree.nodes if n.type == 'BSDF_PRINCIPLED']
    if len(principled) == 1:
        return principled[0], output
    raise MatMorpherError(
        f"material '{material.name}' has no Principled BSDF connected to its Material Output: "
        "MatMorpher reads Base Color, Roughness, Metallic, Normal and Displacement from a Principled BSDF")


# ---------------------------------------------------------------------------
# pixels
# ---------------------------------------------------------------------------

def _srgb_encode(linear: np.ndarray) -> np.ndarray:
    from ..matmorpher_addon.io.materials import linear_to_srgb   # the one sRGB curve of the engine

    return linear_to_srgb(np.clip(linear, 0.0, 1.0))


def image_pixels(image) -> np.ndarray:
    """Pixels of a Blender image, row 0 at the top (Blender stores them bottom-up).

    Parameters
    ----------
    image : bpy.types.Image

    Returns
    -------
    (H, W, C) float32 ndarray

    Raises
    ------
    MatMorpherError
        An image without pixels (missing or unreadable file).
    """
    w, h = image.size
    c = image.channels
    if w == 0 or h == 0:
        where = image.filepath or "(packed)"
        raise MatMorpherError(f"image '{image.name}' has no pixels (file {where} missing or unreadable): "
                              "reload or relink it")
    buf = np.empty(w * h * c, np.float32)
    image.pixels.foreach_get(buf)
    return np.ascontiguousarray(buf.reshape(h, w, c)[::-1])


def _is_linear_float(image) -> bool:
    """True when Blender gives this image's pixels as scene-linear (a float image in a colour-managed space)."""
    space = image.colorspace_settings.name
    return bool(image.is_float) and space not in {"Non-Color", "Raw", "Linear Rec.709", "Linear", "scene_linear"} \
        and not image.colorspace_settings.is_data


def _read(entry, want: str):
    """Array for one traced (node, channel): 'rgb' -> (H,W,3), 'scalar' -> (H,W)."""
    node, channel = entry
    px = image_pixels(node.image)
    if channel is not None:
        return px[..., min(channel, px.shape[2] - 1)]
    if want == "rgb":
        if px.shape[2] == 1:
            return np.repeat(px, 3, axis=2)
        return px[..., :3]
    if px.shape[2] >= 3:  # greyscale stored as RGB: take the mean of the three
        return px[..., :3].mean(axis=2)
    return px[..., 0]


# ---------------------------------------------------------------------------
# public entry
# ---------------------------------------------------------------------------

def read_material(material) -> Material:
    """An engine :class:`Material` from a Blender material, on the grid of its largest map.

    Parameters
    ----------
    material : bpy.types.Material
        A material whose Principled BSDF is fed by image textures.

    Returns
    -------
    Material
        In the engine's conventions; ``info`` says which image fed each map and what was assumed.

    Raises
    ------
    MatMorpherError
        No Principled BSDF, an input fed by something other than an image, an
        image without pixels, or no image texture at all.
    """
    bsdf, output = find_principled(material)
    traced: dict[str, tuple] = {}
    info = MaterialInfo(name=material.name, normal_convention="opengl")

    for name, socket in (("albedo", "Base Color"), ("roughness", "Roughness"), ("metallic", "Metallic")):
        t = _trace_image(bsdf.inputs[socket])
        if t is not None:
            traced[name] = t

    # Normal: Normal Map node (tangent space) -> image; or a Bump node, whose height is ours
    # and whose own Normal input may carry the Normal Map.
    normal_out = _linked_from(bsdf.inputs["Normal"])
    bump_node = None
    if normal_out is not None:
        node = normal_out.node
        if node.type == 'BUMP':
            bump_node = node
            inner = _linked_from(node.inputs["Normal"])
            node = inner.node if inner is not None else None
        if node is not None and node.type == 'NORMAL_MAP':
            if node.space != 'TANGENT':
                raise MatMorpherError(f"Normal Map node '{node.name}' is in {node.space} space: "
                                      "MatMorpher reads tangent-space normal maps")
            t = _trace_image(node.inputs["Color"])
            if t is not None:
                traced["normal"] = t
        elif node is not None:
            raise MatMorpherError(f"the Normal input of '{bsdf.name}' comes from '{node.name}' ({node.bl_label}): "
                                  "connect the normal image through a Normal Map node")

    if output is not None:
        disp = _linked_from(output.inputs["Displacement"])
        if disp is not None and disp.node.type == 'DISPLACEMENT':
            t = _trace_image(disp.node.inputs["Height"])
            if t is not None:
                traced["height"] = t
    if "height" not in traced and bump_node is not None:
        t = _trace_image(bump_node.inputs["Height"])
        if t is not None:
            traced["height"] = t

    if not traced:
        raise MatMorpherError(f"material '{material.name}' has no Image Texture on its Principled BSDF: "
                              "MatMorpher morphs textured materials (or pick a folder of texture files)")

    arrays: dict[str, np.ndarray] = {}
    for name, entry in traced.items():
        node, _ = entry
        want = "rgb" if name in ("albedo", "normal") else "scalar"
        a = _read(entry, want).astype(np.float32)
        if name == "albedo" and _is_linear_float(node.image):
            a = _srgb_encode(a)
        arrays[name] = a
        info.maps[name] = node.image.filepath or f"<image {node.image.name}>"
        info.bit_depth[name] = "float" if node.image.is_float else "uint8"
        info.source_resolution[name] = tuple(node.image.size)

    # One working grid: the largest map's.
    shape = max((a.shape[:2] for a in arrays.values()), key=lambda s: s[0] * s[1])
    for name in list(arrays):
        if arrays[name].shape[:2] != shape:
            info.warnings.append(f"{name} resampled from {arrays[name].shape[1]}x{arrays[name].shape[0]} "
                                 f"to {shape[1]}x{shape[0]}")
            arrays[name] = resample_image(arrays[name], shape)
    h, w = shape

    if "albedo" not in arrays:
        col = np.array(bsdf.inputs["Base Color"].default_value[:3], np.float32)
        arrays["albedo"] = np.broadcast_to(_srgb_encode(col), (h, w, 3)).copy()
        info.defaults_applied.append("albedo: constant Base Color of the Principled BSDF")
    for name, socket in (("roughness", "Roughness"), ("metallic", "Metallic")):
        if name not in arrays:
            arrays[name] = np.full((h, w), float(bsdf.inputs[socket].default_value), np.float32)
            info.defaults_applied.append(f"{name}: constant {socket} of the Principled BSDF")
    if "normal" in arrays:
        n = arrays["normal"] * 2.0 - 1.0
        norm = np.linalg.norm(n, axis=2, keepdims=True)
        arrays["normal"] = np.where(norm > 1e-6, n / np.maximum(norm, 1e-6), np.array([0, 0, 1], np.float32))
    if "height" not in arrays:
        if "normal" in arrays:
            arrays["height"] = _height_from_normal(arrays["normal"], info)
        else:
            arrays["height"] = np.full((h, w), 0.5, np.float32)
            info.defaults_applied.append("height: flat 0.5 (no height or normal map linked)")
    if "normal" not in arrays:
        if "height" in traced:
            arrays["normal"] = normal_maps.normals_from_height(arrays["height"])
            info.defaults_applied.append("normal: derived from the height map")
        else:
            n = np.zeros((h, w, 3), np.float32)
            n[..., 2] = 1.0
            arrays["normal"] = n
            info.defaults_applied.append("normal: flat")

    m = Material(
        albedo=np.clip(arrays["albedo"], 0, 1).astype(np.float32),
        normal=arrays["normal"].astype(np.float32),
        roughness=np.clip(arrays["roughness"], 0, 1).astype(np.float32),
        metallic=np.clip(arrays["metallic"], 0, 1).astype(np.float32),
        height=np.clip(arrays["height"], 0, 1).astype(np.float32),
        info=info,
    )
    m.validate()
    return m


def _height_from_normal(normal: np.ndarray, info: MaterialInfo) -> np.ndarray:
    """Height integrated from the normals (Frankot–Chellappa, the folder loader's routine)."""
    info.defaults_applied.append("height: integrated from the normal map (Frankot-Chellappa)")
    return normal_maps.integrate_normals_frankot_chellappa(normal)
