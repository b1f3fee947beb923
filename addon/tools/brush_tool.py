# SPDX-License-Identifier: GPL-3.0-or-later
"""The Enhance sculpt tool: a Sculpt Mode ``WorkSpaceTool`` whose left-click starts a Drag Dot stroke.

Drag Dot (thesis §3.5): press places the dab under the cursor (ray cast against the mesh as it
was when the stroke started), dragging moves it and shows the result at the new spot (dabs
never accumulate), release commits one dab as one undo step by calling ``sculpt.tq_enhance_dab``
— the operator headless tests exercise — and Esc or right-click cancels. Any error restores the
positions. The preview is a GPU overlay of the moved region (``brush_overlay``, a POST_VIEW
handler): nothing is written to the mesh during the drag — every write from Python makes
Blender rebuild its sculpt structure, O(mesh) — and the release writes it once. The hit's
location, radius and strength are rounded to float32 as the operator's properties store them,
so the overlay shows bit for bit what the release writes. Without a usable GPU module the
preview writes the mesh instead (the earlier behaviour).

*Space* stroke (``stroke_method``): dabs every ``spacing`` % of the on-screen radius along the
cursor's path, each on the result of the previous ones (``DabSession.accumulate``), shown in the
overlay and released as one undo step.

Radius: in screen pixels (converted to scene units at the depth of the hit, like Blender's
brushes) or in scene units. Shift smooths instead of enhancing, Ctrl inverts the direction.

* **Settings shared like Blender's unified brush settings**: radius, strength and the pen
  pressure toggles live on the scene (``Scene.tq_enhance_brush``, :class:`TQ_EnhanceBrushSettings`)
  rather than on the tool's operator properties, because ``wm.radial_control`` (F / Shift+F,
  in the tool's keymap) needs an RNA path from the context, and a tool's operator properties
  have none (``WorkSpaceTool.operator_properties`` is a function). The paths are
  ``scene.tq_enhance_brush.radius_px`` / ``.radius`` / ``.strength``.
* **Pen pressure** (``event.pressure``, 1 for a mouse) scales the strength and/or the radius
  when the toggles are on (:func:`pressure_scaled`), as Blender's brushes do.
* **No backlog** (:class:`StrokeEvents`): mouse moves (``MOUSEMOVE``, ``INBETWEEN_MOUSEMOVE``)
  only record the newest cursor sample; a window timer (60 Hz) solves for the newest sample, once
  per tick. Events that arrive during a long solve are folded into one solve, so the latency
  does not grow with the event rate. Release commits at the newest sample.
* **Hover cursor**: a tiny ``sculpt.tq_enhance_hover`` operator in the tool's keymap on
  ``MOUSEMOVE`` records the cursor and passes the event through; a region draw handler draws the
  brush circle there while the tool is active (radius in pixels; with *Scene* units the circle is
  shown during the stroke only, its on-screen size needs the depth of the surface). Red: enhance,
  blue: smooth, as in the thesis's Fig. 3-10. Lines are drawn with the ``POLYLINE_UNIFORM_COLOR``
  builtin shader, which honours the line width on every GPU backend (OpenGL, Vulkan, Metal).

Modal operators cannot be driven headless; everything they do besides event handling lives in
``tools/brush.py`` (``DabSession``) and ``sculpt.tq_enhance_dab``.
"""

import math

import bpy
import mathutils
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty
from bpy.types import Operator, PropertyGroup, WorkSpaceTool

from ..core.schema import DEFAULT_STRENGTH, FALLOFF_ITEMS
from .brush_ops import poll_sculpt

TOOL_IDNAME = "tq_laplacian.enhance_brush"
#: ``wm.radial_control`` data paths (F: radius in pixels, Shift+F: strength).
RADIUS_PATH = "scene.tq_enhance_brush.radius_px"
STRENGTH_PATH = "scene.tq_enhance_brush.strength"

DIRECTION_ITEMS = (
    ('ENHANCE', "Enhance", "Inflate along the reverse curvature direction, keeping the detail (negative λ)"),
    ('SMOOTH', "Smooth", "Laplacian smoothing of the region (positive λ)"),
)
STROKE_ITEMS = (
    ('DRAG_DOT', "Drag Dot", "One dab: press places it, dragging moves it (shown before release), release applies it"),
    ('SPACE', "Space", "Dabs every Spacing percent of the radius along the stroke, each on the result of the "
     "previous ones; release applies them as one undo step"),
)
#: Space stroke: default spacing (percent of the radius, Blender's brushes default to 10) and the
#: most dabs one timer tick places (a fast flick is spread over the next ticks, no backlog).
SPACING_DEFAULT = 10
MAX_DABS_PER_TICK = 16

RADIUS_UNIT_ITEMS = (
    ('VIEW', "View", "Radius in screen pixels, converted at the depth of the surface under the cursor"),
    ('SCENE', "Scene", "Radius in scene units"),
)

# Stroke colours (RGBA).
COLOR_ENHANCE = (1.0, 0.35, 0.3, 0.9)
COLOR_SMOOTH = (0.35, 0.6, 1.0, 0.9)


CIRCLE_WIDTH = 2.0
TIMER_STEP = 1.0 / 60.0

# The newest hover sample: region pointer and cursor position in region pixels.
_HOVER = {"region": None, "mouse": None}
_DRAW_HANDLE = None
_STROKE_RUNNING = [0]


def pressure_scaled(strength, radius, pressure, use_pressure_strength, use_pressure_radius):
    """``(strength, radius)`` with pen pressure applied as Blender's brushes do: each multiplied by
    the pressure (clamped to [0, 1]) when its toggle is on. The radius keeps at least 1 % so the
    dab stays well defined at a feather touch."""
    p = min(max(float(pressure), 0.0), 1.0)
    return (strength * p if use_pressure_strength else strength,
            radius * max(p, 0.01) if use_pressure_radius else radius)


class StrokeEvents:
    """Coalesces cursor samples: moves record the newest one, a timer tick takes it (once)."""

    MOVES = frozenset({'MOUSEMOVE', 'INBETWEEN_MOUSEMOVE'})

    def __init__(self):
        self.pending = None

    def feed(self, event):
        """What the modal should do with ``event``: ``'SOLVE'`` (a tick with a new sample),
        ``'COMMIT'``, ``'CANCEL'`` or ``None`` (nothing; moves only record)."""
        if event.type in self.MOVES:
            self.pending = ((event.mouse_region_x, event.mouse_region_y), getattr(event, "pressure", 1.0))
            return None
        if event.type == 'TIMER':
            return 'SOLVE' if self.pending is not None else None
        if event.type == 'LEFTMOUSE' and event.value == 'RELEASE':
            return 'COMMIT'
        if event.type in {'ESC', 'RIGHTMOUSE'} and event.value == 'PRESS':
            return 'CANCEL'
        return None

    def take(self):
        """The newest sample ``((x, y), pressure)`` and forget it; ``None`` when there is none."""
        sample, self.pending = self.pending, None
        return sample


def settings_of(context):
    """The scene's Enhance brush settings (radius, strength, pressure toggles)."""
    return context.scene.tq_enhance_brush


def _circle(cx, cy, r, color):
    import gpu
    from gpu_extras.batch import batch_for_shader

    n = 64
    pts = [(cx + r * math.cos(2 * math.pi * k / n), cy + r * math.sin(2 * math.pi * k / n)) for k in range(n + 1)]
    shader = gpu.shader.from_builtin('POLYLINE_UNIFORM_COLOR')
    batch = batch_for_shader(shader, 'LINE_STRIP', {"pos": pts})
    gpu.state.blend_set('ALPHA')
    shader.uniform_float("viewportSize", gpu.state.viewport_get()[2:])
    shader.uniform_float("lineWidth", CIRCLE_WIDTH)
    shader.uniform_float("color", color)
    batch.draw(shader)
    gpu.state.blend_set('NONE')


def _draw_overlay(op):
    """POST_VIEW draw handler of a running stroke: the previewed region (``brush_overlay``)."""
    session = op._session
    if session is None or session.overlay is None or bpy.context.region_data is None:
        return
    from .brush_overlay import draw

    rv3d = bpy.context.region_data
    draw(session.overlay, op._obj.matrix_world, rv3d.view_matrix, rv3d.perspective_matrix)


def overlay_available():
    """Whether the GPU overlay preview can be used (its shader compiles here); otherwise the
    stroke previews by writing the mesh, as before."""
    try:
        from .brush_overlay import shader

        shader()
        return True
    except Exception:  # no GPU module (background), or a backend that refuses the shader
        return False


def _draw_circle(op):
    """POST_PIXEL draw handler of a running stroke: the brush circle at the cursor."""
    if op._screen_radius is None:
        return
    _circle(*op._mouse, op._screen_radius, COLOR_ENHANCE if op._sign < 0 else COLOR_SMOOTH)


def tool_is_active(context):
    """Whether the Enhance tool is the active Sculpt Mode tool of this workspace."""
    obj = context.active_object
    if obj is None or obj.mode != 'SCULPT' or context.workspace is None:
        return False
    tool = context.workspace.tools.from_space_view3d_mode('SCULPT', create=False)
    return tool is not None and tool.idname == TOOL_IDNAME


def _draw_hover():
    """POST_PIXEL draw handler (always installed): the hover circle while the tool is active."""
    context = bpy.context
    if _STROKE_RUNNING[0] or _HOVER["mouse"] is None or context.region is None:
        return
    if _HOVER["region"] != context.region.as_pointer() or not tool_is_active(context):
        return
    settings = settings_of(context)
    if settings.radius_unit != 'VIEW':
        return
    props = context.workspace.tools.from_space_view3d_mode('SCULPT').operator_properties("sculpt.tq_enhance_stroke")
    _circle(*_HOVER["mouse"], float(settings.radius_px), COLOR_ENHANCE if props.direction == 'ENHANCE' else COLOR_SMOOTH)


class TQ_EnhanceBrushSettings(PropertyGroup):
    """The Enhance brush's size and strength (``Scene.tq_enhance_brush``; see the module doc)."""

    radius_unit: EnumProperty(name="Radius Unit", items=RADIUS_UNIT_ITEMS, default='VIEW')
    radius_px: IntProperty(
        name="Radius", description="Brush radius in screen pixels", default=60, min=1, max=5000, soft_max=500,
        subtype='PIXEL',
    )
    radius: FloatProperty(
        name="Radius", description="Brush radius in scene units", default=0.1, min=1e-6, soft_min=0.001, soft_max=2.0,
        subtype='DISTANCE', unit='LENGTH',
    )
    strength: FloatProperty(
        name="Strength",
        description="|λ| of the implicit Laplacian step: about 2–10 subtle, 10–50 strong, 100 and more saturates",
        default=DEFAULT_STRENGTH, min=0.0, max=1e6, soft_max=100.0,
    )
    use_pressure_strength: BoolProperty(
        name="Strength Pressure", description="Pen pressure scales the strength", default=False,
    )
    use_pressure_radius: BoolProperty(
        name="Radius Pressure", description="Pen pressure scales the radius", default=False,
    )


class SCULPT_OT_tq_enhance_hover(Operator):
    """Record the cursor for the Enhance tool's hover circle (passes the event on)"""

    bl_idname = "sculpt.tq_enhance_hover"
    bl_label = "TQ Laplacian: Enhance Hover"
    bl_options = {'INTERNAL'}

    @classmethod
    def poll(cls, context):
        return context.region is not None and context.area is not None and context.area.type == 'VIEW_3D'

    def invoke(self, context, event):
        _HOVER["region"] = context.region.as_pointer()
        _HOVER["mouse"] = (event.mouse_region_x, event.mouse_region_y)
        context.region.tag_redraw()
        return {'PASS_THROUGH'}


class SCULPT_OT_tq_enhance_stroke(Operator):
    """Enhance brush (Drag Dot): press places the dab, drag moves it, release applies it; Esc or right-click cancels"""

    bl_idname = "sculpt.tq_enhance_stroke"
    bl_label = "TQ Laplacian: Enhance Stroke"
    # No 'UNDO' here: the commit calls sculpt.tq_enhance_dab, which pushes the one undo step.
    bl_options = {'BLOCKING'}

    direction: EnumProperty(name="Direction", items=DIRECTION_ITEMS, default='ENHANCE')
    falloff: EnumProperty(name="Falloff", items=FALLOFF_ITEMS, default='SMOOTH')
    use_symmetry: BoolProperty(
        name="Symmetry", description="Mirror the dab with the mesh's sculpt symmetry (X/Y/Z mirror)", default=True,
    )
    use_automask_face_sets: BoolProperty(
        name="Face Sets", description="Auto-masking: affect only the vertices of the face set under the cursor",
        default=False,
    )
    stroke_method: EnumProperty(name="Stroke", items=STROKE_ITEMS, default='DRAG_DOT')
    spacing: IntProperty(
        name="Spacing", description="Space stroke: a dab every this percentage of the radius along the stroke",
        default=SPACING_DEFAULT, min=1, max=500, subtype='PERCENTAGE',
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
        self._overlay_handle = None
        self._last_dab_mouse = None  # Space stroke: where the last dab was placed (region pixels)
        self._hit = None  # (world location, world radius, local centre, local radius, face set or None)
        self._screen_radius = None
        self._mouse = (event.mouse_region_x, event.mouse_region_y)
        self._pressure = getattr(event, "pressure", 1.0)
        self._events = StrokeEvents()
        self._timer = None
        self._settings = settings_of(context)
        self._sign = -1.0 if self.direction == 'ENHANCE' else 1.0
        if event.shift:
            self._sign = 1.0
        if event.ctrl:
            self._sign = -self._sign
        try:
            # The preview is a GPU overlay (the mesh is written once, on release) where the
            # overlay's shader compiles; else each preview writes the mesh (docs/brush.md).
            self._session = DabSession(obj, tqlbo, interactive=True, overlay=overlay_available())
            # Ray casts go against the surface as it was when the stroke started (object space),
            # not against the preview, so the dot follows the original surface.
            self._bvh = BVHTree.FromObject(obj, context.evaluated_depsgraph_get())
            self._update(context)
        except Exception as ex:  # restore and report whatever went wrong
            return self._fail(context, ex)
        self._handle = bpy.types.SpaceView3D.draw_handler_add(_draw_circle, (self,), 'WINDOW', 'POST_PIXEL')
        if self._session.overlay is not None:
            self._overlay_handle = bpy.types.SpaceView3D.draw_handler_add(_draw_overlay, (self,), 'WINDOW', 'POST_VIEW')
        self._timer = context.window_manager.event_timer_add(TIMER_STEP, window=context.window)
        _STROKE_RUNNING[0] += 1
        context.window_manager.modal_handler_add(self)
        context.area.tag_redraw()
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        try:
            action = self._events.feed(event)
            if action == 'SOLVE':
                self._take_sample()
                self._update(context)
                context.area.tag_redraw()
            elif action == 'COMMIT':
                if self._take_sample():
                    if self.stroke_method == 'SPACE':
                        self._space_update(context)  # the dabs up to the release point
                    else:
                        # The newest position, not yet solved: where the dab goes (the commit re-runs it).
                        hit = self._ray_cast(context)
                        self._hit = hit or self._hit
                return self._commit(context)
            elif action == 'CANCEL':
                self._session.restore()
                self._cleanup(context)
                return {'CANCELLED'}
        except Exception as ex:
            return self._fail(context, ex)
        return {'RUNNING_MODAL'}

    def _take_sample(self):
        sample = self._events.take()
        if sample is None:
            return False
        self._mouse, self._pressure = sample
        return True

    def cancel(self, context):
        # Called by Blender when the modal is aborted (file load, window closed).
        try:
            if self._session is not None:
                self._session.restore()
        finally:
            self._cleanup(context)

    # --- helpers ----------------------------------------------------------------------------

    def _update(self, context):
        """Ray cast at the cursor; when it hits, preview a dab there (Space: dabs along the way)."""
        if self.stroke_method == 'SPACE':
            self._space_update(context)
            return
        hit = self._ray_cast(context)
        if hit is None:
            # Off the mesh: keep the last preview (Drag Dot keeps the dot where it was).
            if self._hit is None:
                s = self._settings
                self._screen_radius = float(s.radius_px) if s.radius_unit == 'VIEW' else None
            return
        self._hit = hit
        _, _, center_local, radius_local, face_set, strength = hit
        self._session.preview(center_local, radius_local, strength, self.falloff, self.use_symmetry, face_set)

    def _space_update(self, context):
        """Space stroke: dabs every ``spacing`` % of the on-screen radius along the cursor's path
        from the last dab to the newest sample (at most MAX_DABS_PER_TICK per tick), each
        ray-cast and added to the stroke's result (``DabSession.accumulate``)."""
        target = tuple(float(v) for v in self._mouse)
        start = getattr(self, "_last_dab_mouse", None)
        capped = False
        if start is None:
            points = [target]
        else:
            radius_px = self._screen_radius or float(self._settings.radius_px)
            step = max(1.0, self.spacing / 100.0 * radius_px)
            dx, dy = target[0] - start[0], target[1] - start[1]
            dist = math.hypot(dx, dy)
            count = int(dist // step)
            capped = count > MAX_DABS_PER_TICK
            count = min(count, MAX_DABS_PER_TICK)
            points = [(start[0] + dx * (k * step / dist), start[1] + dy * (k * step / dist)) for k in range(1, count + 1)]
        for p in points:
            self._mouse = p
            hit = self._ray_cast(context)
            self._last_dab_mouse = p
            if hit is None:
                continue
            self._hit = hit
            _, _, center_local, radius_local, face_set, strength = hit
            self._session.accumulate(center_local, radius_local, strength, self.falloff, self.use_symmetry, face_set)
        if capped:
            # The rest of the way waits for the next tick.
            self._events.pending = self._events.pending or (target, self._pressure)
        self._mouse = target

    def _commit_space(self, context):
        """Release of a Space stroke: the dabs' result written once, as one undo step."""
        from .brush import note_commit, push_undo_base

        session = self._session
        result = session.accumulated()
        session.restore()
        self._cleanup(context)
        if result is None:
            return {'CANCELLED'}
        # As the Drag Dot commit: a base step first when Blender's own sculpt steps may have run.
        push_undo_base(self._obj)
        session.write(result)
        bpy.ops.ed.undo_push(message="TQ Laplacian: Enhance Stroke")
        note_commit(self._obj)
        return {'FINISHED'}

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
        strength, radius_px, radius_world = self._dab_size()
        if self._settings.radius_unit == 'VIEW':
            edge = view3d_utils.region_2d_to_location_3d(region, rv3d, (mouse[0] + radius_px, mouse[1]), loc_world)
            radius_world = (edge - view3d_utils.region_2d_to_location_3d(region, rv3d, mouse, loc_world)).length
            self._screen_radius = radius_px
        else:
            self._screen_radius = self._projected_radius(region, rv3d, loc_world, radius_world)
        return self._hit_at(loc_world, radius_world, strength, face)

    def _hit_at(self, loc_world, radius_world, strength, face):
        """The hit of a dab at ``loc_world`` (on face ``face``): ``(world location, world radius,
        local centre, local radius, face set or None, strength)``. Location, radius and strength
        are rounded as the commit's operator properties store them, so the preview is exactly the
        dab the release applies (bit for bit)."""
        from .brush import as_operator_values, local_sphere

        loc_world, radius_world, strength = as_operator_values(loc_world, radius_world, strength)
        center_local, radius_local = local_sphere(self._obj, loc_world, radius_world)
        face_set = self._session.face_set_at(center_local, face) if self.use_automask_face_sets else None
        return (loc_world, radius_world, center_local, radius_local, face_set, strength)

    def _dab_size(self):
        """``(signed strength, radius in pixels, radius in scene units)`` of the next dab: the
        scene's settings with the newest pen pressure applied (:func:`pressure_scaled`)."""
        s = self._settings
        strength, radius_px = pressure_scaled(
            self._sign * s.strength, float(s.radius_px), self._pressure, s.use_pressure_strength, s.use_pressure_radius,
        )
        _, radius = pressure_scaled(0.0, s.radius, self._pressure, False, s.use_pressure_radius)
        return strength, radius_px, radius

    @staticmethod
    def _projected_radius(region, rv3d, loc_world, radius_world):
        from bpy_extras import view3d_utils

        right = rv3d.view_rotation @ mathutils.Vector((1.0, 0.0, 0.0))
        a = view3d_utils.location_3d_to_region_2d(region, rv3d, loc_world)
        b = view3d_utils.location_3d_to_region_2d(region, rv3d, loc_world + right * radius_world)
        return None if a is None or b is None else (b - a).length

    def _commit(self, context):
        if self.stroke_method == 'SPACE':
            return self._commit_space(context)
        hit = self._hit
        self._session.restore()
        self._cleanup(context)
        if hit is None:
            return {'CANCELLED'}
        loc_world, radius_world, _, _, face_set, strength = hit
        from .brush import note_commit, push_undo_base

        # The stroke's undo step: the dab operator (same code as the previews). An operator called
        # from Python pushes no undo step unless asked to (the second positional argument).
        # Before it, a base step when Blender's own sculpt steps may have run (push_undo_base).
        push_undo_base(self._obj)
        result = bpy.ops.sculpt.tq_enhance_dab(
            'EXEC_DEFAULT',
            True,
            location=loc_world,
            radius=radius_world,
            strength=strength,
            falloff=self.falloff,
            use_symmetry=self.use_symmetry,
            use_automask_face_sets=face_set is not None,
            face_set=face_set or 0,
        )
        if 'FINISHED' in result:
            note_commit(self._obj)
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
        if self._timer is not None:
            context.window_manager.event_timer_remove(self._timer)
            self._timer = None
            _STROKE_RUNNING[0] = max(0, _STROKE_RUNNING[0] - 1)
        if self._session is not None:
            self._session.close()
        if self._handle is not None:
            bpy.types.SpaceView3D.draw_handler_remove(self._handle, 'WINDOW')
            self._handle = None
        if getattr(self, "_overlay_handle", None) is not None:
            bpy.types.SpaceView3D.draw_handler_remove(self._overlay_handle, 'WINDOW')
            self._overlay_handle = None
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
        ("sculpt.tq_enhance_hover", {"type": 'MOUSEMOVE', "value": 'ANY', "any": True}, None),
        # F / Shift+F, as Blender's sculpt brushes (blender_default.py, _template_paint_radial_control).
        ("wm.radial_control", {"type": 'F', "value": 'PRESS'},
         {"properties": [("data_path_primary", RADIUS_PATH)]}),
        ("wm.radial_control", {"type": 'F', "value": 'PRESS', "shift": True},
         {"properties": [("data_path_primary", STRENGTH_PATH)]}),
    )

    @staticmethod
    def draw_settings(context, layout, tool):
        props = tool.operator_properties("sculpt.tq_enhance_stroke")
        s = settings_of(context)
        row = layout.row(align=True)
        row.prop(props, "direction", expand=True)
        row = layout.row(align=True)
        row.prop(s, "radius_px" if s.radius_unit == 'VIEW' else "radius")
        row.prop(s, "use_pressure_radius", text="", icon='STYLUS_PRESSURE')
        layout.prop(s, "radius_unit", expand=True)
        row = layout.row(align=True)
        row.prop(s, "strength")
        row.prop(s, "use_pressure_strength", text="", icon='STYLUS_PRESSURE')
        layout.prop(props, "falloff")
        layout.prop(props, "use_symmetry")
        layout.prop(props, "use_automask_face_sets")
        row = layout.row(align=True)
        row.prop(props, "stroke_method")
        if props.stroke_method == 'SPACE':
            row.prop(props, "spacing")


classes = (
    TQ_EnhanceBrushSettings,
    SCULPT_OT_tq_enhance_hover,
    SCULPT_OT_tq_enhance_stroke,
)

_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    global _DRAW_HANDLE
    _register_classes()
    bpy.types.Scene.tq_enhance_brush = PointerProperty(type=TQ_EnhanceBrushSettings)
    bpy.utils.register_tool(VIEW3D_T_tq_enhance, separator=True, group=False)
    _DRAW_HANDLE = bpy.types.SpaceView3D.draw_handler_add(_draw_hover, (), 'WINDOW', 'POST_PIXEL')


def unregister():
    global _DRAW_HANDLE
    if _DRAW_HANDLE is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_DRAW_HANDLE, 'WINDOW')
        _DRAW_HANDLE = None
    bpy.utils.unregister_tool(VIEW3D_T_tq_enhance)
    del bpy.types.Scene.tq_enhance_brush
    _unregister_classes()
