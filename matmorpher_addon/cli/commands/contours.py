# SPDX-License-Identifier: GPL-3.0-or-later
"""``matmorpher contours MATERIAL_OR_IMAGE [--channels ...] [--json OUT] [--png OUT]`` (docs/design/product.md). Uses no bpy.

A folder is a material (its selected channels θ; default ``auto``: the channels
whose contours carry the material's structure, see ``contours.extraction.choose_channels``);
a single image file is one greyscale channel (its luma if it has colour). Each
channel is detected at three scales (1, 1/2, 1/4; ``--scales 1`` for the single
scale). The report gives the channels used, curves and points per channel and
scale, and a warning naming the flags to try when there are fewer than a few
thousand points. ``--json`` writes
``{"image_size": [W, H], "curves": [[[x, y], ...], ...]}`` in pixel units of the
detection image, x = column, y = row, pixel centres at integers (the IPOL
convention); ``--png`` draws the curves over the channel.
"""

from __future__ import annotations

from pathlib import Path

from ...errors import MatMorpherError
from ..output_paths import check_output_file


def add_parser(subparsers) -> None:
    """Add ``matmorpher contours`` to the sub-command parsers ``subparsers`` (its ``func`` is :func:`run`)."""
    p = subparsers.add_parser(
        "contours", help="detect the smooth contours D(M, θ) of a material or of one image",
        description="Detect the smooth contours (Grompone von Gioi & Randall, IPOL 2016) that guide the "
                    "transport: of the selected channels of a material folder, or of one greyscale image.")
    p.add_argument("source", metavar="MATERIAL_OR_IMAGE", help="material folder or one image file")
    p.add_argument("--channels", default="auto",
                   help="'auto' (default: the channels whose contours explain most of their gradient energy) or "
                        "comma-separated channels of a material: albedo, roughness, metallic, normal, height; "
                        "ignored for a single image")
    p.add_argument("--scales", default="1,2,4",
                   help="downsampling factors of the multi-scale detection, comma-separated, 1 included "
                        "(default 1,2,4; 1: the single-scale detector)")
    p.add_argument("--json", metavar="OUT", help="write the curves as JSON (pixel units, x = column, y = row)")
    p.add_argument("--png", metavar="OUT", help="write a PNG of the curves drawn over the channel")
    p.add_argument("--q", type=float, default=2.0, help="quantisation parameter Q in 8-bit levels (default 2)")
    p.add_argument("--max-size", type=int, default=1024,
                   help="long side of the detection image; larger inputs are downsampled (default 1024)")
    p.add_argument("--spacing", type=float, default=0.0,
                   help="resample the curves at this spacing in pixels (default 0: the detector's points)")
    p.add_argument("--no-tileable", action="store_true",
                   help="the texture does not tile: filter with mirrored borders instead of wrap-around")
    p.set_defaults(func=run, idle_blas_threads=True)  # no dense linear algebra (cli._idle_blas_threads)


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    from ...atomic import atomic_output

    with atomic_output(path) as tmp:
        tmp.write_bytes(data)


def draw_curves(grey01: np.ndarray, curves: list[np.ndarray]) -> np.ndarray:
    """The greyscale image, dimmed, with the curves drawn in red (anti-aliased).

    Parameters
    ----------
    grey01 : (H, W) ndarray
        Values in [0, 1].
    curves : list of (n, 2) ndarray
        Polylines in pixels (x, y); a jump of more than 4 px (a wrap-around) is not drawn.

    Returns
    -------
    (H, W, 3) float32 ndarray
        RGB in [0, 1].
    """
    import numpy as np

    from skimage.draw import line_aa

    h, w = grey01.shape
    rgb = np.repeat((0.25 + 0.5 * np.clip(grey01, 0.0, 1.0))[..., None], 3, axis=2).astype(np.float32)
    colour = np.array([1.0, 0.15, 0.1], np.float32)
    for c in curves:
        p = np.round(c).astype(np.int64)
        for (x0, y0), (x1, y1), (fx0, fy0), (fx1, fy1) in zip(p[:-1], p[1:], c[:-1], c[1:]):
            if abs(fx1 - fx0) > 4 or abs(fy1 - fy0) > 4:  # a wrap-around jump, not a segment
                continue
            rr, cc, val = line_aa(int(y0), int(x0), int(y1), int(x1))
            ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
            rr, cc, val = rr[ok], cc[ok], val[ok].astype(np.float32)[:, None]
            rgb[rr, cc] = rgb[rr, cc] * (1 - val) + colour * val
    return rgb


def parse_scales(text: str) -> tuple[int, ...]:
    """The ``--scales`` value: comma-separated whole downsampling factors, 1 among them.

    Parameters
    ----------
    text : str

    Returns
    -------
    tuple of int
        The factors, sorted, each once.

    Raises
    ------
    MatMorpherError
        Not whole numbers, a factor below 1, or no factor 1.
    """
    try:
        scales = tuple(int(t) for t in str(text).split(",") if t.strip())
    except ValueError:
        raise MatMorpherError(f"--scales {text}: give whole downsampling factors, e.g. 1,2,4") from None
    if 1 not in scales or any(f < 1 for f in scales):
        raise MatMorpherError(f"--scales {text}: the factors must include 1 and be >= 1, e.g. 1,2,4")
    return tuple(sorted(set(scales)))


#: the CLI's words for the settings ``contours.report.low_points_advice`` suggests
CLI_WORDS = {
    "channels": lambda v: "--channels " + ",".join(v),
    "q": lambda v: f"--q {v:g}",
    "max_size": lambda v: f"--max-size {v}",
}


def run(args) -> int:
    """Run ``matmorpher contours`` with the parsed ``args``; returns the exit status."""
    import numpy as np

    from ...contours.report import report_lines
    from ...contours.extraction import channel_image, downsample, image_contours, material_contours, parse_channel_choice
    from ...io.curves_json import curves_json
    from ...io.images import read_image, write_image
    from .. import imports_done

    imports_done()
    src = Path(args.source)
    tileable = not args.no_tileable
    if args.json:
        check_output_file(args.json, "--json")
    if args.png:
        check_output_file(args.png, "--png", (".png",))
    scales = parse_scales(args.scales)
    if src.is_dir():
        from ...io.materials import load_material

        names = parse_channel_choice(args.channels)
        m = load_material(src)
        res = material_contours(m, names, max_size=args.max_size, tileable=tileable, spacing_px=args.spacing,
                                Q=args.q, scales=scales)
        back = None
        if args.png:
            g, _ = channel_image(m, (res.channels or ("albedo",))[0])
            back = downsample(g, args.max_size, wrap=tileable)
            back = (back - back.min()) / max(float(back.max() - back.min()), 1e-12)
        what = f"{m.info.name or src.name} [{', '.join(res.channels) or 'no channel'}]"
    elif src.is_file():
        pixels, info = read_image(src)
        c = pixels.shape[2]
        grey = pixels[..., :3] @ np.array([0.2126, 0.7152, 0.0722], np.float32) if c >= 3 else pixels[..., 0]
        res = image_contours(grey, bit_depth=info.bit_depth, max_size=args.max_size, tileable=tileable,
                             spacing_px=args.spacing, Q=args.q, name=str(src), scales=scales)
        back = downsample(grey, args.max_size, wrap=tileable) if args.png else None
        what = str(src)
    else:
        raise MatMorpherError(f"{src}: no such file or folder; give a material folder or an image file")
    W, H = res.image_size
    if args.json:
        _atomic_write_bytes(Path(args.json), curves_json((W, H), res.curves_px))
    if args.png:
        write_image(args.png, draw_curves(back, res.curves_px), "png8")
    n_pts = int(sum(c.shape[0] for c in res.curves_px))
    print(f"{what}: {len(res.curves_px)} curves, {n_pts} points, detection image {W}x{H}, {res.time_s:.2f} s")
    for line in report_lines(res, words=CLI_WORDS, Q=args.q):
        print(line)
    return 0
