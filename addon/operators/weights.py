# SPDX-License-Identifier: GPL-3.0-or-later
"""Parent with TQ Weights: the selected meshes to the active armature, with automatic weights
computed by ``tqlbo.skin_weights`` (heat diffusion on the TQ operator; docs/skeleton.md).

Operators
* ``object.tq_parent_weights`` — what Ctrl+P → With Automatic Weights does, with our weights:
  one vertex group per deform bone (other groups kept, same-named ones replaced), an Armature
  modifier, the parent set; one undo step. In the Ctrl+P menu as "With TQ Weights" (the menu
  is ``ui/menus.py``'s) and in Object ▸ Parent.

The work is ``core/weights.py`` (imported lazily).
"""

import bpy
from bpy.props import IntProperty
from bpy.types import Operator

from ..core import native


def _problem(context):
    """Why the operator cannot run in ``context`` (None when it can)."""
    arm = context.active_object
    if arm is None or arm.type != 'ARMATURE':
        return "The active object must be an armature (select the meshes, then the armature last)"
    if context.mode != 'OBJECT' and context.mode != 'POSE':
        return f"Not available in {context.mode.replace('_', ' ').title()} Mode"
    if not any(o.type == 'MESH' for o in context.selected_editable_objects if o is not arm):
        return "Select one or more meshes to parent to the active armature"
    return native.problem()


class OBJECT_OT_tq_parent_weights(Operator):
    """Parent the selected meshes to the active armature with automatic weights computed on the TQ operator"""

    bl_idname = "object.tq_parent_weights"
    bl_label = "With TQ Weights"
    bl_options = {'REGISTER', 'UNDO'}

    max_influences: IntProperty(name="Bones per Vertex", default=4, min=1, max=16,
                                description="Largest number of bones that move a vertex")

    @classmethod
    def poll(cls, context):
        message = _problem(context)
        if message is not None:
            cls.poll_message_set(message)
            return False
        return True

    def execute(self, context):
        from ..core import weights

        arm = context.active_object
        tqlbo = native.load_or_report(self)
        if tqlbo is None:
            return {'CANCELLED'}
        meshes = [o for o in context.selected_editable_objects if o.type == 'MESH' and o is not arm]
        try:
            text = weights.parent_with_tq_weights(context, tqlbo, meshes, arm, max_influences=self.max_influences)
        except ValueError as ex:
            self.report({'ERROR'}, str(ex))
            return {'CANCELLED'}
        self.report({'INFO'}, text)
        return {'FINISHED'}


classes = (
    OBJECT_OT_tq_parent_weights,
)

register, unregister = bpy.utils.register_classes_factory(classes)
