# SPDX-License-Identifier: GPL-3.0-or-later
"""Application handlers that keep bound meshes posed (see ``session`` for the design).

* ``depsgraph_update_post`` — after any change: re-solve objects in Edit Mode whose anchors
  moved, and objects in Object Mode whose handles moved (live: one warm-started solve);
* ``frame_change_post`` — the same for animated handles (keyframes, bone parents);
* a ``bpy.app.timers`` callback — the full-accuracy "settle" re-solve once updates stop;
* ``load_post`` — forget cached bindings (rebuilt from the file's rest data on first use);
* ``undo_post`` / ``redo_post`` — forget the last poses (the mesh may have changed).

Handlers never raise: a failure becomes the object's ``tq_deform.status`` (shown in the panel)
and that object is skipped until its input changes again.
"""

import bpy
from bpy.app.handlers import persistent

_busy = False
_bound_names = None  # names of bound objects; None = rescan bpy.data.objects


def mark_dirty():
    """Rescan for bound objects on the next update (after bind/unbind/load/undo)."""
    global _bound_names
    _bound_names = None


def _bound_objects():
    global _bound_names
    if _bound_names is None:
        _bound_names = {ob.name_full for ob in bpy.data.objects if ob.type == 'MESH' and ob.tq_deform.bound}
    objs = []
    for name in list(_bound_names):
        ob = bpy.data.objects.get(name)
        if ob is None or not ob.tq_deform.bound:
            _bound_names.discard(name)
            continue
        objs.append(ob)
    return objs


def _run(depsgraph, handles_only=False):
    global _busy
    if _busy:
        return
    objs = _bound_objects()
    if not objs:
        return
    _busy = True
    try:
        from . import session

        for ob in objs:
            if not ob.tq_deform.live:
                continue
            if handles_only and (ob.mode != 'OBJECT' or len(ob.tq_deform.handles) == 0):
                continue
            if ob.mode == 'OBJECT' and len(ob.tq_deform.handles) == 0 and session.mode_of(ob) != 'EDIT':
                continue  # nothing drives it live in Object Mode
            try:
                if session.update(ob, depsgraph, live=True) is not None:
                    _schedule_settle()
            except session.DeformError as ex:
                session.set_error(ob, str(ex))
            except Exception as ex:  # never let a handler take the UI down
                session.set_error(ob, f"Laplacian Deform failed: {type(ex).__name__}: {ex}")
    finally:
        _busy = False


@persistent
def on_depsgraph_update(scene, depsgraph):
    _run(depsgraph)


@persistent
def on_frame_change(scene, depsgraph):
    _run(depsgraph, handles_only=True)


@persistent
def on_load(_file):
    from . import session

    session.forget_all()
    mark_dirty()


@persistent
def on_undo(*_args):
    from . import session

    session.invalidate_poses()
    mark_dirty()


def _settle_timer():
    global _busy
    from . import session

    delay = None
    _busy = True
    try:
        import time

        now = time.monotonic()
        for ob in _bound_objects():
            s = session.cached(ob)
            if s is None or not s.settle_pending:
                continue
            wait = s.last_update + session.SETTLE_DELAY - now
            if wait > 0:
                delay = wait if delay is None else min(delay, wait)
                continue
            try:
                session.settle(ob)
            except session.DeformError as ex:
                session.set_error(ob, str(ex))
            except Exception as ex:
                session.set_error(ob, f"Laplacian Deform failed: {type(ex).__name__}: {ex}")
    finally:
        _busy = False
    return delay  # None stops the timer


def _schedule_settle():
    if not bpy.app.timers.is_registered(_settle_timer):
        bpy.app.timers.register(_settle_timer, first_interval=0.35)


_HOOKS = (
    (bpy.app.handlers.depsgraph_update_post, on_depsgraph_update),
    (bpy.app.handlers.frame_change_post, on_frame_change),
    (bpy.app.handlers.load_post, on_load),
    (bpy.app.handlers.undo_post, on_undo),
    (bpy.app.handlers.redo_post, on_undo),
)


def register():
    for hooks, fn in _HOOKS:
        if fn not in hooks:
            hooks.append(fn)
    mark_dirty()


def unregister():
    for hooks, fn in _HOOKS:
        if fn in hooks:
            hooks.remove(fn)
    if bpy.app.timers.is_registered(_settle_timer):
        bpy.app.timers.unregister(_settle_timer)
