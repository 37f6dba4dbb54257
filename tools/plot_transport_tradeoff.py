# SPDX-License-Identifier: GPL-3.0-or-later
"""Registration against distortion: the paper's Laplacian energy over λ, the distortion energy over β.

For three shared pairs (1K height contours), solves the transport with

- the Laplacian energy alone (``energy="laplacian"``, the earlier default: no distortion bounds,
  margin 0.002) for λ ∈ {200, 2 000, 20 000, 200 000};
- the default distortion energy for β ∈ {100, 300, 1 000, 3 000, 10 000, 30 000} (λ = 200);
- the authors' weighting (one point: it folds),

and plots the symmetric registration (relative to the identity map's) against the
share of triangles whose area ratio leaves [1/4, 4] (left) and the anisotropy p99
(right). Writes ``docs/images/transport_tradeoff.png`` and prints the table.

Usage (from the repository root; needs matplotlib: ``.venv/bin/pip install matplotlib``)::

    .venv/bin/python tools/plot_transport_tradeoff.py [--out docs/images/transport_tradeoff.png]

About 2–3 minutes on two cores.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "materials"
PAIRS = (("paving_stones_130", "metal_plates_006"), ("facade_005", "mossy_bricks_075b"),
         ("metal_plates_006", "chainmail_004"))
LAMBDAS = (200.0, 2000.0, 20000.0, 200000.0)
STIFFNESSES = (100.0, 300.0, 1000.0, 3000.0, 10000.0, 30000.0)
LEGACY = dict(energy="laplacian", area_bound=0, anisotropy_bound=0, fold_margin=0.002)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "images" / "transport_tradeoff.png")
    args = ap.parse_args(argv)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from matmorpher.matmorpher_addon import transport as tg
    from matmorpher.matmorpher_addon.contours.extraction import material_contours
    from matmorpher.matmorpher_addon.transport.grid_geometry import distortion_report
    from matmorpher.matmorpher_addon.io.materials import load_pair

    def point(P, Q, **kw):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = tg.solve_transport(P, Q, tg.TransportSettings(**kw))
        d = distortion_report(r.target)
        return (1.0 - d.area_in_range, d.anisotropy_p99, r.registration / r.registration_identity)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    colours = ("tab:blue", "tab:orange", "tab:green")
    print(f"{'pair':40s} {'energy':22s} {'outside [1/4,4]':>15s} {'aniso p99':>10s} {'reg/identity':>12s}")
    for (a, b), colour in zip(PAIRS, colours):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")   # the notice that a 2:1 material is tiled to the square
            ma, mb = load_pair(SHARED / a, SHARED / b)   # as the morph loads them
        P = material_contours(ma, ("height",)).points
        Q = material_contours(mb, ("height",)).points
        label = f"{a.split('_')[0]} → {b.split('_')[0]}"
        curves = {
            "laplacian": [point(P, Q, lam=lam, **LEGACY) for lam in LAMBDAS],
            "distortion": [point(P, Q, stiffness=beta) for beta in STIFFNESSES],
            "authors": [point(P, Q, weighting="authors")],
        }
        for name, values, params in (("laplacian", curves["laplacian"], LAMBDAS),
                                     ("distortion", curves["distortion"], STIFFNESSES),
                                     ("authors", curves["authors"], (200.0,))):
            for (out, an, reg), par in zip(values, params):
                key = {"laplacian": "λ", "distortion": "β", "authors": "λ"}[name]
                print(f"{a + ' -> ' + b:40s} {name + ' ' + key + '=' + format(par, 'g'):22s} "
                      f"{100 * out:14.1f}% {an:10.1f} {reg:12.3f}", flush=True)
        for ax, idx in zip(axes, (0, 1)):
            for name, style in (("laplacian", "s--"), ("distortion", "o-"), ("authors", "x")):
                xs = [v[idx] * (100 if idx == 0 else 1) for v in curves[name]]
                ys = [v[2] for v in curves[name]]
                ax.plot(xs, ys, style, color=colour, ms=6,
                        label=f"{label}: " + {"laplacian": "Laplacian, λ 200 → 200k",
                                              "distortion": "distortion, β 100 → 30k",
                                              "authors": "authors' (folds)"}[name])
            default = curves["distortion"][STIFFNESSES.index(1000.0)]
            ax.plot([default[idx] * (100 if idx == 0 else 1)], [default[2]], "*", color=colour, ms=14)
    axes[0].set_xscale("symlog", linthresh=1.0)
    axes[0].set_xlabel("triangles with area ratio outside [1/4, 4] (%)")
    axes[1].set_xscale("log")
    axes[1].set_xlabel("anisotropy σ₁/σ₂, 99th percentile")
    for ax in axes:
        ax.set_ylabel("registration / identity's (lower: better aligned)")
        ax.grid(True, alpha=0.3)
    axes[1].legend(fontsize=7, loc="upper right")
    fig.suptitle("Alignment against distortion (★: the default, β = 1000)", fontsize=11)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
