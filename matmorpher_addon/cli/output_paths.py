# SPDX-License-Identifier: GPL-3.0-or-later
"""Checks of output paths, done before any long work (a bad ``--out`` fails in milliseconds). Uses no bpy.

Nothing is created here: a folder that does not exist yet is fine as long as it
could be created (its nearest existing ancestor is a writable folder).
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import MatMorpherError

__all__ = ["check_output_folder", "check_output_file"]


def _creatable(folder: Path, flag: str, shown: Path) -> None:
    """``folder`` exists as a writable folder, or could be made inside one."""
    p = folder
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    if p.exists() and not p.is_dir():
        raise MatMorpherError(f"{flag} {shown}: {p} is a file, not a folder; choose another {flag}")
    if p.exists() and not os.access(p, os.W_OK | os.X_OK):
        raise MatMorpherError(f"{flag} {shown}: the folder {p} is not writable; choose another {flag}")


def check_output_folder(path: str | os.PathLike, flag: str = "--out") -> Path:
    """Check that ``path`` is (or can become) a writable output folder; nothing is created.

    Parameters
    ----------
    path : str or PathLike
    flag : str
        The option that gave it, for the message.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    MatMorpherError
        A file of that name exists, or no writable folder can hold it.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise MatMorpherError(f"{flag} {path}: a file of that name exists; give a folder for the outputs "
                              f"(or remove the file)")
    _creatable(path, flag, path)
    return path


def check_output_file(path: str | os.PathLike, flag: str, suffixes: tuple[str, ...] = ()) -> Path:
    """Check that ``path`` can be written as a file: right extension, not a folder, its folder usable.

    Parameters
    ----------
    path : str or PathLike
    flag : str
        The option that gave it, for the message.
    suffixes : tuple of str
        The accepted extensions (lower case, with the dot); empty: any.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    MatMorpherError
        A wrong extension, a folder of that name, a file that is not writable, or no writable
        folder to hold it.
    """
    path = Path(path)
    if suffixes and path.suffix.lower() not in suffixes:
        raise MatMorpherError(f"{flag} {path}: the file name must end in {' or '.join(suffixes)}")
    if path.is_dir():
        raise MatMorpherError(f"{flag} {path}: is a folder; give a file name (e.g. {path / ('out' + (suffixes[0] if suffixes else ''))})")
    if path.exists() and not os.access(path, os.W_OK):
        raise MatMorpherError(f"{flag} {path}: the file exists and is not writable; choose another {flag}")
    _creatable(path.parent if str(path.parent) else Path("."), flag, path)
    return path
