# SPDX-License-Identifier: GPL-3.0-or-later
"""The contour extraction operator D(M, θ) of the MatMorpher paper (Gauthier et al. 2021, §4.1). Uses no bpy.

In pipeline order:

- :mod:`.extraction` — D(M, θ): channel images, downsampling, pooled curves in UV
  (``material_contours``, ``pair_contours``, ``image_contours``);
  :mod:`.channel_choice` — ``channels="auto"``;
- :mod:`.multiscale` — the detector at scales 1, 1/2, 1/4, merged; its stages
  :mod:`.scale_pyramid` (coarse images; twin ``scale_pyramid_jit``), :mod:`.relocation`
  (coarse curves placed on the fine image), :mod:`.extension` (cut at bends, prolonged ends),
  :mod:`.coverage` (the merge) and :mod:`.curve_arrays` (concatenated-curve helpers);
- :mod:`.smooth` — the single-scale smooth contour detector (IPOL 2016) with its compiled twins;
- :mod:`.report` (the words of the report), :mod:`.memo` (reuse of a detection).

The method: ``docs/design/formulas.md`` (§4.1) and ``docs/design/smooth_contours.md``.
"""
