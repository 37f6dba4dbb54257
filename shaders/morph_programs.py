# SPDX-License-Identifier: GPL-3.0-or-later
"""The per-texel morph programs of MatMorpher (paper §5, docs/design/formulas.md). Uses no bpy.

Every function takes an :class:`~.ops.Ops` backend first and only calls its
methods (see the rules in :mod:`shaders.ops`); static configuration comes in a
:class:`MorphConfig`. Entry points:

- :func:`morph_grid` — the preview-grid path: p1 = f_S⁻¹(q) is given (the
  rasterised rest-position attribute in Blender, ``inverse_warp.rasterized_inverse``
  in NumPy); α = α_S(p1); p2 = f(p1) from the ``warp`` displacement image.
- :func:`morph_uv` — any UV-mapped object: p1 from damped Newton steps on
  p + α_S(p)(f(p) − p) = q (:func:`inverse_newton`; or the fixed-point iteration
  p ← q − α_S(p)(f(p) − p), :func:`inverse_fixed_point`), then as above.
- :func:`morph_texel` — the blend of A at p1 and B at p2 with a given α (what both
  paths end with; the NumPy bake calls it with p2 = ``evaluate_grid(target, p1)``).
- :func:`grid_vertex` — where a preview-grid vertex goes (f_S, and the height blended with the
  shading's ratio), traced into the geometry-nodes group that displaces the grid.

Modes (docs/design/formulas.md, warp): ``linear`` — per-texel lerp at q, no warp (the Mix-node
baseline); ``warp`` — the same plain blends, A fetched at p1 and B at p2;
``full`` — warp + histogram-aware albedo (§5.1, Alg. 1) + roughness in squared
space + normal reorientation (§5.2, Alg. 2). Height and metallic blend linearly in
every mode; the normal of ``linear``/``warp`` is the normalised lerp.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .ops import Ops, image_name

MODES = ("full", "warp", "linear")
#: How the full mode's blend ratio varies over the surface: "height" — each texel changes from A to
#: B around its own time τ (B's raised structures emerge out of A: a front, not a fade; the
#: product's default, matmorpher_addon/morph/transition.py); "uniform" — the paper's blend, ratio α everywhere.
TRANSITIONS = ("height", "uniform")
#: Width w of a texel's change in α under the "height" transition: β goes from 0 to 1 while α
#: crosses [τ(1 − w), τ(1 − w) + w]. w ≥ 0.21 keeps a texel's ratio from moving by more than ¼
#: between two of 30 frames (smoothstep's slope is at most 1.5/w): no popping.
TRANSITION_WIDTH = 0.25
COLOR_SPACES = ("rgb", "ycbcr")
ALPHA_SOURCES = ("value", "image")
UV_INVERSES = ("newton", "fixed_point")

#: Step (UV) of the forward differences that give the warp image's Jacobian in the Newton
#: inverse: inside one texel of any warp image up to 2K, where the bilinear image is affine per axis.
NEWTON_DIFF = 1.0 / 4096.0
#: Longest Newton step (UV): far from the solution the linearisation is not trusted further.
NEWTON_MAX_STEP = 0.02
#: Smallest determinant the Newton step divides by (the transport keeps det ≥ 0.05 on the α path).
NEWTON_MIN_DET = 0.05

#: Below this sin θ the slerp falls back to a normalised lerp (θ < 0.0057°).
SLERP_EPS = 1e-4


@dataclass(frozen=True)
class MorphConfig:
    """Static choices that fix the program's graph (changing one rebuilds a node group).

    ``height_factor_a``/``_b`` are the materials' height factors h (paper §5.2.1):
    the coarse normal of a height map H is normalize(−S_x H, −S_y H, h), so the
    *geometric* height is H/h. They change only when a material changes. α never
    appears here: it is always a value.
    """

    mode: str = "full"
    color_space: str = "rgb"
    wrap: bool = True
    """Materials tile (Repeat) or not (Extend); also the borders of height_normal."""
    alpha_source: str = "value"
    """"value": α is the value passed in (socket, attribute, array); "image": α = α_S(p)
    sampled from the ``alpha`` image at p (the passed α is ignored)."""
    uv_inverse: str = "newton"
    """how the UV path inverts f_S: "newton" (damped Newton steps with the warp image's Jacobian,
    the default) or "fixed_point" (p ← q − α_S(p) D(p), converges only where α|∇D| < 1)."""
    newton_iterations: int = 4
    """Newton steps of the UV path (3 warp samples each). On the default grids of three shared pairs at
    1K the error against the exact inverse is the same for 4 as for 6 (mean ≤ 0.21, p99 ≤ 1.13 texel:
    the warp image's own resolution); bench_uv_inverse.py."""
    fixed_point_iterations: int = 16
    height_factor_a: float = 1.0
    height_factor_b: float = 1.0
    transition: str = "uniform"
    """full mode only: "uniform" (the paper's blend, ratio α at every texel; the default of the
    programs) or "height" (:func:`transition_ratio`: each texel changes around its time τ, the third
    channel of the ``warp`` image; the product's default, ``MorphSettings.transition``)."""
    transition_width: float = TRANSITION_WIDTH

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, not {self.mode!r}")
        if self.color_space not in COLOR_SPACES:
            raise ValueError(f"color_space must be one of {COLOR_SPACES}, not {self.color_space!r}")
        if self.alpha_source not in ALPHA_SOURCES:
            raise ValueError(f"alpha_source must be one of {ALPHA_SOURCES}, not {self.alpha_source!r}")
        if self.fixed_point_iterations < 0:
            raise ValueError("fixed_point_iterations must be >= 0")
        if self.uv_inverse not in UV_INVERSES:
            raise ValueError(f"uv_inverse must be one of {UV_INVERSES}, not {self.uv_inverse!r}")
        if self.newton_iterations < 0:
            raise ValueError("newton_iterations must be >= 0")
        if not (self.height_factor_a > 0 and self.height_factor_b > 0):
            raise ValueError("height factors must be > 0")
        if self.transition not in TRANSITIONS:
            raise ValueError(f"transition must be one of {TRANSITIONS}, not {self.transition!r}")
        if not 0.0 < self.transition_width <= 1.0:
            raise ValueError("transition_width must be in (0, 1]")

    @property
    def structured(self) -> bool:
        """The full mode with the "height" transition: the programs read τ from the ``warp`` image."""
        return self.mode == "full" and self.transition == "height"

    def images(self) -> tuple[str, ...]:
        """The image names the programs of this configuration sample (grid or UV path)."""
        per = ("rmh", "detail", f"gauss_{self.color_space}") if self.mode == "full" else ("albedo", "normal", "rmh")
        names = [f"{m}.{w}" for m in ("A", "B") for w in per]
        if self.mode != "linear":
            names.append("warp")
        if self.alpha_source == "image":
            names.append("alpha")
        return tuple(names)

    def luts(self) -> tuple[str, ...]:
        """The lookup tables the programs of this configuration read."""
        if self.mode != "full":
            return ()
        return (f"A.lut_{self.color_space}", f"B.lut_{self.color_space}", "T")


@dataclass
class Fetch:
    """The images of one material fetched at one point (None where the mode needs none)."""

    roughness: Any
    metallic: Any
    height: Any
    albedo: Any = None
    normal: Any = None
    gauss: Any = None
    detail: Any = None


@dataclass
class MorphOutputs:
    """The five morphed maps at one texel: albedo (sRGB-encoded vector), normal (unit
    tangent-space vector, OpenGL), roughness, metallic, height (scalars)."""

    albedo: Any
    normal: Any
    roughness: Any
    metallic: Any
    height: Any


# ---------------------------------------------------------------- α and the warp
def alpha_at(ops: Ops, p, alpha, config: MorphConfig):
    """α at point p, clamped to [0, 1]: the passed value, or α_S(p) from the ``alpha`` image."""
    if config.alpha_source == "image":
        alpha = ops.separate(ops.sample("alpha", p, config.wrap))[0]
    return ops.clamp(alpha, 0.0, 1.0)


def warp_forward(ops: Ops, p1):
    """p2 = f(p1) = p1 + D(p1), D = the ``warp`` displacement image (offsets, docs/design/formulas.md, warp).

    The image's third channel holds τ (:func:`transition_ratio`), not an offset; it lands in
    p2's third component, which sampling ignores (images are read at (u, v))."""
    return ops.vadd(p1, ops.sample("warp", p1, False))


def transition_ratio(ops: Ops, p1, alpha, config: MorphConfig):
    """The blend ratio β at a texel: α itself (the paper's uniform blend), or under the "height"
    transition β = smoothstep(clamp((α − τ·(1 − w))/w)) with τ = the ``warp`` image's third channel
    at p1 (matmorpher_addon/morph/transition.py) and w = ``config.transition_width``.

    β is 0 at α = 0 and 1 at α = 1 whatever τ ∈ [0, 1] (endpoints exact; a constant α of 0 or 1
    returns α itself), continuous in α, and rises from 0 to 1 while α crosses an interval of
    length w starting at τ(1 − w). With an α map, α = α_S(p1): the painted value drives the front.
    """
    if not config.structured:
        return alpha
    if isinstance(alpha, (int, float)) and alpha in (0.0, 1.0):
        return alpha
    w = config.transition_width
    tau = ops.separate(ops.sample("warp", p1, False))[2]
    t = ops.clamp(ops.mul(ops.sub(alpha, ops.mul(tau, 1.0 - w)), 1.0 / w), 0.0, 1.0)
    return ops.mul(ops.mul(t, t), ops.sub(3.0, ops.mul(2.0, t)))


def warp_partial(ops: Ops, p, d, alpha):
    """f_S(p) = p + α·D(p), D(p) = f(p) − p the displacement at p (α already α_S(p)).

    The partial warp of the paper (§5.3): the preview grid's vertices go there
    (:func:`grid_vertex`), and the UV path's Newton inverse solves f_S(p) = q.
    """
    return ops.vadd(p, ops.scale(d, alpha))


def inverse_fixed_point(ops: Ops, q, alpha, config: MorphConfig):
    """p1 ≈ f_S⁻¹(q) by p ← q − α_S(p)·(f(p) − p), starting at p = q (docs/design/formulas.md, warp).

    Unrolled ``config.fixed_point_iterations`` times (a static count). Converges where
    α_S·(f − id) is a contraction; its error against the rasterised inverse is
    measured in tests/engine/morph/test_frame.py.
    """
    p = q
    for _ in range(config.fixed_point_iterations):
        a = alpha_at(ops, p, alpha, config)
        p = ops.vsub(q, ops.scale(ops.sample("warp", p, False), a))
    return p


def inverse_newton(ops: Ops, q, alpha, config: MorphConfig):
    """p1 ≈ f_S⁻¹(q) by damped Newton steps on F(p) = p + α_S(p) D(p) − q, from p = q.

    The Jacobian is I + α ∇D with ∇D from forward differences of the ``warp`` image
    (+:data:`NEWTON_DIFF`, reusing the sample at p that F needs: 3 samples per step; an α
    image's own gradient is left out: a quasi-Newton step there), its determinant floored
    at :data:`NEWTON_MIN_DET` (a fold-free transport keeps it above 0.05 at every α) and
    each step shortened to :data:`NEWTON_MAX_STEP`. Unrolled ``config.newton_iterations``
    times. Unlike the fixed point it converges where the grid compresses or stretches
    strongly (|α ∇D| ≥ 1); measured in ``tests/benchmarks/bench_uv_inverse.py``. (Central
    differences, 5 samples per step, gave the same error: the bilinear warp image is
    affine within a texel, where both differences read the same slope.)
    """
    p = q
    h = NEWTON_DIFF
    ex, ey = ops.vec3(h, 0.0, 0.0), ops.vec3(0.0, h, 0.0)
    inv_h = 1.0 / h
    for _ in range(config.newton_iterations):
        a = alpha_at(ops, p, alpha, config)
        d = ops.sample("warp", p, False)
        F = ops.vsub(warp_partial(ops, p, d, a), q)
        du = ops.vsub(ops.sample("warp", ops.vadd(p, ex), False), d)
        dv = ops.vsub(ops.sample("warp", ops.vadd(p, ey), False), d)
        dux, duy, _ = ops.separate(ops.scale(du, ops.mul(a, inv_h)))
        dvx, dvy, _ = ops.separate(ops.scale(dv, ops.mul(a, inv_h)))
        j00, j11 = ops.add(dux, 1.0), ops.add(dvy, 1.0)      # J = I + α ∇D, columns ∂/∂u, ∂/∂v
        det = ops.max(ops.sub(ops.mul(j00, j11), ops.mul(dvx, duy)), NEWTON_MIN_DET)
        fx, fy, _ = ops.separate(F)
        sx = ops.div(ops.sub(ops.mul(j11, fx), ops.mul(dvx, fy)), det)
        sy = ops.div(ops.sub(ops.mul(j00, fy), ops.mul(duy, fx)), det)
        length = ops.sqrt(ops.add(ops.mul(sx, sx), ops.mul(sy, sy)))
        k = ops.div(NEWTON_MAX_STEP, ops.max(length, NEWTON_MAX_STEP))
        p = ops.vsub(p, ops.scale(ops.vec3(sx, sy, 0.0), k))
    return p


def inverse_uv(ops: Ops, q, alpha, config: MorphConfig):
    """p1 ≈ f_S⁻¹(q) on a UV-mapped object: :func:`inverse_newton` or :func:`inverse_fixed_point`."""
    if config.uv_inverse == "newton":
        return inverse_newton(ops, q, alpha, config)
    return inverse_fixed_point(ops, q, alpha, config)


def srgb_to_linear(ops: Ops, c):
    """The sRGB EOTF per channel (what Blender applies to an sRGB albedo texture): the programs' albedo
    is sRGB-encoded, the Principled BSDF's Base Color linear. The NumPy twin is
    ``matmorpher_addon.io.materials.srgb_to_linear``."""
    out = []
    for x in ops.separate(c):
        lin_lo = ops.mul(x, 1.0 / 12.92)
        lin_hi = ops.power(ops.mul(ops.add(x, 0.055), 1.0 / 1.055), 2.4)
        out.append(ops.select(ops.less_than(x, 0.04045), lin_lo, lin_hi))
    return ops.vec3(*out)


# ---------------------------------------------------------------- fetches
def fetch(ops: Ops, material: str, p, config: MorphConfig) -> Fetch:
    """Sample the images of material ``"A"`` or ``"B"`` that ``config.mode`` needs at p."""
    r, m, h = ops.separate(ops.sample(image_name(material, "rmh"), p, config.wrap))
    f = Fetch(roughness=r, metallic=m, height=h)
    if config.mode == "full":
        f.gauss = ops.sample(image_name(material, f"gauss_{config.color_space}"), p, config.wrap)
        f.detail = ops.normalize(ops.sample(image_name(material, "detail"), p, config.wrap))
    else:
        f.albedo = ops.sample(image_name(material, "albedo"), p, config.wrap)
        f.normal = ops.normalize(ops.sample(image_name(material, "normal"), p, config.wrap))
    return f


# ---------------------------------------------------------------- albedo (§5.1)
def soft_clip(ops: Ops, x, w):
    """Burley's soft-clipping contrast operator S*(x, W) (docs/design/formulas.md), for W ≥ 2/3.

    Only the two branches reachable for a blend of two inputs are built:
    W = √((1−α)² + α²) ≥ 1/√2 > 2/3 for every α, so the ``W < 2/3`` branches of the
    full operator are dead code here (fewer nodes for Eevee). Identity at W = 1.
    """
    u = ops.min(x, ops.sub(1.0, x))
    inv_w = ops.div(1.0, w)
    r_linear = ops.add(ops.mul(ops.sub(u, 0.5), inv_w), 0.5)
    k = ops.div(u, ops.sub(2.0, w))
    r_curve = ops.add(ops.mul(ops.mul(8.0, ops.sub(inv_w, 1.0)), ops.mul(k, k)),
                      ops.mul(ops.sub(3.0, ops.mul(2.0, inv_w)), k))
    in_curve = ops.less_than(u, ops.sub(0.5, ops.mul(0.25, w)))
    r = ops.select(in_curve, r_curve, r_linear)
    return ops.select(ops.less_than(0.5, x), ops.sub(1.0, r), r)


def blend_weight(ops: Ops, alpha):
    """W = √((1 − α)² + α²), the std ratio of a blend of two independent unit Gaussians."""
    b = ops.sub(1.0, alpha)
    return ops.sqrt(ops.add(ops.mul(b, b), ops.mul(alpha, alpha)))


def histogram_channel(ops: Ops, g1, g2, alpha, w, lut1: str, lut2: str, channel: int):
    """Alg. 1 on one channel: g = lerp(G₁, G₂, α); c = T(S*(g, W)); lerp(LUT₁⁻¹(c), LUT₂⁻¹(c), α)."""
    g = ops.mix(g1, g2, alpha)
    c = ops.lut("T", soft_clip(ops, g, w), 0)
    return ops.mix(ops.lut(lut1, c, channel), ops.lut(lut2, c, channel), alpha)


# Full-range BT.601 (docs/design/formulas.md), the inverse of matmorpher_addon.morph.histogram_blend.rgb_to_ycbcr.
def ycbcr_to_rgb(ops: Ops, y, cb, cr):
    """(Y, Cb, Cr) full-range BT.601 (chroma offset ½) to RGB."""
    cb = ops.sub(cb, 0.5)
    cr = ops.sub(cr, 0.5)
    r = ops.add(y, ops.mul(1.402, cr))
    g = ops.sub(ops.sub(y, ops.mul(0.344136, cb)), ops.mul(0.714136, cr))
    b = ops.add(y, ops.mul(1.772, cb))
    return ops.vec3(r, g, b)


def blend_albedo_histogram(ops: Ops, gauss1, gauss2, alpha, config: MorphConfig):
    """Histogram-aware albedo from the gaussianised fetches (paper Alg. 1), clamped to [0, 1]."""
    w = blend_weight(ops, alpha)
    lut1, lut2 = f"A.lut_{config.color_space}", f"B.lut_{config.color_space}"
    a1, a2 = ops.separate(gauss1), ops.separate(gauss2)
    if config.color_space == "rgb":
        chans = [ops.clamp(histogram_channel(ops, a1[c], a2[c], alpha, w, lut1, lut2, c)) for c in range(3)]
        return ops.vec3(*chans)
    y = histogram_channel(ops, a1[0], a2[0], alpha, w, lut1, lut2, 0)
    rgb = ycbcr_to_rgb(ops, y, ops.mix(a1[1], a2[1], alpha), ops.mix(a1[2], a2[2], alpha))
    r, g, b = ops.separate(rgb)
    return ops.vec3(ops.clamp(r), ops.clamp(g), ops.clamp(b))


def blend_roughness_squared(ops: Ops, r1, r2, alpha):
    """r_α = √((1 − α)·r₁² + α·r₂²) (Disney's perceptually linear blend, paper §5.3)."""
    return ops.sqrt(ops.mix(ops.mul(r1, r1), ops.mul(r2, r2), alpha))


# ---------------------------------------------------------------- normals (§5.2)
_Z_FLIP = (-1.0, -1.0, 1.0)


def add_details(ops: Ops, base, detail):
    """RNM addDetails(b, d) = R_b·d, R_b the shortest-arc rotation z → b (docs/design/formulas.md).

    t = b + z, u = (−dₓ, −d_y, d_z), result t·(t·u)/t_z − u: the reflection of u about
    t, so unit b and d give a unit result and no normalize is needed (one node fewer;
    callers pass unit vectors). t_z ≥ 1 for upper-hemisphere b; guarded for safety.
    """
    t = ops.vadd(base, ops.vec3(0.0, 0.0, 1.0))
    u = ops.vmul(detail, ops.vec3(*_Z_FLIP))
    tz = ops.max(ops.separate(t)[2], 1e-6)
    return ops.vsub(ops.scale(t, ops.div(ops.dot(t, u), tz)), u)


def get_details(ops: Ops, base, normal):
    """RNM getDetails(b, n) = R_b⁻¹·n, the exact inverse of :func:`add_details`.

    R_b⁻¹ is the shortest-arc rotation z → (−bₓ, −b_y, b_z), so it is add_details
    with the mirrored base. (Not the paper's literal "apply R(n^h → n) to z", which
    does not round-trip: docs/design/formulas.md.)
    """
    return add_details(ops, ops.vmul(base, ops.vec3(*_Z_FLIP)), normal)


def slerp(ops: Ops, a, b, t):
    """slerp(a, b, t) of unit vectors, normalised; lerp fallback where sin θ < SLERP_EPS."""
    cos_t = ops.clamp(ops.dot(a, b), -1.0, 1.0)
    theta = ops.acos(cos_t)
    s = ops.sin(theta)
    inv_s = ops.div(1.0, ops.max(s, SLERP_EPS))
    w1 = ops.mul(ops.sin(ops.mul(ops.sub(1.0, t), theta)), inv_s)
    w2 = ops.mul(ops.sin(ops.mul(t, theta)), inv_s)
    spherical = ops.vadd(ops.scale(a, w1), ops.scale(b, w2))
    r = ops.vselect(ops.less_than(s, SLERP_EPS), ops.vmix(a, b, t), spherical)
    return ops.normalize(r)


def blend_height(ops: Ops, h1, h2, alpha):
    """h_α = (1 − α)·H₁ + α·H₂: the morphed height map (linear in every mode, paper §5.3)."""
    return ops.mix(h1, h2, alpha)


def geometric_height(ops: Ops, h1, h2, alpha, config: MorphConfig):
    """(1 − α)·H₁/h₁ + α·H₂/h₂: the morphed height surface in normal units.

    Dividing each map by its height factor makes the coarse normal of each endpoint
    exactly that material's n^h (so α = 0, 1 return the inputs), and in between it is
    the normal of the linearly interpolated geometry (paper Fig. 6).
    """
    return ops.mix(ops.mul(h1, 1.0 / config.height_factor_a),
                   ops.mul(h2, 1.0 / config.height_factor_b), alpha)


def blend_normal_reoriented(ops: Ops, d1, d2, h1, h2, alpha, config: MorphConfig):
    """n_α = addDetails(n^h_α, slerp(d₁, d₂, α)), n^h_α the coarse normal of h_α (Alg. 2)."""
    coarse = ops.height_normal(geometric_height(ops, h1, h2, alpha, config), 1.0, config.wrap)
    return add_details(ops, coarse, slerp(ops, d1, d2, alpha))


# ---------------------------------------------------------------- whole texel
def morph_texel(ops: Ops, p1, p2, alpha, config: MorphConfig) -> MorphOutputs:
    """Blend A at p1 with B at p2 with ratio α (already α_S(p1), clamped) — or, under the "height"
    transition, with the per-texel ratio β of :func:`transition_ratio`."""
    alpha = transition_ratio(ops, p1, alpha, config)
    f1 = fetch(ops, "A", p1, config)
    f2 = fetch(ops, "B", p2, config)
    metallic = ops.mix(f1.metallic, f2.metallic, alpha)
    height = blend_height(ops, f1.height, f2.height, alpha)
    if config.mode == "full":
        albedo = blend_albedo_histogram(ops, f1.gauss, f2.gauss, alpha, config)
        roughness = blend_roughness_squared(ops, f1.roughness, f2.roughness, alpha)
        normal = blend_normal_reoriented(ops, f1.detail, f2.detail, f1.height, f2.height, alpha, config)
    else:
        albedo = ops.vmix(f1.albedo, f2.albedo, alpha)
        roughness = ops.mix(f1.roughness, f2.roughness, alpha)
        normal = ops.normalize(ops.vmix(f1.normal, f2.normal, alpha))
    return MorphOutputs(albedo=albedo, normal=normal, roughness=roughness, metallic=metallic, height=height)


def morph_grid(ops: Ops, p1, alpha, config: MorphConfig, p2=None) -> MorphOutputs:
    """Preview-grid path: p1 = f_S⁻¹(q) given; α = α_S(p1); p2 = f(p1).

    ``p2`` may be given too — the rasterised *target*-position attribute of the
    displaced grid, which is f on the same triangles as p1 and so makes α = 1 return
    B exactly (the NumPy bake does the same); otherwise p2 comes from the ``warp``
    displacement image (bilinear f: within ~0.1 texel of the triangles on a coarse
    grid). In ``linear`` mode p1 must be q itself (no warp; ``warp`` is not read).
    """
    a = alpha_at(ops, p1, alpha, config)
    if config.mode == "linear":
        p2 = p1
    elif p2 is None:
        p2 = warp_forward(ops, p1)
    return morph_texel(ops, p1, p2, a, config)


@dataclass
class GridVertex:
    """Where a preview-grid vertex goes: its UV offset f_S(p) − p (z = 0) and the morphed height h_α."""

    offset: Any
    height: Any


def grid_vertex(ops: Ops, p, fp, alpha, config: MorphConfig) -> GridVertex:
    """The preview grid's displacement at a vertex: rest position p, target f(p) (both given per vertex).

    α = α_S(p) is clamped to [0, 1]; the vertex moves to :func:`warp_partial` with the exact
    D(p) = f(p) − p (not the ``warp`` image: the vertex carries f(p)), and its height is
    :func:`blend_height` of A's height at p and B's at f(p) (the ``rmh`` images' third channel)
    with the ratio the shading uses there, :func:`transition_ratio` at p (a grid vertex's rest
    position is its p₁): α itself, or under the "height" transition β from τ, the ``warp``
    image's third channel at p, so the silhouette shows the same front as the shading.
    Rasterising the displaced grid then interpolates p to f_S⁻¹(q), the exact inverse
    :func:`morph_grid` reads. The geometry-nodes group traces this program.
    """
    a = ops.clamp(alpha, 0.0, 1.0)
    moved = warp_partial(ops, p, ops.vsub(fp, p), a)
    h1 = ops.separate(ops.sample(image_name("A", "rmh"), p, config.wrap))[2]
    h2 = ops.separate(ops.sample(image_name("B", "rmh"), fp, config.wrap))[2]
    beta = transition_ratio(ops, p, a, config)
    return GridVertex(offset=ops.vsub(moved, p), height=blend_height(ops, h1, h2, beta))


def morph_uv(ops: Ops, q, alpha, config: MorphConfig) -> MorphOutputs:
    """Any UV-mapped object: p1 from :func:`inverse_uv` at the UV q, then :func:`morph_grid`."""
    p1 = q if config.mode == "linear" else inverse_uv(ops, q, alpha, config)
    return morph_grid(ops, p1, alpha, config)
