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
        problem = native.diagnosis()
        if problem is None:
            layout.label(text=native.status(), icon='INFO')
            return
        # A damaged or unsupported install: what is wrong, what to do, and the raw error. Labels
        # do not wrap, so long sentences are split at word boundaries.
        box = layout.box()
        box.label(text="The native library could not be loaded", icon='ERROR')
        for title, text in (("Cause", problem.cause), ("To fix", problem.remedy), ("Error", problem.detail)):
            if text:
                for i, line in enumerate(_wrap(f"{title}: {text}")):
                    box.label(text=line, icon='BLANK1' if i else 'DOT')


def _wrap(text, width=90):
    import textwrap

    return textwrap.wrap(text, width) or [""]


classes = (
    TQLaplacianPreferences,
)

register, unregister = bpy.utils.register_classes_factory(classes)
