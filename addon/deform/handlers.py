# SPDX-License-Identifier: GPL-3.0-or-later
"""Laplacian Deform as a client of ``core.frame_eval`` (which owns the application handlers and
decides when data may be written; see its module docstring for the contract).

* ``update`` (``depsgraph_update_post``, never during a render) — objects in Edit Mode whose
  anchors moved, and objects in Object Mode whose handles moved. In an interactive session with
  *Live Solve: Fast* this is the drag preview (one warm-started solve) and the idle "settle"
  timer replaces it by the exact pose; everywhere else (``blender -b``, scripts) the exact pose.
* ``frame`` (``frame_change_post``: playback, ``frame_set``, each frame of a render, a bake) —
  handle-driven objects, always the exact pose (all iterations from the rest shape), so a frame
  does not depend on the frames evaluated before it. During a render only when ``ctx.may_write``.
* ``reset`` — after loading a file forget the cached bindings (rebuilt from the file's rest data
  on first use); after undo/redo and after a render forget the last poses.

Handlers never raise: a failure becomes the object's ``tq_deform.status`` (shown in the panel)
and that object is skipped until its input changes again. Objects are visited in name order.
"""

import bpy

from ..core import frame_eval

CLIENT = "tq_deform"


def mark_dirty():
    """Kept for the operators: bound objects are found by a scan on every event."""


def _bound_objects():
    objs = [ob for ob in bpy.data.objects if ob.type == 'MESH' and ob.tq_deform.bound]
    objs.sort(key=lambda ob: ob.name_full)
    return objs


def _pose_all(depsgraph, ctx):
    from . import session

    preview = ctx.preview
    for ob in _bound_objects():
        st = ob.tq_deform
        if not st.live:
            continue
        frame = ctx.event == 'FRAME'
        if frame and (ob.mode != 'OBJECT' or len(st.handles) == 0):
            continue
        if not frame and ob.mode == 'OBJECT' and len(st.handles) == 0 and session.mode_of(ob) != 'EDIT':
            continue  # nothing drives it live in Object Mode
        if not ctx.may_write:
            session.set_note(ob, f"Not posed during the render: {ctx.reason}")
            continue
        try:
            if session.update(ob, depsgraph, live=preview) is not None and preview:
                _schedule_settle()
        except session.DeformError as ex:
            session.set_error(ob, str(ex))
        except Exception as ex:  # never let a handler take the UI down
            session.set_error(ob, f"Laplacian Deform failed: {type(ex).__name__}: {ex}")


def on_update(scene, depsgraph, ctx):
    _pose_all(depsgraph, ctx)


def on_frame(scene, depsgraph, ctx):
    _pose_all(depsgraph, ctx)


def on_reset(kind):
    from . import session

    if kind == 'LOAD':
        session.forget_all()
    else:
        session.invalidate_poses()


def _settle_timer():
    from . import session

    if frame_eval.rendering():
        return 0.5
    delay = None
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
    return delay  # None stops the timer


def _schedule_settle():
    if not bpy.app.timers.is_registered(_settle_timer):
        bpy.app.timers.register(_settle_timer, first_interval=0.35)


def register():
    frame_eval.add_client(CLIENT, update=on_update, frame=on_frame, reset=on_reset)


def unregister():
    frame_eval.remove_client(CLIENT)
    if bpy.app.timers.is_registered(_settle_timer):
        bpy.app.timers.unregister(_settle_timer)
