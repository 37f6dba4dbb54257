# SPDX-License-Identifier: GPL-3.0-or-later
"""Long jobs: synchronous in background mode, off the UI thread in the interface.

An operator that does long work subclasses :class:`JobOperator` and splits
itself in three:

- ``prepare(context) -> payload``: main thread; copies the operator's and the
  scene's properties into engine settings and reads whatever needs bpy (pixels
  of Blender materials). Raise :class:`MatMorpherError` for user mistakes.
- ``work(payload, progress) -> result``: engine calls only, no bpy; may run on a
  worker thread. ``progress(fraction, message)`` returns False once the user
  cancelled, so the engine raises :class:`Cancelled`.
- ``apply(context, result)``: main thread; writes the outputs into the .blend.

``execute()`` runs the three in a row (``blender -b`` never runs modal
handlers or timers). ``invoke()`` in the interface starts a worker thread and a
modal timer that polls it: progress in the status bar and the cursor, Esc
cancels, the UI stays responsive. Either way a :class:`MatMorpherError`
becomes ``self.report({'ERROR'}, message)`` and ``{'CANCELLED'}``.

:func:`set_progress_hook` lets scripts and tests watch (or cancel) any job:
the hook is called with every progress report and a False return cancels.
"""

from __future__ import annotations

import logging
import threading
import time
import traceback

import bpy

from ..matmorpher_addon import notices
from ..matmorpher_addon.errors import Cancelled, MatMorpherError
from .setting_names import error_text, render_for_panel

log = logging.getLogger(__name__)

_progress_hook = None
_running: dict[str, "_Job"] = {}


def set_progress_hook(hook) -> None:
    """Install ``hook(operator_idname, fraction, message) -> bool | None`` (None removes it)."""
    global _progress_hook
    _progress_hook = hook


def is_running(idname: str | None = None) -> bool:
    """True while a job (of ``idname``, or any) runs in the interface."""
    if idname is None:
        return bool(_running)
    return idname in _running


class _Job:
    """State shared between the worker thread and the modal operator."""

    def __init__(self, idname: str):
        self.idname = idname
        self.fraction = 0.0
        self.message = "starting"
        self.cancel = threading.Event()
        self.done = threading.Event()
        self.result = None
        self.error: BaseException | None = None
        self.trace = ""
        self.warnings: list[str] = []
        self.note = ""
        """shown beside the progress for the whole job (the first use's kernel compilation)."""
        self.lock = threading.Lock()

    def progress(self, fraction: float, message: str = "") -> bool:
        with self.lock:
            self.fraction = max(0.0, min(1.0, float(fraction)))
            if message:
                self.message = message
        hook = _progress_hook
        if hook is not None and hook(self.idname, float(fraction), message) is False:
            self.cancel.set()
        return not self.cancel.is_set()

    def call(self, work, payload):
        """``work(payload, progress)``, the engine's notices kept for this job's report.

        The notices reach this job only (``notices.collect`` holds the sink in a context
        variable); nothing process-wide is touched, so two jobs, or a job and the
        interface, never lose or mix each other's warnings.
        """
        from ..matmorpher_addon import jit_warmup

        if jit_warmup.first_use():  # the first job after install waits on Numba's compilation: say why
            self.note = jit_warmup.FIRST_USE_MESSAGE
            self.progress(0.0, jit_warmup.FIRST_USE_MESSAGE)
        with notices.collect(self._notice):
            return work(payload, self.progress)

    def _notice(self, text: str) -> None:
        with self.lock:
            if text not in self.warnings:
                self.warnings.append(text)

    def run(self, work, payload):
        try:
            self.result = self.call(work, payload)
        except BaseException as exc:  # handed to the main thread, which reports it
            self.error = exc
            self.trace = traceback.format_exc()
        finally:
            self.done.set()


def status_text(label: str, job: _Job, elapsed: float) -> str:
    """The status bar's line while ``job`` runs.

    Parameters
    ----------
    label : str
        The operator's ``job_label``.
    job : _Job
    elapsed : float
        Seconds since the job started.

    Returns
    -------
    str
    """
    with job.lock:
        fraction, message, note = job.fraction, job.message, job.note
    extra = f" · {note}" if note and note != message else ""
    return f"{label}: {message} ({100 * fraction:.0f}%, {elapsed:.0f} s){extra} · Esc to cancel"


def start_job_thread(job: _Job, work, payload) -> threading.Thread:
    """Start ``job.run(work, payload)`` on the interface's worker thread (what ``invoke`` does).

    The thread is not an engine worker (``parallel.on_worker_thread()`` is False on it), so the
    engine's band-parallel stages use both cores in the sidebar as on the command line.
    """
    thread = threading.Thread(target=job.run, args=(work, payload), name=f"matmorpher-{job.idname}", daemon=True)
    thread.start()
    return thread


class JobOperator:
    """Mixin for operators with long work; see the module docstring."""

    job_label = "MatMorpher"
    """Shown in the status bar while the job runs."""
    busy_message = "MatMorpher is working on this (Esc cancels it)"
    """Why the button is greyed out while this operator's job runs."""

    @classmethod
    def poll_idle(cls) -> bool:
        """False (with :attr:`busy_message` as the reason) while this operator's job runs."""
        if is_running(cls.bl_idname):
            cls.poll_message_set(cls.busy_message)
            return False
        return True

    # -- to override -----------------------------------------------------------
    def prepare(self, context):
        """Main thread, before the job: read the scene and return the payload of :meth:`work`
        (raise MatMorpherError to refuse)."""
        return None

    def work(self, payload, progress):
        """Worker thread: the engine work on ``payload`` (no Blender data), reporting to ``progress``;
        returns the result :meth:`apply` gets."""
        return None

    def apply(self, context, result):
        """Main thread, after the job: write ``result`` into the scene; returns the operator's status."""
        return {'FINISHED'}

    # -- shared machinery -------------------------------------------------------
    def warn(self, text: str) -> None:
        """Report a warning once (the engine may both warn and list the same text in its result)."""
        text = render_for_panel(str(text))
        reported = self.__dict__.setdefault("_warned", set())
        if text not in reported:
            reported.add(text)
            self.report({'WARNING'}, text)

    def _fail(self, exc: BaseException, trace: str = "") -> set[str]:
        if isinstance(exc, Cancelled):
            # the engine's text names the stage: "transport solve cancelled (transport iteration 3/10)"
            self.report({'ERROR'}, f"{self.job_label}: {error_text(exc)}; nothing was changed")
        elif isinstance(exc, MatMorpherError):
            self.report({'ERROR'}, error_text(exc))
        else:  # a bug, not a user mistake: keep the traceback for the console, not the user's face
            log.error("%s failed:\n%s", self.bl_idname, trace or traceback.format_exc())
            self.report({'ERROR'}, f"{self.job_label} failed unexpectedly: {exc!r} (details in the system console)")
        return {'CANCELLED'}

    def _apply(self, context, job):
        for text in job.warnings:
            self.warn(text)
        try:
            return self.apply(context, job.result)
        except Exception as exc:
            return self._fail(exc)

    def execute(self, context):
        job = _Job(self.bl_idname)
        try:
            payload = self.prepare(context)
            job.result = job.call(self.work, payload)
        except Exception as exc:
            for text in job.warnings:
                self.warn(text)
            return self._fail(exc)
        return self._apply(context, job)

    def invoke(self, context, event):
        if bpy.app.background or context.window_manager is None or context.window is None:
            return self.execute(context)
        if is_running(self.bl_idname):
            self.report({'WARNING'}, f"{self.job_label} is already running (Esc cancels it)")
            return {'CANCELLED'}
        try:
            payload = self.prepare(context)
        except Exception as exc:
            return self._fail(exc)
        job = _Job(self.bl_idname)
        self._job = job
        self._started = time.perf_counter()
        _running[self.bl_idname] = job
        self._thread = start_job_thread(job, self.work, payload)
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.progress_begin(0, 100)
        wm.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def _finish_modal(self, context):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)
        _running.pop(self.bl_idname, None)
        for area in context.screen.areas if context.screen else ():
            area.tag_redraw()

    def modal(self, context, event):
        job = self._job
        if event.type == 'ESC' and event.value == 'PRESS':
            job.cancel.set()  # the engine sees it at its next progress call and raises Cancelled
            with job.lock:
                job.message = "cancelling"
            return {'RUNNING_MODAL'}  # Esc is ours while the job runs
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}  # the rest of the interface keeps working
        with job.lock:
            fraction = job.fraction
        context.window_manager.progress_update(int(100 * fraction))
        if context.workspace is not None:
            context.workspace.status_text_set(status_text(self.job_label, job, time.perf_counter() - self._started))
        if not job.done.is_set():
            return {'PASS_THROUGH'}
        self._thread.join()
        self._finish_modal(context)
        if job.error is not None:
            for text in job.warnings:
                self.warn(text)
            return self._fail(job.error, job.trace)
        return self._apply(context, job)

    def cancel(self, context):
        job = getattr(self, "_job", None)
        if job is not None:
            job.cancel.set()
            self._thread.join()
            self._finish_modal(context)
