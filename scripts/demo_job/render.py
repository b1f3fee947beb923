# SPDX-License-Identifier: GPL-3.0-or-later
"""The demo's one render helper: staging objects, Workbench settings, orthographic cameras and
their framing, rendering to PNG, flattening, side-by-side frames. Every section renders with it.

Headless Blender renders with Workbench (and Cycles on the CPU; no section needs it so far).
Every setting is passed by the caller and nothing else is touched: a section's images depend
only on what it asks for, whatever an earlier section left in the scene.

* Staging: :func:`copy_object`, :func:`activate`, :func:`rendering_only`, :func:`world_points`,
  :func:`place_in_row` (objects side by side across the view, a text label under each).
* Settings: :func:`workbench` (engine, resolution, light, colour source, cavity, X-ray,
  transparent film, PNG colour mode).
* Cameras: :func:`ortho_camera` (replaces every camera of the scene by one),
  :func:`frame_side` (look at one object along its thinnest horizontal extent),
  :func:`frame_view` (look from an azimuth / elevation at a set of objects; the image's height
  follows the content).
* Images: :func:`still` (render to a PNG), :func:`flatten_on_white` (composite a transparent
  render onto white: the Workbench background depends on world settings that vary by version),
  :func:`scaled_copy`, :func:`side_by_side`.
"""

import contextlib
import math

import numpy as np

LABEL_COLOR = (0.12, 0.12, 0.12, 1.0)

# --- staging ---------------------------------------------------------------------------------


def copy_object(bpy, obj, name, color):
    """A copy of ``obj`` with its own copy of the mesh, named ``name``, coloured, in the scene."""
    dup = obj.copy()
    dup.data = obj.data.copy()
    dup.name = name
    dup.color = color
    bpy.context.scene.collection.objects.link(dup)
    return dup


def activate(bpy, obj):
    """Make ``obj`` the only selected object and the active one (what operators act on)."""
    for ob in bpy.context.view_layer.objects:
        ob.select_set(False)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)


@contextlib.contextmanager
def rendering_only(scene, objects):
    """``with rendering_only(scene, objects):`` the scene's other objects are hidden from renders
    (cameras added inside are not); afterwards every object renders again."""
    names = {o.name for o in objects}
    for o in scene.objects:
        o.hide_render = o.name not in names
    try:
        yield
    finally:
        for o in scene.objects:
            o.hide_render = False


def view_vectors(azimuth, elevation):
    """Unit vector from the scene towards the camera, and the camera's right vector."""
    import mathutils

    a, e = math.radians(azimuth), math.radians(elevation)
    view = mathutils.Vector((math.cos(e) * math.sin(a), -math.cos(e) * math.cos(a), math.sin(e)))
    right = mathutils.Vector((math.cos(a), math.sin(a), 0.0))
    return view, right


def world_points(bpy, ob):
    """World coordinates of an object's evaluated vertices (text: its bounding box)."""
    dg = bpy.context.evaluated_depsgraph_get()
    ev = ob.evaluated_get(dg)
    if ob.type == 'MESH':
        co = np.empty(len(ev.data.vertices) * 3)
        ev.data.vertices.foreach_get("co", co)
    else:
        co = np.array([c[:] for c in ev.bound_box], dtype=np.float64)
    M = np.array(ob.matrix_world)
    return co.reshape(-1, 3) @ M[:3, :3].T + M[:3, 3]


def place_in_row(bpy, objects, labels, azimuth, elevation, gap=0.12, label_color=LABEL_COLOR):
    """Place ``objects`` side by side across the view (left to right) with a text label under
    each; returns the labels' objects."""
    view, right = view_vectors(azimuth, elevation)
    r = np.array(right)
    pts = [world_points(bpy, ob) for ob in objects]
    widths = [float(np.ptp(p @ r)) for p in pts]
    height = max(float(np.ptp(p[:, 2])) for p in pts)
    floor = min(float(p[:, 2].min()) for p in pts)
    step = max(widths) * (1.0 + gap)
    out = []
    for k, (ob, p) in enumerate(zip(objects, pts)):
        shift = k * step - float((p @ r).min()) - widths[k] / 2  # centre of object k at k·step
        ob.location += right * shift
        if labels:
            curve = bpy.data.curves.new(f"label {labels[k]}", 'FONT')
            curve.body = labels[k]
            curve.size = 0.07 * height
            curve.align_x = 'CENTER'
            text = bpy.data.objects.new(f"label {labels[k]}", curve)
            bpy.context.scene.collection.objects.link(text)
            q = p + np.array(right * shift)
            base = q.mean(axis=0)
            text.location = (base[0], base[1], floor - 0.13 * height)
            text.location += view * (0.6 * float(np.ptp(q @ np.array(view))))
            text.rotation_euler = (math.radians(90.0 - elevation), 0.0, math.radians(azimuth))
            text.color = label_color
            out.append(text)
    return out


# --- render settings -------------------------------------------------------------------------


def workbench(scene, resolution=None, *, light=None, color_type=None, single_color=None, cavity=None,
              cavity_type=None, xray=None, xray_alpha=None, transparent=None, color_mode=None):
    """Workbench as the render engine; each setting given is applied, the others are left as
    they are. ``resolution``: ``(width, height)``; ``color_mode``: PNG output 'RGB' / 'RGBA'."""
    scene.render.engine = 'BLENDER_WORKBENCH'
    if resolution is not None:
        scene.render.resolution_x, scene.render.resolution_y = resolution
    shading = scene.display.shading
    for name, value in (("light", light), ("color_type", color_type), ("single_color", single_color),
                        ("show_cavity", cavity), ("cavity_type", cavity_type), ("show_xray", xray),
                        ("xray_alpha", xray_alpha)):
        if value is not None:
            setattr(shading, name, value)
    if transparent is not None:
        scene.render.film_transparent = transparent
    if color_mode is not None:
        scene.render.image_settings.file_format = 'PNG'
        scene.render.image_settings.color_mode = color_mode


# --- cameras ---------------------------------------------------------------------------------


def ortho_camera(bpy, scene, location, rotation, ortho_scale, clip_start=None, clip_end=None, name="TQ camera"):
    """An orthographic camera, the scene's only one (earlier cameras are removed), made active."""
    for cam in [o for o in bpy.data.objects if o.type == 'CAMERA']:
        bpy.data.objects.remove(cam)
    cam = bpy.data.objects.new(name, bpy.data.cameras.new(name))
    scene.collection.objects.link(cam)
    cam.data.type = 'ORTHO'
    cam.data.ortho_scale = ortho_scale
    if clip_start is not None:
        cam.data.clip_start = clip_start
    if clip_end is not None:
        cam.data.clip_end = clip_end
    cam.location = tuple(location)
    cam.rotation_euler = rotation
    scene.camera = cam
    return cam


def frame_side(bpy, scene, obj, margin=1.1):
    """Frame ``obj`` (its world bounding box) from the side: along its smallest horizontal
    extent, up = +Z; from above when it is flat. Set the resolution first (the aspect)."""
    from mathutils import Vector

    pts = np.array([tuple(obj.matrix_world @ Vector(c)) for c in obj.bound_box])
    lo, hi = pts.min(0), pts.max(0)
    center = (lo + hi) / 2
    ext = hi - lo
    axis = 0 if ext[0] < ext[1] else 1
    if ext[2] < 0.2 * min(ext[0], ext[1]):
        axis = 2
    direction = np.zeros(3)
    direction[axis] = 1.0  # the camera looks along +axis
    eye = center - direction * (2.0 * float(ext.max()) + 1.0)
    horizontal, vertical = ((1 - axis) if axis != 2 else 0), (2 if axis != 2 else 1)
    aspect = scene.render.resolution_x / scene.render.resolution_y
    return ortho_camera(bpy, scene, eye, Vector(tuple(direction)).to_track_quat('-Z', 'Y').to_euler(),
                        margin * float(max(ext[horizontal], ext[vertical] * aspect)),
                        clip_end=10.0 * float(ext.max()) + 10.0)


def frame_view(bpy, scene, objects, azimuth, elevation, width, margin=1.06):
    """Frame ``objects`` seen from ``azimuth`` / ``elevation`` (degrees) in an image ``width``
    pixels wide whose height follows the content (aspect 0.2 … 1.5); sets the resolution."""
    import mathutils

    view, _ = view_vectors(azimuth, elevation)
    rot = view.to_track_quat('Z', 'Y')
    R = np.array(rot.to_matrix())
    P = np.vstack([world_points(bpy, ob) for ob in objects])
    local = P @ R  # camera axes: x right, y up, z towards the viewer
    lo, hi = local.min(axis=0), local.max(axis=0)
    ext_x, ext_y, depth = (float(v) for v in (hi - lo))
    height = round(width * min(max(ext_y / ext_x, 0.2), 1.5))
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    return ortho_camera(bpy, scene, mathutils.Vector(R @ ((lo + hi) / 2)) + view * (depth + 1.0), rot.to_euler(),
                        margin * max(ext_x, ext_y * width / height), clip_start=0.01, clip_end=2 * depth + 2.0)


# --- images ----------------------------------------------------------------------------------


def still(bpy, scene, path):
    """Render the scene's camera view to ``path``; returns ``path``."""
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    return path


def flatten_on_white(bpy, path):
    """Composite the transparent PNG at ``path`` onto white, in place; returns the loaded image
    (the caller removes it)."""
    img = bpy.data.images.load(path, check_existing=False)
    px = np.empty(len(img.pixels), dtype=np.float32)
    img.pixels.foreach_get(px)
    px = px.reshape(-1, 4)
    alpha = px[:, 3:4]
    px[:, :3] = px[:, :3] * alpha + (1.0 - alpha)
    px[:, 3] = 1.0
    img.pixels.foreach_set(px.ravel())
    img.filepath_raw = path
    img.file_format = 'PNG'
    img.save()
    return img


def scaled_copy(bpy, img, width, path):
    """``img`` scaled to ``width`` pixels (aspect kept), saved as a PNG at ``path``."""
    small = img.copy()
    small.scale(width, round(width * img.size[1] / img.size[0]))
    small.filepath_raw = path
    small.file_format = 'PNG'
    small.save()  # (save_render would apply the view transform a second time)
    bpy.data.images.remove(small)
    return path


def side_by_side(bpy, paths, out, gap=0):
    """Concatenate equally sized PNGs horizontally into ``out``, ``gap`` white pixels apart
    (Blender's image API, no PIL); returns ``out``."""
    imgs = []
    for p in paths:
        im = bpy.data.images.load(p)
        w, h = im.size
        px = np.empty(w * h * 4, dtype=np.float32)
        im.pixels.foreach_get(px)
        imgs.append(px.reshape(h, w, 4))
        bpy.data.images.remove(im)
    parts = []
    for im in imgs:
        if parts and gap:
            parts.append(np.ones((im.shape[0], gap, 4), dtype=np.float32))
        parts.append(im)
    row = np.concatenate(parts, axis=1)
    h, w = row.shape[:2]
    img = bpy.data.images.new("side by side", w, h, alpha=True)
    img.pixels.foreach_set(row.reshape(-1))
    img.filepath_raw = out
    img.file_format = 'PNG'
    img.save()
    bpy.data.images.remove(img)
    return out
