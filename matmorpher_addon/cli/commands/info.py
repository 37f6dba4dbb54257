# SPDX-License-Identifier: GPL-3.0-or-later
"""``matmorpher info MATERIAL [--json]``: what the loader finds in a material (docs/design/product.md). Uses no bpy."""

from __future__ import annotations

import json

from ... import notices


def add_parser(subparsers) -> None:
    """Add ``matmorpher info`` to the sub-command parsers ``subparsers`` (its ``func`` is :func:`run`)."""
    p = subparsers.add_parser(
        "info", help="show the maps found in a material folder, resolution, bit depth, normal convention",
        description="Show the maps found in a material folder, their resolution and bit depth, the normal "
                    "convention detected and the defaults applied for missing maps.")
    p.add_argument("material", metavar="MATERIAL", help="folder holding the material's maps")
    p.add_argument("--json", action="store_true", help="print a JSON object instead of text")
    p.add_argument("--normal-convention", choices=("auto", "opengl", "directx"), default="auto",
                   help="convention of the normal map file (default: detect)")
    p.set_defaults(func=run)


def material_report(material, normal_convention: str = "auto") -> dict:
    """The ``info`` record of a material, as a JSON-ready dict.

    Parameters
    ----------
    material : path or mapping
        What ``io.materials.load_material`` takes.
    normal_convention : {"auto", "opengl", "directx"}

    Returns
    -------
    dict
        Name, maps, resolution, source resolutions, bit depths, normal convention and where it
        came from, defaults applied, warnings.

    Raises
    ------
    MatMorpherError
        As ``load_material``.
    """
    from ...material import MAP_NAMES
    from ...io.materials import load_material

    with notices.collect(lambda _text: None):  # they are collected in info.warnings and reported below
        m = load_material(material, normal_convention=normal_convention)
    i = m.info
    return {
        "name": i.name,
        "maps": dict(sorted(i.maps.items(), key=lambda kv: MAP_NAMES.index(kv[0]))),
        "resolution": list(m.resolution),
        "source_resolution": {k: list(v) for k, v in i.source_resolution.items()},
        "bit_depth": i.bit_depth,
        "normal_convention": i.normal_convention,
        "normal_convention_source": ("detected" if i.normal_convention_detected else "given")
        if "normal" in i.maps else "none (no normal map)",
        "defaults_applied": i.defaults_applied,
        "warnings": i.warnings,
    }


def run(args) -> int:
    """Run ``matmorpher info`` with the parsed ``args``; returns the exit status."""
    from ...material import MAP_NAMES

    report = material_report(args.material, args.normal_convention)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    w, h = report["resolution"]
    print(f"material   {report['name']}  ({w}x{h})")
    for name in MAP_NAMES:
        if name in report["maps"]:
            sw, sh = report["source_resolution"][name]
            print(f"  {name:<10} {report['maps'][name]}  [{report['bit_depth'][name]}, {sw}x{sh}]")
        else:
            print(f"  {name:<10} (missing)")
    if "normal" in report["maps"]:
        print(f"normal     {report['normal_convention']} ({report['normal_convention_source']})")
    else:  # nothing to detect: "opengl (none (no normal map))" read as if a file had been found
        print("normal     (no normal map file)")
    for d in report["defaults_applied"]:
        print(f"default    {d}")
    for wmsg in report["warnings"]:
        print(f"warning    {wmsg}")
    return 0
