# SPDX-License-Identifier: GPL-3.0-or-later
"""Growing a data set from a material library (``matmorpher amplify``): materials, pairs, α maps, the work cache and where tasks run. Uses no bpy."""
