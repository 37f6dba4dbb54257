# SPDX-License-Identifier: GPL-3.0-or-later
"""The one error class for user mistakes. Uses no bpy.

Raise :class:`MatMorpherError` for anything the *user* can fix: a missing or
unreadable file, an unusable setting, an input the method cannot work with. The
message names the file or setting and says what to do. The command line turns it
into one line on stderr and exit status 2; the Blender operators turn it into
``self.report({'ERROR'}, message)``. Programming errors stay ordinary exceptions.
"""


class MatMorpherError(Exception):
    """A user mistake, with a message that names the file or setting and what to do."""


class Cancelled(MatMorpherError):
    """The user cancelled a long job (Esc in Blender, Ctrl-C, a progress callback returning False)."""
