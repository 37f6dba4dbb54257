# SPDX-License-Identifier: GPL-3.0-or-later
"""README picture: contours of a noisy road (procedural painted lines on asphalt grain, top) and of rock
terraces (bottom), single scale beside multi-scale, drawn over the image.

    python tools/render_contours_multiscale.py [--out docs/images/contours_multiscale.png] [--noise 35]
        [--terrace-noise 20]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "support"))  # procedural_edges: test images with known edges


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "docs" / "images" / "contours_multiscale.png"))
    ap.add_argument("--noise", type=float, default=35.0, help="grain σ in 0-255 levels (default 35)")
    ap.add_argument("--terrace-noise", type=float, default=20.0, help="grain σ of the terraces (default 20)")
    ap.add_argument("--size", type=int, default=512, help="side of each panel: the top-left part of the 512 px images")
    args = ap.parse_args(argv)

    from matmorpher.matmorpher_addon.cli.commands.contours import draw_curves
    from matmorpher.matmorpher_addon.io.images import write_image
    from matmorpher.matmorpher_addon.contours.multiscale import multiscale_contours
    from procedural_edges import edge_scores, painted_lines, terraces

    rows = []
    n = int(args.size)
    for e in (painted_lines(512, noise=args.noise, seed=1), terraces(512, noise=args.terrace_noise, seed=1, step=60.0)):
        lo, hi = np.percentile(e.image, [0.5, 99.5])  # the terraces span more than 0-255: shown stretched
        grey = np.clip((e.image - lo) / max(hi - lo, 1e-9), 0.0, 1.0)[:n, :n]
        panels = []
        for scales in ((1,), (1, 2, 4)):
            res = multiscale_contours(e.image, Q=2.0, wrap=True, scales=scales)
            s = edge_scores(res.curves, e.edges, e.image.shape)
            k = int(sum(c.shape[0] for c in res.curves))
            print(f"{e.kind}, grain {e.noise:g}, scales {scales}: {len(res.curves)} curves, {k} points, "
                  f"recall {s.recall:.2f}, precision {s.precision:.2f} (within 1 px, whole 512 px image)")
            # the top-left quarter, drawn at full resolution (curves cut at the panel's side)
            panels.append(draw_curves(grey, [c for c in res.curves if (c < n).any()]))
        gap = np.ones((n, 8, 3), np.float32)
        rows.append(np.concatenate([panels[0], gap, panels[1]], axis=1))
    hgap = np.ones((8, rows[0].shape[1], 3), np.float32)
    write_image(args.out, np.concatenate([rows[0], hgap, rows[1]], axis=0), "png8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
