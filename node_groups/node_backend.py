# SPDX-License-Identifier: GPL-3.0-or-later
"""The node backend of the ``shaders`` op set: tracing a program builds shader nodes.

One source of truth (docs/design/product.md). :class:`NodeOps` implements every op of
:class:`shaders.ops.Ops` by adding Blender shader nodes to the tree of a
:class:`~.builder.TreeBuilder`; a *value* is an output socket (or a Python
constant, which lands in a socket's default value). Running a ``shaders``
program with a ``NodeOps`` therefore *traces* it into a node group that Eevee
and Cycles evaluate per pixel, the same math the NumPy backend evaluates per
texel.

Mapping (see each op's docstring in ``shaders/ops.py``): scalar ops are Math
nodes (Blender's "safe" variants: divide by 0 gives 0, sqrt of a negative 0,
acos clamps), ``clamp`` a Clamp node, ``mix``/``select`` Mix FLOAT nodes, vector
ops Vector Math / Combine XYZ / Separate XYZ / Mix VECTOR nodes; ``sample`` an
Image Texture node (Linear; Repeat or Extend), ``lut`` an Image Texture on an
N × 1 float image at ``x·(N − 1)/N + 0.5/N`` (Extend clamps x to [0, 1]);
``height_normal`` a Bump node (Strength 1, Distance 8·s/(W_m·factor), s the
world size of one UV unit along u) whose world-space normal is brought into the
tangent frame of the UV map (Tangent node, geometry normal).

Constant arguments fold in Python (no node for ``1 - 0.5``), and identical op
calls return the same socket (common-subexpression elimination), which keeps the
generated groups lean (Eevee's instruction limits, docs/design/product.md, the Blender layer).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import bpy
import numpy as np

from ..shaders import ops as shader_ops
from .builder import TreeBuilder

Number = (int, float)


def _is_const(x: Any) -> bool:
    return isinstance(x, Number) and not isinstance(x, bool)


def _key(x: Any):
    if isinstance(x, bpy.types.NodeSocket):
        return ("socket", x.as_pointer())
    if isinstance(x, (tuple, list)):
        return ("tuple", tuple(_key(i) for i in x))
    return ("const", x)


class NodeOps:
    """:class:`shaders.ops.Ops` for Blender shader nodes.

    Parameters
    ----------
    builder
        Where nodes go.
    images
        Image name of the op protocol (``"A.rmh"``, ``"warp"``, lookup tables
        ``"A.lut_rgb"``, ``"T"``, ...) -> ``bpy.types.Image``.
    material_size
        (W_m, H_m), the texel grid of the ``X.*`` images (for ``height_normal``).
    uv_map
        UV map whose tangent frame ``height_normal`` uses ("" = the active one).
    uv_scale
        World units per UV unit along u on the target surface (a constant or a
        socket, e.g. a group input), scaling the Bump distance.
    """

    def __init__(self, builder: TreeBuilder, images: Mapping[str, bpy.types.Image], *,
                 material_size: tuple[int, int], uv_map: str = "", uv_scale: Any = 1.0,
                 fuse_luts: bool = True):
        self.b = builder
        self.images = dict(images)
        self.fuse_luts = fuse_luts
        self._t_input: dict[int, Any] = {}  # T-lookup result socket -> its input (for fusing)
        self.material_size = material_size
        self.uv_map = uv_map
        self.uv_scale = uv_scale
        self._memo: dict[tuple, Any] = {}
        self.node_count = 0

    # -- plumbing ------------------------------------------------------------
    def _cached(self, key: tuple, make):
        k = tuple(_key(p) if i else p for i, p in enumerate(key))
        if k not in self._memo:
            self._memo[k] = make()
        return self._memo[k]

    def _node(self, bl_idname: str, inputs=None, **props) -> bpy.types.Node:
        self.node_count += 1
        return self.b.node(bl_idname, inputs, **props)

    def _math(self, operation: str, *args, fold=None):
        if fold is not None and all(_is_const(a) for a in args):
            return float(fold(*args))

        def make():
            n = self._node("ShaderNodeMath", dict(enumerate(args)), operation=operation)
            return n.outputs[0]
        return self._cached((operation, *args), make)

    def _vmath(self, operation: str, *args, out: int = 0, inputs=None):
        def make():
            n = self._node("ShaderNodeVectorMath", inputs or dict(enumerate(args)), operation=operation)
            return n.outputs[out]
        return self._cached(("V" + operation, *args), make)

    # -- scalar arithmetic ---------------------------------------------------
    def add(self, a, b):
        return self._math("ADD", a, b, fold=lambda x, y: x + y)

    def sub(self, a, b):
        return self._math("SUBTRACT", a, b, fold=lambda x, y: x - y)

    def mul(self, a, b):
        return self._math("MULTIPLY", a, b, fold=lambda x, y: x * y)

    def div(self, a, b):
        return self._math("DIVIDE", a, b, fold=lambda x, y: x / y if y != 0 else 0.0)

    def min(self, a, b):
        return self._math("MINIMUM", a, b, fold=min)

    def max(self, a, b):
        return self._math("MAXIMUM", a, b, fold=max)

    def clamp(self, x, lo=0.0, hi=1.0):
        if _is_const(x):
            return float(min(max(x, lo), hi))
        return self._cached(("clamp", x, lo, hi), lambda: self._node(
            "ShaderNodeClamp", {0: x, 1: lo, 2: hi}, clamp_type="MINMAX").outputs[0])

    def mix(self, a, b, t):
        if _is_const(a) and _is_const(b) and _is_const(t):
            return (1.0 - t) * a + t * b
        return self._cached(("mix", a, b, t), lambda: self._node(
            "ShaderNodeMix", {0: t, 2: a, 3: b}, data_type="FLOAT", clamp_factor=False).outputs[0])

    def less_than(self, a, b):
        return self._math("LESS_THAN", a, b, fold=lambda x, y: 1.0 if x < y else 0.0)

    def select(self, cond, a, b):
        if _is_const(cond):
            return a if cond == 1 else b
        return self.mix(b, a, cond)

    def sqrt(self, x):
        return self._math("SQRT", x, fold=lambda v: math.sqrt(v) if v > 0 else 0.0)

    def exp(self, x):
        return self._math("EXPONENT", x, fold=math.exp)

    def abs(self, x):
        return self._math("ABSOLUTE", x, fold=abs)

    def acos(self, x):
        return self._math("ARCCOSINE", x, fold=lambda v: math.acos(min(max(v, -1.0), 1.0)))

    def sin(self, x):
        return self._math("SINE", x, fold=math.sin)

    def atan2(self, y, x):
        return self._math("ARCTAN2", y, x, fold=math.atan2)

    def power(self, x, p):
        def fold(a, e):
            if a < 0 and e != int(e):
                return 0.0
            return a ** e
        return self._math("POWER", x, p, fold=fold)

    # -- vectors -------------------------------------------------------------
    def vec3(self, x, y, z):
        if all(_is_const(c) for c in (x, y, z)):
            return (float(x), float(y), float(z))
        return self._cached(("vec3", x, y, z), lambda: self._node(
            "ShaderNodeCombineXYZ", {0: x, 1: y, 2: z}).outputs[0])

    def separate(self, v):
        if isinstance(v, tuple):
            return v
        n = self._cached(("separate", v), lambda: self._node("ShaderNodeSeparateXYZ", {0: v}))
        return tuple(n.outputs[i] for i in range(3))

    def vadd(self, a, b):
        return self._vmath("ADD", a, b)

    def vsub(self, a, b):
        return self._vmath("SUBTRACT", a, b)

    def vmul(self, a, b):
        return self._vmath("MULTIPLY", a, b)

    def scale(self, v, s):
        return self._vmath("SCALE", v, s, inputs={0: v, "Scale": s})

    def vmix(self, a, b, t):
        return self._cached(("vmix", a, b, t), lambda: self._node(
            "ShaderNodeMix", {0: t, 4: a, 5: b}, data_type="VECTOR", factor_mode="UNIFORM",
            clamp_factor=False).outputs[1])

    def vselect(self, cond, a, b):
        if _is_const(cond):
            return a if cond == 1 else b
        return self.vmix(b, a, cond)

    def dot(self, a, b):
        return self._vmath("DOT_PRODUCT", a, b, out=1)

    def cross(self, a, b):
        return self._vmath("CROSS_PRODUCT", a, b)

    def normalize(self, v):
        return self._vmath("NORMALIZE", v)

    def length(self, v):
        return self._vmath("LENGTH", v, out=1)

    # -- textures ------------------------------------------------------------
    def _image(self, name: str) -> bpy.types.Image:
        try:
            return self.images[name]
        except KeyError:
            raise KeyError(f"the program samples image {name!r}, which was not provided "
                           f"(have: {', '.join(sorted(self.images))})") from None

    def _tex(self, name: str, uv, extension: str, interpolation: str = "Linear") -> bpy.types.Node:
        img = self._image(name)

        def make():
            n = self._node("ShaderNodeTexImage", {0: uv}, interpolation=interpolation, extension=extension,
                           label=name)
            n.image = img
            return n
        return self._cached(("tex", name, uv, extension, interpolation), make)

    def sample(self, image, uv, wrap):
        return self._tex(image, uv, "REPEAT" if wrap else "EXTEND").outputs["Color"]

    def lut(self, table, x, channel=0):
        if (self.fuse_luts and table != "T" and isinstance(x, bpy.types.NodeSocket)
                and x.as_pointer() in self._t_input):
            return self._fused_lut(table, self._t_input[x.as_pointer()], channel)
        out = self._lut_fetch(table, x, channel)
        if table == "T" and channel == 0 and isinstance(out, bpy.types.NodeSocket):
            self._t_input[out.as_pointer()] = x
        return out

    def _fused_lut(self, table: str, s, channel: int):
        """table(T(s)) from one precomposed table (the histogram blend's L⁻¹(T(·)), paper Alg. 1).

        The program reads T then, at T's result, both materials' inverse CDFs: three
        dependent fetches per channel. Eevee's cost of the morph is mostly these
        fetches (tests/benchmarks/bench_eevee.py), so the backend precomposes, per
        channel c, (A.lut_c ∘ T, B.lut_c ∘ T) into one 2-channel table sampled at s:
        one fetch per channel instead of three. The composition is tabulated at the
        same 4096 knots (error below the tables' own interpolation error; the parity
        test holds it to the NumPy backend, which composes exactly).
        """
        prefix, kind = table.split(".", 1)
        pair = tuple(f"{m}.{kind}" for m in ("A", "B"))
        if not all(p in self.images for p in pair):
            return self._lut_fetch(table, self._lut_fetch("T", s, 0), channel)
        name = f"fused {kind} {channel}"
        if name not in self.images:
            self.images[name] = _fused_table_image(self.images["T"], [self.images[p] for p in pair], channel)
        return self._lut_fetch(name, s, 0 if prefix == "A" else 1)

    def _lut_fetch(self, table, x, channel=0):
        n = shader_ops.LUT_SIZE
        if _is_const(x):
            coord = min(max(float(x), 0.0), 1.0) * (n - 1) / n + 0.5 / n
        else:
            coord = self._cached(("lutcoord", x), lambda: self._node(
                "ShaderNodeMath", {0: x, 1: (n - 1) / n, 2: 0.5 / n}, operation="MULTIPLY_ADD").outputs[0])
        uv = self.vec3(coord, 0.5, 0.0)
        # Closest, not Linear: Eevee picks a mipmap level from screen-space derivatives, and a
        # table read at a coordinate that jumps with the albedo gets a coarse mip (fine stripes in
        # the full morph). On 4096 entries Closest moves a lookup by at most half an entry.
        tex = self._tex(table, uv, "EXTEND", interpolation="Closest")
        sep = self._cached(("lutsep", tex.outputs[0]), lambda: self._node(
            "ShaderNodeSeparateColor", {0: tex.outputs[0]}, mode="RGB"))
        return sep.outputs[channel]

    # -- neighbourhood -------------------------------------------------------
    def _tangent_frame(self):
        def make():
            tan = self._node("ShaderNodeTangent", direction_type="UV_MAP")
            tan.uv_map = self.uv_map
            geo = self._node("ShaderNodeNewGeometry")
            n = geo.outputs["Normal"]
            t = tan.outputs[0]
            # Gram-Schmidt: the UV tangent is not exactly orthogonal to a smooth normal.
            t = self.normalize(self.vsub(t, self.scale(n, self.dot(n, t))))
            b = self.cross(n, t)
            return (t, b, n)
        return self._cached(("tangent_frame",), make)

    def height_normal(self, height, factor, wrap=True):
        w_m, _h_m = self.material_size
        distance = self.mul(self.div(8.0 / w_m, factor), self.uv_scale)

        def make():
            bump = self._node("ShaderNodeBump", {"Strength": 1.0, "Distance": distance, "Height": height})
            return bump.outputs[0]
        world = self._cached(("bump", height, distance), make)
        t, b, n = self._tangent_frame()
        return self.normalize(self.vec3(self.dot(world, t), self.dot(world, b), self.dot(world, n)))

    # -- helpers for the group builders (not part of the op protocol) ---------
    def attribute(self, name: str, kind: str = "vector"):
        """A geometry attribute read by an Attribute node (``kind``: vector, fac, color)."""
        def make():
            n = self._node("ShaderNodeAttribute", attribute_type="GEOMETRY", attribute_name=name)
            return n
        n = self._cached(("attr", name), make)
        return n.outputs[{"color": 0, "vector": 1, "fac": 2}[kind]]

    def uv(self):
        """The UV coordinates of :attr:`uv_map` as a vector (u, v, 0)."""
        def make():
            n = self._node("ShaderNodeUVMap")
            n.uv_map = self.uv_map
            return n.outputs[0]
        return self._cached(("uv",), make)


class GeometryNodeOps(NodeOps):
    """:class:`NodeOps` in a geometry-nodes tree: the program runs per vertex, not per pixel.

    Math, Vector Math, Mix, Clamp and Separate/Combine XYZ are the same nodes in both
    tree types; ``sample`` is the geometry Image Texture node, whose image is a socket
    (``images`` maps a protocol name to a group input, or to a ``bpy.types.Image``).
    The ops that need a surface (``height_normal``, ``lut`` tables are not used per
    vertex) are not available here.
    """

    def __init__(self, builder: TreeBuilder, images: Mapping[str, Any]):
        super().__init__(builder, images, material_size=(1, 1), fuse_luts=False)

    def sample(self, image, uv, wrap):
        src = self._image(image)
        extension = "REPEAT" if wrap else "EXTEND"

        def make():
            n = self._node("GeometryNodeImageTexture", {"Image": src, "Vector": uv}, interpolation="Linear",
                           extension=extension, label=image)
            return n.outputs["Color"]
        return self._cached(("gtex", image, uv, extension), make)

    def lut(self, table, x, channel=0):
        raise NotImplementedError("lookup tables are not sampled per vertex (geometry nodes)")

    def height_normal(self, height, factor, wrap=True):
        raise NotImplementedError("height_normal needs a shaded surface (shader nodes)")


def fused_table_images(images: Mapping[str, bpy.types.Image], labels) -> dict[str, bpy.types.Image]:
    """The fused tables named ``"fused <kind> <channel>"`` in ``labels``, recomputed from ``images``.

    Called whenever a (reused) morph group is handed new images, so a fused table
    never lags behind the inverse CDFs it was composed from.
    """
    out = {}
    for label in labels:
        parts = label.split(" ")
        if len(parts) == 3 and parts[0] == "fused":
            kind, channel = parts[1], int(parts[2])
            pair = [images.get(f"{m}.{kind}") for m in ("A", "B")]
            if images.get("T") is not None and all(pair):
                out[label] = _fused_table_image(images["T"], pair, channel)
    return out


def _fused_table_image(t_image: bpy.types.Image, tables: list[bpy.types.Image], channel: int) -> bpy.types.Image:
    """A 1-row float image whose channel k is ``tables[k][channel] ∘ T`` at the N knots."""
    from .builder import ensure_float_image, image_pixels

    t = image_pixels(t_image)[0, :, 0].astype(np.float64)
    n = t.shape[0]
    out = np.zeros((1, n, 3), np.float32)
    for k, img in enumerate(tables):
        row = image_pixels(img)[0, :, channel].astype(np.float64)
        m = row.shape[0]
        out[0, :, k] = np.interp(np.clip(t, 0.0, 1.0) * (m - 1), np.arange(m), row)
    name = f"{tables[0].name}|{tables[1].name} oT {channel}"
    return ensure_float_image(name[-63:], out)


assert not shader_ops.missing_ops(NodeOps), shader_ops.missing_ops(NodeOps)
