# SPDX-License-Identifier: GPL-3.0-or-later
"""The Enhance sculpt tool: a Sculpt Mode ``WorkSpaceTool`` whose left-click starts a Drag Dot stroke.

Drag Dot (thesis §3.5): press places the dab under the cursor (ray cast against the mesh as it
was when the stroke started), dragging moves it and shows the result at the new spot (the
previous preview is restored first, so dabs never accumulate), release commits one dab as one
undo step by calling ``sculpt.tq_enhance_dab`` — the operator headless tests exercise — and Esc
or right-click cancels, putting the positions back. Any error restores the positions too.

Radius: in screen pixels (converted to scene units at the depth of the hit, like Blender's
brushes) or in scene units. Shift smooths instead of enhancing, Ctrl inverts the direction.
The brush circle is drawn in the region while the stroke runs (red: enhance, blue: smooth, as
in the thesis's Fig. 3-10).

Modal operators cannot be driven headless; everything they do besides event handling lives in
``tools/brush.py`` (``DabSession``) and ``sculpt.tq_enhance_dab``.
"""

import math

import bpy
import mathutils
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty
from bpy.types import Operator, WorkSpaceTool

from ..core.schema import DEFAULT_STRENGTH, FALLOFF_ITEMS
from .brush_ops import poll_sculpt

TOOL_IDNAME = "tq_laplacian.enhance_brush"

DIRECTION_ITEMS = (
    ('ENHANCE', "Enhance", "Inflate along the reverse curvature direction, keeping the detail (negative λ)"),
    ('SMOOTH', "Smooth", "Laplacian smoothing of the region (positive λ)"),
)
RADIUS_UNIT_ITEMS = (
    ('VIEW', "View", "Radius in screen pixels, converted at the depth of the surface under the cursor"),
    ('SCENE', "Scene", "Radius in scene units"),
)

# Stroke colours (RGBA).
COLOR_ENHANCE = (1.0, 0.35, 0.3, 0.9)
COLOR_SMOOTH = (0.35, 0.6, 1.0, 0.9)


def _draw_circle(op):
    """POST_PIXEL draw handler: the brush circle at the cursor."""
    if op._screen_radius is None:
        return
    import gpu
    from gpu_extras.batch import batch_for_shader

    cx, cy = op._mouse
    r = op._screen_radius
    n = 64
    pts = [(cx + r * math.cos(2 * math.pi * k / n), cy + r * math.sin(2 * math.pi * k / n)) for k in range(n + 1)]
    shader = gpu.shader.from_builtin('UNIFORM_COLOR')
    batch = batch_for_shader(shader, 'LINE_STRIP', {"pos": pts})
    gpu.state.blend_set('ALPHA')
    gpu.state.line_width_set(2.0)
    shader.uniform_float("color", COLOR_ENHANCE if op._sign < 0 else COLOR_SMOOTH)
    batch.draw(shader)
    gpu.state.line_width_set(1.0)
    gpu.state.blend_set('NONE')


class SCULPT_OT_tq_enhance_stroke(Operator):
    """Enhance brush (Drag Dot): press places the dab, drag moves it, release applies it; Esc or right-click cancels"""

    bl_idname = "sculpt.tq_enhance_stroke"
    bl_label = "TQ Laplacian: Enhance Stroke"
    # No 'UNDO' here: the commit calls sculpt.tq_enhance_dab, which pushes the one undo step.
    bl_options = {'BLOCKING'}

    radius_unit: EnumProperty(name="Radius Unit", items=RADIUS_UNIT_ITEMS, default='VIEW')
    radius_px: IntProperty(name="Radius", description="Brush radius in screen pixels", default=60, min=1, soft_max=500, subtype='PIXEL')
    radius: FloatProperty(
        name="Radius", description="Brush radius in scene units", default=0.1, min=0.0, soft_max=10.0,
        subtype='DISTANCE', unit='LENGTH',
    )
    strength: FloatProperty(
        name="Strength",
        description="|λ| of the implicit Laplacian step: about 2–10 subtle, 10–50 strong, 100 and more saturates",
        default=DEFAULT_STRENGTH, min=0.0, max=1e6, soft_max=100.0,
    )
    direction: EnumProperty(name="Direction", items=DIRECTION_ITEMS, default='ENHANCE')
    falloff: EnumProperty(name="Falloff", items=FALLOFF_ITEMS, default='SMOOTH')
    use_symmetry: BoolProperty(
        name="Symmetry", description="Mirror the dab with the mesh's sculpt symmetry (X/Y/Z mirror)", default=True,
    )
    use_automask_face_sets: BoolProperty(
        name="Face Sets", description="Auto-masking: affect only the vertices of the face set under the cursor",
        default=False,
    )

    @classmethod
    def poll(cls, context):
        if context.area is None or context.area.type != 'VIEW_3D':
            cls.poll_message_set("The Enhance brush works in the 3D Viewport")
            return False
        return poll_sculpt(cls, context)

    # --- stroke -----------------------------------------------------------------------------

    def invoke(self, context, event):
        from mathutils.bvhtree import BVHTree

        from ..core import native
        from .brush import DabSession, sculpt_problem

        obj = context.active_object
        if (msg := sculpt_problem(obj)) is not None:
            self.report({'ERROR'}, msg)
            return {'CANCELLED'}
        if (tqlbo := native.load_or_report(self)) is None:
            return {'CANCELLED'}
        self._obj = obj
        self._session = None
        self._handle = None
        self._hit = None  # (world location, world radius, local centre, local radius, face set or None)
        self._screen_radius = None
        self._mouse = (event.mouse_region_x, event.mouse_region_y)
        self._sign = -1.0 if self.direction == 'ENHANCE' else 1.0
        if event.shift:
            self._sign = 1.0
        if event.ctrl:
            self._sign = -self._sign
        try:
            self._session = DabSession(obj, tqlbo, interactive=True)
            # Ray casts go against the surface as it was when the stroke started (object space),
            # not against the preview, so the dot follows the original surface.
            self._bvh = BVHTree.FromObject(obj, context.evaluated_depsgraph_get())
            self._update(context)
        except Exception as ex:  # restore and report whatever went wrong
            return self._fail(context, ex)
        self._handle = bpy.types.SpaceView3D.draw_handler_add(_draw_circle, (self,), 'WINDOW', 'POST_PIXEL')
        context.window_manager.modal_handler_add(self)
        context.area.tag_redraw()
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        try:
            if event.type in {'MOUSEMOVE', 'INBETWEEN_MOUSEMOVE'}:
                self._mouse = (event.mouse_region_x, event.mouse_region_y)
                self._update(context)
                context.area.tag_redraw()
                return {'RUNNING_MODAL'}
            if event.type == 'LEFTMOUSE' and event.value == 'RELEASE':
                return self._commit(context)
            if event.type in {'ESC', 'RIGHTMOUSE'} and event.value == 'PRESS':
                self._session.restore()
                self._cleanup(context)
                return {'CANCELLED'}
        except Exception as ex:
            return self._fail(context, ex)
        return {'RUNNING_MODAL'}

    def cancel(self, context):
        # Called by Blender when the modal is aborted (file load, window closed).
        try:
            if self._session is not None:
                self._session.restore()
        finally:
            self._cleanup(context)

    # --- helpers ----------------------------------------------------------------------------

    def _update(self, context):
        """Ray cast at the cursor; when it hits, preview a dab there."""
        hit = self._ray_cast(context)
        if hit is None:
            # Off the mesh: keep the last preview (Drag Dot keeps the dot where it was).
            if self._hit is None:
                self._screen_radius = float(self.radius_px) if self.radius_unit == 'VIEW' else None
            return
        self._hit = hit
        _, _, center_local, radius_local, face_set = hit
        self._session.preview(
            center_local, radius_local, self._sign * self.strength, self.falloff, self.use_symmetry, face_set,
        )

    def _ray_cast(self, context):
        from bpy_extras import view3d_utils

        region, rv3d = context.region, context.region_data
        if region is None or rv3d is None:
            return None
        mouse = self._mouse
        origin = view3d_utils.region_2d_to_origin_3d(region, rv3d, mouse)
        direction = view3d_utils.region_2d_to_vector_3d(region, rv3d, mouse)
        mw = self._obj.matrix_world
        inv = mw.inverted_safe()
        o_local = inv @ origin
        d_local = (inv.to_3x3() @ direction).normalized()
        loc_local, _normal, face, _dist = self._bvh.ray_cast(o_local, d_local)
        if loc_local is None:
            return None
        loc_world = mw @ loc_local
        if self.radius_unit == 'VIEW':
            edge = view3d_utils.region_2d_to_location_3d(region, rv3d, (mouse[0] + self.radius_px, mouse[1]), loc_world)
            radius_world = (edge - view3d_utils.region_2d_to_location_3d(region, rv3d, mouse, loc_world)).length
            self._screen_radius = float(self.radius_px)
        else:
            radius_world = self.radius
            self._screen_radius = self._projected_radius(region, rv3d, loc_world, radius_world)
        from .brush import local_sphere

        center_local, radius_local = local_sphere(self._obj, loc_world, radius_world)
        face_set = self._session.face_set_at(center_local, face) if self.use_automask_face_sets else None
        return (tuple(loc_world), radius_world, center_local, radius_local, face_set)

    @staticmethod
    def _projected_radius(region, rv3d, loc_world, radius_world):
        from bpy_extras import view3d_utils

        right = rv3d.view_rotation @ mathutils.Vector((1.0, 0.0, 0.0))
        a = view3d_utils.location_3d_to_region_2d(region, rv3d, loc_world)
        b = view3d_utils.location_3d_to_region_2d(region, rv3d, loc_world + right * radius_world)
        return None if a is None or b is None else (b - a).length

    def _commit(self, context):
        hit = self._hit
        self._session.restore()
        self._cleanup(context)
        if hit is None:
            return {'CANCELLED'}
        loc_world, radius_world, _, _, face_set = hit
        # The one undo step: the dab operator (same code as the previews). An operator called
        # from Python pushes no undo step unless asked to (the second positional argument).
        bpy.ops.sculpt.tq_enhance_dab(
            'EXEC_DEFAULT',
            True,
            location=loc_world,
            radius=radius_world,
            strength=self._sign * self.strength,
            falloff=self.falloff,
            use_symmetry=self.use_symmetry,
            use_automask_face_sets=face_set is not None,
            face_set=face_set or 0,
        )
        return {'FINISHED'}

    def _fail(self, context, ex):
        try:
            if self._session is not None:
                self._session.restore()
        finally:
            self._cleanup(context)
        self.report({'ERROR'}, f"Enhance brush: {type(ex).__name__}: {ex}")
        return {'CANCELLED'}

    def _cleanup(self, context):
        if self._session is not None:
            self._session.close()
        if self._handle is not None:
            bpy.types.SpaceView3D.draw_handler_remove(self._handle, 'WINDOW')
            self._handle = None
        self._session = None
        if context.area is not None:
            context.area.tag_redraw()


class VIEW3D_T_tq_enhance(WorkSpaceTool):
    bl_space_type = 'VIEW_3D'
    bl_context_mode = 'SCULPT'
    bl_idname = TOOL_IDNAME
    bl_label = "Enhance"
    bl_description = (
        "TQ Laplacian Enhance brush (Drag Dot): inflates the region under the cursor along the reverse "
        "curvature direction, keeping its detail (Shift: smooth, Ctrl: invert)"
    )
    bl_icon = "ops.sculpt.mesh_filter"
    bl_widget = None
    bl_cursor = 'CROSSHAIR'
    bl_keymap = (
        ("sculpt.tq_enhance_stroke", {"type": 'LEFTMOUSE', "value": 'PRESS', "any": True}, None),
    )

    @staticmethod
    def draw_settings(context, layout, tool):
        props = tool.operator_properties("sculpt.tq_enhance_stroke")
        row = layout.row(align=True)
        row.prop(props, "direction", expand=True)
        if props.radius_unit == 'VIEW':
            layout.prop(props, "radius_px")
        else:
            layout.prop(props, "radius")
        layout.prop(props, "radius_unit", expand=True)
        layout.prop(props, "strength")
        layout.prop(props, "falloff")
        layout.prop(props, "use_symmetry")
        layout.prop(props, "use_automask_face_sets")


classes = (
    SCULPT_OT_tq_enhance_stroke,
)

_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    bpy.utils.register_tool(VIEW3D_T_tq_enhance, separator=True, group=False)


def unregister():
    bpy.utils.unregister_tool(VIEW3D_T_tq_enhance)
    _unregister_classes()
