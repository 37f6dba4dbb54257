# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators of the Contours and Transport panels: Compute and Show Contours (paper §4)."""

from __future__ import annotations

import logging
import time

import bpy
import numpy as np
from bpy.types import Operator

from ..matmorpher_addon.errors import MatMorpherError
from ..matmorpher_addon.progress import check, sub_range
from . import sources
from .jobs import JobOperator
from .preview_grid import refresh_preview_target, warp_image_has_transition_times

log = logging.getLogger(__name__)

CONTOURS_NAME = "MatMorpher Contours"


def contour_options(s) -> dict:
    """The contour settings of the Contours panel, in the engine's terms.

    Parameters
    ----------
    s : MatMorpherSettings
        ``Scene.matmorpher``.

    Returns
    -------
    dict
        ``channels`` ("auto" or a tuple of map names), ``Q``, ``max_points`` (None: no cap).

    Raises
    ------
    MatMorpherError
        No channel ticked.
    """
    if 'AUTO' in s.contour_channels:
        channels = "auto"  # Auto wins over channels ticked beside it: it chooses among all of them
    else:
        channels = tuple(c.lower() for c in ("ALBEDO", "ROUGHNESS", "METALLIC", "NORMAL", "HEIGHT")
                         if c in s.contour_channels)
    if not channels:
        raise MatMorpherError("Contours: no channel selected; tick Auto or at least one of albedo, roughness, "
                              "metallic, normal, height")
    return {"channels": channels, "Q": float(s.contour_q),
            "max_points": int(s.contour_max_points) or None}


#: the sidebar's words for the settings ``contours.report.low_points_advice`` suggests
SIDEBAR_WORDS = {
    "channels": lambda v: "Channels: " + " + ".join(c.capitalize() for c in v),
    "q": lambda v: f"Q: {v:g}",
    "max_size": lambda v: f"Working Resolution (Sources): {v}",
}


def contour_report(ca, cb, q: float) -> str:
    """The Contours panel's report of A and B (``contours.report.report_lines``).

    Parameters
    ----------
    ca, cb : ContourResult
        The contours of A and B.
    q : float
        The Q setting, for the advice.

    Returns
    -------
    str
        A "A: ..." and a "B: ..." line, each followed by its indented details.
    """
    from ..matmorpher_addon.contours.report import report_lines

    lines = []
    for label, res in (("A", ca), ("B", cb)):
        body = report_lines(res, words=SIDEBAR_WORDS, Q=q)
        total = next(x for x in body if x.startswith("total: "))
        lines.append(f"{label}: {total[len('total: '):]}")
        lines.extend(f"  {x.strip()}" for x in body if x is not total)
    return "\n".join(lines)


def contour_warnings(report: str) -> list[str]:
    """The warnings of a :func:`contour_report`, each naming its material, for the status bar.

    The report's lines read "warning: only 0 contour points ..." under their material's "A: ..."
    line; the status bar adds its own "Warning:", and without the material the artist cannot
    tell which source to fix.

    Parameters
    ----------
    report : str
        What :func:`contour_report` returned.

    Returns
    -------
    list of str
        "Contours of A: ..." per warning.
    """
    out, side = [], ""
    for line in report.splitlines():
        if not line.startswith(" "):
            side = line.split(":", 1)[0]
        elif "warning" in line:
            text = line.strip()
            text = text[len("warning: "):] if text.startswith("warning: ") else text
            out.append(f"Contours of {side}: {text}")
    return out


def transport_settings(s):
    """The Transport panel's settings as a ``TransportSettings``.

    Parameters
    ----------
    s : MatMorpherSettings
        ``Scene.matmorpher``.

    Returns
    -------
    TransportSettings

    Raises
    ------
    MatMorpherError
        A grid size below 2.
    """
    from ..matmorpher_addon.transport import TransportSettings

    if s.grid_size < 2:
        raise MatMorpherError("Transport: grid size N must be at least 2")
    return TransportSettings(grid_size=int(s.grid_size), lam=float(s.lam), k=int(s.neighbours),
                             s=float(s.s_exponent), iterations=int(s.iterations),
                             boundary=s.boundary.lower(), direction=s.direction.lower(),
                             stiffness=float(s.stiffness))


_MEMO = None
"""The sidebar's :class:`ContourMemo`: *Show Contours* then *Compute Transport* on unchanged
sources and settings detect once."""


def compute_contours(pair, opts, progress, lo=0.0, hi=1.0):
    """Contours of A and B with the sidebar's channels and Q, memoised across operators.

    Parameters
    ----------
    pair : (Material, Material)
    opts : dict
        What :func:`contour_options` returned.
    progress : Progress
    lo, hi : float
        The part of ``progress`` the detection reports on.

    Returns
    -------
    (ContourResult, ContourResult)
        ``contours.extraction.pair_contours``' result.
    """
    global _MEMO
    from ..matmorpher_addon.contours.memo import ContourMemo
    from ..matmorpher_addon.contours.extraction import pair_contours

    if _MEMO is None:
        _MEMO = ContourMemo()
    return pair_contours(*pair, opts["channels"], max_points=opts["max_points"], Q=opts["Q"], tileable=True,
                         progress=sub_range(progress, lo, hi), memo=_MEMO)


def _poll_sources(cls, context) -> bool:
    s = getattr(context.scene, "matmorpher", None)
    if s is None:
        return False
    for side in "ab":
        kind = getattr(s, f"source_{side}_type")
        if kind == 'MATERIAL' and getattr(s, f"source_{side}_material") is None:
            cls.poll_message_set(f"Pick material {side.upper()} (or a folder) in the Sources panel")
            return False
        if kind == 'FOLDER' and not getattr(s, f"source_{side}_dir"):
            cls.poll_message_set(f"Pick folder {side.upper()} (or a material) in the Sources panel")
            return False
    return True


class MATMORPHER_OT_compute_transport(JobOperator, Operator):
    """Detect the contours of A and B and solve the transport grid that carries A's structures onto B's"""

    bl_idname = "matmorpher.compute_transport"
    bl_label = "Compute Transport"
    bl_options = {'REGISTER', 'UNDO'}
    job_label = "MatMorpher transport"

    busy_message = "A solve is running (Esc cancels it)"

    @classmethod
    def poll(cls, context):
        return cls.poll_idle() and _poll_sources(cls, context)

    def prepare(self, context):
        s = context.scene.matmorpher
        spec_a, spec_b = sources.source_specs(s)
        return {
            "specs": (spec_a, spec_b),
            "resolution": int(s.working_resolution),
            "convention": sources.normal_convention(s),
            "contours": contour_options(s),
            "settings": transport_settings(s),
            # a preview made with the "height" transition: its times τ follow the new grid
            "structures": warp_image_has_transition_times(),
        }

    def work(self, p, progress):
        from ..matmorpher_addon.transport import solve_transport

        t0 = time.perf_counter()
        check(progress, 0.0, "loading sources", job="transport")
        pair = sources.load_sources(*p["specs"], p["resolution"], p["convention"])
        ca, cb = compute_contours(pair, p["contours"], progress, 0.05, 0.35)
        # no contours on a side: the engine returns the identity with a warning (docs/design/product.md, bad input)
        result = solve_transport(ca.points, cb.points, p["settings"], progress=sub_range(progress, 0.35, 1.0))
        structures = None
        if p["structures"]:
            from ..matmorpher_addon.morph.transition import structure_signal

            structures = tuple(structure_signal(m.height, m.albedo) for m in pair)
        return {"result": result, "contours": (ca, cb), "time": time.perf_counter() - t0,
                "signature": sources.sources_signature(*p["specs"]), "structures": structures}

    def apply(self, context, out):
        scene = context.scene
        s = scene.matmorpher
        r = out["result"]
        target = np.asarray(r.target, np.float32)
        sources.store_transport(scene, target, direction=str(r.direction), signature=out["signature"])
        ca, cb = out["contours"]
        s.has_transport = True
        s.report_points_a = int(len(ca.points))
        s.report_points_b = int(len(cb.points))
        s.report_energy = float(r.energy[-1]) if len(r.energy) else 0.0
        s.report_time = float(out["time"])
        s.report_min_jacobian = float(r.min_jacobian)
        s.report_folds = int(r.folds)
        s.report_direction = str(r.direction)
        s.report_contours = contour_report(ca, cb, float(s.contour_q))
        if r.folds == 0 and r.path_min_jacobian > 0:
            folds = "no fold-over at any α"
        else:
            folds = f"folds between the endpoints (min Jacobian {r.path_min_jacobian:.3g})"
        rep = r.distortion
        s.report_status = (f"{folds}; {100 * rep.area_in_range:.0f}% of cells within ¼–4× area, "
                           f"anisotropy p99 {rep.anisotropy_p99:.1f}" if rep is not None else folds)
        for w in r.warnings:
            self.warn(str(w))
        if s.report_points_a == 0 or s.report_points_b == 0:
            self.warn("no contours on one side: tick another channel in Contours (e.g. albedo) or lower Q")
        for text in contour_warnings(s.report_contours):
            self.warn(text)
        # A preview made from an older grid follows the new one.
        refresh_preview_target(context, target, out.get("structures"))
        self.report({'INFO'}, f"Transport computed in {out['time']:.1f} s: {s.report_points_a} + "
                              f"{s.report_points_b} contour points, {folds}")
        return {'FINISHED'}


def _contour_mesh(name: str, ca, cb, size: float = 2.0, z: float = 0.002):
    """A mesh of edges: A's contours (attribute matmorpher_source = 0) and B's (= 1), in preview coordinates."""
    verts, edges, side = [], [], []
    for k, res in enumerate((ca, cb)):
        for curve in res.curves_uv:
            c = np.asarray(curve, np.float64)
            if len(c) < 2:
                continue
            start = len(verts)
            xy = (c - 0.5) * size
            verts.extend((x, y, z * (k + 1)) for x, y in xy)
            edges.extend((start + i, start + i + 1) for i in range(len(c) - 1))
            side.extend([k] * len(c))
    me = bpy.data.meshes.get(name)
    if me is None:
        me = bpy.data.meshes.new(name)
    else:
        me.clear_geometry()
    me.from_pydata(verts, edges, [])
    attr = me.attributes.new("matmorpher_source", 'INT', 'POINT')
    if side:
        attr.data.foreach_set("value", np.asarray(side, np.int32))
    me.update()
    return me


class MATMORPHER_OT_show_contours(JobOperator, Operator):
    """Show the contours detected in A and B as an edge object over the preview grid"""

    bl_idname = "matmorpher.show_contours"
    bl_label = "Show Contours"
    bl_options = {'REGISTER', 'UNDO'}
    job_label = "MatMorpher contours"

    busy_message = "Contours are being detected (Esc cancels)"

    @classmethod
    def poll(cls, context):
        return cls.poll_idle() and _poll_sources(cls, context)

    def prepare(self, context):
        s = context.scene.matmorpher
        return {"specs": sources.source_specs(s), "resolution": int(s.working_resolution),
                "convention": sources.normal_convention(s), "contours": contour_options(s)}

    def work(self, p, progress):
        pair = sources.load_sources(*p["specs"], p["resolution"], p["convention"])
        return compute_contours(pair, p["contours"], progress, 0.1, 1.0)

    def apply(self, context, out):
        ca, cb = out
        s = context.scene.matmorpher
        me = _contour_mesh(CONTOURS_NAME, ca, cb)
        obj = s.contours_object
        if obj is None or obj.matmorpher.role != 'CONTOURS':
            obj = bpy.data.objects.get(CONTOURS_NAME)
            if obj is None or obj.matmorpher.role != 'CONTOURS':
                obj = bpy.data.objects.new(CONTOURS_NAME, me)
        obj.data = me
        obj.matmorpher.role = 'CONTOURS'
        obj.show_in_front = True
        obj.color = (1.0, 0.35, 0.1, 1.0)
        if context.scene.collection.objects.get(obj.name) is None and not obj.users_collection:
            context.scene.collection.objects.link(obj)
        preview = s.preview_object
        if preview is not None:
            obj.parent = preview
            obj.matrix_parent_inverse.identity()
            obj.location = (0.0, 0.0, 0.0)
        s.contours_object = obj
        s.report_contours = contour_report(ca, cb, float(s.contour_q))
        for text in contour_warnings(s.report_contours):
            self.warn(text)
        self.report({'INFO'}, f"Contours: {len(ca.points)} points in A, {len(cb.points)} in B")
        return {'FINISHED'}


classes = (MATMORPHER_OT_compute_transport, MATMORPHER_OT_show_contours)
