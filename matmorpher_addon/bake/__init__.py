# SPDX-License-Identifier: GPL-3.0-or-later
"""Morph frames written to texture files: one α or a sequence, and contact sheets. Uses no bpy."""
