# SPDX-License-Identifier: GPL-3.0-or-later
"""Families of shapes (thesis §3.6, Fig. 3-1 and 3-5): one shape key per λ.

Optionally applies Blender's own Catmull-Clark subdivision first (a SUBSURF modifier, applied;
Blender interpolates the vertex groups, so weights painted on the coarse cage carry over as
smooth influence zones), then computes, from the base shape, one Enhance/Smooth result per λ
from ``lambda_start`` to ``lambda_end`` in ``steps`` equal steps (both ends included), each
stored as a shape key named like ``TQ λ=-5.0`` relative to the Basis, value 0. Keys of an
earlier run with the same names are overwritten. All members share one ``tqlbo.Smoother``
(same topology: the operator pattern and the Cholesky analysis are reused).

The subdivision is computed on a temporary copy; the object gets the subdivided mesh only
when every member has been computed, so cancelling (Esc) or an error leaves it unchanged.
"""

import bpy
from bpy.props import BoolProperty, IntProperty
from bpy.types import Operator

from ..core import checks
from ..core.schema import lambda_property, parameter_properties
from ..deform.guard import poll_not_bound
from ..ui.layout import draw_parameters
from .modal import TaskOperator

MAX_LEVELS = 6
MAX_STEPS = 1000


def _family_properties():
    props = parameter_properties(lambda_factor=0.0, lambda_border=0.0, use_volume_preserve=True)
    del props["lambda_factor"]  # λ runs from lambda_start to lambda_end
    props.update(
        use_subdivide=BoolProperty(
            name="Subdivide", description="Apply Blender's Catmull-Clark subdivision first (vertex groups are "
            "interpolated)", default=False),
        levels=IntProperty(name="Levels", description="Catmull-Clark subdivision levels", default=1, min=1,
                           max=MAX_LEVELS, soft_max=4),
        lambda_start=lambda_property("λ Start", "λ of the first shape key", 0.0),
        lambda_end=lambda_property("λ End", "λ of the last shape key", -240.0),
        steps=IntProperty(name="Steps", description="Number of equal λ steps from start to end (steps + 1 "
                          "shape keys)", default=48, min=1, max=MAX_STEPS, soft_max=100),
    )
    return props


class OBJECT_OT_tq_shape_family(TaskOperator, Operator):
    """Create a family of shapes: one shape key per λ from start to end (optionally after \
Catmull-Clark subdivision)"""

    bl_idname = "object.tq_shape_family"
    bl_label = "TQ Laplacian: Family of Shapes"
    bl_options = {'REGISTER', 'UNDO'}
    __annotations__ = _family_properties()

    @classmethod
    def poll(cls, context):
        return checks.poll_active_mesh(cls, context, modes=('OBJECT',)) and poll_not_bound(cls, context.active_object)

    def work_size(self, context):
        n = len(context.active_object.data.vertices)
        if self.use_subdivide:
            n *= 4 ** self.levels
        return n * (self.steps + 1) * self.iterations

    def make_task(self, context):
        from ..core import native, smoothing

        obj = context.active_object
        params = smoothing.params_of(self, lambda_factor=0.0)  # each member sets its own λ
        lambdas = smoothing.family_lambdas(self.lambda_start, self.lambda_end, self.steps)
        return smoothing.FamilyTask(native.load(), context, obj, params, lambdas,
                                    levels=self.levels if self.use_subdivide else 0)

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        col = layout.column()
        row = col.row(heading="Subdivide")
        row.prop(self, "use_subdivide", text="")
        sub = row.row()
        sub.active = self.use_subdivide
        sub.prop(self, "levels")
        col.prop(self, "lambda_start")
        col.prop(self, "lambda_end")
        col.prop(self, "steps")
        step = (self.lambda_end - self.lambda_start) / max(self.steps, 1)
        col.label(text=f"{self.steps + 1} shape keys, λ step {step:g}")
        draw_parameters(layout, self, context.active_object, show_lambda=False)


classes = (
    OBJECT_OT_tq_shape_family,
)

register, unregister = bpy.utils.register_classes_factory(classes)
