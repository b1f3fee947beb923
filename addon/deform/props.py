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

ROTATION_ITEMS = (
    ('best_fit', "Best Fit", "Rotate each differential coordinate by the rotation that best maps its rest one-ring "
     "onto the posed one (as-rigid-as-possible local step)"),
    ('tangent_edge', "Tangent Edge", "Blender's Laplacian Deform: a frame from the normal and the most tangent edge"),
    ('none', "None", "Keep the differential coordinates fixed in world space (no rotation)"),
)
ANCHOR_ITEMS = (
    ('hard', "Hard", "Anchors stay exactly where you put them"),
    ('soft', "Soft", "Anchors are least-squares constraints weighted by their vertex-group weight (like Blender's modifier)"),
)
LAPLACIAN_ITEMS = (
    ('tqlbo', "TQLBO", "The thesis operator: cotangent on triangles, averaged fans on quads and n-gons"),
    ('cotan', "Cotangent", "Cotangent weights of each face's fan from its first corner"),
    ('uniform', "Uniform", "One per edge"),
    ('polygon', "Polygon", "Bunge et al. 2020 polygon Laplacian"),
)


class TQDeformHandle(PropertyGroup):
    """One handle empty: the object and its object-space matrix when the anchors were based."""

    target: PointerProperty(type=bpy.types.Object, name="Handle")
    rest_matrix: FloatVectorProperty(size=16, name="Rest Matrix", options={'HIDDEN'})


class TQDeformSettings(PropertyGroup):
    # Settings (used at bind; iterations also live).
    vertex_group: StringProperty(name="Anchors", description="Vertex group of the anchor vertices (weight > 0)")
    iterations: IntProperty(
        name="Iterations", default=2, min=0, max=50,
        description="Rotation updates after the first solve (each costs one more solve)")
    rotation: EnumProperty(name="Rotation", items=ROTATION_ITEMS, default='best_fit')
    anchors: EnumProperty(name="Anchor Mode", items=ANCHOR_ITEMS, default='hard')
    laplacian: EnumProperty(name="Laplacian", items=LAPLACIAN_ITEMS, default='tqlbo')
    live: BoolProperty(
        name="Live", default=True,
        description="Follow moved anchors and handles as they move (off: only with Update Pose)")
    live_solve: EnumProperty(
        name="Live Solve", default='FAST',
        items=(('FAST', "Fast", "While you drag in the viewport: one solve per update, started from the previous "
                "pose, and the exact pose once the motion stops. Frames, renders, bakes and scripts always get the "
                "exact pose"),
               ('FULL', "Full", "The exact pose (all iterations from the rest shape) on every update, also while "
                "dragging (slower)")))

    # Bind record (written by Bind, read when the binding is rebuilt after loading a file).
    bound: BoolProperty(name="Bound", default=False, options={'HIDDEN'})
    n_vertices: IntProperty(options={'HIDDEN'})
    n_faces: IntProperty(options={'HIDDEN'})
    n_corners: IntProperty(options={'HIDDEN'})
    connectivity_hash: StringProperty(options={'HIDDEN'}, description="64-bit hash of the faces at bind (hex)")
    n_anchors: IntProperty(options={'HIDDEN'})
    handles: CollectionProperty(type=TQDeformHandle)
    bind_id: StringProperty(options={'HIDDEN'}, description="Identity of the bind (a random hex id)")

    # On a handle empty: the bound object it drives (a pointer: survives renames; a duplicated
    # mesh object whose handles point to another owner is a copy, not a binding).
    handle_owner: PointerProperty(type=bpy.types.Object, name="Handle Of", options={'HIDDEN'})

    # Bake for farms (object.tq_deform_bake_range): the point cache and its frames.
    bake_path: StringProperty(name="Baked Cache", subtype='FILE_PATH', options={'HIDDEN'})
    bake_start: IntProperty(options={'HIDDEN'})
    bake_end: IntProperty(options={'HIDDEN'})

    # Last outcome of a live update, shown in the panel (handlers cannot report).
    status: StringProperty(name="Status", options={'SKIP_SAVE'})
    status_is_error: BoolProperty(options={'SKIP_SAVE'})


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
