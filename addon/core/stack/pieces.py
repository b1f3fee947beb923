# SPDX-License-Identifier: GPL-3.0-or-later
"""The stack's pieces in the file: each TQ step is an entry of ``Object.tq_smooth_stack.modifiers``
(its parameters), a Geometry Nodes modifier in ``Object.modifiers`` (its position) and a hidden
helper object with its own vertex-only mesh (its last result). This module adds, finds, orders,
renames, shows and removes them; it never evaluates.

A helper is not linked to any scene; it is marked (``helper["tq_role"] = 'HELPER'``) and points
at the object it serves (``helper.tq_smooth_stack.owner``), so duplicates, batch runs and clean-ups
can tell it from the user's objects. Removing the last step removes every helper: no TQ data is
left in the file (tested by counting objects and meshes); so does disabling the extension
(:func:`remove_all_helpers`: the steps then pass their input through, as a modifier whose add-on
is missing should; enabling it again recreates and recomputes them, :func:`repair`).
"""

import bpy

from .. import checks, frame_eval, mesh_io
from . import nodes, state

HELPER_ROLE = 'HELPER'


def has_stack(obj):
    return obj is not None and obj.type == 'MESH' and len(obj.tq_smooth_stack.modifiers) > 0


def is_legacy(obj):
    """A stack saved by the shape-key version (its result key name is set)."""
    return has_stack(obj) and bool(obj.tq_smooth_stack.result_key)


def is_helper(ob):
    """A helper object of a TQ step (this version's mark, or an earlier version's owner pointer),
    or an earlier version's probe: never a user's object."""
    return ob.get("tq_role") in (HELPER_ROLE, 'PROBE') or ob.tq_smooth_stack.owner is not None


def step_modifier(obj, mod):
    """The Geometry Nodes modifier of TQ step ``mod`` (found by its helper; when the helper was
    deleted, the step modifier of the same name without a helper), or None."""
    for md in obj.modifiers:
        if is_step_modifier(md) and nodes.get_input(md, "Helper") == mod.helper and (mod.helper is not None
                                                                                    or md.name == mod.name):
            return md
    return None


is_step_modifier = nodes.is_step_modifier


def steps(obj):
    """``[(modifier index in obj.modifiers, index in the TQ list, TQ modifier, GN modifier)]`` in
    stack order; TQ modifiers without a node modifier are left out."""
    out = []
    for i, mod in enumerate(obj.tq_smooth_stack.modifiers):
        md = step_modifier(obj, mod)
        if md is not None:
            out.append((obj.modifiers.find(md.name), i, mod, md))
    out.sort(key=lambda row: row[0])
    return out


def carrier_problem(obj):
    """Why ``obj`` cannot carry a stack, or None."""
    if obj.library is not None or obj.data.library is not None:
        return f"'{obj.name}' is linked from a library and cannot be edited"
    return None


def base_problem(obj):
    return checks.coordinates_problem(obj.data.name, mesh_io.read_positions32(obj.data))


def new_helper(obj, name):
    mesh = bpy.data.meshes.new(f"TQ Helper {obj.name} {name}")
    helper = bpy.data.objects.new(mesh.name, mesh)
    helper["tq_role"] = HELPER_ROLE
    helper.hide_render = True
    helper.hide_select = True
    helper.tq_smooth_stack.owner = obj
    return helper


def _new_step_modifier(obj, mod):
    md = obj.modifiers.new(mod.name, 'NODES')
    md.node_group = nodes.step_group()
    md.show_in_editmode = False  # the helper holds the last Object-Mode result, not the edits
    nodes.set_input(md, "Helper", mod.helper)
    return md


def add_step(obj, kind, name, defaults):
    """Append a TQ step at the end of ``obj``'s modifier stack (as Blender's Add Modifier)."""
    st = obj.tq_smooth_stack
    state.busy[0] = True
    try:
        mod = st.modifiers.add()
        mod.name = name
        mod.kind = kind
        for key, value in defaults.items():
            setattr(mod, key, value)
        mod.helper = new_helper(obj, name)
        _new_step_modifier(obj, mod)
    finally:
        state.busy[0] = False
    st.active_index = len(st.modifiers) - 1
    return mod


def remove_object(ob):
    """Remove a helper object and its mesh (when nothing else uses it)."""
    if ob is None:
        return
    mesh = ob.data if ob.type == 'MESH' else None
    bpy.data.objects.remove(ob)
    if mesh is not None and mesh.users == 0:
        bpy.data.meshes.remove(mesh)


def forget_step(obj, index):
    """Remove TQ entry ``index`` and its helper (its node modifier is already gone or kept by the
    caller); returns its name."""
    st = obj.tq_smooth_stack
    mod = st.modifiers[index]
    name, helper = mod.name, mod.helper
    st.modifiers.remove(index)
    if helper is not None and helper.tq_smooth_stack.owner == obj:
        remove_object(helper)
    st.active_index = max(0, min(st.active_index, len(st.modifiers) - 1))
    state.forget(obj.session_uid)
    return name


def remove_step(obj, index):
    md = step_modifier(obj, obj.tq_smooth_stack.modifiers[index])
    if md is not None:
        obj.modifiers.remove(md)
    return forget_step(obj, index)


def prune(obj):
    """Forget the steps whose node modifier the user removed (or applied) in Blender's own
    modifier panel: the entry, and its helper when this object owns it."""
    st = obj.tq_smooth_stack
    for i in reversed(range(len(st.modifiers))):
        mod = st.modifiers[i]
        if mod.helper is not None and step_modifier(obj, mod) is None:
            forget_step(obj, i)


def remove_all_helpers():
    """Remove every helper of this file (the extension is being disabled), with its mesh.

    The steps' node modifiers stay where the user put them, in the file's own data; with no helper
    they pass their input through (``nodes.py``), so the object shows Blender's modifiers alone,
    as it would with any modifier whose add-on is gone, and no TQ object or mesh is left behind.
    The entries keep their parameters (``Object.tq_smooth_stack`` is ID-property data once the
    class is unregistered): enabling the extension again recreates the helpers and computes them
    (:func:`repair`, ``handlers.revive``). A file *saved* with the extension enabled still holds
    its helpers, so opening it where the extension is not installed shows the last result.
    Library data and a running render are left alone. Returns how many helpers were removed."""
    try:
        objects = bpy.data.objects
    except AttributeError:  # Blender starting or quitting: bpy.data is restricted, nothing to do
        return 0
    if frame_eval.rendering():  # the render reads them
        return 0
    helpers = [ob for ob in objects if ob.get("tq_role") == HELPER_ROLE and ob.library is None]
    for ob in helpers:
        remove_object(ob)
    return len(helpers)


def repair(obj):
    """Recreate deleted helpers (they are computed again on the next evaluation)."""
    for mod in obj.tq_smooth_stack.modifiers:
        if mod.helper is None:
            md = step_modifier(obj, mod)
            if md is not None:
                mod.helper = new_helper(obj, mod.name)
                nodes.set_input(md, "Helper", mod.helper)


def rename_step(mod):
    """Keep the node modifier's name equal to the TQ step's (called on rename)."""
    md = step_modifier(mod.id_data, mod)
    if md is not None and md.name != mod.name:
        md.name = mod.name


def show_step(mod):
    md = step_modifier(mod.id_data, mod)
    if md is not None:
        for flag in ("show_viewport", "show_render"):
            if getattr(md, flag) != mod.show_viewport:
                setattr(md, flag, mod.show_viewport)


def move_modifier(obj, i, to):
    if "move" in obj.modifiers.bl_rna.functions:
        obj.modifiers.move(i, to)
        return
    with bpy.context.temp_override(object=obj, active_object=obj):  # Blender < 4.1
        bpy.ops.object.modifier_move_to_index(modifier=obj.modifiers[i].name, index=to)


def move_step(obj, index, direction):
    """Move TQ step ``index`` one place up or down in Blender's modifier stack."""
    md = step_modifier(obj, obj.tq_smooth_stack.modifiers[index])
    if md is None:
        return False
    i = obj.modifiers.find(md.name)
    to = i - 1 if direction == 'UP' else i + 1
    if not 0 <= to < len(obj.modifiers):
        return False
    move_modifier(obj, i, to)
    sort_steps(obj)
    return True


def sort_steps(obj):
    """Order the TQ list like the node modifiers in Blender's stack (the user may drag them)."""
    st = obj.tq_smooth_stack
    names = [st.modifiers[row[1]].name for row in steps(obj)]
    active = st.modifiers[st.active_index].name if 0 <= st.active_index < len(st.modifiers) else None
    moved = False
    for target, name in enumerate(names):
        current = [m.name for m in st.modifiers].index(name)
        if current != target:
            st.modifiers.move(current, target)
            moved = True
    if moved and active is not None:
        st.active_index = [m.name for m in st.modifiers].index(active)


def own_pieces(obj):
    """A duplicated object (Shift+D or Alt+D) still points at the original's helpers: give it its
    own copies (the copies keep the last result). Returns True when it changed."""
    changed = False
    for mod in obj.tq_smooth_stack.modifiers:
        helper = mod.helper
        if helper is None or helper.tq_smooth_stack.owner == obj:
            continue
        md = step_modifier(obj, mod)
        copy = helper.copy()
        copy.data = helper.data.copy()
        copy.name = copy.data.name = f"TQ Helper {obj.name} {mod.name}"
        copy.tq_smooth_stack.owner = obj
        mod.helper = copy
        if md is not None:
            nodes.set_input(md, "Helper", copy)
        changed = True
    if changed:
        state.forget(obj.session_uid)
    return changed


def remove_orphans():
    """Remove the helpers whose object is gone: deleted (the owner pointer is then empty), or
    dropped by Blender — joined into another object, converted — but kept alive only by the
    helpers' own owner pointers (in no collection, no other user); such an object is removed with
    them, as Blender meant to. Returns how many helpers."""
    helpers = [ob for ob in bpy.data.objects if ob.get("tq_role") == HELPER_ROLE and ob.library is None]
    held = {}
    for ob in helpers:
        owner = ob.tq_smooth_stack.owner
        if owner is not None:
            held.setdefault(owner.name_full, []).append(ob)
    gone = [ob for ob in helpers if ob.tq_smooth_stack.owner is None]
    dropped = []
    for pieces in held.values():
        owner = pieces[0].tq_smooth_stack.owner
        if (owner.library is None and not owner.users_collection and not owner.use_fake_user
                and owner.users == len(pieces)):
            gone.extend(pieces)
            dropped.append(owner)
    for ob in gone:
        remove_object(ob)
    for owner in dropped:
        if owner.users == 0:
            bpy.data.objects.remove(owner)
    return len(gone)
