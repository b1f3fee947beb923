# SPDX-License-Identifier: GPL-3.0-or-later
"""Add-on preferences (Edit > Preferences > Add-ons > TQ Laplacian)."""

import bpy
from bpy.types import AddonPreferences


class TQLaplacianPreferences(AddonPreferences):
    # Extensions are registered under their package name (``bl_ext.<repo>.tq_laplacian``),
    # so the id must be ``__package__``, never a literal.
    bl_idname = __package__

    def draw(self, context):
        from .core import native

        layout = self.layout
        status = native.status()
        layout.label(text=status, icon='INFO' if native.available() else 'ERROR')


classes = (
    TQLaplacianPreferences,
)

register, unregister = bpy.utils.register_classes_factory(classes)
