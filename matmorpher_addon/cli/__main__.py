# SPDX-License-Identifier: GPL-3.0-or-later
"""``python -m matmorpher.matmorpher_addon.cli``: the ``matmorpher`` command line. Uses no bpy."""

import sys

from . import entry

sys.exit(entry())
