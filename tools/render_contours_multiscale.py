# SPDX-License-Identifier: GPL-3.0-or-later
"""README picture: contours of a noisy road (procedural painted lines on asphalt grain), single scale
(before issue 13) beside multi-scale (after), drawn over the albedo luma.

    python tools/render_contours_multiscale.py [--out docs/images/contours_multiscale.png] [--noise 35]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "docs" / "images" / "contours_multiscale.png"))
    ap.add_argument("--noise", type=float, default=35.0, help="grain σ in 0-255 levels (default 35)")
    ap.add_argument("--size", type=int, default=512)
    args = ap.parse_args(argv)

    from matmorpher.matmorpher_addon.commands.contours import draw_curves
    from matmorpher.matmorpher_addon.image_io import write_image
    from matmorpher.matmorpher_addon.multiscale_contours import multiscale_contours
    from matmorpher.matmorpher_addon.procedural_edges import edge_scores, painted_lines

    e = painted_lines(args.size, noise=args.noise, seed=1)
    grey = np.clip(e.image / 255.0, 0.0, 1.0)
    panels = []
    for scales in ((1,), (1, 2, 4)):
        res = multiscale_contours(e.image, Q=2.0, wrap=True, scales=scales)
        s = edge_scores(res.curves, e.edges, e.image.shape)
        n = int(sum(c.shape[0] for c in res.curves))
        print(f"scales {scales}: {len(res.curves)} curves, {n} points, recall {s.recall:.2f}, "
              f"precision {s.precision:.2f} (within 1 px)")
        panels.append(draw_curves(grey, res.curves))
    gap = np.ones((args.size, 8, 3), np.float32)
    write_image(args.out, np.concatenate([panels[0], gap, panels[1]], axis=1), "png8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
