# SPDX-License-Identifier: GPL-3.0-or-later
"""The contour extraction operator D(M, θ) of paper §4.1: single- and multi-scale smooth contours, their report and memo. Uses no bpy."""
