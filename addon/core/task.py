# SPDX-License-Identifier: GPL-3.0-or-later
"""Long work split into steps: the contract between the tools' workers and the one modal runner.

A task (``core/smoothing.py``: ``SmoothTask``, ``FamilyTask``; ``core/skeleton.py``:
``SkeletonTask``) is built from its inputs — reading the mesh and checking it, raising
:class:`InputError` (or ``tqlbo``'s errors, ``core/native.errors``) for unusable input — and
then has:

* ``total``, ``done``, ``finished``: steps in all, steps done (``done`` may jump ahead when the
  work stops early, e.g. a contraction reaching its volume ratio);
* ``status``: one line for the status bar, about the step that comes next;
* ``step()``: one unit of work; returns ``finished``;
* ``finish(context)``: writes the result into Blender data (all steps done) and returns
  ``(level, message)`` for the report area;
* ``cancel()``: drops what the steps computed.

Nothing is written before ``finish``, so a cancelled or failed task leaves the mesh and the
scene exactly as they were. ``operators/modal.py`` runs a task from a timer (one step per tick,
progress, Esc cancels) or all at once in ``execute``; scripts and tests call :meth:`Task.run`.
"""


class InputError(Exception):
    """A problem with the input, worded for the report area; nothing was changed."""


class Task:
    """Base of the tasks: ``finished``, ``run`` and a no-op ``cancel``."""

    total = 1
    done = 0

    @property
    def finished(self):
        return self.done >= self.total

    @property
    def status(self):
        return f"step {min(self.done + 1, self.total)} of {self.total}"

    def step(self):
        raise NotImplementedError

    def run(self):
        """Every remaining step (scripts, ``execute``); ``finish`` is still the caller's."""
        while not self.finished:
            self.step()

    def finish(self, context=None):
        raise NotImplementedError

    def cancel(self):
        pass
