# SPDX-License-Identifier: GPL-3.0-or-later
"""Sub-commands of the ``matmorpher`` command line, one module each. Uses no bpy."""
