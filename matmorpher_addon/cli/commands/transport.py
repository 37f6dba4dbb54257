# SPDX-License-Identifier: GPL-3.0-or-later
"""``matmorpher transport (A B | --points-a P.txt --points-b Q.txt) ... --out GRID.npz`` (docs/design/product.md). Uses no bpy.

Materials are loaded as a pair on one working grid and their contours detected;
point files hold one ``x y`` per line in [0, 1]² (UV; blank lines and lines
starting with ``#`` are skipped). GRID.npz holds ``target`` (N, N, 2) with
target[l, k] = f(v_kl), v_kl = (k/(N-1), l/(N-1)), plus the solve report
(energy per iteration, time_s, min_jacobian, folds, path_min_jacobian, points_used,
direction, deformation_energy, registration, registration_identity, settings). It is
written to a temporary name in the same folder and then renamed.
"""

from __future__ import annotations

import os
from pathlib import Path

from ...errors import MatMorpherError
from .. import transport_options
from ..output_paths import check_output_file


def add_parser(subparsers) -> None:
    """Add ``matmorpher transport`` to the sub-command parsers ``subparsers`` (its ``func`` is :func:`run`)."""
    p = subparsers.add_parser(
        "transport", help="compute the transport grid from material A to material B (paper §4.2)",
        description="Compute the transport grid f: A -> B from the contours of two materials, or from two "
                    "point files (one 'x y' per line, UV in [0,1]^2).")
    p.add_argument("materials", nargs="*", metavar="A B", help="two material folders (or omit and give point files)")
    p.add_argument("--points-a", metavar="P.txt", help="contour points of A, one 'x y' per line in [0,1]^2")
    p.add_argument("--points-b", metavar="Q.txt", help="contour points of B, one 'x y' per line in [0,1]^2")
    transport_options.add_arguments(p)  # --channels, --grid-size, --lambda, ... (shared with morph, batch)
    p.add_argument("--out", required=True, metavar="GRID.npz", help="output grid file (.npz)")
    p.set_defaults(func=run)


def read_points(path: str | os.PathLike) -> np.ndarray:
    """Points of a text file: one ``x y`` (or ``x,y``) per line in [0, 1]²; blank and ``#`` lines skipped.

    Parameters
    ----------
    path : str or PathLike

    Returns
    -------
    (n, 2) float64 ndarray

    Raises
    ------
    MatMorpherError
        A missing or unreadable file, or a line that is not a point of [0, 1]² (named by its number).
    """
    import numpy as np

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MatMorpherError(f"point file {path}: not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MatMorpherError(f"point file {path}: cannot be read ({exc})") from None
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        parts = stripped.replace(",", " ").split()
        try:
            if len(parts) != 2:
                raise ValueError
            x, y = float(parts[0]), float(parts[1])
        except ValueError:
            raise MatMorpherError(f"point file {path}, line {number}: expected two numbers 'x y', "
                                  f"got {stripped[:60]!r}") from None
        if not (np.isfinite(x) and np.isfinite(y)) or not (0.0 <= x <= 1.0 and 0.0 <= y <= 1.0):
            raise MatMorpherError(f"point file {path}, line {number}: point ({x}, {y}) is outside [0,1]^2 "
                                  f"(points are UV coordinates)")
        rows.append((x, y))
    return np.asarray(rows, dtype=np.float64).reshape(-1, 2)


def save_grid(path: str | os.PathLike, result, settings) -> Path:
    """Write GRID.npz atomically (a temporary file in the same folder, then ``os.replace``).

    Parameters
    ----------
    path : str or PathLike
        The ``.npz`` file.
    result : TransportResult
        The solve: ``target`` and its report.
    settings : TransportSettings
        The settings it was solved with, stored beside it.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    MatMorpherError
        A path that cannot be written (``--out``).
    """
    import numpy as np

    path = check_output_file(path, "--out", (".npz",))
    arrays = dict(
        target=np.asarray(result.target, dtype=np.float64),
        energy=np.asarray(result.energy, dtype=np.float64),
        time_s=np.float64(result.time_s),
        min_jacobian=np.float64(result.min_jacobian),
        folds=np.int64(result.folds),
        points_used=np.asarray(result.points_used, dtype=np.int64),
        direction=np.str_(result.direction),
        deformation_energy=np.float64(result.deformation_energy),
        registration=np.float64(result.registration),
        registration_identity=np.float64(result.registration_identity),
        path_min_jacobian=np.float64(result.path_min_jacobian),
        stiffness=np.float64(settings.stiffness), regularity_energy=np.str_(settings.energy),
        grid_size=np.int64(settings.grid_size), lam=np.float64(settings.lam), mu=np.float64(settings.mu),
        k=np.int64(settings.k), s=np.float64(settings.s), eps=np.float64(settings.eps),
        iterations=np.int64(settings.iterations), boundary=np.str_(settings.boundary),
        weighting=np.str_(settings.weighting),
    )
    from ...atomic import atomic_output

    with atomic_output(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
    return path


def run(args) -> int:
    """Run ``matmorpher transport`` with the parsed ``args``; returns the exit status."""
    from ...transport import solve_transport

    have_files = args.points_a is not None or args.points_b is not None
    if have_files and args.materials:
        raise MatMorpherError("transport: give either two materials A B or --points-a/--points-b, not both")
    if have_files:
        if args.points_a is None or args.points_b is None:
            raise MatMorpherError("transport: --points-a and --points-b go together (give both point files)")
    elif len(args.materials) != 2:
        raise MatMorpherError(f"transport: expected two materials A B (got {len(args.materials)}) "
                              f"or --points-a P.txt --points-b Q.txt")
    out = check_output_file(args.out, "--out", (".npz",))  # before any work
    settings = transport_options.settings_from_args(args)
    if have_files:
        P = read_points(args.points_a)
        Q = read_points(args.points_b)
    else:
        from ...contours.extraction import material_contours
        from ...io.materials import load_pair

        channels = transport_options.channels_from_args(args)
        a, b = load_pair(args.materials[0], args.materials[1])
        P = material_contours(a, channels).points
        Q = material_contours(b, channels).points
    result = solve_transport(P, Q, settings)
    save_grid(out, result, settings)
    print(f"transport {result.direction}: {result.points_used[0]} + {result.points_used[1]} points, "
          f"N={settings.grid_size}, {result.time_s:.2f} s, registration {result.registration:.4g} "
          f"(identity {result.registration_identity:.4g}); "
          + (result.distortion.summary() if result.distortion is not None else f"folds {result.folds}")
          + f" -> {out}")
    return 0
