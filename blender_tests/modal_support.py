# SPDX-License-Identifier: GPL-3.0-or-later
"""Stand-ins for driving a modal operator headless (the tests of ``operators/modal.py``'s
runner: test_smooth_ui.py, test_skeleton.py).

Headless Blender has no window, no event loop and no timers, so a modal run is driven by
calling ``invoke`` and ``modal`` of an *unregistered* instance of the operator's Python class
with a recording window manager, a workspace and events made here.

Nothing here imports bpy at module level (conftest must redirect Blender's user folder first).
"""


class Timer:
    pass


class WindowManager:
    """Records timer, modal-handler and progress calls."""

    def __init__(self):
        self.calls = []
        self.timer = Timer()

    def event_timer_add(self, step, window=None):
        self.calls.append(("timer_add", step))
        return self.timer

    def event_timer_remove(self, timer):
        self.calls.append(("timer_remove",))

    def modal_handler_add(self, op):
        self.calls.append(("modal_handler_add",))

    def progress_begin(self, lo, hi):
        self.calls.append(("progress_begin", lo, hi))

    def progress_update(self, value):
        self.calls.append(("progress_update", value))

    def progress_end(self):
        self.calls.append(("progress_end",))

    def progress(self):
        """The ``progress_update`` values, in order."""
        return [c[1] for c in self.calls if c[0] == "progress_update"]


class Workspace:
    def __init__(self):
        self.texts = []

    def status_text_set(self, text):
        self.texts.append(text)


class Context:
    """A window manager, a workspace and a window of our own; anything else is ``bpy.context``'s."""

    def __init__(self, bpy):
        self._bpy = bpy
        self.window_manager = WindowManager()
        self.workspace = Workspace()
        self.window = object()
        self.active_object = bpy.context.active_object
        self.object = self.active_object
        self.mode = bpy.context.mode

    def __getattr__(self, name):
        return getattr(self._bpy.context, name)


class Event:
    def __init__(self, type, timer=None, value='NOTHING'):
        self.type, self.timer, self.value = type, timer, value


class _App:
    background = False


class _Bpy:
    app = _App()


def modal_operator(bpy, addon_module, monkeypatch, base, idname, **params):
    """An instance of a ``TaskOperator`` with ``base``'s ``make_task`` and ``work_size`` that is not
    registered with Blender (so its modal methods can be called directly), the properties of
    operator ``idname`` at their defaults updated with ``params``, ``report`` recorded, and
    ``bpy.app.background`` off and no size threshold for the modal runner."""
    modal = addon_module("operators.modal")
    monkeypatch.setattr(modal, "bpy", _Bpy)
    monkeypatch.setattr(modal, "MODAL_THRESHOLD", 0)
    module, name = idname.split(".")
    rna = getattr(getattr(bpy.ops, module), name).get_rna_type()

    class Run(modal.TaskOperator):
        make_task = base.make_task
        work_size = base.work_size

        def __init__(self):
            self.reports = []
            defaults = {p.identifier: p.default for p in rna.properties if p.identifier != "rna_type"}
            defaults.update(params)
            self.__dict__.update(defaults)

        def report(self, level, message):
            self.reports.append((set(level), message))

    return Run()
