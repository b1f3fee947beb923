# SPDX-License-Identifier: GPL-3.0-or-later
"""Skeletons of real models through the add-on's operators (``object.tq_skeleton`` with skeleton
weights, ``object.tq_skeleton_preview``), rendered with Workbench into ``out/skeleton/``: the
skeleton and the armature's joints through the mesh, and the contraction after 2 and 30
iterations (thesis Fig. 6-5 b)."""

import os
import time

import numpy as np

from . import render
from .render import rendering_only
from .tables import markdown

MESH_COLOR = (0.75, 0.75, 0.72, 1.0)
CONTRACTED_COLOR = (0.8, 0.55, 0.3, 1.0)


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
        written.append(_render_skeleton(bpy, obj, sk, rig, os.path.join(out, f"{stem}_skeleton.png")))
        # The contraction after 2 iterations and at the end (thesis Fig. 6-5 b).
        for it in (2, 30):
            bpy.ops.object.select_all(action='DESELECT')
            bpy.context.view_layer.objects.active = obj
            bpy.ops.object.tq_skeleton_preview(iterations=it)
            prev = bpy.data.objects[f"{obj.name}.contracted"]
            written.append(_render(bpy, [prev], obj, os.path.join(out, f"{stem}_contracted_{it}.png"), show_frame=False))
            bpy.data.objects.remove(prev)
    table = markdown(rows)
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


def _render_skeleton(bpy, obj, sk, rig, path):
    """The skeleton's edges as red tubes and the armature's joints as blue spheres, through the
    semi-transparent mesh."""
    co = np.array([v.co[:] for v in obj.data.vertices])
    size = float(np.linalg.norm(co.max(0) - co.min(0)))
    mw = obj.matrix_world
    nodes = [mw @ v.co for v in sk.data.vertices]
    segs = [(tuple(nodes[e.vertices[0]]), tuple(nodes[e.vertices[1]])) for e in sk.data.edges]
    tube = _tube(bpy, "skeleton_tube", segs, 0.004 * size, (0.9, 0.1, 0.05, 1.0))
    joints = {tuple(round(c, 6) for c in rig.matrix_world @ p) for b in rig.data.bones for p in (b.head_local, b.tail_local)}
    heads = _spheres(bpy, "bone_joints", joints, 0.012 * size, (0.1, 0.3, 0.95, 1.0))
    try:
        return _render(bpy, [tube, heads], obj, path, xray=True)
    finally:
        for ob in (tube, heads):
            bpy.data.objects.remove(ob)


def _render(bpy, extra, frame_obj, path, xray=False, show_frame=True):
    """Workbench render of ``extra`` (and ``frame_obj`` unless ``show_frame`` is off), framed on
    ``frame_obj`` from the side; the rest of the scene is hidden."""
    scene = bpy.context.scene
    render.workbench(scene, (900, 700), transparent=False, light='STUDIO', color_type='OBJECT', xray=xray,
                     xray_alpha=0.35)
    frame_obj.color = MESH_COLOR
    for o in extra:
        if o.type == 'MESH' and o.name.endswith('.contracted'):
            o.color = CONTRACTED_COLOR
    with rendering_only(scene, ([frame_obj] if show_frame else []) + list(extra)):
        render.frame_side(bpy, scene, frame_obj)
        return render.still(bpy, scene, path)
