# SPDX-License-Identifier: GPL-3.0-or-later
"""Drawing shared by operators' redo panels and the panels: the smoothing parameters (the
schema is ``core/schema.py``) and the mixin of the Properties-editor panels on mesh objects."""


def draw_parameters(layout, owner, obj, show_lambda=True, decorate=False):
    """The parameters as Blender's Laplacian Smooth modifier lays them out, plus ours.
    ``owner`` is an operator or a stack modifier (both carry ``schema.parameter_properties``);
    ``decorate``: the keyframe decorators (the stack's animatable parameters)."""
    layout.use_property_split = True
    layout.use_property_decorate = decorate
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


class MeshPropertiesPanel:
    """Mixin of our Properties-editor panels (like ``MeshButtonsPanel`` of
    ``bl_ui/properties_data_mesh.py``): shown for a mesh object; subclasses set ``bl_context``."""

    bl_space_type = 'PROPERTIES'
    bl_region_type = 'WINDOW'

    @classmethod
    def poll(cls, context):
        obj = context.object
        return obj is not None and obj.type == 'MESH'
