# SPDX-License-Identifier: GPL-3.0-or-later
"""``python -m matmorpher``: the same command line as the ``matmorpher`` script."""
import sys

from .matmorpher_addon.cli import entry

sys.exit(entry())
