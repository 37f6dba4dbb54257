# SPDX-License-Identifier: GPL-3.0-or-later
"""Where materials come from and go to: image files, PBR material folders, normal-map conventions, generated demo materials. Uses no bpy."""
