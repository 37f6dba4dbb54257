# SPDX-License-Identifier: GPL-3.0-or-later
"""One morph frame M_α (paper §5): the warp and its inverse, the fetch between texels, the histogram-aware blend, normals, transition times. Uses no bpy."""
