# SPDX-License-Identifier: GPL-3.0-or-later
"""The "TQ Laplacian" submenu, in the 3D Viewport's Object menu (Object Mode) and Mesh menu
(Edit Mode). A new tool adds one ``(idname, text, icon)`` line to ``ENTRIES``."""

import bpy
from bpy.types import Menu

# Drawn in this order; an operator whose poll fails is shown greyed out with its reason.
ENTRIES = (
    ("object.tq_check_mesh", "Check Mesh", 'CHECKMARK'),
    ("object.tq_skeleton", "Skeleton", 'ARMATURE_DATA'),
    ("object.tq_skeleton_preview", "Contraction Preview", 'MOD_SHRINKWRAP'),
    ("object.tq_smooth", "Smooth", 'MOD_SMOOTH'),
    ("object.tq_enhance", "Enhance", 'MOD_CAST'),
    ("object.tq_shape_family", "Family of Shapes", 'SHAPEKEY_DATA'),
    ("object.tq_deform_bind", "Bind Deform", 'LINKED'),
    ("object.tq_deform_update", "Update Deform Pose", 'FILE_REFRESH'),
    ("object.tq_deform_bake", "Bake Deform Pose", 'SHAPEKEY_DATA'),
    ("object.tq_deform_unbind", "Unbind Deform", 'UNLINKED'),
)

# Menus the submenu is appended to: Object > TQ Laplacian and (Edit Mode) Mesh > TQ Laplacian
# and Vertex > TQ Laplacian.
PARENT_MENUS = ("VIEW3D_MT_object", "VIEW3D_MT_edit_mesh", "VIEW3D_MT_edit_mesh_vertices")


class VIEW3D_MT_tq_laplacian(Menu):
    bl_label = "TQ Laplacian"

    def draw(self, context):
        layout = self.layout
        for idname, text, icon in ENTRIES:
            layout.operator(idname, text=text, icon=icon)


def menu_func(self, context):
    self.layout.separator()
    self.layout.menu(VIEW3D_MT_tq_laplacian.__name__)


classes = (
    VIEW3D_MT_tq_laplacian,
)

_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    for name in PARENT_MENUS:
        getattr(bpy.types, name).append(menu_func)


def unregister():
    for name in PARENT_MENUS:
        getattr(bpy.types, name).remove(menu_func)
    _unregister_classes()
