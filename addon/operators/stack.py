# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators editing an object's TQ modifier stack: add, remove, move, apply, apply all, update.

The stack itself (a Geometry Nodes modifier per step, helpers, evaluation) is the package
``core/stack/``. Every operator here changes data, so all have ``{'REGISTER', 'UNDO'}``; each
evaluates the stack at once (an explicit action should show its result immediately; parameter
edits are debounced instead).
"""

import bpy
from bpy.props import EnumProperty, IntProperty
from bpy.types import Operator

from ..core import checks
from ..core.schema import KIND_DEFAULTS, KIND_ITEMS  # a new modifier gets its kind's defaults
from ..deform.guard import poll_not_bound


def _report_stack(self, obj):
    st = obj.tq_smooth_stack
    failed = [f"'{m.name}': {m.error}" for m in st.modifiers if m.error]  # each names its culprit
    if (st.status_level == 'ERROR' and st.status) or failed:
        self.report({'WARNING'}, "; ".join(([st.status] if st.status else []) + failed))


def _apply_reporting(operator, apply):
    """Run an apply function returning ``(level, message)``; report it, or report the error
    (missing native library, nothing to smooth, a tqlbo error) and cancel."""
    from ..core import native, smoothing

    if (tqlbo := native.load_or_report(operator)) is None:
        return {'CANCELLED'}
    try:
        level, message = apply()
    except (smoothing.SmoothError, *native.errors(tqlbo)) as ex:
        operator.report({'ERROR'}, str(ex))
        return {'CANCELLED'}
    operator.report(level, message)
    return {'FINISHED'}


class _StackOperator:
    """Mixin: an active mesh object in Object Mode with at least one TQ modifier."""

    bl_options = {'REGISTER', 'UNDO'}
    need_modifier = True

    @classmethod
    def poll(cls, context):
        if not checks.poll_active_mesh(cls, context, modes=('OBJECT',)):
            return False
        if cls.need_modifier and not context.active_object.tq_smooth_stack.modifiers:
            cls.poll_message_set("The object has no TQ modifiers")
            return False
        return True


def _index_property(verb):
    return IntProperty(name="Index", description=f"Modifier to {verb} (-1: the active one)", default=-1)


class _ModifierOperator(_StackOperator):
    """Mixin: acts on the modifier at ``index`` (-1: the active one), checked before
    ``run_on(obj, stack, index)``."""

    def execute(self, context):
        obj = context.active_object
        st = obj.tq_smooth_stack
        index = st.active_index if self.index < 0 else self.index
        if not 0 <= index < len(st.modifiers):
            self.report({'ERROR'}, f"No TQ modifier at index {index} (the stack has {len(st.modifiers)})")
            return {'CANCELLED'}
        return self.run_on(obj, st, index)


class OBJECT_OT_tq_stack_add(_StackOperator, Operator):
    """Add a Smooth or Enhance step at the end of the active object's modifier stack"""

    bl_idname = "object.tq_stack_add"
    bl_label = "Add TQ Modifier"
    need_modifier = False

    kind: EnumProperty(name="Type", items=KIND_ITEMS, default='SMOOTH')

    @classmethod
    def poll(cls, context):
        return super().poll(context) and poll_not_bound(cls, context.active_object)

    def execute(self, context):
        from ..core import stack

        obj = context.active_object
        if (problem := stack.carrier_problem(obj) or stack.base_problem(obj)) is not None:
            self.report({'ERROR'}, problem)  # checked first: nothing is changed
            return {'CANCELLED'}
        st = obj.tq_smooth_stack
        label = dict((k, name) for k, name, *_ in KIND_ITEMS)[self.kind]
        names = {m.name for m in st.modifiers} | {m.name for m in obj.modifiers}
        name, i = label, 0
        while name in names:
            i += 1
            name = f"{label}.{i:03d}"
        stack.add_step(obj, self.kind, name, KIND_DEFAULTS[self.kind])
        from ..core import frame_eval

        if frame_eval.ensure_render_lock(context.scene):  # renders compute each frame (as Deform's Bind)
            self.report({'INFO'}, "Turned on Render > Lock Interface so that renders compute each frame's TQ steps")
        stack.evaluate_now(obj)
        _report_stack(self, obj)
        return {'FINISHED'}


class OBJECT_OT_tq_stack_remove(_ModifierOperator, Operator):
    """Remove a TQ step (its Geometry Nodes modifier and helper go with it)"""

    bl_idname = "object.tq_stack_remove"
    bl_label = "Remove TQ Modifier"

    index: _index_property("remove")

    def run_on(self, obj, st, index):
        from ..core import stack

        name = stack.remove_step(obj, index)
        stack.evaluate_now(obj)
        self.report({'INFO'}, f"Removed TQ modifier '{name}'")
        return {'FINISHED'}


class OBJECT_OT_tq_stack_move(_ModifierOperator, Operator):
    """Move the active TQ step one place up or down Blender's modifier stack"""

    bl_idname = "object.tq_stack_move"
    bl_label = "Move TQ Modifier"

    direction: EnumProperty(items=(('UP', "Up", ""), ('DOWN', "Down", "")), default='UP')
    index: _index_property("move")

    def run_on(self, obj, st, index):
        from ..core import stack

        if not stack.move_step(obj, index, self.direction):
            return {'CANCELLED'}
        stack.evaluate_now(obj)
        return {'FINISHED'}


class OBJECT_OT_tq_stack_apply(_ModifierOperator, Operator):
    """Apply a TQ step as Blender applies a modifier: write its result into the mesh and remove it"""

    bl_idname = "object.tq_stack_apply"
    bl_label = "Apply TQ Modifier"

    index: _index_property("apply")

    def run_on(self, obj, st, index):
        from ..core import stack

        return _apply_reporting(self, lambda: stack.apply_modifier(obj, index))


class OBJECT_OT_tq_stack_apply_all(_StackOperator, Operator):
    """Apply every TQ step (each must reach the top of the modifier stack in turn)"""

    bl_idname = "object.tq_stack_apply_all"
    bl_label = "Apply TQ Stack"

    def execute(self, context):
        from ..core import stack

        obj = context.active_object
        return _apply_reporting(self, lambda: stack.apply_all(obj))


class OBJECT_OT_tq_stack_update(_StackOperator, Operator):
    """Re-evaluate the TQ stack now (after changing vertex-group weights by script, for example)"""

    bl_idname = "object.tq_stack_update"
    bl_label = "Update TQ Stack"

    def execute(self, context):
        from ..core import cache, stack

        obj = context.active_object
        cache.smoothers.drop(lambda key: key[:2] == ("stack", obj.session_uid))
        stack.state.forget(obj.session_uid)
        stack.results.drop(lambda key: key[0] == obj.session_uid)
        if stack.is_legacy(obj):
            stack.convert_legacy(obj)
        stack.repair(obj)
        stack.evaluate_now(obj)
        st = obj.tq_smooth_stack
        failed = "".join(f"; '{m.name}': {m.error}" for m in st.modifiers if m.error)  # each names its culprit
        self.report({'WARNING'} if st.status_level != 'INFO' else {'INFO'}, f"TQ stack of '{obj.name}': {st.status}{failed}")
        return {'FINISHED'}


classes = (
    OBJECT_OT_tq_stack_add,
    OBJECT_OT_tq_stack_remove,
    OBJECT_OT_tq_stack_move,
    OBJECT_OT_tq_stack_apply,
    OBJECT_OT_tq_stack_apply_all,
    OBJECT_OT_tq_stack_update,
)

register, unregister = bpy.utils.register_classes_factory(classes)
