# SPDX-License-Identifier: GPL-3.0-or-later
"""Atomic file writes with the permissions a new file normally gets. Uses no bpy.

Every output (maps, sequences, contact sheets, grids, curve files) is written to a
temporary name in its destination folder and renamed over the final name once
complete, so an interrupted write never leaves a file that looks finished. The
temporary file comes from ``tempfile.mkstemp``, which creates it mode 0600 (private,
whatever the umask); renaming keeps the mode, so :func:`atomic_output` sets the
mode an ordinary ``open(path, "w")`` would give (0666 minus the umask) before the
rename: other users and tools (a render farm, a web server) read the outputs as
they read any file the user makes.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import threading
from pathlib import Path
from typing import Iterator

__all__ = ["atomic_output", "new_file_mode", "new_dir_mode", "publish_folder"]

_LOCK = threading.Lock()


def _umask() -> int:
    # os.umask can only be read by setting it; the lock keeps two writers of this process apart,
    # and the temporary value is the strict 0o077, so a file another thread creates meanwhile
    # is private rather than world-writable.
    with _LOCK:
        mask = os.umask(0o077)
        os.umask(mask)
    return mask


def new_file_mode() -> int:
    """0666 minus the process's umask: the mode ``open()`` gives a new file.

    Returns
    -------
    int
        The permission bits an output written through a temporary file is given.
    """
    return 0o666 & ~_umask()


def new_dir_mode() -> int:
    """0777 minus the umask: the mode ``mkdir`` gives a new folder (``mkdtemp`` makes them 0700).

    Returns
    -------
    int
        The permission bits an output folder built under a temporary name is given.
    """
    return 0o777 & ~_umask()


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, *, keep_suffix: bool = True) -> Iterator[Path]:
    """A temporary path beside ``path`` that becomes ``path`` only when the block succeeds.

    On success the file gets the normal mode (:func:`new_file_mode`) and is renamed to
    ``path``; on any error (or Ctrl-C) it is removed. A context manager.

    Parameters
    ----------
    path : str or PathLike
        The final file.
    keep_suffix : bool
        The temporary name ends with ``path``'s extension (writers that choose the
        format from the name need it).

    Yields
    ------
    Path
        The temporary path to write.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    folder.mkdir(parents=True, exist_ok=True)
    suffix = f".partial{path.suffix}" if keep_suffix else ".partial"
    fd, name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=suffix, dir=folder)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, new_file_mode())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def publish_folder(staging: str | os.PathLike, final: str | os.PathLike) -> bool:
    """Move a finished staging folder to its final name, replacing an older folder of that name.

    The staging folder (made by ``tempfile.mkdtemp`` beside ``final``, so mode 0700) gets the
    mode a new folder normally gets (:func:`new_dir_mode`) and is renamed; an existing
    ``final`` is first renamed aside and removed after, so at every moment ``final`` is either
    the old complete folder or the new complete one. Used by ``matmorpher batch`` (one folder
    per pair) and ``matmorpher amplify`` (one per sample).

    Parameters
    ----------
    staging : path
        The complete folder, on the same file system as ``final``.
    final : path

    Returns
    -------
    bool
        True when an older ``final`` was replaced.
    """
    import shutil

    staging, final = Path(staging), Path(final)
    os.chmod(staging, new_dir_mode())
    if final.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".old", dir=final.parent))
        os.replace(final, old / final.name)
        os.replace(staging, final)
        shutil.rmtree(old, ignore_errors=True)
        return True
    os.replace(staging, final)
    return False
