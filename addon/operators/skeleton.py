# SPDX-License-Identifier: GPL-3.0-or-later
"""Skeleton: extract a curve skeleton by Laplacian contraction and build an edge mesh and an
Armature from it (thesis ch. 6; Au et al. 2008).

Operators
* ``object.tq_skeleton`` — skeleton of the active mesh: (a) an edge-mesh object of the
  skeleton graph, (b) an Armature whose bone chains follow the skeleton's branches (a cycle is
  cut at one edge, and the report says so), optionally (c) the mesh parented to it with
  TQ weights (``core/weights.py``, the default), weights from the skeleton's vertex → node map
  or Blender's automatic weights. It runs on the
  common modal task (``operators/modal.py``): invoked from the UI on a big enough mesh, one
  contraction iteration per timer tick with a progress bar and status text, other input
  blocked, Esc or right-click cancels and leaves the scene untouched; ``execute()`` (headless,
  scripts, the redo panel) runs the same steps in one call.
* ``object.tq_skeleton_preview`` — a copy of the mesh contracted by N iterations, like the
  contraction viewer of the thesis's sjSkeletonizer (Fig. 6-5 b).

The work — the rig, the objects, the steps — is ``core/skeleton.py`` (imported lazily).
"""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty
from bpy.types import Operator

from ..core import checks, native
from ..core.schema import laplacian_property
from .modal import TaskOperator

PARENTING = (
    ('NONE', "None", "Do not parent the mesh"),
    ('TQ', "TQ Weights",
     "Parent with automatic weights computed on the TQ operator (heat diffusion, one vertex group per bone)"),
    ('SKELETON', "Skeleton Regions",
     "Parent with weights from the skeleton's vertex → node map (each vertex follows the bones of its node)"),
    ('AUTO', "Automatic Weights", "Parent with Blender's automatic (bone heat) weights"),
)

#: The operator's properties passed to ``tqlbo.SkeletonContraction``.
CONTRACTION_OPTIONS = ("laplacian", "max_iterations", "volume_ratio", "sl", "wd", "shape_weight", "sampling_weight",
                       "prune")


def _contraction_properties():
    """What the skeleton and its preview share."""
    return dict(
        laplacian=laplacian_property("Operator used for the contraction, recomputed every iteration"),
        sl=FloatProperty(name="Contraction Growth", default=2.0, min=1.0, max=10.0,
                         description="Factor S_L by which the contraction weight grows every iteration"),
        wd=FloatProperty(name="Normal Constraint", default=0.0, min=0.0, max=100.0,
                         description="Weight of the thesis's plane constraint (eq. 6-3): vertices prefer to move "
                                     "along their normals. 0 = off (measured not to help once nodes are centred)"),
    )


def _skeleton_properties():
    return dict(
        **_contraction_properties(),
        max_iterations=IntProperty(name="Max Iterations", default=30, min=1, max=200,
                                   description="Stop contracting after this many iterations"),
        volume_ratio=FloatProperty(name="Volume Ratio", default=1e-5, min=0.0, max=0.5, precision=6, step=1,
                                   description="Stop when the volume has shrunk to this fraction of the original"),
        shape_weight=FloatProperty(name="Shape Cost", default=0.1, min=0.0, max=10.0,
                                   description="Surgery: weight of the shape cost (distance to the incident edge lines)"),
        sampling_weight=FloatProperty(name="Sampling Cost", default=1.0, min=0.0, max=10.0,
                                      description="Surgery: weight of the sampling cost (keeps nodes evenly spaced)"),
        prune=BoolProperty(name="Prune Twigs", default=True,
                           description="Merge branches shorter than the local radius into their junction"),
        create_mesh=BoolProperty(name="Skeleton Mesh", default=True,
                                 description="Create an edge-mesh object of the skeleton"),
        create_armature=BoolProperty(name="Armature", default=True,
                                     description="Create an armature whose bones follow the skeleton's branches"),
        bone_length=FloatProperty(name="Bone Length", default=0.08, min=0.0, max=1.0, subtype='FACTOR',
                                  description="Target bone length as a fraction of the object's size (0: one bone "
                                              "per skeleton edge)"),
        parenting=EnumProperty(name="Parent Mesh", items=PARENTING, default='TQ',
                               description="Parent the mesh to the new armature (when one is made)"),
    )


class OBJECT_OT_tq_skeleton(TaskOperator, Operator):
    """Extract the curve skeleton of the active mesh by Laplacian contraction and build an edge mesh and an armature from it"""

    bl_idname = "object.tq_skeleton"
    bl_label = "TQ Laplacian: Skeleton"
    bl_options = {'REGISTER', 'UNDO'}
    __annotations__ = _skeleton_properties()

    @classmethod
    def poll(cls, context):
        return checks.poll_active_mesh(cls, context)

    def work_size(self, context):
        return len(context.active_object.data.vertices) * self.max_iterations

    def make_task(self, context):
        from ..core import skeleton

        options = {name: getattr(self, name) for name in CONTRACTION_OPTIONS}
        return skeleton.SkeletonTask(native.load(), context.active_object, options, create_mesh=self.create_mesh,
                                     create_armature=self.create_armature, bone_length=self.bone_length,
                                     parenting=self.parenting)

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        col = layout.column(heading="Contraction")
        for p in ("laplacian", "max_iterations", "volume_ratio", "sl", "wd"):
            col.prop(self, p)
        col = layout.column(heading="Surgery")
        for p in ("shape_weight", "sampling_weight", "prune"):
            col.prop(self, p)
        col = layout.column(heading="Output")
        col.prop(self, "create_mesh")
        col.prop(self, "create_armature")
        sub = col.column()
        sub.active = self.create_armature
        sub.prop(self, "bone_length")
        sub.prop(self, "parenting")


class OBJECT_OT_tq_skeleton_preview(Operator):
    """Create a copy of the active mesh contracted by the skeleton's Laplacian contraction (a preview of its first iterations)"""

    bl_idname = "object.tq_skeleton_preview"
    bl_label = "TQ Laplacian: Contraction Preview"
    bl_options = {'REGISTER', 'UNDO'}

    __annotations__ = dict(
        iterations=IntProperty(name="Iterations", default=3, min=0, max=200,
                               description="Contraction iterations to preview"),
        **_contraction_properties(),
    )

    @classmethod
    def poll(cls, context):
        return checks.poll_active_mesh(cls, context)

    def execute(self, context):
        from ..core import mesh_io
        from ..core.skeleton import link_like

        obj = context.active_object
        if (ready := checks.mesh_and_native(self, obj)) is None:
            return {'CANCELLED'}
        mesh, tqlbo = ready
        positions, corner_verts, face_offsets = mesh_io.read_mesh(mesh)
        try:
            job = tqlbo.SkeletonContraction(positions, corner_verts, face_offsets, laplacian=self.laplacian,
                                            sl=self.sl, wd=self.wd, max_iterations=self.iterations)
            while not job.done:
                job.step()
            contracted = job.positions()
            info = job.progress()
        except native.errors(tqlbo) as ex:
            self.report({'ERROR'}, f"Mesh '{mesh.name}': {ex}")
            return {'CANCELLED'}
        if obj.mode != 'OBJECT':
            bpy.ops.object.mode_set(mode='OBJECT')
        copy = mesh.copy()
        copy.name = f"{mesh.name}.contracted"
        mesh_io.write_positions(copy, contracted)
        new = bpy.data.objects.new(f"{obj.name}.contracted", copy)
        link_like(context, new, obj)
        self.report({'INFO'}, f"'{new.name}': contracted by {info['iteration']} iterations to volume ratio {info['ratio']:.1e}")
        return {'FINISHED'}


classes = (
    OBJECT_OT_tq_skeleton,
    OBJECT_OT_tq_skeleton_preview,
)

register, unregister = bpy.utils.register_classes_factory(classes)
