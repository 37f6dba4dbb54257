# SPDX-License-Identifier: GPL-3.0-or-later
"""Morph frames written to texture files. Uses no bpy.

- :mod:`.sequence`: one α or a sequence baked to files, atomically;
- :mod:`.contact_sheet`: the contact sheet ``preview.png`` beside them.
"""
