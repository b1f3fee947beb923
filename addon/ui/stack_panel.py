# SPDX-License-Identifier: GPL-3.0-or-later
"""The TQ modifier stack in the Properties editor's Modifiers tab: a list of the object's TQ
steps (add Smooth / Enhance at the end of the modifier stack, remove, move, show/hide), each row
with its position in Blender's stack and the reason when it passes its input through; the active
step's parameters (animatable: right-click > Insert Keyframe, drivers) and Apply; the status,
Update and Apply All. See ``core/stack/``."""

import bpy
from bpy.types import Panel, UIList

from ..core.schema import KIND_ICONS
from .layout import MeshPropertiesPanel, draw_parameters


def _reason(obj, item):
    from ..core import stack

    for k, row in enumerate(stack.steps(obj)):
        if row[2] == item:
            return stack.reason(obj, k)
    return "" if item.helper is not None else "The helper mesh is missing: press Update"


class TQ_UL_smooth_stack(UIList):
    """One row per TQ modifier: icon, name, λ, error sign, viewport toggle."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0, flt_flag=0):
        row = layout.row(align=True)
        row.prop(item, "name", text="", emboss=False, icon=KIND_ICONS.get(item.kind, 'MOD_SMOOTH'))
        sub = row.row(align=True)
        sub.active = item.show_viewport
        sub.label(text=f"λ {item.lambda_factor:g}")
        from ..core import stack

        obj = data.id_data
        md = stack.step_modifier(obj, item)
        if md is None:
            row.label(text="no modifier", icon='ERROR')
        else:
            sub.label(text=f"#{obj.modifiers.find(md.name) + 1}")
        if item.error or _reason(obj, item):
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
            layout.label(text="Non-destructive Smooth / Enhance steps in the modifier stack", icon='INFO')
            return

        if 0 <= st.active_index < len(st.modifiers):
            mod = st.modifiers[st.active_index]
            box = layout.box()
            head = box.row(align=True)
            head.prop(mod, "name", text="", icon=KIND_ICONS.get(mod.kind, 'MOD_SMOOTH'))
            head.operator("object.tq_stack_apply", text="Apply", icon='CHECKMARK').index = st.active_index
            why = mod.error or _reason(obj, mod)
            if why:
                box.label(text=why, icon='ERROR')
            draw_parameters(box, mod, obj, decorate=True)
            row = box.row()
            row.active = bool(mod.vertex_group)
            row.prop(mod, "vertex_group_influence", text="Influence")

        box = layout.box()
        if st.status:
            icon = {'ERROR': 'ERROR', 'WARNING': 'ERROR'}.get(st.status_level, 'INFO')
            box.label(text=st.status, icon=icon)
        row = box.row(align=True)
        row.operator("object.tq_stack_update", text="Update", icon='FILE_REFRESH')
        row.operator("object.tq_stack_apply_all", text="Apply All", icon='CHECKMARK')


classes = (
    TQ_UL_smooth_stack,
    DATA_PT_tq_smooth_stack,
)

register, unregister = bpy.utils.register_classes_factory(classes)
