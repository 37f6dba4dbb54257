# SPDX-License-Identifier: GPL-3.0-or-later
"""The in-memory SVBRDF record shared by every engine stage. Uses no bpy.

A material is five maps on one texel grid (docs/design/formulas.md, conventions), float32 arrays indexed
``[row, col(, channel)]`` with row 0 at the top:

- ``albedo``    (H, W, 3), sRGB-encoded values in [0, 1], as artists author them;
- ``normal``    (H, W, 3), unit tangent-space vectors, OpenGL (+Y) convention;
- ``roughness`` (H, W), ``metallic`` (H, W), ``height`` (H, W), all in [0, 1].

``info`` records where each map came from and what the loader had to do, so that
``matmorpher info`` and the Blender reports can say it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

MAP_NAMES = ("albedo", "normal", "roughness", "metallic", "height")
SCALAR_MAPS = ("roughness", "metallic", "height")


@dataclass
class MaterialInfo:
    """What the loader found and did (``matmorpher info``, docs/design/product.md)."""

    name: str = ""
    maps: dict[str, str] = field(default_factory=dict)
    """map name -> source file, for the maps that were read from a file."""
    bit_depth: dict[str, str] = field(default_factory=dict)
    """map name -> storage format of its file ("uint8", "uint16", "half", "float")."""
    source_resolution: dict[str, tuple[int, int]] = field(default_factory=dict)
    """map name -> (W, H) of its file, before any resampling to the working grid."""
    normal_convention: str = "opengl"
    """convention of the normal *file* ("opengl" or "directx"); memory is always OpenGL."""
    normal_convention_detected: bool = False
    """True when the convention came from comparing normals with the height gradient."""
    defaults_applied: list[str] = field(default_factory=list)
    """human-readable notes for every map that was defaulted or derived."""
    warnings: list[str] = field(default_factory=list)


@dataclass
class Material:
    """One SVBRDF on one texel grid. See the module docstring for conventions."""

    albedo: np.ndarray
    normal: np.ndarray
    roughness: np.ndarray
    metallic: np.ndarray
    height: np.ndarray
    info: MaterialInfo = field(default_factory=MaterialInfo)

    @property
    def resolution(self) -> tuple[int, int]:
        """(W, H) of the working grid, texels.

        Returns
        -------
        (int, int)
        """
        h, w = self.height.shape
        return (w, h)

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the working grid, NumPy order.

        Returns
        -------
        (int, int)
        """
        return self.height.shape

    def map(self, name: str) -> np.ndarray:
        """One map by name.

        Parameters
        ----------
        name : str
            One of :data:`MAP_NAMES`.

        Returns
        -------
        ndarray
            The map itself (not a copy).
        """
        return getattr(self, name)

    def with_maps(self, **maps: np.ndarray) -> "Material":
        """A copy with some maps replaced (the source record is never edited).

        Parameters
        ----------
        **maps : ndarray
            Map name -> its new array.

        Returns
        -------
        Material
            The new record; the info is shared.
        """
        return replace(self, **maps)

    def validate(self) -> None:
        """Assert the invariants every stage relies on (programming errors, not user ones)."""
        h, w = self.height.shape
        assert self.albedo.shape == (h, w, 3), self.albedo.shape
        assert self.normal.shape == (h, w, 3), self.normal.shape
        for n in SCALAR_MAPS:
            assert getattr(self, n).shape == (h, w), (n, getattr(self, n).shape)
        for n in MAP_NAMES:
            assert getattr(self, n).dtype == np.float32, (n, getattr(self, n).dtype)


def flat_material(height: int, width: int, name: str = "flat") -> Material:
    """A neutral material: grey albedo, flat normal, roughness 0.5, metallic 0, height 0.5.

    Parameters
    ----------
    height, width : int
        The texel grid.
    name : str

    Returns
    -------
    Material
    """
    normal = np.zeros((height, width, 3), np.float32)
    normal[..., 2] = 1.0
    return Material(
        albedo=np.full((height, width, 3), 0.5, np.float32),
        normal=normal,
        roughness=np.full((height, width), 0.5, np.float32),
        metallic=np.zeros((height, width), np.float32),
        height=np.full((height, width), 0.5, np.float32),
        info=MaterialInfo(name=name),
    )
