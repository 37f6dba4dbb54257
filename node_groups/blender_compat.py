# SPDX-License-Identifier: GPL-3.0-or-later
"""What differs between the Blender releases the extension supports (4.2 LTS to 5.x), in one place.

Every difference is detected from the API itself (does the property exist?), not from
``bpy.app.version``, so a release that back-ports or keeps an API just works:

- **Material node trees.** ``bpy.data.materials.new()`` returns a material without a node
  tree in 4.2–4.5 until ``use_nodes`` is set; from 5.0 a new material always has one (and
  ``use_nodes`` is deprecated). :func:`new_node_material`.
- **Geometry-nodes modifier inputs.** Up to 5.0 a modifier stores its group inputs as ID
  properties keyed by the socket identifier (``modifier["Socket_2"] = value``); from 5.1 they
  are RNA properties at ``modifier.properties.inputs.Socket_2.value`` and item assignment
  raises "id properties not supported for this type". :func:`set_modifier_input`,
  :func:`get_modifier_input` and :func:`modifier_input_path` (the data path a driver needs).
- **Unified paint settings** (brush colour, weight, strength shared by all brushes): one
  ``tool_settings.unified_paint_settings`` in 4.2–4.5, one per paint mode
  (``tool_settings.image_paint.unified_paint_settings``) from 5.0.
  :func:`unified_paint_settings`.
- **The Eevee engine's identifier**: ``BLENDER_EEVEE_NEXT`` in 4.2–4.5, ``BLENDER_EEVEE``
  in 5.x. :func:`eevee_engine`.
"""

from __future__ import annotations

from typing import Any

import bpy


def new_node_material(name: str) -> bpy.types.Material:
    """A new material ``name`` that has a shader node tree in every supported release."""
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:  # 4.2–4.5: no tree until use_nodes is set
        mat.use_nodes = True
    return mat


def _modifier_interface(modifier: bpy.types.Modifier):
    """``modifier.properties.inputs`` where inputs are RNA properties (5.1+), else None."""
    props = getattr(modifier, "properties", None)
    return getattr(props, "inputs", None) if props is not None else None


def set_modifier_input(modifier: bpy.types.Modifier, identifier: str, value: Any) -> None:
    """Set the geometry-nodes modifier's group input ``identifier`` (``"Socket_N"``) to ``value``."""
    inputs = _modifier_interface(modifier)
    if inputs is None:
        modifier[identifier] = value
    else:
        getattr(inputs, identifier).value = value


def get_modifier_input(modifier: bpy.types.Modifier, identifier: str) -> Any:
    """The value of the geometry-nodes modifier's group input ``identifier``."""
    inputs = _modifier_interface(modifier)
    return modifier[identifier] if inputs is None else getattr(inputs, identifier).value


def modifier_input_path(modifier: bpy.types.Modifier, identifier: str) -> str:
    """The data path, from the object, of the modifier's group input ``identifier`` (for drivers)."""
    base = f'modifiers["{modifier.name}"]'
    if _modifier_interface(modifier) is None:
        return f'{base}["{identifier}"]'
    return f"{base}.properties.inputs.{identifier}.value"


def unified_paint_settings(tool_settings: bpy.types.ToolSettings, paint: bpy.types.Paint):
    """The unified paint settings that apply to the paint mode ``paint`` (e.g. ``tool_settings.image_paint``)."""
    per_mode = getattr(paint, "unified_paint_settings", None)
    return per_mode if per_mode is not None else tool_settings.unified_paint_settings


def eevee_engine() -> str:
    """The identifier of the Eevee render engine in this Blender (for ``scene.render.engine``)."""
    items = bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items.keys()
    return "BLENDER_EEVEE_NEXT" if "BLENDER_EEVEE_NEXT" in items else "BLENDER_EEVEE"
