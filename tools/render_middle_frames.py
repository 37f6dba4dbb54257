# SPDX-License-Identifier: GPL-3.0-or-later
"""The middle frames at full size: α = 0.25 / 0.5 / 0.75, MatMorpher beside the linear mix.

For each pair of material folders, computes the transport with the default settings
(the whole pipeline a user runs: contours, transport, morph), bakes the albedo at
α = 0.25, 0.5 and 0.75 in ``full`` mode and in ``linear`` mode, crops one
``--crop``² region at full resolution (no downscaling: tearing, smearing and
softness stay visible) and writes one PNG per pair plus a combined sheet:
rows = pairs × (MatMorpher, linear), columns = A, α = 0.25, 0.5, 0.75, B.

Usage (from the repository root)::

    .venv/bin/python tools/render_middle_frames.py [--pairs A:B,C:D,...] [--resolution 1024]
        [--crop 256] [--out docs/images/middle_frames.jpg] [--settings '{"stiffness": 1000}'] [--per-pair]

``--settings``: JSON of :class:`TransportSettings` fields, to compare energies by eye.
About 20 s per pair at 1K on two cores.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "materials"
DEFAULT_PAIRS = "paving_stones_130:metal_plates_006,facade_005:mossy_bricks_075b,wood_floor_040:chainmail_004"
ALPHAS = (0.25, 0.5, 0.75)


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pairs", default=DEFAULT_PAIRS,
                   help="comma-separated A:B pairs of material folders (names under ../shared/materials or paths)")
    p.add_argument("--resolution", type=int, default=1024, help="working resolution of the morph")
    p.add_argument("--crop", type=int, default=256, help="side of the full-resolution crop, in texels")
    p.add_argument("--at", default="0.5,0.5", help="centre of the crop in UV")
    p.add_argument("--out", type=Path, default=REPO / "docs" / "images" / "middle_frames.jpg",
                   help="the sheet (.jpg: quality 90, a tenth of the PNG's size for these photographs; or .png)")
    p.add_argument("--settings", default="{}", help="JSON of TransportSettings fields (default: the defaults)")
    p.add_argument("--per-pair", action="store_true", help="also write one PNG per pair beside --out")
    return p.parse_args(argv)


def _folder(name: str) -> Path:
    p = Path(name)
    return p if p.is_dir() else SHARED / name


def _crop(img: np.ndarray, crop: int, at: tuple[float, float]) -> np.ndarray:
    h, w = img.shape[:2]
    c = min(crop, h, w)
    x0 = int(np.clip(at[0] * w - c / 2, 0, w - c))
    y0 = int(np.clip((1.0 - at[1]) * h - c / 2, 0, h - c))
    return img[y0:y0 + c, x0:x0 + c]


def render_pair(a_dir: Path, b_dir: Path, args, settings) -> tuple[np.ndarray, str]:
    from matmorpher.matmorpher_addon.morph import frame as morph
    from matmorpher.matmorpher_addon import transport as tg
    from matmorpher.matmorpher_addon.transport.grid_geometry import distortion_report
    from matmorpher.matmorpher_addon.io.materials import load_pair

    a, b = load_pair(a_dir, b_dir, resolution=args.resolution)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = tg.transport_between(a, b, settings)
    report = distortion_report(res.target)
    line = (f"{a_dir.name} -> {b_dir.name}: transport {time.perf_counter() - t0:.1f} s, registration "
            f"{res.registration / max(res.registration_identity, 1e-12):.2f}x identity, {report.summary()}")
    at = tuple(float(x) for x in args.at.split(","))
    pre_a, pre_b = morph.precompute(a), morph.precompute(b)
    rows = []
    for mode in ("full", "linear"):
        tiles = [_crop(a.albedo, args.crop, at)]
        for al in ALPHAS:
            m = morph.morph_frame(a, b, res.target, al, morph.MorphSettings(mode=mode), pre_a, pre_b)
            tiles.append(_crop(m.albedo, args.crop, at))
        tiles.append(_crop(b.albedo, args.crop, at))
        gap = np.ones((tiles[0].shape[0], 4, 3), np.float32)
        rows.append(np.concatenate(sum(([t[..., :3], gap] for t in tiles), [])[:-1], axis=1))
    hgap = np.ones((4, rows[0].shape[1], 3), np.float32)
    return np.concatenate([rows[0], hgap, rows[1]], axis=0), line


def save_sheet(sheets: list, out: Path, gap: int) -> None:
    """Stack the (H, W, 3) float ``sheets`` top to bottom, ``gap`` white rows apart, into ``out``
    (JPEG at quality 90 for .jpg/.jpeg, else 8-bit PNG)."""
    from matmorpher.matmorpher_addon.io.images import write_image

    space = np.ones((gap, sheets[0].shape[1], 3), np.float32)
    sheet = np.clip(np.concatenate(sum(([s, space] for s in sheets), [])[:-1], axis=0), 0, 1)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() in (".jpg", ".jpeg"):
        from PIL import Image

        Image.fromarray((sheet * 255 + 0.5).astype(np.uint8)).save(out, quality=90)
    else:
        write_image(out, sheet, "png8")


def main(argv=None) -> int:
    args = parse_args(argv)
    from matmorpher.matmorpher_addon import transport as tg
    from matmorpher.matmorpher_addon.io.images import write_image

    settings = tg.TransportSettings(**json.loads(args.settings))
    sheets = []
    for pair in args.pairs.split(","):
        a_name, b_name = pair.split(":")
        img, line = render_pair(_folder(a_name), _folder(b_name), args, settings)
        print(line, flush=True)
        sheets.append(img)
        if args.per_pair:
            out = args.out.with_name(f"{args.out.stem}_{Path(a_name).name}_{Path(b_name).name}.png")
            write_image(out, np.clip(img, 0, 1), "png8")
    save_sheet(sheets, args.out, gap=12)
    print(f"wrote {args.out} (rows per pair: MatMorpher, linear; columns: A, α = "
          f"{', '.join(str(a) for a in ALPHAS)}, B)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
