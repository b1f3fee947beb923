# SPDX-License-Identifier: GPL-3.0-or-later
"""Laplacian Smooth and Enhance operators (thesis ch. 3–4) on the active mesh.

Object Mode smooths the whole mesh (the active shape key when it has keys); Edit Mode only the
selected vertices (the others are pinned: weight 0). The properties are named like those of
Blender's Laplacian Smooth modifier where they overlap; ``laplacian`` picks the operator kind
and ``update_curvature`` rebuilds it at every iteration (Blender's modifier does not).

*Enhance* is the same operator with defaults for inflation: λ = −30 (thesis Fig. 3-8 uses
−30, −100, −400), volume preservation on (turn it off to let the shape grow). λ keeps its sign
in both: a negative λ in Smooth enhances, a positive one in Enhance smooths.

``execute`` is thin: the work is in ``core/smoothing.py`` (imported lazily); long runs go modal
with progress and Esc (``operators/modal.py``).
"""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty
from bpy.types import Operator

from ..core import checks
from ..core.smoothing import LAPLACIAN_ITEMS
from .modal import TaskOperator

# λ: the hard range lets any value be typed, so that tqlbo can refuse |λ| > 1e5 with its own
# message ("lambda_factor = 1e6 is outside the supported range ..."); the soft range is what
# dragging gives.
LAMBDA_HARD = 1e7
LAMBDA_SOFT = 1000.0
MAX_ITERATIONS = 10_000  # tqlbo's own limit


def _vertex_group_search(self, context, edit_text):
    obj = getattr(self, "id_data", None)
    if not isinstance(obj, bpy.types.Object):
        obj = context.active_object
    if obj is None:
        return []
    text = edit_text.lower()
    return [g.name for g in obj.vertex_groups if text in g.name.lower()]


def parameter_properties(lambda_factor=0.5, lambda_border=0.0, use_volume_preserve=True, update=None, options=None):
    """Annotations of the smoothing parameters, shared by the operators and the stack's
    modifiers (which pass ``update`` so that a change re-evaluates the stack)."""
    kw = {} if update is None else {"update": update}
    if options is not None:
        kw["options"] = options
    return {
        "lambda_factor": FloatProperty(
            name="Lambda Factor",
            description="Signed diffusion factor λ: positive smooths, negative enhances (inflates). With "
            "Normalized it is scale-free; area-weighted it has units of area",
            default=lambda_factor, min=-LAMBDA_HARD, max=LAMBDA_HARD, soft_min=-LAMBDA_SOFT, soft_max=LAMBDA_SOFT,
            step=10, precision=3, **kw),
        "lambda_border": FloatProperty(
            name="Border",
            description="Signed factor for boundary vertices (open or non-manifold edges), smoothed as curves "
            "with inverse edge-length weights (thesis eq. 4-3); 0 keeps them fixed",
            default=lambda_border, min=-LAMBDA_HARD, max=LAMBDA_HARD, soft_min=-LAMBDA_SOFT, soft_max=LAMBDA_SOFT,
            step=10, precision=3, **kw),
        "iterations": IntProperty(
            name="Repeat", description="Number of implicit smoothing steps",
            default=1, min=1, max=MAX_ITERATIONS, soft_max=20, **kw),
        "use_volume_preserve": BoolProperty(
            name="Preserve Volume",
            description="Rescale about the centroid after each step so the enclosed volume stays the original "
            "(exactly, even with pinned vertices or masked axes)",
            default=use_volume_preserve, **kw),
        "use_normalized": BoolProperty(
            name="Normalized",
            description="Normalized operator (each vertex's weights sum to one, thesis eq. 3-7); off: the "
            "area-weighted Laplace-Beltrami operator (one step on the unit sphere gives radius 1/(1+2λ))",
            default=True, **kw),
        "use_x": BoolProperty(name="X", description="Smooth along the local X axis", default=True, **kw),
        "use_y": BoolProperty(name="Y", description="Smooth along the local Y axis", default=True, **kw),
        "use_z": BoolProperty(name="Z", description="Smooth along the local Z axis", default=True, **kw),
        "vertex_group": StringProperty(
            name="Vertex Group",
            description="Vertex group whose weights scale λ per vertex (weight 0 pins a vertex)",
            default="", search=_vertex_group_search, **kw),
        "invert_vertex_group": BoolProperty(
            name="Invert", description="Use 1 − weight", default=False, **kw),
        "laplacian": EnumProperty(
            name="Laplacian", description="Discrete Laplace operator", items=LAPLACIAN_ITEMS, default='tqlbo', **kw),
        "update_curvature": BoolProperty(
            name="Update Curvature",
            description="Rebuild the operator from the current shape at every repeat (curvature flow). Off: "
            "factor once and re-solve, as Blender's Laplacian Smooth modifier does",
            default=True, **kw),
    }


def draw_parameters(layout, owner, obj, show_lambda=True):
    """The parameters as Blender's Laplacian Smooth modifier lays them out, plus ours."""
    layout.use_property_split = True
    layout.use_property_decorate = False
    col = layout.column()
    if show_lambda:
        col.prop(owner, "lambda_factor", text="Lambda Factor")
    col.prop(owner, "lambda_border", text="Border")
    col.prop(owner, "iterations")
    row = col.row(heading="Axis", align=True)
    for axis in ("use_x", "use_y", "use_z"):
        row.prop(owner, axis, toggle=True)
    col.prop(owner, "use_volume_preserve")
    col.prop(owner, "use_normalized")
    col.prop(owner, "update_curvature")
    col.prop(owner, "laplacian")
    row = col.row(align=True)
    if obj is not None and obj.type == 'MESH':
        row.prop_search(owner, "vertex_group", obj, "vertex_groups", text="Vertex Group")
    else:
        row.prop(owner, "vertex_group")
    sub = row.row(align=True)
    sub.active = bool(owner.vertex_group)
    sub.prop(owner, "invert_vertex_group", text="", icon='ARROW_LEFTRIGHT')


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
    __annotations__ = parameter_properties(lambda_factor=0.5, lambda_border=0.0, use_volume_preserve=True)


class OBJECT_OT_tq_enhance(_SmoothBase, Operator):
    """Enhance (inflate) the shape along its curvature: Laplacian smoothing run backwards \
(negative λ), volume preserved by default"""

    bl_idname = "object.tq_enhance"
    bl_label = "TQ Laplacian: Enhance"
    verb = "Enhanced"
    __annotations__ = parameter_properties(lambda_factor=-30.0, lambda_border=0.0, use_volume_preserve=True)


classes = (
    OBJECT_OT_tq_smooth,
    OBJECT_OT_tq_enhance,
)

register, unregister = bpy.utils.register_classes_factory(classes)
