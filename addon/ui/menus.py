# SPDX-License-Identifier: GPL-3.0-or-later
"""The "TQ Laplacian" submenu, in the 3D Viewport's Object menu (Object Mode) and Mesh menu
(Edit Mode). A new tool adds one ``(idname, text, icon)`` line to ``ENTRIES``.

Also "With TQ Weights" (``object.tq_parent_weights``) where Blender's parenting choices are:
Object ▸ Parent (a Python menu, appended to), and the Ctrl+P menu. Blender builds the Ctrl+P
menu in C inside ``object.parent_set``'s invoke, so nothing can be appended to it: the add-on
maps Ctrl+P in Object Mode to :class:`VIEW3D_MT_tq_parent_set`, which lists Blender's own
entries for the active object's type (the same ``object.parent_set`` calls) with ours after
"With Automatic Weights". The mapping is an add-on keymap item, so Preferences ▸ Keymap shows
it and can turn it off; disabling the extension removes it."""

import bpy
from bpy.types import Menu

# Drawn in this order; an operator whose poll fails is shown greyed out with its reason.
ENTRIES = (
    ("object.tq_check_mesh", "Check Mesh", 'CHECKMARK'),
    ("object.tq_skeleton", "Skeleton", 'ARMATURE_DATA'),
    ("object.tq_skeleton_preview", "Contraction Preview", 'MOD_SHRINKWRAP'),
    ("object.tq_parent_weights", "Parent with TQ Weights", 'GROUP_BONE'),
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


# Blender's Ctrl+P entries: (text, parent_set type, keep_transform), in Blender's order.
_PARENT_OBJECT = (("Object", 'OBJECT', False), ("Object (Keep Transform)", 'OBJECT', True))
_PARENT_BY_TYPE = {
    'ARMATURE': (("Armature Deform", 'ARMATURE', False), ("   With Empty Groups", 'ARMATURE_NAME', False),
                 ("   With Envelope Weights", 'ARMATURE_ENVELOPE', False),
                 ("   With Automatic Weights", 'ARMATURE_AUTO', False), None,
                 ("Bone", 'BONE', False), ("Bone Relative", 'BONE_RELATIVE', False)),
    'CURVE': (("Curve Deform", 'CURVE', False), ("Follow Path", 'FOLLOW', False), ("Path Constraint", 'PATH_CONST', False)),
    'LATTICE': (("Lattice Deform", 'LATTICE', False),),
}
TQ_WEIGHTS_TEXT = "   With TQ Weights"


class VIEW3D_MT_tq_parent_set(Menu):
    """Blender's Ctrl+P choices for the active object, with "With TQ Weights" for an armature."""

    bl_label = "Set Parent To"

    def draw(self, context):
        layout = self.layout
        layout.operator_context = 'EXEC_DEFAULT'
        for text, kind, keep in _PARENT_OBJECT:
            op = layout.operator("object.parent_set", text=text)
            op.type, op.keep_transform = kind, keep
        layout.operator("object.parent_no_inverse_set", text="Object (Without Inverse)").keep_transform = False
        layout.operator("object.parent_no_inverse_set", text="Object (Keep Transform Without Inverse)").keep_transform = True
        active = context.active_object
        for entry in _PARENT_BY_TYPE.get(active.type if active else None, ()):
            if entry is None:
                layout.operator("object.tq_parent_weights", text=TQ_WEIGHTS_TEXT)
                continue
            text, kind, keep = entry
            layout.operator("object.parent_set", text=text).type = kind


def parent_menu_func(self, context):
    """Object ▸ Parent: "With TQ Weights" after Blender's entries."""
    self.layout.separator()
    self.layout.operator("object.tq_parent_weights", text="With TQ Weights")


_keymaps = []


def _register_keymap():
    kc = bpy.context.window_manager.keyconfigs.addon
    if kc is None:  # background mode
        return
    km = kc.keymaps.new(name="Object Mode", space_type='EMPTY')
    kmi = km.keymap_items.new("wm.call_menu", 'P', 'PRESS', ctrl=True)
    kmi.properties.name = VIEW3D_MT_tq_parent_set.__name__
    _keymaps.append((km, kmi))


def _unregister_keymap():
    for km, kmi in _keymaps:
        km.keymap_items.remove(kmi)
    _keymaps.clear()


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
    VIEW3D_MT_tq_parent_set,
)

_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    for name in PARENT_MENUS:
        getattr(bpy.types, name).append(menu_func)
    bpy.types.VIEW3D_MT_object_parent.append(parent_menu_func)
    _register_keymap()


def unregister():
    _unregister_keymap()
    bpy.types.VIEW3D_MT_object_parent.remove(parent_menu_func)
    for name in PARENT_MENUS:
        getattr(bpy.types, name).remove(menu_func)
    _unregister_classes()
