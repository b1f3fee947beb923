# SPDX-License-Identifier: GPL-3.0-or-later
"""TQ Apply: Blender's own Apply (``object.modifier_apply``) of the step's node modifier, once the
step has been computed, then the step's entry and helper are removed.

So it refuses what Blender refuses, in Blender's words ("Modifiers cannot be applied to
multi-user data", shape keys, ...), and writes what the stack showed: the node modifier reads
the helper, which holds the step's result for the mesh. A step that is not first is applied as
Blender applies any modifier that is not first: to the mesh itself, ignoring the modifiers above
(the helper is given the step computed on the mesh, ``compute.result_on_mesh``, for the moment
of Blender's Apply), with Blender's own note "Applied modifier was not first, result may not be
as expected". The operator is one undo step.
"""

import bpy

from .. import smoothing
from . import compute, pieces, state


def _blender_apply(obj, md):
    with bpy.context.temp_override(object=obj, active_object=obj, selected_objects=[obj],
                                   selected_editable_objects=[obj]):
        try:
            bpy.ops.object.modifier_apply(modifier=md.name, report=False)
        except RuntimeError as ex:  # Blender's own refusal, its words
            raise smoothing.SmoothError(str(ex).removeprefix("Error: ").strip()) from None


def _check(obj):
    if obj.data.users > 1:
        raise smoothing.SmoothError("Modifiers cannot be applied to multi-user data")  # Blender's wording


NOT_FIRST = "Applied modifier was not first, result may not be as expected"  # Blender's words


def apply_modifier(obj, index):
    """Apply step ``index`` as Blender's Apply would. Returns ``(level, message)``; raises
    SmoothError and changes nothing when it cannot."""
    st = obj.tq_smooth_stack
    mod = st.modifiers[index]
    md = pieces.step_modifier(obj, mod)
    if md is None:
        raise smoothing.SmoothError(f"TQ step '{mod.name}' has no Geometry Nodes modifier")
    _check(obj)
    first = obj.modifiers.find(md.name) == 0
    if mod.helper is None:
        pieces.repair(obj)
    if first:
        compute.evaluate_now(obj)
        k = [row[1] for row in pieces.steps(obj)].index(index)
        if compute.reason(obj, k):
            raise smoothing.SmoothError(f"TQ step '{mod.name}' fails: {compute.reason(obj, k)}")
        if len(mod.helper.data.vertices) != len(obj.data.vertices):
            raise smoothing.SmoothError(f"TQ step '{mod.name}' has no result for this mesh")
    else:
        if obj.data.shape_keys is not None:  # Blender's refusal for a modifier that is not a deform-only one
            raise smoothing.SmoothError("Modifier cannot be applied to a mesh with shape keys")
        result = compute.result_on_mesh(obj, mod)  # before anything changes: it may raise
        busy, state.busy[0] = state.busy[0], True  # the stack's handlers must not recompute the helper now
        try:
            compute.write_helper(mod.helper, result)  # tags the helper's mesh for update
            bpy.context.evaluated_depsgraph_get()  # Blender's Apply reads the helper as evaluated
        finally:
            state.busy[0] = busy
    name = mod.name
    try:
        _blender_apply(obj, md)
    except smoothing.SmoothError:
        if not first:
            compute.evaluate_now(obj)  # the helper back to the stack's result
        raise
    names = [m.name for m in st.modifiers]
    if name in names:  # else the update handler has already pruned it
        pieces.forget_step(obj, names.index(name))
    compute.evaluate_now(obj)
    if not first:
        return {'INFO'}, f"{NOT_FIRST}: applied modifier '{name}' to the mesh of '{obj.name}'"
    return {'INFO'}, f"Applied modifier '{name}' to the mesh of '{obj.name}'"


def apply_all(obj):
    """Apply every step, top first; refused (nothing changed) unless the steps are the first
    modifiers of the stack and none passes its input through."""
    st = obj.tq_smooth_stack
    rows = pieces.steps(obj)
    if len(rows) != len(st.modifiers) or any(row[0] != k for k, row in enumerate(rows)):
        raise smoothing.SmoothError("The TQ steps are not the first modifiers of the stack: move them to the top "
                                    "to apply them")
    _check(obj)
    if obj.data.shape_keys is not None:
        raise smoothing.SmoothError("Modifier cannot be applied to a mesh with shape keys")
    compute.evaluate_now(obj)
    for k, (_, _, mod, _) in enumerate(rows):
        if compute.reason(obj, k):
            raise smoothing.SmoothError(f"TQ step '{mod.name}' fails: {compute.reason(obj, k)}")
    n = 0
    while st.modifiers:
        apply_modifier(obj, pieces.steps(obj)[0][1])
        n += 1
    return {'INFO'}, f"Applied {n} modifier{'s' if n != 1 else ''} to the mesh of '{obj.name}'"
