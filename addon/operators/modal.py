# SPDX-License-Identifier: GPL-3.0-or-later
"""Running a long task in steps: progress in the window and the status bar, Esc to cancel.

The one modal runner of the add-on: Smooth, Enhance, Family of Shapes and Skeleton all run
through :class:`TaskOperator`. A *task* follows the contract of ``core/task.py`` (``total``,
``done``, ``finished``, ``status``, ``step()``, ``finish(context)``, ``cancel()``); nothing is
written before ``finish``, so cancelling leaves the mesh and the scene as they were.

:class:`TaskOperator` is a mixin for operators built on a task. ``execute`` runs every step
and finishes (the redo panel, scripts, headless runs), with the window manager's progress
cursor. ``invoke`` starts a modal run driven by a window timer — one step per tick,
``progress_begin/update/end`` and the workspace status text — when the work is big enough to be
worth it and a UI exists; otherwise it calls ``execute``. While it runs, other input is
swallowed (the mesh must not change under the task); Esc or right-click cancels. Modal
operators cannot be driven headless (``bpy.app.background``), so the logic lives in the task
and the tests drive ``invoke``/``modal`` with stand-in events (``blender_tests/test_smooth_ui.py``,
``test_skeleton.py``).
"""

import bpy

# Below this many vertex-steps (vertices × iterations or family members) a run takes well
# under a second and is done directly.
MODAL_THRESHOLD = 200_000


class TaskOperator:
    """Mixin: subclasses define ``make_task(context) -> task`` and ``work_size(context)``."""

    _task = None
    _timer = None

    # --- to implement -----------------------------------------------------------------------

    def make_task(self, context):
        raise NotImplementedError

    def work_size(self, context):
        """Estimated vertex-steps, to decide between a direct and a modal run."""
        return 0

    def task_errors(self):
        """Exceptions that mean bad input or a failed solve (reported, never raised)."""
        from ..core import native
        from ..core.task import InputError

        try:
            errors = native.errors(native.load())
        except native.NativeUnavailable:  # make_task reports it
            errors = (ValueError,)
        return (InputError, *errors)

    # --- shared -------------------------------------------------------------------------------

    def _start(self, context):
        """Build the task; report and return None on failure."""
        from ..core import native

        try:
            native.load()
            return self.make_task(context)
        except native.NativeUnavailable as ex:
            self.report({'ERROR'}, str(ex))
        except self.task_errors() as ex:
            self.report({'ERROR'}, str(ex))
        return None

    def _fail(self, task, ex):
        task.cancel()
        self.report({'ERROR'}, str(ex))
        return {'CANCELLED'}

    def _finish(self, context, task):
        try:
            level, message = task.finish(context)
        except self.task_errors() as ex:
            return self._fail(task, ex)
        self.report(level, message)
        return {'FINISHED'}

    def execute(self, context):
        task = self._start(context)
        if task is None:
            return {'CANCELLED'}
        wm = context.window_manager
        wm.progress_begin(0, task.total)
        try:
            while not task.finished:
                task.step()
                wm.progress_update(task.done)
        except self.task_errors() as ex:
            return self._fail(task, ex)
        finally:
            wm.progress_end()
        return self._finish(context, task)

    def invoke(self, context, event):
        if bpy.app.background or context.window is None or self.work_size(context) < MODAL_THRESHOLD:
            return self.execute(context)
        task = self._start(context)
        if task is None:
            return {'CANCELLED'}
        self._task = task
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.01, window=context.window)
        wm.modal_handler_add(self)
        wm.progress_begin(0, task.total)
        self._status(context)
        return {'RUNNING_MODAL'}

    def _status(self, context):
        if context.workspace is not None:
            context.workspace.status_text_set(f"{self._task.status} — Esc to cancel")

    def _cleanup(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)
        task, self._task = self._task, None
        return task

    def modal(self, context, event):
        task = self._task
        if event.type in {'ESC', 'RIGHTMOUSE'} and event.value == 'PRESS':
            self._cleanup(context)
            task.cancel()
            self.report({'INFO'}, f"Cancelled after {task.done} of {task.total} steps; nothing was changed")
            return {'CANCELLED'}
        if event.type != 'TIMER' or event.timer is not self._timer:
            # Block other input while the mesh is being worked on (it must not change under us).
            return {'RUNNING_MODAL'}
        try:
            done = task.step()
        except self.task_errors() as ex:
            self._cleanup(context)
            return self._fail(task, ex)
        context.window_manager.progress_update(task.done)
        if not done:
            self._status(context)
            return {'RUNNING_MODAL'}
        self._cleanup(context)
        return self._finish(context, task)

    def cancel(self, context):
        """Blender ends the modal run (file loaded, window closed): drop the task, write nothing."""
        task = self._cleanup(context)
        if task is not None:
            task.cancel()
