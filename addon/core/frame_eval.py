# SPDX-License-Identifier: GPL-3.0-or-later
"""Render-safe, deterministic per-frame evaluation of data the add-on computes itself.

Python cannot register a modifier type, so a tool that poses or rebuilds a mesh from other data
(Laplacian Deform from its handles; the TQ modifier stack of issue 16) writes the mesh from
application handlers. This module owns those handlers — one registration for every such tool —
and tells the tools *when* they may write and *how* they must compute.

Blender's rule (``bpy.app.handlers``, "Note on Altering Data"): while rendering, the
``frame_change_pre``/``frame_change_post`` handlers run on the render thread while the viewport
draws from another; a handler that changes data the viewport reads can crash Blender unless the
interface is locked (*Render > Lock Interface*, ``RenderSettings.use_lock_interface``).
``frame_change_post`` is the one place a frame's data may be changed: it runs after the frame's
animation (keyframes, drivers, bone parents) is evaluated, and when a callback tagged data for
update, ``BKE_scene_graph_update_for_newframe`` evaluates the depsgraph a second time (without
callbacks) before the frame is drawn or rendered — so the render sees what the callback wrote.

Contract
--------
A client registers ``add_client(name, update=..., frame=..., reset=...)``:

* ``frame(scene, depsgraph, ctx)`` — a frame changed (playback, scrubbing, ``frame_set``, each
  frame of a render, a bake). The client must compute the frame's result **from that frame's
  inputs only** (no warm start from the previous frame: frames are evaluated in any order, on
  several machines) and may write it only when ``ctx.may_write``.
* ``update(scene, depsgraph, ctx)`` — ``depsgraph_update_post`` outside renders (the user or a
  script changed something). ``ctx.preview`` is True only in an interactive session (a window,
  no render running): only then may the client show a cheaper, history-dependent preview, and it
  must replace it by the deterministic result when the interaction ends. Never called while a
  render runs (the render thread owns the data then).
* ``reset(kind)`` — ``'LOAD'`` (a file was opened), ``'UNDO'`` (undo/redo replaced data) or
  ``'RENDER_END'`` (a render finished: re-evaluate the current frame on the next ``frame`` call,
  which this module makes right away in the background, or from a main-thread timer in the UI).

Writes during a render (``ctx.rendering``): allowed when Blender has no interface thread
(``bpy.app.background``: ``blender -b -a``, the ``bpy`` module) or the interface is locked —
Blender's documented remedy; otherwise ``ctx.may_write`` is False and ``ctx.reason`` says why
(the client shows it; :func:`ensure_render_lock` turns the lock on for a scene).

A render is "running" between ``render_init`` and ``render_complete``/``render_cancel``, or when
``bpy.app.is_job_running('RENDER')`` says so (a render started before this module registered).
Callbacks never raise; exceptions are the client's to report.
"""

import bpy
from bpy.app.handlers import persistent

_clients = {}  # name -> dict(update=, frame=, reset=)
_state = {"renders": 0, "busy": False}


class Context:
    """What a client may do in this call (see the module contract)."""

    __slots__ = ("event", "may_write", "preview", "reason", "rendering")

    def __init__(self, event, scene):
        self.event = event
        self.rendering = rendering()
        self.preview = event == 'UPDATE' and interactive()
        self.may_write, self.reason = True, ""
        if self.rendering and not (headless() or (scene is not None and scene.render.use_lock_interface)):
            self.may_write = False
            self.reason = ("a render is running with the interface unlocked: turn on Render > Lock Interface "
                           "(Blender's rule for data changed during renders) or bake the animation")


def rendering():
    """True while a render job runs (F12, ``render(animation=True)``, ``blender -b -a``)."""
    if _state["renders"] > 0:
        return True
    try:
        return bool(bpy.app.is_job_running('RENDER'))
    except (AttributeError, TypeError, ValueError):
        return False


def headless():
    """True without an interface thread (``blender -b``, the ``bpy`` module)."""
    return bool(bpy.app.background)


def interactive():
    """True in an interactive session (Blender with a window) when no render runs: the only case
    where a client may show a history-dependent preview."""
    return not headless() and not rendering()


def ensure_render_lock(scene):
    """Turn on *Lock Interface* for ``scene``'s renders; returns True when it changed."""
    if scene.render.use_lock_interface:
        return False
    scene.render.use_lock_interface = True
    return True


def add_client(name, *, update=None, frame=None, reset=None):
    """Register (or replace) a client and make sure the handlers are installed."""
    _clients[name] = {"update": update, "frame": frame, "reset": reset}
    for hooks, fn in _HOOKS:
        if fn not in hooks:
            hooks.append(fn)


def remove_client(name):
    """Unregister a client; the handlers go with the last one."""
    _clients.pop(name, None)
    if _clients:
        return
    for hooks, fn in _HOOKS:
        if fn in hooks:
            hooks.remove(fn)
    if bpy.app.timers.is_registered(_after_render):
        bpy.app.timers.unregister(_after_render)
    _state["renders"] = 0


def _call(kind, *args):
    if _state["busy"]:
        return  # our own writes cause updates: never re-enter
    _state["busy"] = True
    try:
        for client in list(_clients.values()):
            fn = client[kind]
            if fn is not None:
                fn(*args)
    finally:
        _state["busy"] = False


def evaluate_frame(scene, frame):
    """Go to ``frame`` (its animation evaluated and every client's ``frame`` run) and return the
    evaluated depsgraph: the deterministic result of that frame, as a render would see it."""
    scene.frame_set(int(frame))
    return bpy.context.evaluated_depsgraph_get()


@persistent
def _on_depsgraph_update(scene, depsgraph):
    if rendering():
        return
    _call("update", scene, depsgraph, Context('UPDATE', scene))


@persistent
def _on_frame_change(scene, depsgraph):
    _call("frame", scene, depsgraph, Context('FRAME', scene))


@persistent
def _on_render_init(*_args):
    _state["renders"] += 1


@persistent
def _on_render_end(scene, *_args):
    _state["renders"] = max(0, _state["renders"] - 1)
    _call("reset", 'RENDER_END')
    if headless():
        _reevaluate(scene)
    elif not bpy.app.timers.is_registered(_after_render):
        bpy.app.timers.register(_after_render, first_interval=0.0)  # on the main thread


def _reevaluate(scene):
    """The current frame again: a render leaves the data at its last rendered frame."""
    if scene is not None and not rendering():
        scene.frame_set(scene.frame_current, subframe=scene.frame_subframe)


def _after_render():
    if rendering():
        return 0.2
    _reevaluate(bpy.context.scene)
    return None


@persistent
def _on_load(*_args):
    _state["renders"] = 0
    _call("reset", 'LOAD')


@persistent
def _on_undo(*_args):
    _call("reset", 'UNDO')


_HOOKS = (
    (bpy.app.handlers.depsgraph_update_post, _on_depsgraph_update),
    (bpy.app.handlers.frame_change_post, _on_frame_change),
    (bpy.app.handlers.render_init, _on_render_init),
    (bpy.app.handlers.render_complete, _on_render_end),
    (bpy.app.handlers.render_cancel, _on_render_end),
    (bpy.app.handlers.load_post, _on_load),
    (bpy.app.handlers.undo_post, _on_undo),
    (bpy.app.handlers.redo_post, _on_undo),
)
