# SPDX-License-Identifier: GPL-3.0-or-later
"""The engine's warnings to the user, delivered to whoever runs the job. Uses no bpy.

A *notice* is something the user should read but that does not stop the work (a
map resampled, α clamped, no contours found). Engine code calls :func:`warn`.

- Inside :func:`collect` (a Blender job, a CLI command, one pair of a batch), the
  notice goes to that caller's sink, and only to it: the sink is held in a
  ``contextvars.ContextVar``, so two jobs on two threads, or a job and the
  interface, never see each other's notices, and nothing process-wide (the
  ``warnings`` filters, ``warnings.showwarning``) is touched. The engine's worker
  pools (``parallel.worker_pool``) run each task in the submitter's context, so a
  notice raised on a band or frame worker reaches the job that started it.
- Outside any :func:`collect`, it is an ordinary ``UserWarning`` (scripts using the
  engine as a library see the usual Python warnings).

Messages may name settings as ``{key}`` placeholders (see :mod:`.errors`); the
interface renders them in its own words.
"""

from __future__ import annotations

import contextlib
import contextvars
import warnings
from typing import Callable, Iterator

__all__ = ["warn", "collect", "Collector"]

_SINK: contextvars.ContextVar[Callable[[str], None] | None] = contextvars.ContextVar(
    "matmorpher_notice_sink", default=None)


def warn(message: str, stacklevel: int = 1) -> None:
    """Tell the user ``message``: to the current :func:`collect` sink, else as a ``UserWarning``.

    Parameters
    ----------
    message : str
        One line in the words of the interface.
    stacklevel : int
        For the ``UserWarning`` (1: the caller of ``warn``).
    """
    sink = _SINK.get()
    if sink is not None:
        sink(str(message))
    else:
        warnings.warn(str(message), UserWarning, stacklevel=stacklevel + 1)


@contextlib.contextmanager
def collect(sink: Callable[[str], None]) -> Iterator[None]:
    """Deliver the notices raised in this context (and the engine workers it starts) to ``sink``.

    A context manager; the sink lives in a context variable, so two jobs never mix their notices.

    Parameters
    ----------
    sink : callable
        ``sink(message)``, called once per notice.

    Yields
    ------
    None
    """
    token = _SINK.set(sink)
    try:
        yield
    finally:
        _SINK.reset(token)


class Collector:
    """A thread-safe sink keeping each distinct notice once, in order: ``with notices.collect(c): ...``."""

    def __init__(self) -> None:
        import threading

        self._lock = threading.Lock()
        self.messages: list[str] = []

    def __call__(self, message: str) -> None:
        with self._lock:
            if message not in self.messages:
                self.messages.append(message)
