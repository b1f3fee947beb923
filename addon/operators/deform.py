# SPDX-License-Identifier: GPL-3.0-or-later
"""Laplacian Deform operators: Bind, Unbind, Update Pose, Bake Pose, Bake Range (for farms).

Thin: each ``execute`` checks the context, calls ``deform.session`` (imported lazily) and turns
its ``DeformError`` into an error report with ``{'CANCELLED'}`` — the object is then unchanged.
Posing itself is live (``deform.handlers``); *Update Pose* is the same solve behind
``execute()``, for scripts, headless runs and when *Live* is off.
"""

import bpy
from bpy.props import BoolProperty, IntProperty, StringProperty
from bpy.types import Operator

from ..core import checks
from ..core.schema import deform_properties


def _poll_bound(cls, context, modes=('OBJECT',), bound=True):
    if not checks.poll_active_mesh(cls, context, modes):
        return False
    if bound and not context.active_object.tq_deform.bound:
        cls.poll_message_set("The active object is not bound (Bind it first)")
        return False
    return True


def _run_reporting(op, call):
    """Run a ``deform.session`` call that returns a message: report it (and tell the handlers),
    or report its ``DeformError`` and cancel."""
    from ..deform import handlers, session

    try:
        message = call()
    except session.DeformError as ex:
        op.report({'ERROR'}, str(ex))
        return {'CANCELLED'}
    handlers.mark_dirty()
    op.report({'INFO'}, message)
    return {'FINISHED'}


def _path_options():
    """Blender 4.5+ warns about a '//' path unless the property says it supports it; 4.2 has no
    such option (registering it fails there)."""
    return {'PATH_SUPPORTS_BLEND_RELATIVE'} if bpy.app.version >= (4, 5, 0) else set()


def _vertex_groups(self, context):
    obj = context.active_object
    groups = obj.vertex_groups if obj is not None else ()
    return [(g.name, g.name, f"Anchors: the vertices of '{g.name}' with weight > 0") for g in groups] or [
        ('', "(no vertex groups)", "Add a vertex group with the anchor vertices")]


class OBJECT_OT_tq_deform_bind(Operator):
    """Bind the mesh for Laplacian deformation: the vertices of the vertex group are the anchors;
    moving them (in Edit Mode or with the handles) poses the rest of the mesh"""

    bl_idname = "object.tq_deform_bind"
    bl_label = "TQ Laplacian: Bind Deform"
    bl_options = {'REGISTER', 'UNDO'}

    # The settings the object stores (core/schema.py), plus what only binding needs.
    __annotations__ = dict(
        vertex_group=StringProperty(
            name="Anchors", description="Vertex group of the anchors (weight > 0); empty: the active group",
            options={'SKIP_SAVE'}),
        **deform_properties(),
        handles=BoolProperty(
            name="Create Handles", default=True,
            description="An empty per connected group of anchors: move, rotate or animate it (or parent it to a "
                        "bone) to pose the mesh in Object Mode"),
    )

    @classmethod
    def poll(cls, context):
        if not checks.poll_active_mesh(cls, context, ('OBJECT',)):
            return False
        if len(context.active_object.vertex_groups) == 0:
            cls.poll_message_set("Add a vertex group with the anchor vertices first")
            return False
        return True

    def invoke(self, context, event):
        obj = context.active_object
        if not self.vertex_group:
            self.vertex_group = obj.tq_deform.vertex_group or (obj.vertex_groups.active.name if obj.vertex_groups.active else "")
        return self.execute(context)

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.prop_search(self, "vertex_group", context.active_object, "vertex_groups")
        for name in ("energy", "iterations", "rotation", "anchors", "laplacian", "handles"):
            layout.prop(self, name)

    def execute(self, context):
        from ..deform import session

        obj = context.active_object
        group = self.vertex_group or (obj.vertex_groups.active.name if obj.vertex_groups.active else "")
        return _run_reporting(self, lambda: session.bind(
            obj, group, iterations=self.iterations, rotation=self.rotation, anchors=self.anchors,
            laplacian=self.laplacian, energy=self.energy, handles=self.handles))


class OBJECT_OT_tq_deform_unbind(Operator):
    """Remove the Laplacian Deform binding (and its handles)"""

    bl_idname = "object.tq_deform_unbind"
    bl_label = "TQ Laplacian: Unbind Deform"
    bl_options = {'REGISTER', 'UNDO'}

    restore: BoolProperty(name="Restore Rest Shape", default=True,
                          description="Put the mesh back in the shape it had when it was bound")
    delete_handles: BoolProperty(name="Delete Handles", default=True)

    @classmethod
    def poll(cls, context):
        return _poll_bound(cls, context)

    def execute(self, context):
        from ..deform import handlers, session

        obj = context.active_object
        session.unbind(obj, restore=self.restore, delete_handles=self.delete_handles)
        handlers.mark_dirty()
        self.report({'INFO'}, f"Unbound '{obj.name}'" + (" (rest shape restored)" if self.restore else ""))
        return {'FINISHED'}


class OBJECT_OT_tq_deform_update(Operator):
    """Solve the pose now from the current anchors (Edit Mode) or handles, with the full iteration count"""

    bl_idname = "object.tq_deform_update"
    bl_label = "TQ Laplacian: Update Pose"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        return _poll_bound(cls, context, modes=('OBJECT', 'EDIT'))

    def execute(self, context):
        from ..deform import session

        obj = context.active_object
        try:
            ms = session.update(obj, context.evaluated_depsgraph_get(), live=False, force=True)
        except session.DeformError as ex:
            session.set_error(obj, str(ex))
            self.report({'ERROR'}, str(ex))
            return {'CANCELLED'}
        t = session.timings(obj)
        self.report({'INFO'}, f"Posed '{obj.name}': solve {ms:.1f} ms ({t.get('iterations')} iterations), "
                              f"write {t.get('write_ms', 0):.1f} ms")
        return {'FINISHED'}


class OBJECT_OT_tq_deform_bake(Operator):
    """Store the current pose as a shape key (over a Basis holding the rest shape) and unbind"""

    bl_idname = "object.tq_deform_bake"
    bl_label = "TQ Laplacian: Bake Pose to Shape Key"
    bl_options = {'REGISTER', 'UNDO'}

    name: StringProperty(name="Shape Key", default="Pose")

    @classmethod
    def poll(cls, context):
        return _poll_bound(cls, context)

    def execute(self, context):
        from ..deform import session

        obj = context.active_object
        return _run_reporting(self, lambda: session.bake(obj, self.name or "Pose"))


class OBJECT_OT_tq_deform_bake_range(Operator):
    """Bake the exact pose of every frame of a range to a point cache (PC2) played by a Mesh Cache
    modifier, so renders (a farm) need no add-on"""

    bl_idname = "object.tq_deform_bake_range"
    bl_label = "TQ Laplacian: Bake Deform Animation"
    bl_options = {'REGISTER', 'UNDO'}

    frame_start: IntProperty(name="Start", description="First frame (default: the scene's)", default=-(2**30))
    frame_end: IntProperty(name="End", description="Last frame (default: the scene's)", default=-(2**30))
    filepath: StringProperty(
        name="Cache File", subtype='FILE_PATH', default="//tq_deform_{object}.pc2", options=_path_options(),
        description="PC2 point cache to write ('//' is the .blend file's folder; {object} is the object's name)")

    @classmethod
    def poll(cls, context):
        return _poll_bound(cls, context)

    def execute(self, context):
        from ..deform import session

        obj = context.active_object
        scene = context.scene
        start = scene.frame_start if self.frame_start == -(2**30) else self.frame_start
        end = scene.frame_end if self.frame_end == -(2**30) else self.frame_end
        path = self.filepath.replace("{object}", bpy.path.clean_name(obj.name))
        return _run_reporting(self, lambda: session.bake_range(obj, scene, start, end, path))


classes = (
    OBJECT_OT_tq_deform_bind,
    OBJECT_OT_tq_deform_unbind,
    OBJECT_OT_tq_deform_update,
    OBJECT_OT_tq_deform_bake,
    OBJECT_OT_tq_deform_bake_range,
)

register, unregister = bpy.utils.register_classes_factory(classes)
