# SPDX-License-Identifier: GPL-3.0-or-later
"""When the stack runs: a client of ``core/frame_eval.py`` (the render-safe frame evaluation
shared with Laplacian Deform).

* ``frame`` — every frame change, each frame of a render: every stack is computed from that
  frame's inputs only (``compute.py``), in the depsgraph of that frame (a render's own during a
  render); the stages leave it evaluated with the frame's results.
* ``update`` — ``depsgraph_update_post`` outside renders: edits of the object, its mesh, its
  modifiers, the steps' parameters, an Action or a shape key. Before evaluating it brings the
  object's pieces in order (a step modifier removed in Blender's panel removes the step; a
  duplicate gets its own helpers; an earlier version's stack is converted) and removes the helpers
  whose object is gone.
* ``reset`` — a file loaded, undo/redo, a render finished: what is kept in memory is dropped.

Edit Mode: the node modifiers are hidden there (``show_in_editmode`` off: the helper holds the
last Object-Mode result, which would mask the edits) and nothing is computed until the object
leaves Edit Mode. Other modes (Sculpt, Weight Paint) evaluate on every update, so painting the
step's vertex group shows its effect live.
"""

import bpy

from .. import frame_eval
from . import compute, digests, inputs, migration, pieces, prefetch, state

CLIENT = "tq_stack"


def stack_objects():
    objs = [ob for ob in bpy.data.objects if ob.type == 'MESH' and len(ob.tq_smooth_stack.modifiers)
            and not pieces.is_helper(ob)]
    objs.sort(key=lambda ob: ob.name_full)
    return objs


def _safe(obj, fn, *args):
    try:
        return fn(*args)
    except Exception as ex:  # a handler never raises: the panel shows it
        state.reasons[(obj.session_uid, 0)] = f"Internal error: {type(ex).__name__}: {ex}"
        import traceback

        traceback.print_exc()
        return None


def on_frame(scene, depsgraph, ctx):
    for ob in stack_objects():
        if ob.mode == 'EDIT' or pieces.is_legacy(ob) or ob.library is not None:
            continue
        if not ctx.may_write:
            for k in range(len(ob.tq_smooth_stack.modifiers)):
                state.reasons[(ob.session_uid, k)] = f"Not evaluated during the render: {ctx.reason}"
            continue
        _safe(ob, compute.evaluate, ob, depsgraph, not ctx.rendering, "frame")


def _users(objs, data):
    """The objects of ``objs`` that use ``data`` (a mesh, its shape keys or an Action)."""
    out = set()
    for ob in objs:
        ad = ob.animation_data
        mesh = ob.data
        if data in (mesh, mesh.shape_keys) or (ad is not None and ad.action == data):
            out.add(ob.session_uid)
    return out


def on_update(scene, depsgraph, ctx):
    if state.busy[0]:
        return
    objs = stack_objects()
    touched, data_changed = set(), False
    updated = inputs.updated_ids(depsgraph.updates)  # read before _tidy may remove some of them
    for update in depsgraph.updates:
        ob = update.id
        if isinstance(ob, bpy.types.Object):
            ob = ob.original
            touched.add(ob.session_uid)
            owner = ob.tq_smooth_stack.owner
            if owner is not None:
                touched.add(owner.session_uid)
        elif isinstance(ob, (bpy.types.Mesh, bpy.types.Action, bpy.types.Key)):
            # Only the objects that use it: an edit of another mesh (a sculpt stroke elsewhere)
            # does not re-evaluate every stack of the scene.
            touched |= _users(objs, ob.original)
            data_changed = True
    for ob in objs:
        if ob.library is None and ob.session_uid in touched:
            _safe(ob, _tidy, ob)
    if data_changed or touched:
        try:
            pieces.remove_orphans()
        except (ReferenceError, RuntimeError):  # never raise from a handler
            import traceback

            traceback.print_exc()
    for ob in stack_objects():
        if ob.mode == 'EDIT' or ob.session_uid not in touched or ob.library is not None:
            continue
        if not ob.tq_smooth_stack.modifiers or pieces.is_legacy(ob):
            continue
        reuse = "update" if inputs.self_only(ob, updated) else None  # a λ change: no capture
        _safe(ob, compute.evaluate, ob, depsgraph, True, reuse)


def _tidy(ob):
    if pieces.is_legacy(ob):
        migration.convert_legacy(ob)
        return
    migration.upgrade(ob)
    pieces.prune(ob)
    if ob.tq_smooth_stack.modifiers:
        pieces.own_pieces(ob)
        pieces.sort_steps(ob)


def on_reset(kind):
    if kind != 'RENDER_END':
        prefetch.stop()
        prefetch._prefetched.clear()
    state.memo.clear()
    state.inputs.clear()
    digests.clear()
    if kind != 'RENDER_END':
        state.results.clear()
    if kind == 'LOAD':
        state.reasons.clear()
        for ob in stack_objects():
            if pieces.is_legacy(ob):
                _safe(ob, migration.convert_legacy, ob)
            else:
                _safe(ob, _revive, ob)  # a file saved with the extension disabled has no helpers
    elif kind == 'UNDO':
        for ob in stack_objects():
            if not pieces.is_legacy(ob):
                _safe(ob, compute.evaluate_now, ob)


def register_handlers():
    frame_eval.add_client(CLIENT, update=on_update, frame=on_frame, reset=on_reset)
    revive()


def revive():
    """The extension was enabled in a running Blender (after a disable, which removed the
    helpers, ``pieces.remove_all_helpers``): recreate the helpers and compute every stack. At
    start-up ``bpy.data`` is restricted and the file's load handler does it instead."""
    try:
        objs = stack_objects()
    except AttributeError:  # bpy.data restricted: Blender is starting
        return
    if frame_eval.rendering():
        return
    for ob in objs:
        if ob.library is None and not pieces.is_legacy(ob):
            _safe(ob, _revive, ob)


def _revive(ob):
    pieces.repair(ob)
    compute.evaluate_now(ob)


def unregister_handlers():
    frame_eval.remove_client(CLIENT)
    prefetch.stop(wait=True)
    prefetch._prefetched.clear()
    digests.clear()
    state.memo.clear()
    state.inputs.clear()
    state.reasons.clear()
