# SPDX-License-Identifier: GPL-3.0-or-later
"""Laplacian Smooth and Enhance operators (thesis ch. 3–4) on the active mesh.

Object Mode smooths the whole mesh (the active shape key when it has keys); Edit Mode only the
selected vertices (the others are pinned: weight 0). The properties are named like those of
Blender's Laplacian Smooth modifier where they overlap; ``laplacian`` picks the operator kind
and ``update_curvature`` rebuilds it at every iteration (Blender's modifier does not).

*Enhance* is the same operator with defaults for inflation: λ = −30 (thesis Fig. 3-8 uses
−30, −100, −400), volume preservation on (turn it off to let the shape grow). λ keeps its sign
in both: a negative λ in Smooth enhances, a positive one in Enhance smooths.

The properties are ``core/schema.py``'s (shared with the TQ stack's modifiers), drawn by
``ui/layout.py``. ``execute`` is thin: the work is in ``core/smoothing.py`` (imported lazily);
long runs go modal with progress and Esc (``operators/modal.py``).
"""

import bpy
from bpy.types import Operator

from ..core import checks
from ..core.schema import KIND_DEFAULTS, parameter_properties
from ..ui.layout import draw_parameters
from .modal import TaskOperator


class _SmoothBase(TaskOperator):
    bl_options = {'REGISTER', 'UNDO'}
    verb = "Smoothed"

    @classmethod
    def poll(cls, context):
        return checks.poll_active_mesh(cls, context)

    def work_size(self, context):
        obj = context.active_object
        return len(obj.data.vertices) * self.iterations

    def make_task(self, context):
        from ..core import native, smoothing

        obj = context.active_object
        params = smoothing.params_of(self)
        target = smoothing.read_target(obj, params["vertex_group"], params["invert_vertex_group"])
        return smoothing.SmoothTask(native.load(), target, params, verb=self.verb)

    def draw(self, context):
        draw_parameters(self.layout, self, context.active_object)


class OBJECT_OT_tq_smooth(_SmoothBase, Operator):
    """Laplacian smoothing with the TQLBO operator: the whole mesh in Object Mode, the selected \
vertices in Edit Mode"""

    bl_idname = "object.tq_smooth"
    bl_label = "TQ Laplacian: Smooth"
    __annotations__ = parameter_properties(**KIND_DEFAULTS['SMOOTH'])


class OBJECT_OT_tq_enhance(_SmoothBase, Operator):
    """Enhance (inflate) the shape along its curvature: Laplacian smoothing run backwards \
(negative λ), volume preserved by default"""

    bl_idname = "object.tq_enhance"
    bl_label = "TQ Laplacian: Enhance"
    verb = "Enhanced"
    __annotations__ = parameter_properties(**KIND_DEFAULTS['ENHANCE'])


classes = (
    OBJECT_OT_tq_smooth,
    OBJECT_OT_tq_enhance,
)

register, unregister = bpy.utils.register_classes_factory(classes)
