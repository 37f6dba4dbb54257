# SPDX-License-Identifier: GPL-3.0-or-later
"""Why a bounded transport registers worse than the authors' onto a sparse target: a picture.

For one pair whose target has far fewer contour points than its source (default
facade_005 → mossy_bricks_075b, 1K height contours: 105k points onto 27k), solves the
transport with the defaults and with the authors' weighting, and draws

- top: a UV crop of B's contour points (orange) with A's points moved by each grid
  (blue): the authors' grid piles A's points onto B's few curves, the default grid
  carries A's structures whole;
- bottom: log₂ of each triangle's area ratio det J over the whole grid (white: 1;
  blue: crushed; red: stretched; the default's bounds are ±1.85), with the share of
  triangles within [¼, 4] and the symmetric registration (relative to the identity).

Writes ``docs/images/sparse_target.png`` and prints the figures.

Usage (from the repository root; needs matplotlib and the shared materials)::

    .venv/bin/python tools/plot_sparse_target.py [--pair facade_005:mossy_bricks_075b] [--out PATH]

About half a minute on two cores.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "materials"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pair", default="facade_005:mossy_bricks_075b",
                    help="A:B, material folders under ../shared/materials (or paths)")
    ap.add_argument("--crop", type=float, nargs=4, default=(0.25, 0.25, 0.45, 0.45), metavar=("U0", "V0", "U1", "V1"),
                    help="UV window of the point plots")
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "images" / "sparse_target.png")
    args = ap.parse_args(argv)
    try:
        a_name, b_name = args.pair.split(":")
    except ValueError:
        print(f"--pair {args.pair!r}: expected A:B (two material folders joined by a colon)")
        return 2
    dirs = [Path(n) if Path(n).is_dir() else SHARED / n for n in (a_name, b_name)]
    missing = [str(d) for d in dirs if not d.is_dir()]
    if missing:
        print(f"--pair: no material folder {', '.join(missing)} (the shared materials live in ../shared/materials)")
        return 2
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from matmorpher.matmorpher_addon import transport as tg
    from matmorpher.matmorpher_addon.contours.extraction import material_contours
    from matmorpher.matmorpher_addon.transport.grid_geometry import distortion_report, triangle_jacobians
    from matmorpher.matmorpher_addon.transport.grid_geometry import evaluate_grid
    from matmorpher.matmorpher_addon.io.materials import load_pair

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the notice that a 2:1 material is tiled to the square
        pair = load_pair(*dirs)   # as the morph loads them
    P, Q = (material_contours(m, ("height",)).points for m in pair)
    grids = {}
    for label, settings in (("default (bounded)", tg.TransportSettings()),
                            ("authors' weighting", tg.TransportSettings(weighting="authors"))):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = tg.solve_transport(P, Q, settings)
        grids[label] = r
        d = distortion_report(r.target)
        print(f"{label}: registration {r.registration:.5f} ({r.registration / r.registration_identity:.3f}x the "
              f"identity), {100 * d.area_in_range:.1f}% of triangles in [1/4, 4], anisotropy p99 "
              f"{d.anisotropy_p99:.1f}, {d.path_folds} triangles fold on the α path")

    u0, v0, u1, v1 = args.crop
    fig, axes = plt.subplots(2, 2, figsize=(10, 9.6))
    for col, (label, r) in enumerate(grids.items()):
        moved = evaluate_grid(r.target, P)
        ax = axes[0, col]
        for X, colour, size in ((moved, "tab:blue", 0.6), (Q, "tab:orange", 2.5)):
            inside = (X[:, 0] >= u0) & (X[:, 0] <= u1) & (X[:, 1] >= v0) & (X[:, 1] <= v1)
            ax.scatter(X[inside, 0], X[inside, 1], s=size, c=colour, linewidths=0)
        ax.set_xlim(u0, u1)
        ax.set_ylim(v0, v1)
        ax.set_aspect("equal")
        ax.set_title(f"{label}: A's points moved (blue), B's (orange)\n"
                     f"registration {r.registration / r.registration_identity:.2f}× the identity's", fontsize=10)
        det = np.linalg.det(triangle_jacobians(r.target))
        N = r.target.shape[0] - 1
        # the two triangles of a cell (all lower ones first, then all upper ones), averaged in log:
        # one value per cell, rows along v
        cell = np.log2(np.clip(det, 1e-6, None)).reshape(2, N, N).mean(axis=0)
        d = distortion_report(r.target)
        ax = axes[1, col]
        im = ax.imshow(np.clip(cell, -4, 4), origin="lower", extent=(0, 1, 0, 1), cmap="RdBu_r", vmin=-4, vmax=4)
        ax.set_title(f"log₂ area ratio per cell\n{100 * d.area_in_range:.0f}% of triangles in [¼, 4]", fontsize=10)
    fig.colorbar(im, cax=fig.add_axes([0.88, 0.06, 0.02, 0.36]), label="log₂ det J (clipped to ±4)")
    fig.suptitle(f"{a_name} → {b_name}: {len(P):,} points onto {len(Q):,}", fontsize=12)
    fig.subplots_adjust(left=0.06, right=0.86, top=0.92, bottom=0.04, hspace=0.25, wspace=0.15)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
