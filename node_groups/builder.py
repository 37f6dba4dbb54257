# SPDX-License-Identifier: GPL-3.0-or-later
"""An idempotent node-tree builder: groups reused by name, stamped, rebuilt when stale.

Every node group MatMorpher creates goes through :func:`ensure_node_group`:

- a group of that name and type whose stamp (the custom property
  ``matmorpher_version`` on the tree) equals the requested version is returned
  untouched, so re-running an operator never yields ``Group.001``;
- a group with another stamp (a .blend saved by an older MatMorpher) is cleared
  and rebuilt *in place*: its users keep pointing at it, and interface sockets
  whose name and type did not change keep their identifiers, so links from
  group nodes and modifier input values survive the rebuild;
- nodes are laid out automatically (columns by dataflow depth), never at
  hand-tuned coordinates.

:class:`TreeBuilder` keeps the bpy calls short: ``b.node("ShaderNodeMath",
{0: x, 1: 2.0}, operation="MULTIPLY")`` makes a node, sets its properties and
feeds its inputs, each either a socket (linked) or a constant (default value).

Float images (lookup tables, displacement offsets) go through
:func:`ensure_float_image`: Non-Color, packed into the .blend, fake user, so they
come back bit-exact after save and reload (docs/design/blender.md).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from typing import Any

import bpy
import numpy as np

from . import blender_compat

log = logging.getLogger(__name__)

STAMP_KEY = "matmorpher_version"

SOCKET_TYPES = {
    "float": "NodeSocketFloat", "int": "NodeSocketInt", "bool": "NodeSocketBool",
    "vector": "NodeSocketVector", "color": "NodeSocketColor", "string": "NodeSocketString",
    "image": "NodeSocketImage", "geometry": "NodeSocketGeometry", "shader": "NodeSocketShader",
}

InputValue = Any  # a bpy NodeSocket (linked) or a constant (float, tuple, Image, str)


class TreeBuilder:
    """Builds the content of one node tree; see the module docstring."""

    def __init__(self, tree: bpy.types.NodeTree):
        self.tree = tree
        self._kept: list[Any] = []
        self._group_in = None
        self._group_out = None

    # -- interface ---------------------------------------------------------
    def _socket(self, name: str, in_out: str, socket_type: str, description: str = ""):
        socket_type = SOCKET_TYPES.get(socket_type, socket_type)
        for item in self.tree.interface.items_tree:
            if (item.item_type == "SOCKET" and item.name == name and item.in_out == in_out
                    and item.socket_type == socket_type and item not in self._kept):
                break
        else:
            item = self.tree.interface.new_socket(name, in_out=in_out, socket_type=socket_type)
        item.description = description
        self._kept.append(item)
        return item

    @property
    def group_input(self) -> bpy.types.Node:
        if self._group_in is None:
            self._group_in = self.tree.nodes.new("NodeGroupInput")
        return self._group_in

    @property
    def group_output(self) -> bpy.types.Node:
        if self._group_out is None:
            self._group_out = self.tree.nodes.new("NodeGroupOutput")
            self._group_out.is_active_output = True
        return self._group_out

    def input(self, name: str, socket_type: str = "float", default: Any = None, *,
              min: float | None = None, max: float | None = None, description: str = ""):
        """Declare a group input; returns the Group Input node's socket for it."""
        item = self._socket(name, "INPUT", socket_type, description)
        if default is not None and hasattr(item, "default_value"):
            item.default_value = default
        if min is not None and hasattr(item, "min_value"):
            item.min_value = min
        if max is not None and hasattr(item, "max_value"):
            item.max_value = max
        return self._interface_socket(self.group_input.outputs, item)

    def output(self, name: str, socket_type: str, value: InputValue, *, description: str = ""):
        """Declare a group output and feed it ``value``."""
        item = self._socket(name, "OUTPUT", socket_type, description)
        self.set_input(self._interface_socket(self.group_output.inputs, item), value)

    @staticmethod
    def _interface_socket(sockets, item):
        for s in sockets:
            if s.identifier == item.identifier:
                return s
        raise KeyError(item.name)

    def finish_interface(self) -> None:
        """Remove interface sockets no longer declared; order the rest as declared."""
        for item in list(self.tree.interface.items_tree):
            if item.item_type == "SOCKET" and item not in self._kept:
                self.tree.interface.remove(item)
        for position, item in enumerate(i for i in self._kept if i.in_out == "OUTPUT"):
            self.tree.interface.move(item, position)
        n_out = sum(1 for i in self._kept if i.in_out == "OUTPUT")
        for position, item in enumerate(i for i in self._kept if i.in_out == "INPUT"):
            self.tree.interface.move(item, n_out + position)

    # -- nodes ---------------------------------------------------------------
    def node(self, bl_idname: str, inputs: Mapping[int | str, InputValue] | None = None, *,
             label: str = "", **props: Any) -> bpy.types.Node:
        """A new node with properties set first (they change sockets), then inputs fed."""
        n = self.tree.nodes.new(bl_idname)
        for k, v in props.items():
            setattr(n, k, v)
        if label:
            n.label = label
        for key, value in (inputs or {}).items():
            self.set_input(n.inputs[key], value)
        return n

    def set_input(self, socket, value: InputValue) -> None:
        """Link ``value`` into ``socket`` if it is a socket, else set the default value."""
        if isinstance(value, bpy.types.NodeSocket):
            self.tree.links.new(value, socket)
        elif isinstance(value, bpy.types.Node):
            self.tree.links.new(value.outputs[0], socket)
        elif value is not None:
            if isinstance(value, (tuple, list)) and hasattr(socket.default_value, "__len__"):
                n = len(socket.default_value)
                value = (tuple(value) + (1.0,) * n)[:n]
            socket.default_value = value


def prune_unused(tree: bpy.types.NodeTree) -> int:
    """Remove nodes whose outputs feed nothing (traced values a later op made redundant)."""
    removed = 0
    keep = {"NodeGroupOutput", "NodeGroupInput", "ShaderNodeOutputMaterial", "GeometryNodeViewer"}
    while True:
        used = {link.from_node.name for link in tree.links}
        dead = [n for n in tree.nodes if n.bl_idname not in keep and n.name not in used]
        if not dead:
            return removed
        for n in dead:
            tree.nodes.remove(n)
        removed += len(dead)


def clear_tree(tree: bpy.types.NodeTree) -> None:
    """Remove every node (the interface is synchronised by the builder)."""
    tree.nodes.clear()


def ensure_node_group(name: str, tree_type: str, version: str,
                      build: Callable[[TreeBuilder], None], *, force: bool = False) -> bpy.types.NodeTree:
    """The node group ``name`` at ``version``: reused, rebuilt in place, or created.

    Parameters
    ----------
    name : str
        The group's name (never a ``.001`` copy).
    tree_type : str
        ``"ShaderNodeTree"`` or ``"GeometryNodeTree"``.
    version : str
        The stamp; a group with another stamp is rebuilt in place.
    build : callable
        ``build(TreeBuilder)`` on an empty tree declares the interface and the nodes.
    force : bool
        Rebuild even when the stamp matches.

    Returns
    -------
    bpy.types.NodeTree
        Stamped with ``version``.
    """
    tree = bpy.data.node_groups.get(name)
    if tree is not None and tree.bl_idname != tree_type:
        log.warning("node group %r is a %s, not a %s: renaming it aside", name, tree.bl_idname, tree_type)
        tree.name = name + " (other)"
        tree = None
    if tree is not None and tree.get(STAMP_KEY) == version and not force:
        return tree
    if tree is None:
        tree = bpy.data.node_groups.new(name, tree_type)
    else:
        log.info("rebuilding node group %r: stamp %r -> %r", name, tree.get(STAMP_KEY), version)
        clear_tree(tree)
    b = TreeBuilder(tree)
    build(b)
    b.finish_interface()
    prune_unused(tree)
    auto_layout(tree)
    tree[STAMP_KEY] = version
    return tree


def auto_layout(tree: bpy.types.NodeTree, dx: float = 220.0, dy: float = 40.0) -> None:
    """Place nodes in columns by their longest upstream path (a plain layered layout)."""
    nodes = list(tree.nodes)
    upstream: dict[str, list[str]] = {n.name: [] for n in nodes}
    for link in tree.links:
        upstream[link.to_node.name].append(link.from_node.name)
    depth: dict[str, int] = {}

    def d(name: str, guard: int = 0) -> int:
        if name not in depth:
            depth[name] = 0 if guard > len(nodes) else 1 + max(
                (d(u, guard + 1) for u in upstream[name]), default=-1)
        return depth[name]
    for n in nodes:
        d(n.name)
    last = max(depth.values(), default=0)
    for n in nodes:
        if n.bl_idname == "NodeGroupOutput":
            depth[n.name] = last + 1
    columns: dict[int, float] = {}
    for n in nodes:
        c = depth[n.name]
        y = columns.get(c, 0.0)
        n.location = (c * dx, -y)
        height = 60.0 + 22.0 * (sum(1 for s in n.inputs if s.enabled and not s.hide)
                                + sum(1 for s in n.outputs if s.enabled))
        columns[c] = y + height + dy


def ensure_float_image(name: str, array: np.ndarray) -> bpy.types.Image:
    """A packed, Non-Color float image holding ``array``.

    Reused by name when its size matches (pixels rewritten), otherwise replaced
    under the same name. Packed with a fake user so it survives save and reload
    bit-exact (docs/design/blender.md); never a ``.001`` copy.

    Parameters
    ----------
    name : str
    array : (H, W) or (H, W, C) float ndarray
        Row 0 at the top (engine order).

    Returns
    -------
    bpy.types.Image
    """
    a = np.asarray(array, dtype=np.float32)
    if a.ndim == 2:
        a = a[..., None]
    h, w, c = a.shape
    rgba = np.ones((h, w, 4), np.float32)
    if c == 1:
        rgba[..., :3] = a
    else:
        rgba[..., :c] = a[..., :4]
    img = bpy.data.images.get(name)
    if img is not None and (tuple(img.size) != (w, h) or not img.is_float):
        bpy.data.images.remove(img)
        img = None
    if img is None:
        img = bpy.data.images.new(name, width=w, height=h, alpha=True, float_buffer=True)
    img.colorspace_settings.name = "Non-Color"
    img.alpha_mode = "CHANNEL_PACKED"
    # Blender stores the bottom row first.
    img.pixels.foreach_set(np.ascontiguousarray(rgba[::-1]).ravel())
    img.file_format = "OPEN_EXR"
    img.pack()
    img.use_fake_user = True
    return img


def image_pixels(img: bpy.types.Image) -> np.ndarray:
    """The pixels of ``img`` as (H, W, 4) float32, row 0 at the top (engine order)."""
    w, h = img.size
    buf = np.empty(w * h * 4, np.float32)
    img.pixels.foreach_get(buf)
    return buf.reshape(h, w, 4)[::-1].copy()


def group_input_identifier(tree: bpy.types.NodeTree, name: str) -> str:
    """The identifier (``Socket_N``) of a group input: the key of a modifier's input value."""
    for item in tree.interface.items_tree:
        if item.item_type == "SOCKET" and item.in_out == "INPUT" and item.name == name:
            return item.identifier
    raise KeyError(f"node group {tree.name!r} has no input {name!r}")


def set_modifier_input(modifier: bpy.types.Modifier, name: str, value: Any) -> None:
    """Set a geometry-nodes modifier input by its interface *name*."""
    blender_compat.set_modifier_input(modifier, group_input_identifier(modifier.node_group, name), value)


def get_modifier_input(modifier: bpy.types.Modifier, name: str) -> Any:
    """A geometry-nodes modifier input's value, by its interface *name*."""
    return blender_compat.get_modifier_input(modifier, group_input_identifier(modifier.node_group, name))


def modifier_input_path(modifier: bpy.types.Modifier, name: str) -> str:
    """The data path (from the object) of a geometry-nodes modifier input, by its interface *name*."""
    return blender_compat.modifier_input_path(modifier, group_input_identifier(modifier.node_group, name))
