# SPDX-License-Identifier: GPL-3.0-or-later
"""Settings and bind record of Laplacian Deform, stored on the object (saved in the .blend)."""

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatVectorProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)
from bpy.types import PropertyGroup

from ..core.schema import deform_properties


class TQDeformHandle(PropertyGroup):
    """One handle empty: the object and its object-space matrix when the anchors were based."""

    target: PointerProperty(type=bpy.types.Object, name="Handle")
    rest_matrix: FloatVectorProperty(size=16, name="Rest Matrix", options={'HIDDEN'})


def _energy_changed(settings, context):
    """A bound object's energy changed: its live binding is rebuilt (from the saved rest data)
    by the next update, which the change itself triggers (the key of a pose includes the energy).
    Nothing to do here but make sure that update comes, also for a change made by a script."""
    obj = settings.id_data
    if isinstance(obj, bpy.types.Object) and settings.bound:
        obj.update_tag()


def _settings_properties():
    return dict(
        # Settings (used at bind; iterations also live), the Bind operator's (core/schema.py).
        vertex_group=StringProperty(name="Anchors", description="Vertex group of the anchor vertices (weight > 0)"),
        **deform_properties(energy_update=_energy_changed),
        live=BoolProperty(
            name="Live", default=True,
            description="Follow moved anchors and handles as they move (off: only with Update Pose)"),
        live_solve=EnumProperty(
            name="Live Solve", default='FAST',
            items=(('FAST', "Fast", "While you drag in the viewport: one solve per update, started from the previous "
                    "pose, and the exact pose once the motion stops. Frames, renders, bakes and scripts always get the "
                    "exact pose"),
                   ('FULL', "Full", "The exact pose (all iterations from the rest shape) on every update, also while "
                    "dragging (slower)"))),
        # Bind record (written by Bind, read when the binding is rebuilt after loading a file).
        bound=BoolProperty(name="Bound", default=False, options={'HIDDEN'}),
        n_vertices=IntProperty(options={'HIDDEN'}),
        n_faces=IntProperty(options={'HIDDEN'}),
        n_corners=IntProperty(options={'HIDDEN'}),
        connectivity_hash=StringProperty(options={'HIDDEN'}, description="64-bit hash of the faces at bind (hex)"),
        n_anchors=IntProperty(options={'HIDDEN'}),
        handles=CollectionProperty(type=TQDeformHandle),
        bind_id=StringProperty(options={'HIDDEN'}, description="Identity of the bind (a random hex id)"),
        # On a handle empty: the bound object it drives (a pointer: survives renames; a duplicated
        # mesh object whose handles point to another owner is a copy, not a binding).
        handle_owner=PointerProperty(type=bpy.types.Object, name="Handle Of", options={'HIDDEN'}),
        # Bake for farms (object.tq_deform_bake_range): the point cache and its frames.
        bake_path=StringProperty(name="Baked Cache", subtype='FILE_PATH', options={'HIDDEN'}),
        bake_start=IntProperty(options={'HIDDEN'}),
        bake_end=IntProperty(options={'HIDDEN'}),
        # Last outcome of a live update, shown in the panel (handlers cannot report).
        status=StringProperty(name="Status", options={'SKIP_SAVE'}),
        status_is_error=BoolProperty(options={'SKIP_SAVE'}),
    )


class TQDeformSettings(PropertyGroup):
    """Laplacian Deform's settings and bind record of one object (``Object.tq_deform``)."""

    __annotations__ = _settings_properties()


classes = (
    TQDeformHandle,
    TQDeformSettings,
)

_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    bpy.types.Object.tq_deform = PointerProperty(type=TQDeformSettings)


def unregister():
    del bpy.types.Object.tq_deform
    _unregister_classes()
