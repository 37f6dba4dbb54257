# SPDX-License-Identifier: GPL-3.0-or-later
"""The MatMorpher engine, laid out as the pipeline (Gauthier et al. 2021). Uses no bpy.

- :mod:`.io`: materials in and maps out (image files, material folders, normal maps,
  generated materials);
- :mod:`.contours`: the contours D(M, θ) of a material (§4.1);
- :mod:`.transport`: the transport grid f from A's contours to B's (§4.2);
- :mod:`.morph`: the frame at α: warp and inverse, histogram-aware blend (§5.1), normal
  details (§5.2), the NumPy evaluator of the ``shaders`` programs (§5.3);
- :mod:`.bake`: frames and sequences written to files, with a contact sheet;
- :mod:`.amplify`: a data set grown from a material library (the application of §2 and §8);
- :mod:`.cli`: the ``matmorpher`` command line;

and the shared modules: :mod:`.errors`, :mod:`.notices`, :mod:`.progress`,
:mod:`.parallel`, :mod:`.atomic`, :mod:`.coords`, :mod:`.material`, :mod:`.jit` (the
kernel policy, docs/design/compiled.md) and :mod:`.jit_warmup`. Submodules are
imported on demand so that ``import matmorpher`` stays cheap inside Blender.
"""

from .errors import Cancelled, MatMorpherError

__all__ = ["Cancelled", "MatMorpherError"]
