# SPDX-License-Identifier: GPL-3.0-or-later
"""Check Mesh: assemble every Laplacian kind on the active mesh and report whether each is sound."""

import bpy
from bpy.types import Operator

from ..core import checks


class OBJECT_OT_tq_check_mesh(Operator):
    """Assemble every Laplacian kind on the active mesh and report whether each is sound"""

    bl_idname = "object.tq_check_mesh"
    bl_label = "TQ Laplacian: Check Mesh"
    # No 'UNDO': the operator only reads the mesh and reports, so an undo step would hold no
    # change (like the copy-to-clipboard operators of bl_operators/copy_global_transform.py).
    bl_options = {'REGISTER'}

    @classmethod
    def poll(cls, context):
        return checks.poll_active_mesh(cls, context)

    def execute(self, context):
        # Heavy imports (numpy, the native library) only when the operator runs.
        from ..core import diagnose, mesh_io, native

        obj = context.active_object  # poll() made sure it is a mesh object
        if (ready := checks.mesh_and_native(self, obj)) is None:
            return {'CANCELLED'}
        mesh, tqlbo = ready
        try:
            positions, corner_verts, face_offsets = mesh_io.read_mesh(mesh)
            results = diagnose.assess(tqlbo, positions, corner_verts, face_offsets)
        except native.errors(tqlbo) as ex:
            self.report({'ERROR'}, f"Mesh '{mesh.name}': {ex}")
            return {'CANCELLED'}

        all_ok = all(r.ok for r in results)
        self.report({'INFO'} if all_ok else {'WARNING'}, summary(obj.name, face_offsets, results))
        return {'FINISHED'}


def summary(name, face_offsets, results):
    """One line: face counts by size, assembly time per kind, and the verdict of the checks."""
    from ..core import mesh_io

    tris, quads, ngons = mesh_io.count_faces_by_size(face_offsets)
    times = ", ".join(f"{r.kind} {r.seconds * 1e3:.1f} ms" for r in results)
    failed = [f"{r.kind}: {', '.join(r.failures())}" for r in results if not r.ok]
    verdict = ("FAILED " + "; ".join(failed)) if failed else "all finite, symmetric, rows sum to 0, mass = area"
    return (
        f"'{name}': {len(face_offsets) - 1} faces ({tris} triangles, {quads} quads, {ngons} n-gons) "
        f"| assembled {times} | {verdict}"
    )


classes = (
    OBJECT_OT_tq_check_mesh,
)

register, unregister = bpy.utils.register_classes_factory(classes)
