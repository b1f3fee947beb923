# SPDX-License-Identifier: GPL-3.0-or-later
"""Skinning weights: ``object.tq_parent_weights`` (TQ weights) beside Blender's
``parent_set(type='ARMATURE_AUTO')`` (bone heat) on the same mesh and armature, one process.

    .venv/bin/python scripts/bench_weights.py [--zip dist/tq_laplacian-<v>.zip] [--models camel,hand]
                                              [--no-big] [--no-failures] [--pictures DIR] [--out out]

* The armature is the skeleton's (``object.tq_skeleton``, parenting None), made once per model;
  both meshes are weighted to it. One limb bone is turned by 75° (the mid-bone of the longest
  unbranched chain that ends in a leaf, about its local X axis).
* Metrics of the posed mesh (evaluated by Blender): p99 of the edge stretch ``|l/l₀ − 1|``;
  inverted faces — whose normal points away from the rest normal turned by the nearest bone's
  rotation (nearest by distance from the face centre to the bone segments, the same for both
  weightings); the volume ratio posed / rest (signed volume; open meshes: of the surface as
  is); vertices in no deform group or with all weights 0 ("unweighted"); the wall time of the
  operator (ours: the whole operator, weights written; Blender's: the whole parent_set). Each
  mesh is deformed by the Armature modifier its operator set up (ours: Preserve Volume on).
* ~50k vertices (``BIG``; ``--big`` to choose, ``--no-big`` skips them): the spot, penguin and
  cactus after 2, 4 and 3 Catmull-Clark levels, where bone heat succeeds — the ~50k timing of
  the issue — and the camel after one (58.6k), where it fails.
* Blender's known failure cases, Blender's outcome beside ours: a part no bone sees (a prop in
  front of the body), a garment shell over a body, tiny faces at scale 1e-3, a non-manifold
  scan (a fin of three faces on one edge).
* ``--pictures DIR``: Workbench renders of the weight heat map of the bent bone and of the bent
  limb, ours beside Blender's (for docs/skeleton.md and the demo).

Writes ``<out>/bench_weights.md`` and ``.json`` and prints the tables.
"""

import argparse
import json
import math
import os
import re
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, "blender_tests"))

import benchrecord  # noqa: E402
import blender_env  # noqa: E402

MODELS = ("camel.obj", "hand_lowres_open.obj", "cactus.obj", "penguin_control_mesh.obj", "spot_quadrangulated.obj")
ANGLE = 75.0
# ~50k vertices: bone heat weights the spot after two Catmull-Clark levels (46.9k vertices), the
# penguin after four (53.8k) and the cactus after three (59.3k); it fails on the camel after one
# (58.6k; also triangulated, and with the rig of the camel before subdivision: "+tri", "@rig0").
BIG = ("spot_quadrangulated.obj+cc2", "penguin_control_mesh.obj+cc4", "cactus.obj+cc3", "camel.obj+cc1")


# --- metrics (numpy) ---------------------------------------------------------------------------


def edges_of(cv, fo):
    a = cv
    nxt = np.arange(len(cv)) + 1
    starts = fo[:-1]
    ends = fo[1:]
    face_of = np.repeat(np.arange(len(starts)), ends - starts)
    last = nxt == ends[face_of]
    nxt[last] = starts[face_of[last]]
    e = np.sort(np.stack([a, cv[nxt]], 1), axis=1)
    return np.unique(e, axis=0)


def face_normals(P, cv, fo):
    """(F, 3) vector areas (Newell) and (F, 3) centres."""
    nxt = np.arange(len(cv)) + 1
    face_of = np.repeat(np.arange(len(fo) - 1), np.diff(fo))
    last = nxt == fo[1:][face_of]
    nxt[last] = fo[:-1][face_of[last]]
    c = np.cross(P[cv], P[cv[nxt]])
    area = np.zeros((len(fo) - 1, 3))
    np.add.at(area, face_of, 0.5 * c)
    centre = np.zeros((len(fo) - 1, 3))
    np.add.at(centre, face_of, P[cv])
    return area, centre / np.diff(fo)[:, None]


def volume(P, cv, fo):
    area, centre = face_normals(P, cv, fo)
    return float(np.einsum("fk,fk->", area, centre) / 3.0)


def seg_dist(p, a, b):
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(ab @ ab, 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def metrics(rest, posed, cv, fo, edges, bone_segs, bone_rots):
    l0 = np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1)
    l1 = np.linalg.norm(posed[edges[:, 0]] - posed[edges[:, 1]], axis=1)
    ok = l0 > 0
    stretch = np.abs(l1[ok] / l0[ok] - 1.0)
    n0, c0 = face_normals(rest, cv, fo)
    n1, _ = face_normals(posed, cv, fo)
    d = np.stack([seg_dist(c0, a, b) for a, b in bone_segs], 1)
    R = bone_rots[d.argmin(axis=1)]
    expect = np.einsum("fij,fj->fi", R, n0)
    big = np.linalg.norm(n0, axis=1) > 1e-12 * np.linalg.norm(n0, axis=1).max()
    inverted = int(np.count_nonzero((np.einsum("fk,fk->f", expect, n1) < 0) & big))
    v0 = volume(rest, cv, fo)
    return dict(p99_stretch=float(np.percentile(stretch, 99)), inverted=inverted, faces=len(fo) - 1,
                volume_ratio=volume(posed, cv, fo) / v0 if v0 else float("nan"))


# --- Blender -----------------------------------------------------------------------------------


def read_mesh(obj, evaluated=False, bpy=None):
    if evaluated:
        dg = bpy.context.evaluated_depsgraph_get()
        ev = obj.evaluated_get(dg)
        me = ev.to_mesh()
        P = blender_env.read_positions(me)
        ev.to_mesh_clear()
        return P
    return blender_env.read_positions(obj.data)


def unweighted(obj, names):
    idx = {obj.vertex_groups[n].index for n in names if n in obj.vertex_groups}
    count = 0
    for v in obj.data.vertices:
        if not any(g.group in idx and g.weight > 0 for g in v.groups):
            count += 1
    return count


def max_bones(obj, names):
    idx = {obj.vertex_groups[n].index for n in names if n in obj.vertex_groups}
    return max((sum(1 for g in v.groups if g.group in idx and g.weight > 0) for v in obj.data.vertices), default=0)


def copy_object(bpy, obj, name):
    new = obj.copy()
    new.data = obj.data.copy()
    new.name = new.data.name = name
    for c in obj.users_collection:
        c.objects.link(new)
    return new


def parent_ours(bpy, mesh_obj, rig):
    blender_env.select_only([mesh_obj, rig], rig)
    t = time.perf_counter()
    bpy.ops.object.tq_parent_weights()
    return time.perf_counter() - t, "ok"


def parent_blender(bpy, mesh_obj, rig):
    blender_env.select_only([mesh_obj, rig], rig)
    t = time.perf_counter()
    import io
    from contextlib import redirect_stdout

    buf = io.StringIO()
    with redirect_stdout(buf):
        bpy.ops.object.parent_set(type='ARMATURE_AUTO')
    seconds = time.perf_counter() - t
    text = buf.getvalue()
    status = "failed to find solution" if "failed to find solution" in text else "ok"
    return seconds, status


def limb_bone(rig):
    """The mid-bone of the longest unbranched chain that ends in a leaf."""
    best = None
    for b in rig.data.bones:
        if b.children:
            continue
        chain = [b]
        while chain[-1].parent is not None and len(chain[-1].parent.children) == 1:
            chain.append(chain[-1].parent)
        length = sum(x.length for x in chain)
        if len(chain) >= 2 and (best is None or length > best[0]):
            best = (length, chain)
    if best is None:
        return max(rig.data.bones, key=lambda x: x.length)
    chain = best[1][::-1]  # from the junction to the leaf
    return chain[len(chain) // 2 - (1 if len(chain) % 2 == 0 else 0)] if len(chain) > 2 else chain[0]


def pose(bpy, rig, bone, angle):
    pb = rig.pose.bones[bone.name]
    pb.rotation_mode = 'XYZ'
    pb.rotation_euler = (math.radians(angle), 0.0, 0.0)
    bpy.context.view_layer.update()


def bone_frames(rig, mesh_obj):
    """Per deform bone: its rest segment in the mesh's space and the rotation of its pose."""
    from mathutils import Matrix

    to_mesh = mesh_obj.matrix_world.inverted() @ rig.matrix_world
    segs, rots = [], []
    for b in rig.data.bones:
        if not b.use_deform:
            continue
        segs.append((np.array(to_mesh @ b.head_local), np.array(to_mesh @ b.tail_local)))
        pm = rig.pose.bones[b.name].matrix @ b.matrix_local.inverted()
        m3 = (to_mesh @ pm @ to_mesh.inverted()).to_3x3()
        rots.append(np.array(Matrix(m3).normalized()))
    return segs, np.array(rots)


def run_case(bpy, name, obj, rig, rows, bend=True, pictures=None):
    """Both weightings of ``obj`` to ``rig``; a row each."""
    cv, fo = blender_env.read_topology(obj.data)
    edges = edges_of(cv, fo)
    rest = read_mesh(obj)
    names = [b.name for b in rig.data.bones if b.use_deform]
    mine = copy_object(bpy, obj, f"{obj.name}.tq")
    theirs = copy_object(bpy, obj, f"{obj.name}.heat")
    t_ours, s_ours = parent_ours(bpy, mine, rig)
    t_bl, s_bl = parent_blender(bpy, theirs, rig)
    bone = limb_bone(rig) if bend else None
    if bend:
        pose(bpy, rig, bone, ANGLE)
    segs, rots = bone_frames(rig, obj)
    out = []
    for who, o, t, status in (("TQ weights", mine, t_ours, s_ours), ("Blender bone heat", theirs, t_bl, s_bl)):
        m = metrics(rest, read_mesh(o, True, bpy), cv, fo, edges, segs, rots) if bend else {}
        row = dict(model=name, vertices=len(rest), bones=len(names), weights=who, seconds=t, status=status,
                   unweighted=unweighted(o, names), max_bones=max_bones(o, names), **m)
        rows.append(row)
        out.append(row)
    if pictures and bend:
        obj.hide_set(True)  # the unweighted source stands where ours does
        obj.hide_render = True
        render_pair(bpy, name, mine, theirs, rig, bone, pictures)
    if bend:
        pose(bpy, rig, bone, 0.0)
    for o in (mine, theirs):
        o.hide_set(True)
        o.hide_render = True
    return out


# --- failure cases -------------------------------------------------------------------------------


def tube_mesh(bpy, name, length=2.0, r=0.2, nu=24, nv=40, offset=(0.0, 0.0, 0.0), scale=1.0):
    verts, faces = [], []
    for j in range(nv + 1):
        x = length * j / nv
        for i in range(nu):
            a = 2 * math.pi * i / nu
            verts.append((x, r * math.cos(a), r * math.sin(a)))
    for j in range(nv):
        for i in range(nu):
            q = (j * nu + i, j * nu + (i + 1) % nu, (j + 1) * nu + (i + 1) % nu, (j + 1) * nu + i)
            faces.append(q)
    c0, c1 = len(verts), len(verts) + 1
    verts += [(0.0, 0.0, 0.0), (length, 0.0, 0.0)]
    for i in range(nu):
        faces.append((c0, (i + 1) % nu, i))
        faces.append((c1, nv * nu + i, nv * nu + (i + 1) % nu))
    verts = [tuple(scale * (v[k] + offset[k]) for k in range(3)) for v in verts]
    return verts, faces


def object_from(bpy, name, parts):
    verts, faces = [], []
    for v, f in parts:
        base = len(verts)
        verts += v
        faces += [tuple(i + base for i in face) for face in f]
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], faces)
    me.update()
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def rig_along(bpy, name, points, scale=1.0):
    arm = bpy.data.armatures.new(name)
    rig = bpy.data.objects.new(name, arm)
    bpy.context.scene.collection.objects.link(rig)
    blender_env.select_only([rig], rig)
    bpy.ops.object.mode_set(mode='EDIT')
    prev = None
    for k in range(len(points) - 1):
        eb = arm.edit_bones.new(f"b{k}")
        eb.head = tuple(scale * c for c in points[k])
        eb.tail = tuple(scale * c for c in points[k + 1])
        if prev is not None:
            eb.parent = prev
            eb.use_connect = True
        prev = eb
    bpy.ops.object.mode_set(mode='OBJECT')
    return rig


def failure_cases(bpy, rows):
    axis = [(0.1, 0.0, 0.0), (0.7, 0.0, 0.0), (1.3, 0.0, 0.0), (1.9, 0.0, 0.0)]
    cases = []
    # A part no bone sees: a prop (a small closed tube) in front of the body.
    cases.append(("prop no bone sees", [tube_mesh(bpy, "b"), tube_mesh(bpy, "p", 0.4, 0.05, 12, 6, (0.8, 0.6, 0.0))], 1.0))
    # A garment shell over a body: a second, larger tube around the first.
    cases.append(("garment shell over a body", [tube_mesh(bpy, "b"), tube_mesh(bpy, "s", 1.6, 0.26, 24, 32, (0.2, 0, 0))], 1.0))
    # Tiny faces at scale 1e-3.
    cases.append(("tiny faces at scale 1e-3", [tube_mesh(bpy, "b", scale=1e-3)], 1e-3))
    # A non-manifold scan: a fin of three faces sharing one edge of the tube.
    v, f = tube_mesh(bpy, "b")
    e0, e1 = f[5][0], f[5][1]
    v2 = v + [(v[e0][0], v[e0][1] + 0.3, v[e0][2] + 0.3), (v[e1][0], v[e1][1] + 0.3, v[e1][2] + 0.3)]
    n = len(v)
    f2 = f + [(e0, e1, n + 1, n)]
    cases.append(("non-manifold fin", [(v2, f2)], 1.0))
    for label, parts, scale in cases:
        obj = object_from(bpy, label.split()[0], parts)
        rig = rig_along(bpy, f"{obj.name}.rig", axis, scale)
        run_case(bpy, label, obj, rig, rows, bend=True)


# --- pictures -----------------------------------------------------------------------------------


def render_pair(bpy, name, mine, theirs, rig, bone, folder):
    """Weight heat maps of ``bone`` and the bent limb, ours left, Blender's right (Workbench,
    orthographic, looking along the shorter horizontal axis of the model)."""
    os.makedirs(folder, exist_ok=True)
    import mathutils

    scene = bpy.context.scene
    scene.render.engine = 'BLENDER_WORKBENCH'
    scene.render.resolution_x, scene.render.resolution_y = 1200, 600
    scene.display.shading.light = 'STUDIO'
    scene.display.shading.show_specular_highlight = False
    stem = os.path.splitext(name)[0]
    saved = theirs.matrix_world.copy()
    lo, hi = bounds(mine)
    ext = hi - lo
    size = float(ext.max())
    view = 0 if ext[0] < ext[1] else 1  # look along the shorter horizontal axis
    side = 1 - view
    for o in (mine, theirs):
        o.hide_set(False)
        o.hide_render = False
    rig.hide_render = True
    shift = mathutils.Vector((0.0, 0.0, 0.0))
    shift[side] = (-1.15 if view == 0 else 1.15) * ext[side]
    # Blender's copy stands beside ours with a copy of the posed rig moved along: the Armature
    # modifier deforms in the rig's space, so a mesh moved away from its rig would be bent about
    # bones that are no longer where they were (the turned part thrown by (R − I)·shift).
    twin = rig.copy()
    twin.hide_render = True
    for c in rig.users_collection:
        c.objects.link(twin)
    twin.matrix_world = mathutils.Matrix.Translation(shift) @ rig.matrix_world
    mod = theirs.modifiers["Armature"]
    mod.object = twin
    theirs.matrix_world = mathutils.Matrix.Translation(shift) @ saved
    cam = bpy.data.objects.get("bench camera") or bpy.data.objects.new("bench camera", bpy.data.cameras.new("bench camera"))
    if cam.name not in scene.collection.objects:
        scene.collection.objects.link(cam)
    scene.camera = cam
    cam.data.type = 'ORTHO'
    centre = mathutils.Vector(((lo + hi) / 2).tolist()) + shift / 2
    cam.data.ortho_scale = 2.4 * float(ext[side]) + 0.2 * size
    offset = mathutils.Vector((0.0, 0.0, 0.0))
    offset[view] = -3.0 * size
    cam.location = centre + offset
    cam.rotation_euler = (math.radians(90), 0.0, math.radians(-90) if view == 0 else 0.0)
    cam.data.clip_end = 10 * size
    written = []
    for kind in ("weights", "bent"):
        if kind == "weights":
            for o in (mine, theirs):
                paint(o, bone.name)
            scene.display.shading.color_type = 'VERTEX'
        else:
            scene.display.shading.color_type = 'OBJECT'
            mine.color, theirs.color = (0.55, 0.75, 0.95, 1.0), (0.95, 0.75, 0.55, 1.0)
        for o in (mine, theirs):
            o.modifiers["Armature"].show_render = o.modifiers["Armature"].show_viewport = kind == "bent"
        path = os.path.join(folder, f"weights_{stem}_{kind}.png")
        scene.render.filepath = path
        bpy.ops.render.render(write_still=True)
        written.append(path)
    theirs.matrix_world = saved
    mod.object = rig
    bpy.data.objects.remove(twin)
    for o in (mine, theirs):
        o.modifiers["Armature"].show_render = o.modifiers["Armature"].show_viewport = True
    return written


def bounds(obj):
    P = blender_env.read_positions(obj.data)
    M = np.array(obj.matrix_world)
    W = P @ M[:3, :3].T + M[:3, 3]
    return W.min(0), W.max(0)


def paint(obj, group):
    """A colour attribute: the weight of ``group`` as a blue (0) → red (1) heat map."""
    import importlib

    n = len(obj.data.vertices)
    mesh_io = importlib.import_module(f"{blender_env.ADDON_MODULE}.core.mesh_io")
    w = mesh_io.vertex_group_weights(obj, group) if group in obj.vertex_groups else np.zeros(n)
    t = np.clip(w, 0.0, 1.0)[:, None]
    cold, mid, hot = np.array([0.1, 0.2, 0.8]), np.array([0.95, 0.95, 0.3]), np.array([0.85, 0.1, 0.1])
    rgb = np.where(t < 0.5, cold + (mid - cold) * (2 * t), mid + (hot - mid) * (2 * t - 1))
    name = "tq_weight_heat"
    attr = obj.data.color_attributes.get(name) or obj.data.color_attributes.new(name, 'FLOAT_COLOR', 'POINT')
    col = np.concatenate([rgb, np.ones((n, 1))], 1).astype(np.float32)
    attr.data.foreach_set("color", col.ravel())
    obj.data.color_attributes.active_color = attr
    obj.data.color_attributes.render_color_index = obj.data.color_attributes.active_color_index
    obj.data.update()


# --- main ----------------------------------------------------------------------------------------


KEYS = ["model", "vertices", "bones", "weights", "p99_stretch", "inverted", "faces", "volume_ratio", "unweighted",
        "max_bones", "seconds", "status"]


def table(rows, keys=KEYS):
    """The rows as a Markdown table (``demo_job.tables.markdown``), numbers to 3 digits."""
    from demo_job.tables import markdown

    def fmt(v):
        if isinstance(v, float):
            return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
        return str(v)

    return markdown([keys] + [[fmt(r.get(k, "")) for k in keys] for r in rows])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--zip", help="extension zip (default: the one in dist/)")
    ap.add_argument("--models", default=",".join(MODELS), help="comma-separated model files of ../shared/models")
    ap.add_argument("--no-big", action="store_true", help="skip the ~50k-vertex meshes (Catmull-Clark levels)")
    ap.add_argument("--big", default=",".join(BIG), help="the ~50k-vertex meshes: model+ccN (N Catmull-Clark levels), "
                    "+tri (triangulated), @rig0 (the armature of the model before subdivision)")
    ap.add_argument("--no-failures", action="store_true", help="skip Blender's known failure cases")
    ap.add_argument("--pictures", help="render heat maps and the bent limb into this folder")
    ap.add_argument("--out", default=os.path.join(ROOT, "out"))
    benchrecord.add_argument(ap)
    args = ap.parse_args(argv)

    rows = []
    with blender_env.bench_blender(ROOT, args.zip, args.out) as env:
        bpy = env.bpy
        models = os.path.join(ROOT, "..", "shared", "models")
        load = "load average %.1f %.1f %.1f" % os.getloadavg()
        print(f"# TQ weights (tqlbo {env.tqlbo.__version__}) vs Blender {bpy.app.version_string} bone heat, "
              f"{os.cpu_count()} cores, {load} at the start", flush=True)
        todo = [m for m in args.models.split(",") if m]
        if not args.no_big:
            todo += [m for m in args.big.split(",") if m]
        for name in todo:
            bpy.ops.wm.read_homefile(use_empty=True)
            file = name.split("+")[0]
            obj = blender_env.import_obj(os.path.join(models, file))
            # The big ones: the skeleton's armature of the model as it is ("@rig0"), or of the
            # subdivided mesh.
            if "@rig0" in name:
                blender_env.select_only([obj], obj)
                bpy.ops.object.tq_skeleton(parenting='NONE', create_mesh=False)
            if (cc := re.search(r"\+cc(\d)", name)) is not None:
                mod = obj.modifiers.new("cc", 'SUBSURF')
                mod.levels = int(cc.group(1))
                blender_env.select_only([obj], obj)
                bpy.ops.object.modifier_apply(modifier=mod.name)
            if "+tri" in name:
                mod = obj.modifiers.new("tri", 'TRIANGULATE')
                bpy.ops.object.modifier_apply(modifier=mod.name)
            if "@rig0" not in name:
                blender_env.select_only([obj], obj)
                bpy.ops.object.tq_skeleton(parenting='NONE', create_mesh=False)
            rig = bpy.data.objects[f"{obj.name}.rig"]
            for r in run_case(bpy, name, obj, rig, rows, pictures=args.pictures if "+" not in name else None):
                print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()}, flush=True)
        if not args.no_failures:
            bpy.ops.wm.read_homefile(use_empty=True)
            failure_cases(bpy, rows)
        text = table(rows)
        print("\n" + text)
        print("load average %.1f %.1f %.1f at the end" % os.getloadavg())
        with open(os.path.join(args.out, "bench_weights.md"), "w", encoding="utf-8") as fh:
            fh.write(f"# TQ weights vs Blender {bpy.app.version_string} bone heat ({os.cpu_count()} cores, {load} at the "
                     f"start), {ANGLE:g}° bend of a limb bone\n\n{text}\n")
        with open(os.path.join(args.out, "bench_weights.json"), "w", encoding="utf-8") as fh:
            json.dump(rows, fh, indent=1)
        benchrecord.write(args.record, "weights", [benchrecord.table("weights", rows, key=["model", "weights"])],
                          models=args.models, big=not args.no_big, failures=not args.no_failures)
    if blender_env.shutdown(bpy):
        return 0
    blender_env.exit_process(0)


if __name__ == "__main__":
    sys.exit(main())
