# SPDX-License-Identifier: GPL-3.0-or-later
"""TQ Apply: Blender's own Apply (``object.modifier_apply``) of the step's node modifier, once the
step has been computed, then the step's entry and helper are removed.

So it refuses what Blender refuses, in Blender's words ("Modifiers cannot be applied to
multi-user data", shape keys, ...), and writes what the stack showed: the node modifier reads
the helper, which holds the step's result for the mesh. Only a step at the top of the stack can
be applied (its input is then the mesh itself; Blender would apply a lower one to the plain mesh,
which is not what the stack showed). The operator is one undo step.
"""

import bpy

from .. import smoothing
from . import compute, pieces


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


def apply_modifier(obj, index):
    """Apply step ``index`` when it is first in Blender's stack. Returns ``(level, message)``;
    raises SmoothError and changes nothing when it cannot."""
    st = obj.tq_smooth_stack
    mod = st.modifiers[index]
    md = pieces.step_modifier(obj, mod)
    if md is None:
        raise smoothing.SmoothError(f"TQ step '{mod.name}' has no Geometry Nodes modifier")
    if obj.modifiers.find(md.name) != 0:
        raise smoothing.SmoothError(f"TQ step '{mod.name}' is not first in the modifier stack: move it to the top "
                                    "to apply it")
    _check(obj)
    compute.evaluate_now(obj)
    k = [row[1] for row in pieces.steps(obj)].index(index)
    if compute.reason(obj, k):
        raise smoothing.SmoothError(f"TQ step '{mod.name}' fails: {compute.reason(obj, k)}")
    if len(mod.helper.data.vertices) != len(obj.data.vertices):
        raise smoothing.SmoothError(f"TQ step '{mod.name}' has no result for this mesh")
    name = mod.name
    _blender_apply(obj, md)
    names = [m.name for m in st.modifiers]
    if name in names:  # else the update handler has already pruned it
        pieces.forget_step(obj, names.index(name))
    compute.evaluate_now(obj)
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
