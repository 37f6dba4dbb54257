# SPDX-License-Identifier: GPL-3.0-or-later
"""Where materials come from and go to. Uses no bpy.

- :mod:`.images`: reading and writing image files (OpenImageIO), PNG levels, quantisation;
- :mod:`.map_names`: which file of a material folder is which map;
- :mod:`.materials`: loading a material set into the engine's conventions, resampling, pairs;
- :mod:`.normal_maps`: decoding normal maps, their convention, height from normals and back;
- :mod:`.saving`: engine maps written to files;
- :mod:`.curves_json`: contour curves as the ``contours --json`` document (compiled twin ``curves_json_jit``);
- :mod:`.procedural`: the generated demo and test materials.
"""
