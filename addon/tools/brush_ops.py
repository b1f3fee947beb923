# SPDX-License-Identifier: GPL-3.0-or-later
"""``sculpt.tq_enhance_dab``: one Enhance brush dab with explicit properties.

What the Drag Dot tool (``brush_tool``) calls when the mouse is released, and what scripts and
headless tests call. The work is in ``tools/brush.py`` (imported on first use).
"""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty
from bpy.types import Operator

from ..core import checks
from ..core.schema import DEFAULT_STRENGTH, FALLOFF_ITEMS  # not tools/brush.py: registering needs no numpy


def poll_sculpt(cls, context):
    """``poll``: an active mesh object in Sculpt Mode."""
    return checks.poll_active_mesh(cls, context, modes=('SCULPT',))


class SCULPT_OT_tq_enhance_dab(Operator):
    """One Enhance brush dab: enhance (negative strength) or smooth (positive) the vertices inside a sphere"""

    bl_idname = "sculpt.tq_enhance_dab"
    bl_label = "TQ Laplacian: Enhance Dab"
    bl_options = {'REGISTER', 'UNDO'}

    location: FloatVectorProperty(
        name="Location", description="Centre of the brush sphere (world space)", subtype='XYZ', size=3,
        options={'SKIP_SAVE'},
    )
    radius: FloatProperty(
        name="Radius", description="Radius of the brush sphere (world units)", default=0.1, min=0.0,
        soft_max=10.0, subtype='DISTANCE', unit='LENGTH',
    )
    strength: FloatProperty(
        name="Strength",
        description="λ of the implicit Laplacian step: negative enhances (inflates, keeping detail), "
        "positive smooths. About 2–10 subtle, 10–50 strong; 100 and more saturates",
        default=-DEFAULT_STRENGTH, min=-1e6, max=1e6, soft_min=-100.0, soft_max=100.0,
    )
    falloff: EnumProperty(name="Falloff", items=FALLOFF_ITEMS, default='SMOOTH')
    use_symmetry: BoolProperty(
        name="Symmetry", description="Mirror the dab with the mesh's sculpt symmetry (X/Y/Z mirror)", default=True,
    )
    use_automask_face_sets: BoolProperty(
        name="Face Sets", description="Auto-masking: affect only the vertices of the face set under the brush",
        default=False,
    )
    face_set: IntProperty(
        name="Face Set", description="Face set for Face Sets auto-masking (0: the face set of the surface nearest "
        "to the location)", default=0, options={'SKIP_SAVE'},
    )

    @classmethod
    def poll(cls, context):
        return poll_sculpt(cls, context)

    def execute(self, context):
        import numpy as np

        from ..core import native
        from ..core.mesh_io import read_positions32, write_positions32
        from .brush import apply_dab, sculpt_problem

        obj = context.active_object
        if (msg := sculpt_problem(obj)) is not None:
            self.report({'ERROR'}, msg)
            return {'CANCELLED'}
        if not self.radius > 0.0:
            self.report({'ERROR'}, "The brush radius must be positive")
            return {'CANCELLED'}
        if (tqlbo := native.load_or_report(self)) is None:
            return {'CANCELLED'}
        before = None
        try:
            before = read_positions32(obj.data)
            moved, _ = apply_dab(
                obj, self.location, self.radius, self.strength, self.falloff, self.use_symmetry, tqlbo,
                use_automask_face_sets=self.use_automask_face_sets, face_set=self.face_set,
            )
        except native.errors(tqlbo) as ex:
            if before is not None and not np.array_equal(read_positions32(obj.data), before):
                write_positions32(obj.data, before)
            self.report({'ERROR'}, f"Enhance dab on '{obj.name}': {ex}")
            return {'CANCELLED'}
        if moved == 0:
            # Nothing inside the sphere (or all of it protected): no change, no undo step.
            return {'CANCELLED'}
        return {'FINISHED'}


classes = (
    SCULPT_OT_tq_enhance_dab,
)

register, unregister = bpy.utils.register_classes_factory(classes)
