# SPDX-License-Identifier: GPL-3.0-or-later
"""The backend-neutral op set the morph programs are written against. Uses no bpy.

One source of truth (docs/design/product.md): the per-texel morph lives in
:mod:`shaders.morph_programs` as plain Python functions ``program(ops, ...)`` that
only call the methods of an :class:`Ops` backend. Two backends exist:

- the NumPy backend (``matmorpher_addon.morph.numpy_ops.NumpyOps``): a *value* is a
  float32 array over a tile of output texels, shape ``(h, w)`` for a scalar and
  ``(3, h, w)`` (planar) for a vector; the program runs once per tile of the image;
- the node backend (``node_groups``): a *value* is an output socket of a Blender
  shader node; every op call adds (at most a few) nodes, so a program *traces* into a
  node group.

Rules that keep programs traceable
==================================
1. **Values are opaque.** A program never inspects a value: no ``if``/``while``/
   ``min()``/``abs()``/indexing/arithmetic operators on values. Branches are written
   with :meth:`Ops.less_than` + :meth:`Ops.select`; *both* branches are evaluated,
   so each must be finite everywhere (guard divisions with :meth:`Ops.max`).
   Python control flow on *static* configuration (mode, colour space, number of
   fixed-point iterations, which α source) is fine: it fixes the graph once, and
   the graph never depends on α (docs/design/product.md, the Blender layer: dragging α never recompiles Eevee).
2. **Constants are Python floats** (or ints), accepted wherever a scalar value is.
   ``vec3`` accepts floats or scalar values per component. Constant-folding is the
   backend's business (the node backend writes floats into socket default values).
3. **Two kinds of value**: *scalar* and *vector* (always 3 components; a UV is
   the vector ``(u, v, 0)``). Scalar ops take scalars, ``v*`` ops take vectors.
   Results are scalars unless the op says vector.
4. **Total functions.** Every op is defined for every finite input, with the
   behaviour of the matching Blender node (see each op): ``div`` by 0 gives 0,
   ``sqrt`` of a negative gives 0, ``acos`` clamps to [-1, 1], ``normalize`` of
   the zero vector gives the zero vector.

UV convention
=============
Blender's UV: origin at the bottom-left corner of the image, u to the right, v up,
the image covers [0, 1]². Texel (row r, col c) of an ``H × W`` image (row 0 = top,
as files and NumPy arrays store it) has its centre at ``u = (c + 0.5)/W``,
``v = 1 − (r + 0.5)/H`` (``matmorpher_addon/coords.py``). ``sample`` interpolates
bilinearly between texel centres (Blender Image Texture node, *Linear*
interpolation); ``wrap=True`` is *Repeat* extension, ``wrap=False`` is *Extend*
(clamp to the edge texel).

Images and their names
======================
Every image is a float32 RGB image (3 channels; Blender: a float image,
colourspace *Non-Color*, packed into the .blend). ``sample`` returns its three
channels as one vector; take channels apart with :meth:`Ops.separate`. Values are
stored raw (no sRGB decoding, negative values allowed). The names (see
:data:`IMAGE_NAMES`; ``X`` is ``A`` or ``B``):

=================  ========================================================================
``X.albedo``       albedo, sRGB-encoded values in [0, 1] (``linear``/``warp`` modes)
``X.normal``       tangent-space unit normal, OpenGL +Y, raw xyz in [-1, 1] (``linear``/``warp``)
``X.rmh``          **packed scalars of one material** (docs/design/product.md, the Blender layer): R = roughness,
                   G = metallic, B = height (raw height in [0, 1]) — all modes
``X.detail``       RNM detail normal d = getDetails(n^h, n), raw xyz in [-1, 1] (``full``)
``X.gauss_rgb``    gaussianised albedo G = T⁻¹(F(I)) per R, G, B channel, in [0, 1] (``full``, RGB)
``X.gauss_ycbcr``  R = gaussianised luma Y, G = raw Cb, B = raw Cr (``full``, YCbCr)
``warp``           displacement f(p) − p of the transport map, R = du, G = dv, B = 0,
                   sampled with ``wrap=False`` (textures store offsets, never absolute
                   positions: docs/design/formulas.md, warp)
``alpha``          the morph-ratio map α_S over A's domain, in R (G, B ignored)
=================  ========================================================================

Lookup tables (``lut``) are images too, ``N × 1`` texels (N = 4096), read with
:meth:`Ops.lut`, never with ``sample``:

=================  ========================================================================
``X.lut_rgb``      inverse CDF F⁻¹(u) of the albedo, channel c = R, G, B
``X.lut_ycbcr``    inverse CDF of the luma Y in channel 0 (channels 1, 2 unused)
``T``              the truncated-Gaussian CDF T(x) on [0, 1] (μ = ½, σ = ⅙) in channel 0
=================  ========================================================================

Why T is a table and not an ``erf`` polynomial: T appears once per histogram-blended
channel. As a 4096-entry table with linear interpolation its error is below 1e-7
(|T''| ≤ 9, h = 1/4095 → h²|T''|/8 ≈ 7e-8), it costs one texture fetch and two
Math nodes, and the table is shared by all channels (one Eevee sampler; a material
may use ≤ 16). Abramowitz–Stegun 7.1.26 would cost ~14 Math nodes per channel plus
the sign handling, for an error of 1.5e-7: more instructions, no better result.

Image budget (Eevee ≤ 16 images, docs/design/product.md, the Blender layer): ``full`` mode samples A.gauss_*,
A.rmh, A.detail, B.gauss_*, B.rmh, B.detail, A.lut_*, B.lut_*, T, warp and, if
used, alpha: **11 images**. ``linear``/``warp``: X.albedo, X.normal, X.rmh for both,
warp, alpha: **8**. Attributes (Eevee ≤ 14): the grid path reads 1 (the rest
position p1, FLOAT2) plus optionally α (a float point attribute) and the target
position p2 (``morph_programs.morph_grid(..., p2=...)``, exact on the grid's
triangles); the UV path reads the UV map only.

The neighbourhood op
====================
``height_normal(height, factor, wrap)`` is the one op that looks at neighbours: the
coarse normal of the height *field* whose value at this texel is ``height``:

    n = normalize(−S_x(height), −S_y(height), factor)

with ``S_x``, ``S_y`` the 3×3 Sobel filters of docs/design/formulas.md **in texels of the
materials' grid** (W_m × H_m, the size of the ``X.*`` images) with y pointing up
(OpenGL), i.e. ``S_x ≈ 8·∂height/∂u / W_m`` and ``S_y ≈ 8·∂height/∂v / H_m``. NumPy:
Sobel over the output image (wrap-around borders when ``wrap``; rescaled by
W_out/W_m and H_out/H_m when the output grid differs). Nodes: a Bump node, Strength
1, Height = ``height``, Distance = 8/(W_m·factor) on a surface where one UV unit is
one world unit along u (see docs/design/blender.md: the Bump node reproduces
normalize(−∇(d·H), 1)), expressed in tangent space. ``height`` must not itself
depend on another ``height_normal``.
"""

from __future__ import annotations

from typing import Any, Protocol, Sequence, runtime_checkable

#: Number of entries of every lookup table (inverse CDFs and T).
LUT_SIZE = 4096

#: Truncated Gaussian parameters on [0, 1] (Burley 2019; docs/design/formulas.md, histogram-aware blend).
GAUSS_MU = 0.5
GAUSS_SIGMA = 1.0 / 6.0

#: The materials a program reads (the image-name prefixes).
MATERIALS = ("A", "B")


def image_name(material: str, what: str) -> str:
    """``image_name("A", "rmh") -> "A.rmh"``: the one way programs spell image names."""
    if material not in MATERIALS:
        raise ValueError(f"material must be one of {MATERIALS}, not {material!r}")
    return f"{material}.{what}"


#: Per-material images (suffixes after ``"A."``/``"B."``) and the shared ones.
MATERIAL_IMAGES = ("albedo", "normal", "rmh", "detail", "gauss_rgb", "gauss_ycbcr")
MATERIAL_LUTS = ("lut_rgb", "lut_ycbcr")
SHARED_IMAGES = ("warp", "alpha")
SHARED_LUTS = ("T",)
IMAGE_NAMES = tuple(f"{m}.{w}" for m in MATERIALS for w in MATERIAL_IMAGES) + SHARED_IMAGES
LUT_NAMES = tuple(f"{m}.{w}" for m in MATERIALS for w in MATERIAL_LUTS) + SHARED_LUTS

#: Channels of the packed ``X.rmh`` image.
RMH_CHANNELS = ("roughness", "metallic", "height")

Value = Any
"""An opaque backend value (NumPy array, node socket). Scalar or 3-vector."""
Scalar = Any
"""A scalar value or a Python float."""
Vector = Any
"""A 3-vector value."""


@runtime_checkable
class Ops(Protocol):
    """The op protocol. Each op names the Blender node it maps to.

    Scalar arguments accept a value or a Python float; vector arguments accept a
    vector value (build constant vectors with :meth:`vec3`).
    """

    # ---- scalar arithmetic (Math node) ------------------------------------------
    def add(self, a: Scalar, b: Scalar) -> Scalar:
        """a + b (Math ADD)."""

    def sub(self, a: Scalar, b: Scalar) -> Scalar:
        """a − b (Math SUBTRACT)."""

    def mul(self, a: Scalar, b: Scalar) -> Scalar:
        """a · b (Math MULTIPLY)."""

    def div(self, a: Scalar, b: Scalar) -> Scalar:
        """a / b, and 0 where b == 0 (Math DIVIDE)."""

    def min(self, a: Scalar, b: Scalar) -> Scalar:
        """min(a, b) (Math MINIMUM)."""

    def max(self, a: Scalar, b: Scalar) -> Scalar:
        """max(a, b) (Math MAXIMUM)."""

    def clamp(self, x: Scalar, lo: float = 0.0, hi: float = 1.0) -> Scalar:
        """min(max(x, lo), hi) (Clamp node, MINMAX; lo ≤ hi are constants)."""

    def mix(self, a: Scalar, b: Scalar, t: Scalar) -> Scalar:
        """(1 − t)·a + t·b, t not clamped (Mix node, FLOAT, clamp factor off)."""

    def less_than(self, a: Scalar, b: Scalar) -> Scalar:
        """1.0 where a < b else 0.0 (Math LESS_THAN)."""

    def select(self, cond: Scalar, a: Scalar, b: Scalar) -> Scalar:
        """a where cond == 1 else b; cond is a 0/1 value from :meth:`less_than`.

        Both a and b are evaluated. Nodes: Mix FLOAT with factor cond, A = b, B = a.
        """

    def sqrt(self, x: Scalar) -> Scalar:
        """√x, and 0 for x < 0 (Math SQRT)."""

    def exp(self, x: Scalar) -> Scalar:
        """eˣ (Math EXPONENT)."""

    def abs(self, x: Scalar) -> Scalar:
        """|x| (Math ABSOLUTE)."""

    def acos(self, x: Scalar) -> Scalar:
        """arccos(clamp(x, −1, 1)) in radians (Math ARCCOSINE)."""

    def sin(self, x: Scalar) -> Scalar:
        """sin x, radians (Math SINE)."""

    def atan2(self, y: Scalar, x: Scalar) -> Scalar:
        """atan2(y, x) in radians (Math ARCTAN2)."""

    def power(self, x: Scalar, p: Scalar) -> Scalar:
        """x^p for x ≥ 0 (Math POWER); 0 for x < 0 with a non-integer p."""

    # ---- vectors (Combine/Separate XYZ, Vector Math, Mix VECTOR) ------------------
    def vec3(self, x: Scalar, y: Scalar, z: Scalar) -> Vector:
        """The vector (x, y, z) (Combine XYZ)."""

    def separate(self, v: Vector) -> tuple[Scalar, Scalar, Scalar]:
        """(x, y, z) of a vector (Separate XYZ)."""

    def vadd(self, a: Vector, b: Vector) -> Vector:
        """a + b (Vector Math ADD)."""

    def vsub(self, a: Vector, b: Vector) -> Vector:
        """a − b (Vector Math SUBTRACT)."""

    def vmul(self, a: Vector, b: Vector) -> Vector:
        """Componentwise a ⊙ b (Vector Math MULTIPLY)."""

    def scale(self, v: Vector, s: Scalar) -> Vector:
        """s · v (Vector Math SCALE)."""

    def vmix(self, a: Vector, b: Vector, t: Scalar) -> Vector:
        """(1 − t)·a + t·b, uniform scalar t, not clamped (Mix node, VECTOR)."""

    def vselect(self, cond: Scalar, a: Vector, b: Vector) -> Vector:
        """a where cond == 1 else b (Mix VECTOR with factor cond, A = b, B = a)."""

    def dot(self, a: Vector, b: Vector) -> Scalar:
        """a · b (Vector Math DOT_PRODUCT)."""

    def cross(self, a: Vector, b: Vector) -> Vector:
        """a × b (Vector Math CROSS_PRODUCT)."""

    def normalize(self, v: Vector) -> Vector:
        """v / |v|, and the zero vector for v = 0 (Vector Math NORMALIZE)."""

    def length(self, v: Vector) -> Scalar:
        """|v| (Vector Math LENGTH)."""

    # ---- textures ------------------------------------------------------------------
    def sample(self, image: str, uv: Vector, wrap: bool) -> Vector:
        """The RGB of image ``image`` at ``uv`` (x = u, y = v; z ignored), bilinear.

        Blender Image Texture node: Linear interpolation, extension Repeat if
        ``wrap`` else Extend; the image is Non-Color float, so the Color output is
        the stored values. ``image`` is one of :data:`IMAGE_NAMES`.
        """

    def lut(self, table: str, x: Scalar, channel: int = 0) -> Scalar:
        """Channel ``channel`` (0, 1, 2) of lookup table ``table`` at x ∈ [0, 1].

        Tables have N = :data:`LUT_SIZE` entries ``L[0..N-1]`` sampled at
        x_i = i/(N − 1). Result: linear interpolation of L at x·(N − 1), x clamped
        to [0, 1]. Nodes: the table is an N × 1 float image; Image Texture (Linear,
        Extend) at the vector (x·(N − 1)/N + 0.5/N, 0.5, 0), then Separate Color.
        ``table`` is one of :data:`LUT_NAMES`.
        """

    # ---- neighbourhood ---------------------------------------------------------------
    def height_normal(self, height: Scalar, factor: Scalar, wrap: bool = True) -> Vector:
        """Coarse normal normalize(−S_x h, −S_y h, factor) of the height field (module doc)."""


def missing_ops(ops: object) -> Sequence[str]:
    """Names of the ops of the protocol that ``ops`` lacks (empty when complete)."""
    names = [n for n in vars(Ops) if not n.startswith("_") and callable(getattr(Ops, n))]
    return [n for n in names if not callable(getattr(ops, n, None))]
