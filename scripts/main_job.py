# SPDX-License-Identifier: GPL-3.0-or-later
"""The demo's main job: runs inside Blender (the venv's ``bpy``) with the extension installed.

    python scripts/main_job.py --zip dist/tq_laplacian-<v>.zip [--out out] [--models ../shared/models]

``scripts/demo`` builds the zip and calls this. It installs the zip into an isolated Blender
user folder (``<out>/blender-user``, see ``blender_tests/blender_env.py``), loads every model
through Blender's OBJ importer and runs the sections of ``SECTIONS`` in order. A section is a
function ``section(job) -> list of written paths``; later tools (smoothing, deform, skeleton,
renders) add one function and one entry in ``SECTIONS``.
"""

import argparse
import json
import os
import shutil
import sys
import time
from dataclasses import dataclass, field

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "blender_tests"))

import blender_env  # noqa: E402  (imports nothing of Blender)


@dataclass
class Job:
    """What every section gets: the Blender session, the add-on's modules, the models, ``out/``."""

    env: blender_env.BlenderEnv
    models_dir: str
    model_files: list
    out_dir: str
    manifest: dict = field(default_factory=dict)

    @property
    def bpy(self):
        return self.env.bpy

    @property
    def tqlbo(self):
        return self.env.tqlbo

    def addon(self, name):
        """A module of the installed add-on, e.g. ``job.addon("core.mesh_io")``."""
        import importlib

        return importlib.import_module(f"{blender_env.ADDON_MODULE}.{name}")

    def load_model(self, name):
        """Empty the scene, import one model with Blender's OBJ importer; return the active object."""
        self.bpy.ops.wm.read_homefile(use_empty=True)  # keeps the extension enabled
        return blender_env.import_obj(os.path.join(self.models_dir, name))


# --- sections ---------------------------------------------------------------------------------


def section_operators(job, repeats=3):
    """Assemble every operator kind on every model and check its invariants (table + JSON)."""
    mesh_io, diagnose = job.addon("core.mesh_io"), job.addon("core.diagnose")
    kinds = list(job.tqlbo.KINDS)
    rows = []
    for name in job.model_files:
        obj = job.load_model(name)
        # The add-on's own operator, as a user would run it.
        try:
            op_status = sorted(job.bpy.ops.object.tq_check_mesh())[0]
        except RuntimeError as ex:  # the operator reported an error
            op_status = f"error: {ex}".strip()
        positions, corner_verts, face_offsets = mesh_io.read_mesh(obj.data)
        runs = [diagnose.assess(job.tqlbo, positions, corner_verts, face_offsets) for _ in range(repeats)]
        results = runs[0]
        best_ms = {r.kind: min(run[i].seconds for run in runs) * 1e3 for i, r in enumerate(results)}
        tris, quads, ngons = mesh_io.count_faces_by_size(face_offsets)
        rows.append(
            {
                "model": name,
                "vertices": len(positions),
                "triangles": tris,
                "quads": quads,
                "ngons": ngons,
                "operator": op_status,
                "kinds": {
                    r.kind: {
                        "ms": best_ms[r.kind],
                        "nnz": r.nnz,
                        "finite": r.finite,
                        "symmetric": r.symmetric,
                        "asymmetry": r.asymmetry,
                        "rows_sum_to_zero": r.rows_sum_to_zero,
                        "row_sum_error": r.row_sum_error,
                        "mass_sum": r.mass_sum,
                        "area": r.area,
                        "mass_is_area": r.mass_is_area,
                        "area_rel_error": r.area_rel_error,
                        "ok": r.ok,
                    }
                    for r in results
                },
            }
        )

    head = ["model", "vertices", "triangles", "quads", "n-gons"] + [f"{k} ms" for k in kinds] + ["checks"]
    table = [head]
    for row in rows:
        failed = [k for k in kinds if not row["kinds"][k]["ok"]]
        if row["operator"] != "FINISHED":
            failed.append(f"Check Mesh {row['operator']}")
        table.append(
            [row["model"], row["vertices"], row["triangles"], row["quads"], row["ngons"]]
            + [f"{row['kinds'][k]['ms']:.2f}" for k in kinds]
            + ["ok" if not failed else "FAILED " + ", ".join(failed)]
        )
    checks = [["model", "kind", "finite", "symmetric (max rel. asymmetry)", "rows sum to 0 (max rel)",
               f"mass = area (rel err, ≤ {diagnose.AREA_RTOL:g})"]]
    for row in rows:
        for k in kinds:
            r = row["kinds"][k]
            checks.append([
                row["model"], k, _yes(r["finite"]),
                f"{_yes(r['symmetric'])} ({r['asymmetry']:.1e})",
                f"{_yes(r['rows_sum_to_zero'])} ({r['row_sum_error']:.1e})",
                "n/a" if r["mass_is_area"] is None else f"{_yes(r['mass_is_area'])} ({r['area_rel_error']:.1e})",
            ])

    print("\n## Operators: assembly time (best of %d) and checks\n" % repeats)
    print(_markdown(table))
    print()
    print(_markdown(checks))
    md = os.path.join(job.out_dir, "operators.md")
    with open(md, "w", encoding="utf-8") as fh:
        fh.write(f"# Operators (tqlbo {job.tqlbo.__version__}, Blender {job.bpy.app.version_string})\n\n")
        fh.write(_markdown(table) + "\n\n" + _markdown(checks) + "\n")
    js = os.path.join(job.out_dir, "operators.json")
    with open(js, "w", encoding="utf-8") as fh:
        json.dump(rows, fh, indent=1)
    job.manifest["operators_ok"] = all(r["kinds"][k]["ok"] for r in rows for k in kinds) and all(
        r["operator"] == "FINISHED" for r in rows
    )
    return [md, js]


def section_skeleton(job, models=("camel.obj", "hand_lowres_open.obj")):
    """Skeleton and armature of real models with the add-on's operators, rendered (Workbench)."""
    bpy = job.bpy
    out = os.path.join(job.out_dir, "skeleton")
    os.makedirs(out, exist_ok=True)
    rows = [["model", "faces", "seconds", "nodes", "ends", "junctions", "cycles", "bones", "report"]]
    written = []
    ok = True
    for name in models:
        if name not in job.model_files:
            continue
        obj = job.load_model(name)
        faces = len(obj.data.polygons)
        t = time.perf_counter()
        try:
            bpy.ops.object.tq_skeleton(parenting='SKELETON')
            status = "FINISHED"
        except RuntimeError as ex:
            status = f"error: {ex}".strip()
            ok = False
        seconds = time.perf_counter() - t
        sk = bpy.data.objects.get(f"{obj.name}.skeleton")
        rig = bpy.data.objects.get(f"{obj.name}.rig")
        if sk is None or rig is None:
            rows.append([name, faces, f"{seconds:.2f}", "–", "–", "–", "–", "–", status])
            ok = False
            continue
        deg = [0] * len(sk.data.vertices)
        for e in sk.data.edges:
            deg[e.vertices[0]] += 1
            deg[e.vertices[1]] += 1
        cycles = len(sk.data.edges) - len(sk.data.vertices) + 1
        rows.append([name, faces, f"{seconds:.2f}", len(sk.data.vertices), deg.count(1), sum(d >= 3 for d in deg),
                     cycles, len(rig.data.bones), status])
        stem = os.path.splitext(name)[0]
        written.append(_render_skeleton(job, obj, sk, rig, os.path.join(out, f"{stem}_skeleton.png")))
        # The contraction after 2 iterations and at the end (thesis Fig. 6-5 b).
        for it in (2, 30):
            bpy.ops.object.select_all(action='DESELECT')
            bpy.context.view_layer.objects.active = obj
            bpy.ops.object.tq_skeleton_preview(iterations=it)
            prev = bpy.data.objects[f"{obj.name}.contracted"]
            written.append(_render_objects(job, [prev], obj, os.path.join(out, f"{stem}_contracted_{it}.png"), show_frame=False))
            bpy.data.objects.remove(prev)
    table = _markdown(rows)
    print("\n## Skeleton (object.tq_skeleton, parent with skeleton weights)\n")
    print(table)
    md = os.path.join(out, "skeleton.md")
    with open(md, "w", encoding="utf-8") as fh:
        fh.write(f"# Skeletons (tqlbo {job.tqlbo.__version__}, Blender {job.bpy.app.version_string})\n\n{table}\n")
    job.manifest["skeleton_ok"] = ok
    return [md] + written


def _tube(bpy, name, segments, radius, color):
    """A curve object of poly segments with a round bevel (edges and bones render as tubes)."""
    cu = bpy.data.curves.new(name, 'CURVE')
    cu.dimensions = '3D'
    cu.bevel_depth = radius
    cu.bevel_resolution = 2
    for a, b in segments:
        sp = cu.splines.new('POLY')
        sp.points.add(1)
        sp.points[0].co = (*a, 1.0)
        sp.points[1].co = (*b, 1.0)
    ob = bpy.data.objects.new(name, cu)
    ob.color = color
    bpy.context.collection.objects.link(ob)
    return ob


def _spheres(bpy, name, centers, radius, color):
    """One mesh object of small spheres (the armature's joints)."""
    import bmesh
    from mathutils import Matrix

    bm = bmesh.new()
    for c in centers:
        bmesh.ops.create_icosphere(bm, subdivisions=2, radius=radius, matrix=Matrix.Translation(c))
    me = bpy.data.meshes.new(name)
    bm.to_mesh(me)
    bm.free()
    ob = bpy.data.objects.new(name, me)
    ob.color = color
    bpy.context.collection.objects.link(ob)
    return ob


def _render_skeleton(job, obj, sk, rig, path):
    bpy = job.bpy
    import numpy as np

    co = np.array([v.co[:] for v in obj.data.vertices])
    size = float(np.linalg.norm(co.max(0) - co.min(0)))
    mw = obj.matrix_world
    nodes = [mw @ v.co for v in sk.data.vertices]
    segs = [(tuple(nodes[e.vertices[0]]), tuple(nodes[e.vertices[1]])) for e in sk.data.edges]
    tube = _tube(bpy, "skeleton_tube", segs, 0.004 * size, (0.9, 0.1, 0.05, 1.0))
    joints = {tuple(round(c, 6) for c in rig.matrix_world @ p) for b in rig.data.bones for p in (b.head_local, b.tail_local)}
    heads = _spheres(bpy, "bone_joints", joints, 0.012 * size, (0.1, 0.3, 0.95, 1.0))
    try:
        return _render_objects(job, [tube, heads], obj, path, xray=True)
    finally:
        for ob in (tube, heads):
            bpy.data.objects.remove(ob)


def _render_objects(job, extra, frame_obj, path, xray=False, show_frame=True):
    """Workbench render of the scene's visible objects, framed on ``frame_obj`` from the front."""
    bpy = job.bpy
    import numpy as np
    from mathutils import Vector

    scene = bpy.context.scene
    scene.render.engine = 'BLENDER_WORKBENCH'
    scene.render.resolution_x, scene.render.resolution_y = 900, 700
    scene.render.film_transparent = False
    shading = scene.display.shading
    shading.light = 'STUDIO'
    shading.color_type = 'OBJECT'
    shading.show_xray = xray
    shading.xray_alpha = 0.35
    frame_obj.color = (0.75, 0.75, 0.72, 1.0)
    visible = set(([frame_obj.name] if show_frame else []) + [o.name for o in extra])
    for o in extra:
        if o.type == 'MESH' and o.name.endswith('.contracted'):
            o.color = (0.8, 0.55, 0.3, 1.0)
    for o in scene.objects:
        o.hide_render = o.name not in visible
    pts = np.array([tuple(frame_obj.matrix_world @ Vector(c)) for c in frame_obj.bound_box])
    lo, hi = pts.min(0), pts.max(0)
    center = (lo + hi) / 2
    ext = hi - lo
    cam_data = bpy.data.cameras.new("skeleton_cam")
    cam_data.type = 'ORTHO'
    cam = bpy.data.objects.new("skeleton_cam", cam_data)
    scene.collection.objects.link(cam)
    # Look along the smallest horizontal extent (the model's side), up = +Z; from above if flat.
    axis = 0 if ext[0] < ext[1] else 1
    if ext[2] < 0.2 * min(ext[0], ext[1]):
        axis = 2
    direction = np.zeros(3)
    direction[axis] = 1.0  # camera looks along +axis
    eye = center - direction * (2.0 * float(ext.max()) + 1.0)
    cam.location = tuple(eye)
    cam.rotation_euler = Vector(tuple(direction)).to_track_quat('-Z', 'Y').to_euler()
    horizontal, vertical = ((1 - axis) if axis != 2 else 0), (2 if axis != 2 else 1)
    aspect = scene.render.resolution_x / scene.render.resolution_y
    cam_data.ortho_scale = 1.1 * float(max(ext[horizontal], ext[vertical] * aspect))
    cam_data.clip_end = 10.0 * float(ext.max()) + 10.0
    scene.camera = cam
    scene.render.filepath = path
    try:
        bpy.ops.render.render(write_still=True)
    finally:
        bpy.data.objects.remove(cam)
        for o in scene.objects:
            o.hide_render = False
    return path


def section_brush(job, strength=-150.0):
    """Enhance brush: one dab on the camel's front leg (thesis Fig. 3-10), rendered before and after,
    next to the same added volume pushed along the normals (what Blender's Inflate brush does)."""
    import numpy as np

    bpy = job.bpy
    mesh_io = job.addon("core.mesh_io")
    obj = job.load_model("camel.obj")
    sub = obj.modifiers.new("Subdivision", 'SUBSURF')
    sub.levels = 1
    bpy.ops.object.modifier_apply(modifier=sub.name)  # 58,610 vertices, quads
    bpy.ops.object.shade_smooth()
    mesh = obj.data
    m = np.array(obj.matrix_world, dtype=np.float64)
    base = mesh_io.read_positions32(mesh)
    world = base.astype(np.float64) @ m[:3, :3].T + m[:3, 3]
    # The upper front leg (Blender's Z up, the camel along Y, head at -Y).
    target = np.array([0.04, -0.03, -0.16])
    centre = world[np.argmin(np.linalg.norm(world - target, axis=1))]
    radius = 0.085
    normals = np.empty(len(base) * 3, dtype=np.float32)
    mesh.vertex_normals.foreach_get("vector", normals)
    normals = normals.reshape(-1, 3).astype(np.float64) @ m[:3, :3].T

    bpy.ops.object.mode_set(mode='SCULPT')
    t0 = time.perf_counter()
    status = bpy.ops.sculpt.tq_enhance_dab(location=centre, radius=radius, strength=strength)
    seconds = time.perf_counter() - t0
    enhanced = mesh_io.read_positions32(mesh)
    bpy.ops.object.mode_set(mode='OBJECT')
    moved = int(np.count_nonzero(np.any(enhanced != base, axis=1)))

    def volume(p):
        cv, _ = blender_env.read_topology(mesh)
        q = p.astype(np.float64)[cv].reshape(-1, 4, 3)  # all quads after subdivision
        t1 = np.einsum("ij,ij->i", q[:, 0], np.cross(q[:, 1], q[:, 2]))
        t2 = np.einsum("ij,ij->i", q[:, 0], np.cross(q[:, 2], q[:, 3]))
        return abs((t1 + t2).sum()) / 6.0

    dv = volume(enhanced) - volume(base)
    # Normal inflation with the same falloff, scaled to add the same volume.
    d = np.linalg.norm(world - centre, axis=1) / radius
    w = np.where(d < 1, 1 - d * d * (3 - 2 * d), 0.0)
    unit = base + (normals * w[:, None]) @ np.linalg.inv(m[:3, :3]).T * 1e-3
    scale = dv / (volume(unit.astype(np.float32)) - volume(base)) * 1e-3
    inflated = (base + (normals * (scale * w)[:, None]) @ np.linalg.inv(m[:3, :3]).T).astype(np.float32)

    scene = bpy.context.scene
    scene.render.engine = 'BLENDER_WORKBENCH'
    scene.display.shading.light = 'STUDIO'
    scene.display.shading.color_type = 'SINGLE'
    scene.display.shading.single_color = (0.8, 0.72, 0.55)
    scene.display.shading.show_cavity = True
    scene.render.resolution_x, scene.render.resolution_y = 420, 560
    scene.render.film_transparent = False
    cam_data = bpy.data.cameras.new("BrushCam")
    cam_data.type = 'ORTHO'
    cam_data.ortho_scale = 0.34
    cam = bpy.data.objects.new("BrushCam", cam_data)
    scene.collection.objects.link(cam)
    cam.location = (1.0, centre[1], centre[2] - 0.03)
    cam.rotation_euler = (np.pi / 2, 0.0, np.pi / 2)  # looking along -X at the leg's side
    scene.camera = cam
    frames = []
    for label, p in (("original", base), ("normals", inflated), ("enhance", enhanced)):
        mesh.attributes["position"].data.foreach_set("vector", np.ascontiguousarray(p).reshape(-1))
        mesh.update()
        path = os.path.join(job.out_dir, f"brush_{label}.png")
        scene.render.filepath = path
        bpy.ops.render.render(write_still=True)
        frames.append(path)
    mesh.attributes["position"].data.foreach_set("vector", base.reshape(-1))
    mesh.update()
    combined = os.path.join(job.out_dir, "brush_camel_leg.png")
    _side_by_side(bpy, frames, combined)
    summary = os.path.join(job.out_dir, "brush.md")
    with open(summary, "w", encoding="utf-8") as fh:
        fh.write(
            f"Enhance dab on camel CC1 ({len(base):,} vertices): centre {tuple(np.round(centre, 3))}, radius {radius}, "
            f"strength {strength}: {status}, {moved} vertices moved in {seconds * 1e3:.1f} ms "
            f"(operator, includes reading and writing the mesh); added volume {dv:.3e} "
            f"(the normal-inflation frame adds the same).\n"
        )
    print("\n## Enhance brush\n")
    print(open(summary, encoding="utf-8").read())
    job.manifest["brush_ok"] = status == {'FINISHED'} and moved > 0 and dv > 0
    return frames + [combined, summary]


def _side_by_side(bpy, paths, out):
    """Concatenate equally sized PNG renders horizontally (Blender's image API, no PIL)."""
    import numpy as np

    imgs = []
    for p in paths:
        im = bpy.data.images.load(p)
        w, h = im.size
        px = np.empty(w * h * 4, dtype=np.float32)
        im.pixels.foreach_get(px)
        imgs.append(px.reshape(h, w, 4))
        bpy.data.images.remove(im)
    gap = np.ones((imgs[0].shape[0], 6, 4), dtype=np.float32)
    row = np.concatenate([x for im in imgs for x in (im, gap)][:-1], axis=1)
    h, w = row.shape[:2]
    img = bpy.data.images.new("brush_side_by_side", w, h, alpha=True)
    img.pixels.foreach_set(row.reshape(-1))
    img.filepath_raw = out
    img.file_format = 'PNG'
    img.save()
    bpy.data.images.remove(img)
# --- smoothing (issue 3): noisy scan, camel Enhance family, mixed-mesh before/after ----------

SMOOTH_IMAGE_WIDTH = 1600  # out/*.png; docs/images/ gets SMOOTH_DOC_WIDTH wide copies
SMOOTH_DOC_WIDTH = 800
SMOOTH_COLORS = {"before": (0.70, 0.71, 0.74, 1.0), "ours": (0.82, 0.63, 0.45, 1.0),
                 "blender": (0.55, 0.68, 0.86, 1.0), "label": (0.12, 0.12, 0.12, 1.0)}


def _sm_view(azimuth, elevation):
    """Unit vector from the scene towards the camera, and the camera's right vector."""
    import math

    import mathutils

    a, e = math.radians(azimuth), math.radians(elevation)
    view = mathutils.Vector((math.cos(e) * math.sin(a), -math.cos(e) * math.cos(a), math.sin(e)))
    right = mathutils.Vector((math.cos(a), math.sin(a), 0.0))
    return view, right


def _sm_points(job, ob):
    """World coordinates of an object's evaluated vertices (text: its bounding box)."""
    import numpy as np

    dg = job.bpy.context.evaluated_depsgraph_get()
    ev = ob.evaluated_get(dg)
    if ob.type == 'MESH':
        co = np.empty(len(ev.data.vertices) * 3)
        ev.data.vertices.foreach_get("co", co)
    else:
        co = np.array([c[:] for c in ev.bound_box], dtype=np.float64)
    M = np.array(ob.matrix_world)
    return co.reshape(-1, 3) @ M[:3, :3].T + M[:3, 3]


def _sm_row(job, objects, labels, azimuth, elevation, gap=0.12):
    """Place ``objects`` side by side across the view (left to right) with a text label under
    each; returns the labels' objects."""
    import math

    import numpy as np

    bpy = job.bpy
    view, right = _sm_view(azimuth, elevation)
    r = np.array(right)
    pts = [_sm_points(job, ob) for ob in objects]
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
            text.color = SMOOTH_COLORS["label"]
            out.append(text)
    return out


def _sm_render(job, objects, path, azimuth=-30.0, elevation=15.0, width=SMOOTH_IMAGE_WIDTH, doc_copy=None):
    """Workbench render of ``objects`` (studio light, cavity, smooth shading, object colours)
    through an orthographic camera framed around them, flattened onto white; the image's
    height follows the content. ``doc_copy``: also a SMOOTH_DOC_WIDTH wide copy with that name in
    ``<out>/docs-images/`` (the ones worth showing are copied by hand into docs/images/)."""
    import mathutils
    import numpy as np

    bpy = job.bpy
    scene = bpy.context.scene
    scene.render.engine = 'BLENDER_WORKBENCH'
    shading = scene.display.shading
    shading.light = 'STUDIO'
    shading.color_type = 'OBJECT'
    shading.show_cavity = True
    shading.cavity_type = 'WORLD'
    scene.render.film_transparent = True
    scene.render.image_settings.file_format = 'PNG'
    scene.render.image_settings.color_mode = 'RGBA'
    for cam in [o for o in bpy.data.objects if o.type == 'CAMERA']:
        bpy.data.objects.remove(cam)
    cam = bpy.data.objects.new("TQ camera", bpy.data.cameras.new("TQ camera"))
    scene.collection.objects.link(cam)
    scene.camera = cam
    cam.data.type = 'ORTHO'
    view, _ = _sm_view(azimuth, elevation)
    rot = view.to_track_quat('Z', 'Y')
    R = np.array(rot.to_matrix())
    for ob in objects:
        if ob.type == 'MESH' and hasattr(ob.data, "shade_smooth"):
            ob.data.shade_smooth()
    P = np.vstack([_sm_points(job, ob) for ob in objects])
    local = P @ R  # camera axes: x right, y up, z towards the viewer
    lo, hi = local.min(axis=0), local.max(axis=0)
    ext_x, ext_y, depth = (float(v) for v in (hi - lo))
    margin = 1.06
    height = round(width * min(max(ext_y / ext_x, 0.2), 1.5))
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    cam.data.ortho_scale = margin * max(ext_x, ext_y * width / height)
    cam.location = mathutils.Vector(R @ ((lo + hi) / 2)) + view * (depth + 1.0)
    cam.rotation_euler = rot.to_euler()
    cam.data.clip_start = 0.01
    cam.data.clip_end = 2 * depth + 2.0
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    # Flatten onto white (the Workbench background depends on world settings that vary by version).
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
    written = [path]
    if doc_copy:
        docs = os.path.join(job.out_dir, "docs-images")
        os.makedirs(docs, exist_ok=True)
        small = img.copy()
        small.scale(SMOOTH_DOC_WIDTH, round(SMOOTH_DOC_WIDTH * height / width))
        small.filepath_raw = os.path.join(docs, doc_copy)
        small.file_format = 'PNG'
        small.save()  # (save_render would apply the view transform a second time)
        bpy.data.images.remove(small)
        written.append(os.path.join(docs, doc_copy))
    bpy.data.images.remove(img)
    return written


def _sm_copy(job, obj, name, color):
    dup = obj.copy()
    dup.data = obj.data.copy()
    dup.name = name
    dup.color = color
    job.bpy.context.scene.collection.objects.link(dup)
    return dup


def _sm_activate(job, obj):
    bpy = job.bpy
    for ob in bpy.context.view_layer.objects:
        ob.select_set(False)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)


def section_smooth_scan(job, model="spot_quadrangulated.obj", noise=0.25, lambda_factor=1.0, iterations=2):
    """A noisy scan: a real model with Gaussian noise of ``noise`` × its mean edge length in every
    coordinate, smoothed by the operator; before / after render, and the error to the clean
    model along its normals."""
    import numpy as np

    mesh_io = job.addon("core.mesh_io")
    obj = job.load_model(model)
    clean, cv, fo = mesh_io.read_mesh(obj.data)
    nxt = np.arange(len(cv)) + 1
    nxt[fo[1:] - 1] = fo[:-1]
    edge = float(np.linalg.norm(clean[cv] - clean[cv[nxt]], axis=1).mean())
    normals = np.empty(len(clean) * 3, dtype=np.float32)
    obj.data.vertex_normals.foreach_get("vector", normals)
    normals = normals.reshape(-1, 3).astype(np.float64)
    original = _sm_copy(job, obj, "original", SMOOTH_COLORS["before"])
    mesh_io.write_positions(obj.data, clean + np.random.default_rng(7).normal(0.0, noise * edge, clean.shape))
    obj.color = SMOOTH_COLORS["before"]
    after = _sm_copy(job, obj, "smoothed", SMOOTH_COLORS["ours"])
    _sm_activate(job, after)
    t0 = time.perf_counter()
    result = job.bpy.ops.object.tq_smooth(lambda_factor=lambda_factor, iterations=iterations)
    seconds = time.perf_counter() - t0

    def normal_rms(x):
        return float(np.sqrt(np.mean(np.einsum("ij,ij->i", x - clean, normals) ** 2)))

    err_noisy = normal_rms(mesh_io.read_positions(obj.data))
    err_smooth = normal_rms(mesh_io.read_positions(after.data))
    print(f"\n## Smoothing a noisy scan ({model}, noise σ = {noise:g} × mean edge {edge:.4g})\n")
    print(f"object.tq_smooth λ = {lambda_factor:g}, {iterations} iterations: {sorted(result)[0]} in {seconds:.3f} s; "
          f"RMS distance to the clean model along its normals {err_noisy:.4g} → {err_smooth:.4g} "
          f"({err_smooth / err_noisy:.2f}×)")
    azimuth, elevation = -55.0, 10.0
    row = [original, obj, after]
    labels = _sm_row(job, row, ["original", f"noise σ = {noise:g} × edge",
                                f"TQ Smooth λ = {lambda_factor:g}, ×{iterations}"], azimuth, elevation)
    paths = _sm_render(job, row + labels, os.path.join(job.out_dir, "smooth_scan.png"), azimuth, elevation,
                       doc_copy="smooth_scan.png")
    job.manifest["smooth_scan_ok"] = result == {'FINISHED'} and err_smooth < err_noisy
    return paths


def section_enhance_family(job, lambdas=(0.0, -30.0, -100.0, -400.0)):
    """The camel's Enhance family (thesis Fig. 3-8): λ = 0, −30, −100, −400 side by side, volume
    preserved (the operator's default)."""
    bpy = job.bpy
    base = job.load_model("camel.obj")
    base.color = SMOOTH_COLORS["before"]
    objs, rows = [base], []
    for lam in lambdas[1:]:
        ob = _sm_copy(job, base, f"camel {lam:g}", SMOOTH_COLORS["ours"])
        _sm_activate(job, ob)
        t0 = time.perf_counter()
        res = bpy.ops.object.tq_enhance(lambda_factor=lam)
        rows.append([f"{lam:g}", sorted(res)[0], f"{time.perf_counter() - t0:.3f}"])
        objs.append(ob)
    print("\n## Enhance family of the camel (thesis Fig. 3-8), volume preserved\n")
    print(_markdown([["λ", "object.tq_enhance", "seconds"]] + rows))
    azimuth, elevation = -90.0, 6.0
    labels = _sm_row(job, objs, [f"λ = {lam:g}" for lam in lambdas], azimuth, elevation, gap=0.02)
    paths = _sm_render(job, objs + labels, os.path.join(job.out_dir, "enhance_camel_family.png"), azimuth, elevation,
                       doc_copy="enhance_camel_family.png")
    job.manifest["enhance_family_ok"] = all(r[1] == "FINISHED" for r in rows)
    return paths


def section_smooth_mixed(job, model="mixed_faring_hybrid_open.obj", lambda_factor=2.0, lambda_border=1.0,
                         iterations=2):
    """Before / after on a mixed triangle / quad / n-gon model with open, jagged rims (Border
    smooths them as curves), next to Blender's own Laplacian Smooth with the same parameters."""
    bpy = job.bpy
    mesh_io = job.addon("core.mesh_io")
    obj = job.load_model(model)
    _, _, fo = mesh_io.read_mesh(obj.data)
    obj.color = SMOOTH_COLORS["before"]
    ours = _sm_copy(job, obj, "ours", SMOOTH_COLORS["ours"])
    theirs = _sm_copy(job, obj, "blender", SMOOTH_COLORS["blender"])
    params = dict(lambda_factor=lambda_factor, lambda_border=lambda_border, iterations=iterations,
                  use_volume_preserve=False)
    _sm_activate(job, ours)
    t0 = time.perf_counter()
    result = bpy.ops.object.tq_smooth(**params)
    seconds = time.perf_counter() - t0
    mod = theirs.modifiers.new("Laplacian Smooth", 'LAPLACIANSMOOTH')
    for k, v in params.items():
        setattr(mod, k, v)
    tris, quads, ngons = mesh_io.count_faces_by_size(fo)
    print(f"\n## Mixed mesh ({model}: {tris} triangles, {quads} quads, {ngons} n-gons, open)\n")
    print(f"object.tq_smooth {params}: {sorted(result)[0]} in {seconds:.3f} s "
          "(left: original, middle: ours, right: Blender's Laplacian Smooth, same parameters)")
    azimuth, elevation = 0.0, 12.0
    labels = _sm_row(job, [obj, ours, theirs], ["original", "TQ Smooth", "Blender Laplacian Smooth"], azimuth,
                     elevation)
    paths = _sm_render(job, [obj, ours, theirs] + labels, os.path.join(job.out_dir, "smooth_mixed.png"), azimuth,
                       elevation, doc_copy="smooth_mixed.png")
    job.manifest["smooth_mixed_ok"] = result == {'FINISHED'}
    return paths
def section_deform(job):
    """Laplacian Deform: pose two real models through the add-on (Bind, move a handle, Update
    Pose) and render each before and after — the cactus of thesis Fig. 5-5 (the right arm turned
    70°) and Spot (head lowered 35°); anchors blue, the solved vertices yellow."""
    import numpy as np
    from mathutils import Matrix, Vector

    bpy = job.bpy
    written, rows = [], []
    # Regions, pivots and axes in the OBJ files' frame (y up): the importer keeps the vertex
    # coordinates and rotates the object, so the object's rotation is cleared for the renders.
    poses = (
        # model, moved / fixed anchor predicates (OBJ frame), pivot, axis, degrees, camera (Blender frame)
        ("cactus.obj",
         lambda q: (q[:, 0] > 0.24) & (q[:, 1] > 0.2),
         lambda q: (q[:, 1] < -0.5) | ((q[:, 1] > 0.35) & (np.abs(q[:, 0]) < 0.12)) | ((q[:, 0] < -0.24) & (q[:, 1] > 0.2)),
         (0.27, 0.0, 0.0), (0.0, 0.0, 1.0), -70.0, ((0.0, -0.1, 3.0), (0.0, 0.0, 0.0)), 1.7),
        ("spot_quadrangulated.obj",
         lambda q: (q[:, 2] < -0.3) & (q[:, 1] > 0.25),
         lambda q: (q[:, 1] < -0.45) | (q[:, 2] > 0.55),
         (0.0, 0.3, -0.15), (1.0, 0.0, 0.0), -35.0, ((3.0, 0.1, 0.2), (0.0, np.pi / 2, 0.0)), 2.3),
    )
    for name, moved_of, fixed_of, pivot, axis, degrees, (cam_loc, cam_rot), ortho in poses:
        obj = job.load_model(name)
        obj.rotation_euler = (0.0, 0.0, 0.0)
        mesh = obj.data
        p = job.addon("core.mesh_io").read_positions(mesh)
        moved, fixed = moved_of(p), fixed_of(p) & ~moved_of(p)
        anchors = np.flatnonzero(moved | fixed)
        obj.vertex_groups.new(name="anchors").add(anchors.tolist(), 1.0, 'REPLACE')
        _deform_colour(mesh, moved | fixed)
        before = _deform_render(job, obj, f"deform_{name[:-4]}_before.png", cam_loc, cam_rot, ortho)
        t0 = time.perf_counter()
        assert bpy.ops.object.tq_deform_bind(vertex_group="anchors", handles=True) == {'FINISHED'}
        t_bind = time.perf_counter() - t0
        # The handle of the moved group: turn it about the pivot.
        handle_of = np.empty(len(p), dtype=np.int32)
        mesh.attributes[".tq_deform_handle"].data.foreach_get("value", handle_of)
        k = int(np.bincount(handle_of[moved]).argmax())
        handle = obj.tq_deform.handles[k].target
        centre = Vector(pivot)
        turn = Matrix.Translation(centre) @ Matrix.Rotation(np.radians(degrees), 4, Vector(axis)) @ Matrix.Translation(-centre)
        handle.matrix_basis = turn @ handle.matrix_basis
        t0 = time.perf_counter()
        assert bpy.ops.object.tq_deform_update() == {'FINISHED'}
        t_pose = time.perf_counter() - t0
        x = job.addon("core.mesh_io").read_positions(mesh)
        after = _deform_render(job, obj, f"deform_{name[:-4]}_after.png", cam_loc, cam_rot, ortho)
        pair = _deform_side_by_side(job, before, after, f"deform_{name[:-4]}.png")
        written += [before, after, pair]
        # Detail preservation: |δ| change of the solved vertices, ours vs a linear blend of the
        # moved group's rotation (weight by distance to the moved/fixed anchors).
        free = ~(moved | fixed)
        rot = np.array(turn)[:3, :3]
        piv = np.array(pivot)
        d_m = np.min(np.linalg.norm(p[:, None, :] - p[moved][None, :, :], axis=2), axis=1)
        d_f = np.min(np.linalg.norm(p[:, None, :] - p[fixed][None, :, :], axis=2), axis=1)
        wgt = np.where(moved, 1.0, np.where(fixed, 0.0, d_f / (d_f + d_m)))
        lin = p + wgt[:, None] * ((p - piv) @ rot.T + piv - p)
        cv, fo = job.addon("core.mesh_io").read_corner_verts(mesh), job.addon("core.mesh_io").read_face_offsets(mesh)
        rows.append({
            "model": name, "vertices": len(p), "anchors": len(anchors), "bind_s": t_bind, "pose_s": t_pose,
            "max_displacement": float(np.abs(x - p).max()),
            "delta_change_ours": _deform_delta_change(job.tqlbo, p, x, cv, fo, free),
            "delta_change_linear": _deform_delta_change(job.tqlbo, p, lin, cv, fo, free),
        })
    table = [["model", "vertices", "anchors", "bind s", "pose s", "|δ| change ours", "|δ| change linear blend"]]
    for r in rows:
        table.append([r["model"], r["vertices"], r["anchors"], f"{r['bind_s']:.3f}", f"{r['pose_s']:.3f}",
                      f"{r['delta_change_ours']:.3f}", f"{r['delta_change_linear']:.3f}"])
    print("\n## Laplacian Deform: posed models\n")
    print(_markdown(table))
    md = os.path.join(job.out_dir, "deform.md")
    with open(md, "w", encoding="utf-8") as fh:
        fh.write("# Laplacian Deform (main job)\n\n" + _markdown(table) + "\n")
    job.manifest["deform_ok"] = all(r["delta_change_ours"] < 0.5 * r["delta_change_linear"] for r in rows)
    return written + [md]


def _deform_colour(mesh, is_anchor):
    """Point colour attribute: anchors blue, the rest yellow (as in the thesis' figures)."""
    import numpy as np

    attr = mesh.color_attributes.new("deform_anchors", 'FLOAT_COLOR', 'POINT')
    col = np.where(is_anchor[:, None], [[0.15, 0.35, 0.95, 1.0]], [[0.95, 0.8, 0.2, 1.0]]).astype(np.float32)
    attr.data.foreach_set("color", col.reshape(-1))
    mesh.color_attributes.active_color = attr


def _deform_render(job, obj, filename, cam_loc, cam_rot, ortho):
    bpy = job.bpy
    scene = bpy.context.scene
    cam = scene.camera
    if cam is None:
        cam = bpy.data.objects.new("deform_cam", bpy.data.cameras.new("deform_cam"))
        scene.collection.objects.link(cam)
        scene.camera = cam
    cam.location, cam.rotation_euler = cam_loc, cam_rot
    cam.data.type, cam.data.ortho_scale = 'ORTHO', ortho
    scene.render.engine = 'BLENDER_WORKBENCH'
    scene.display.shading.color_type = 'VERTEX'
    scene.render.resolution_x = scene.render.resolution_y = 480
    scene.render.filepath = os.path.join(job.out_dir, filename)
    bpy.ops.render.render(write_still=True)
    return scene.render.filepath


def _deform_side_by_side(job, left, right, filename):
    import numpy as np

    bpy = job.bpy
    a, b = bpy.data.images.load(left), bpy.data.images.load(right)
    w, h = a.size
    pa = np.empty(w * h * 4, dtype=np.float32)
    pb = np.empty(w * h * 4, dtype=np.float32)
    a.pixels.foreach_get(pa)
    b.pixels.foreach_get(pb)
    both = np.concatenate([pa.reshape(h, w, 4), pb.reshape(h, w, 4)], axis=1)
    out = bpy.data.images.new(filename, 2 * w, h, alpha=True)
    out.pixels.foreach_set(both.reshape(-1))
    out.filepath_raw = os.path.join(job.out_dir, filename)
    out.file_format = 'PNG'
    out.save()
    return out.filepath_raw


def _deform_delta_change(tqlbo, rest, x, cv, fo, free):
    """Mean relative change of |C(x) x| (operator re-assembled on the posed mesh) over ``free``."""
    import numpy as np

    def mags(p):
        rows, cols, vals, _ = tqlbo.laplacian(p, cv, fo)
        d = np.zeros_like(p)
        np.add.at(d, rows, vals[:, None] * p[cols])
        return np.linalg.norm(d, axis=1)

    a, b = mags(rest), mags(x)
    return float(np.abs(b - a)[free].sum() / a[free].sum())


SECTIONS = (
    section_operators,
    section_skeleton,
    section_brush,
    section_smooth_scan,
    section_enhance_family,
    section_smooth_mixed,
    section_deform,
)


# --- helpers ----------------------------------------------------------------------------------


def _yes(flag):
    return "yes" if flag else "NO"


def _markdown(table):
    cells = [[str(c) for c in row] for row in table]
    widths = [max(len(row[i]) for row in cells) for i in range(len(cells[0]))]

    def line(row):
        return "| " + " | ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) + " |"

    rule = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([line(cells[0]), rule] + [line(r) for r in cells[1:]])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--zip", required=True, help="the extension zip to install")
    parser.add_argument("--out", default=os.path.join(ROOT, "out"), help="output folder (default: out/)")
    parser.add_argument("--models", default=os.path.join(ROOT, "..", "shared", "models"), help="folder of .obj models")
    args = parser.parse_args(argv)

    out_dir = os.path.abspath(args.out)
    user_dir = os.path.join(out_dir, "blender-user")
    shutil.rmtree(user_dir, ignore_errors=True)  # a fresh Blender user folder every run
    os.makedirs(out_dir, exist_ok=True)
    models_dir = os.path.abspath(args.models)
    model_files = sorted(f for f in os.listdir(models_dir) if f.endswith(".obj"))
    if not model_files:
        raise SystemExit(f"no .obj models in {models_dir}")

    t0 = time.perf_counter()
    env = blender_env.start_blender(args.zip, user_dir)
    print(f"Blender {env.bpy.app.version_string}, extension {blender_env.ADDON_MODULE} from {env.zip_path}")
    print(f"tqlbo {env.tqlbo.__version__} from {os.path.dirname(env.tqlbo.__file__)}")
    job = Job(env=env, models_dir=models_dir, model_files=model_files, out_dir=out_dir)

    written = []
    for section in SECTIONS:
        written += section(job)

    print(f"\nDone in {time.perf_counter() - t0:.1f} s. Outputs written:")
    for path in written:
        print(f"  {path}")
    print(f"  {user_dir}  (the isolated Blender user folder with the installed extension)")
    status = 0 if all(v for k, v in job.manifest.items() if k.endswith("_ok")) else 1
    if not blender_env.shutdown(env.bpy):
        blender_env.exit_process(status)  # this bpy module crashes in its own exit
    return status


if __name__ == "__main__":
    sys.exit(main())
