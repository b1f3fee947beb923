# SPDX-License-Identifier: GPL-3.0-or-later
"""The TQ modifier stack in the Properties editor's Modifiers tab: a list of the object's TQ
modifiers (add Smooth / Enhance, remove, move, show/hide), the active one's parameters and
Apply, and the result (blend slider, status, Update, Apply All). See ``core/stack.py``."""

import bpy
from bpy.types import Panel, UIList

from ..core.schema import KIND_ICONS
from .layout import MeshPropertiesPanel, draw_parameters


class TQ_UL_smooth_stack(UIList):
    """One row per TQ modifier: icon, name, λ, error sign, viewport toggle."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0, flt_flag=0):
        row = layout.row(align=True)
        row.prop(item, "name", text="", emboss=False, icon=KIND_ICONS.get(item.kind, 'MOD_SMOOTH'))
        sub = row.row(align=True)
        sub.active = item.show_viewport
        sub.label(text=f"λ {item.lambda_factor:g}")
        if item.error:
            row.label(text="", icon='ERROR')
        row.prop(item, "show_viewport", text="", emboss=False,
                 icon='RESTRICT_VIEW_OFF' if item.show_viewport else 'RESTRICT_VIEW_ON')


class DATA_PT_tq_smooth_stack(MeshPropertiesPanel, Panel):
    bl_context = 'modifier'
    bl_label = "TQ Laplacian Stack"

    def draw(self, context):
        layout = self.layout
        obj = context.object
        st = obj.tq_smooth_stack

        row = layout.row(align=True)
        row.operator("object.tq_stack_add", text="Smooth", icon=KIND_ICONS['SMOOTH']).kind = 'SMOOTH'
        row.operator("object.tq_stack_add", text="Enhance", icon=KIND_ICONS['ENHANCE']).kind = 'ENHANCE'

        row = layout.row()
        row.template_list("TQ_UL_smooth_stack", "", st, "modifiers", st, "active_index", rows=3)
        col = row.column(align=True)
        col.operator("object.tq_stack_remove", icon='REMOVE', text="")
        col.separator()
        col.operator("object.tq_stack_move", icon='TRIA_UP', text="").direction = 'UP'
        col.operator("object.tq_stack_move", icon='TRIA_DOWN', text="").direction = 'DOWN'

        if not st.modifiers:
            layout.label(text="Non-destructive Smooth / Enhance, stored as the shape key 'TQ Result'", icon='INFO')
            return

        if 0 <= st.active_index < len(st.modifiers):
            mod = st.modifiers[st.active_index]
            box = layout.box()
            head = box.row(align=True)
            head.prop(mod, "name", text="", icon=KIND_ICONS.get(mod.kind, 'MOD_SMOOTH'))
            head.operator("object.tq_stack_apply", text="Apply", icon='CHECKMARK').index = st.active_index
            if mod.error:
                box.label(text=mod.error, icon='ERROR')
            draw_parameters(box, mod, obj)

        from ..core import stack

        box = layout.box()
        kb = stack.result_key(obj)
        if kb is not None:
            row = box.row(align=True)
            row.prop(kb, "value", text="Result Blend")
            row.prop(kb, "mute", text="", icon='HIDE_ON' if kb.mute else 'HIDE_OFF', emboss=False)
            if obj.active_shape_key == kb:
                box.label(text=f"The active shape key '{kb.name}' is recomputed: edit the Basis instead",
                          icon='ERROR')
        else:
            box.label(text="The result key is missing: press Update to recreate it", icon='ERROR')
        if st.status:
            icon = {'ERROR': 'ERROR', 'WARNING': 'ERROR'}.get(st.status_level, 'INFO')
            box.label(text=st.status, icon=icon)
        if obj.name in stack.pending():
            box.label(text="Updating…", icon='TIME')
        row = box.row(align=True)
        row.operator("object.tq_stack_update", text="Update", icon='FILE_REFRESH')
        row.operator("object.tq_stack_apply_all", text="Apply All", icon='CHECKMARK')


classes = (
    TQ_UL_smooth_stack,
    DATA_PT_tq_smooth_stack,
)

register, unregister = bpy.utils.register_classes_factory(classes)
