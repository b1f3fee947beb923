# SPDX-License-Identifier: GPL-3.0-or-later
"""The Laplacian Deform panel (Properties editor > Object Data), next to the vertex groups."""

import bpy
from bpy.types import Panel

from .layout import MeshPropertiesPanel


class DATA_PT_tq_deform(MeshPropertiesPanel, Panel):
    bl_label = "TQ Laplacian Deform"
    bl_context = "data"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        obj = context.object
        st = obj.tq_deform
        if not st.bound:
            op = layout.operator("object.tq_deform_bind", text="Bind", icon='LINKED')
            if obj.vertex_groups.active is not None:
                op.vertex_group = obj.vertex_groups.active.name
            layout.label(text="Anchors: the active vertex group (weight > 0)", icon='INFO')
            return
        col = layout.column()
        col.label(text=f"Anchors: '{st.vertex_group}' ({st.n_anchors} vertices)", icon='GROUP_VERTEX')
        col.prop(st, "energy")
        if st.energy == 'ARAP':
            col.label(text=f"{st.anchors.title()} anchors")
        else:
            col.label(text=f"{st.rotation.replace('_', ' ').title()} rotations, {st.anchors} anchors, {st.laplacian}")
        col.prop(st, "iterations")
        col.prop(st, "live")
        sub = col.column()
        sub.active = st.live
        sub.prop(st, "live_solve")
        if len(st.handles):
            box = layout.box()
            box.label(text=f"Handles ({len(st.handles)})")
            for h in st.handles:
                box.prop(h, "target", text="")
        row = layout.row(align=True)
        row.operator("object.tq_deform_update", text="Update Pose", icon='FILE_REFRESH')
        row.operator("object.tq_deform_bake", text="Bake", icon='SHAPEKEY_DATA')
        layout.operator("object.tq_deform_bake_range", text="Bake Animation (Point Cache)", icon='FILE_CACHE')
        layout.operator("object.tq_deform_unbind", text="Unbind", icon='UNLINKED')
        if st.bake_path:
            layout.label(text=f"Baked {st.bake_start}–{st.bake_end}: {st.bake_path}", icon='FILE_CACHE')
        if not context.scene.render.use_lock_interface and len(st.handles):
            layout.label(text="Renders need Render > Lock Interface (or a bake)", icon='ERROR')
        if st.status:
            layout.label(text=st.status, icon='ERROR' if st.status_is_error else 'CHECKMARK')
        from ..deform import session

        if note := session.note(obj):
            layout.label(text=note, icon='INFO')


classes = (
    DATA_PT_tq_deform,
)

register, unregister = bpy.utils.register_classes_factory(classes)
