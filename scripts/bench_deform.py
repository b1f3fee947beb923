# SPDX-License-Identifier: GPL-3.0-or-later
"""Laplacian Deform benchmark, in one Blender process: ours against Blender's LAPLACIANDEFORM.

    python scripts/bench_deform.py [--zip dist/tq_laplacian-<v>.zip] [--out out] [--repeats 3]
                                   [--blender-max-vertices N] [--sizes camel,sword0,sword1,sword2]

Meshes: camel (9,770 vertices, triangles) and sword_quad_dominant with Blender's Catmull-Clark
(subsurf modifier applied) at levels 0, 1, 2 (22,293 / 89,514 / 358,050 vertices).
Anchors: the 8 % of the vertices at either end of the longest axis (one vertex group). Pose: the
far-end anchors moved sideways by 10 % of the length, the others kept.

Blender's modifier (iterations = 1, its default): bind = ``laplaciandeform_bind`` plus the
evaluation that builds and factors its system; pose = moving the anchor vertices in the mesh,
``view_layer.update()`` and reading the evaluated positions (the read forces the evaluation; a
re-evaluation without a change would hit Blender's cache and measure nothing, so every timed pose
changes the input first).

Ours, through the add-on as an artist uses it: bind = ``object.tq_deform_bind`` (reads the mesh
and the vertex group, factors, records the rest data, creates the handles); pose = moving the
far-end handle, ``view_layer.update()`` and reading the evaluated positions, with the handler set
to solve all iterations from scratch (Live Solve "Full") — 1 iteration like Blender's default,
and our default 2; the same pose through the *Update Pose* operator (which adds Blender's undo
step); live = one depsgraph update in the default Live Solve "Fast" (one warm-started solve:
what a drag costs per step); Edit Mode = anchors moved in the edit-mesh and one depsgraph update
(the handler reads the anchors, solves, writes the edit-mesh). The native solve alone
(``DeformBinding.solve``) is listed too.

Every timing is the best of ``--repeats`` (each with a new pose), process CPU time (all threads)
and wall time. The machine is shared: wall times include waiting for a core.
"""

import argparse
import json
import os
import resource
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "blender_tests"))

import blender_env  # noqa: E402

SIZES = {
    "camel": ("camel.obj", 0),
    "sword0": ("sword_quad_dominant.obj", 0),
    "sword1": ("sword_quad_dominant.obj", 1),
    "sword2": ("sword_quad_dominant.obj", 2),
}


class Clock:
    def __enter__(self):
        self.c, self.w = time.process_time(), time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.cpu, self.wall = time.process_time() - self.c, time.perf_counter() - self.w


def best(clocks):
    return min(c.cpu for c in clocks), min(c.wall for c in clocks)


def load(bpy, models, name, levels):
    bpy.ops.wm.read_homefile(use_empty=True)
    obj = blender_env.import_obj(os.path.join(models, name))
    if levels:
        mod = obj.modifiers.new("subsurf", 'SUBSURF')
        mod.levels = levels
        bpy.ops.object.modifier_apply(modifier=mod.name)
    return obj


def positions(mesh):
    return blender_env.read_positions(mesh, np.float32)


set_positions = blender_env.write_positions


def setup_anchors(obj):
    p = positions(obj.data)
    ax = int(np.argmax(np.ptp(p, axis=0)))
    t = (p[:, ax] - p[:, ax].min()) / np.ptp(p[:, ax])
    anchors = np.flatnonzero((t < 0.08) | (t > 0.92))
    far = np.flatnonzero(t > 0.92)
    obj.vertex_groups.new(name="anchors").add(anchors.tolist(), 1.0, 'REPLACE')
    side = np.zeros(3)
    side[(ax + 1) % 3] = 0.1 * np.ptp(p[:, ax])
    return p, anchors, far, side


def bench_blender(bpy, obj, p, anchors, far, side, repeats):
    mesh = obj.data
    mod = obj.modifiers.new("LaplacianDeform", 'LAPLACIANDEFORM')
    mod.vertex_group = "anchors"
    mod.iterations = 1
    bpy.context.view_layer.update()
    with Clock() as bind:
        bpy.ops.object.laplaciandeform_bind(modifier=mod.name)
        bpy.context.view_layer.update()
        ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
        positions(ev)
    poses = []
    for r in range(repeats):
        q = p.copy()
        q[far] += side * (1.0 + 0.1 * r)
        set_positions(mesh, q)
        with Clock() as c:
            bpy.context.view_layer.update()
            ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
            x = positions(ev)
        poses.append(c)
    mod_bound = mod.is_bind
    # The modifier's own report: Blender keeps the input when its solver fails ("The system did
    # not find a solution"), so check that the non-anchor vertices moved.
    free = np.ones(len(p), dtype=bool)
    free[anchors] = False
    moved = float(np.abs(x[free] - p[free]).max())
    exec_time = float(getattr(mod, "execution_time", float("nan")))
    obj.modifiers.remove(mod)
    set_positions(mesh, p)
    return {"bind": (bind.cpu, bind.wall), "pose": best(poses), "free_moved": moved, "execution_time": exec_time,
            "is_bind": bool(mod_bound)}


def bench_ours(bpy, tqlbo, obj, p, anchors, far, side, repeats, addon):
    session = addon("deform.session")
    mesh = obj.data
    with Clock() as bind:
        assert bpy.ops.object.tq_deform_bind(vertex_group="anchors", handles=True) == {'FINISHED'}
    st = obj.tq_deform
    info = session.session(obj).binding.info
    handle_of = np.empty(len(p), dtype=np.int32)
    mesh.attributes[".tq_deform_handle"].data.foreach_get("value", handle_of)
    k = int(np.bincount(handle_of[far][handle_of[far] >= 0]).argmax())
    handle = st.handles[k].target
    start = handle.location.copy()
    out = {"bind": (bind.cpu, bind.wall), "info": {k2: info[k2] for k2 in ("method", "unknowns", "factor_nnz", "seconds")}}
    # Pose: a handle moved, one depsgraph update; the handler solves with all iterations from
    # scratch (Live Solve "Full"), like Blender re-evaluating its modifier.
    st.live_solve = 'FULL'
    for its in (1, 2):
        st.iterations = its
        clocks = []
        for r in range(repeats):
            handle.location = start + __import__("mathutils").Vector((side * (1.0 + 0.1 * r)).tolist())
            with Clock() as c:
                bpy.context.view_layer.update()
                positions(obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data)
            clocks.append(c)
        out[f"pose_it{its}"] = best(clocks)
    # The same through the Update Pose operator (adds Blender's undo step).
    clocks = []
    for r in range(repeats):
        handle.location = start + __import__("mathutils").Vector((side * (1.2 + 0.1 * r)).tolist())
        with Clock() as c:
            assert bpy.ops.object.tq_deform_update() == {'FINISHED'}
        clocks.append(c)
    out["operator_it2"] = best(clocks)
    st.live_solve = 'FAST'
    # Live (Fast): one depsgraph update after a small handle move (one warm-started solve: the
    # drag preview, which only an interactive session gets — pretend to be one).
    frame_eval = addon("core.frame_eval")
    frame_eval.interactive, interactive = (lambda: True), frame_eval.interactive
    clocks = []
    for _ in range(repeats):
        handle.location.z += 0.002 * np.ptp(p[:, 0])
        with Clock() as c:
            bpy.context.view_layer.update()
        clocks.append(c)
    out["live"] = best(clocks)
    out["live_detail"] = session.timings(obj)
    # The native solve alone (no Blender I/O), same targets as the last pose.
    b = session.session(obj).binding
    targets = positions(mesh)[b.anchors].astype(np.float64)
    for its in (1, 2):
        clocks = []
        for _ in range(repeats):
            with Clock() as c:
                b.solve(targets, iterations=its)
            clocks.append(c)
        out[f"native_it{its}"] = best(clocks)
    bpy.ops.object.tq_deform_unbind()
    # Edit Mode: anchors moved in the edit-mesh, one depsgraph update.
    import bmesh

    assert bpy.ops.object.tq_deform_bind(vertex_group="anchors", handles=False) == {'FINISHED'}
    bpy.ops.object.mode_set(mode='EDIT')
    bm = bmesh.from_edit_mesh(mesh)
    bm.verts.ensure_lookup_table()
    far_list = far.tolist()
    clocks = []
    for r in range(repeats + 1):
        step = side * 0.02
        for i in far_list:
            v = bm.verts[i]
            v.co.x += step[0]
            v.co.y += step[1]
            v.co.z += step[2]
        bmesh.update_edit_mesh(mesh)
        with Clock() as c:
            bpy.context.view_layer.update()
        if r:  # the first update after entering Edit Mode also checks the topology
            clocks.append(c)
    out["edit"] = best(clocks)
    out["edit_detail"] = session.timings(obj)
    frame_eval.interactive = interactive
    bpy.ops.object.mode_set(mode='OBJECT')
    bpy.ops.object.tq_deform_unbind()
    return out


def fmt(pair):
    cpu, wall = pair
    return f"{cpu:.3f} / {wall:.3f}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--zip", default=os.path.join(ROOT, "dist", "tq_laplacian-0.1.0.zip"))
    ap.add_argument("--out", default=os.path.join(ROOT, "out"))
    ap.add_argument("--models", default=os.path.join(ROOT, "..", "shared", "models"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--blender-max-vertices", type=int, default=400_000,
                    help="skip Blender's modifier above this size")
    ap.add_argument("--sizes", default=",".join(SIZES))
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    env = blender_env.start_blender(args.zip, os.path.join(args.out, "bench-deform-user"))
    bpy, tqlbo = env.bpy, env.tqlbo
    import importlib

    def addon(name):
        return importlib.import_module(f"{blender_env.ADDON_MODULE}.{name}")

    print(f"Blender {bpy.app.version_string}, tqlbo {tqlbo.__version__}, {os.cpu_count()} cores", flush=True)
    rows = []
    for key in args.sizes.split(","):
        name, levels = SIZES[key]
        obj = load(bpy, args.models, name, levels)
        p, anchors, far, side = setup_anchors(obj)
        n = len(p)
        row = {"mesh": f"{name} L{levels}" if "sword" in name else name, "vertices": n, "anchors": len(anchors)}
        print(f"\n{row['mesh']}: {n} vertices, {len(anchors)} anchors", flush=True)
        row["ours"] = bench_ours(bpy, tqlbo, obj, p, anchors, far, side, args.repeats, addon)
        print("  ours:", json.dumps(row["ours"]), flush=True)
        if n <= args.blender_max_vertices:
            row["blender"] = bench_blender(bpy, obj, p, anchors, far, side, args.repeats)
            print("  blender:", json.dumps(row["blender"]), flush=True)
        row["maxrss_gb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
        rows.append(row)

    head = ["mesh", "vertices", "anchors", "Blender bind", "Blender pose (1 it)", "ours bind", "ours pose (1 it)",
            "ours pose (2 it)", "ours Update Pose op (2 it)", "ours live step", "ours Edit Mode step", "native solve (1 it)",
            "per pose vs Blender, 1 it (CPU / wall)"]
    table = [head]
    for r in rows:
        o, b = r["ours"], r.get("blender")
        ratio = (f"{b['pose'][0] / o['pose_it1'][0]:.0f}× / {b['pose'][1] / o['pose_it1'][1]:.0f}×" if b else "—")
        if b and b["free_moved"] < 1e-9:
            failed = " (no solution: mesh unchanged)"
            ratio = "— (Blender fails)"
        else:
            failed = ""
        table.append([r["mesh"], r["vertices"], r["anchors"], (fmt(b["bind"]) + failed) if b else "not run",
                      (fmt(b["pose"]) + failed) if b else "not run", fmt(o["bind"]), fmt(o["pose_it1"]), fmt(o["pose_it2"]),
                      fmt(o["operator_it2"]), fmt(o["live"]), fmt(o["edit"]), fmt(o["native_it1"]), ratio])
    md = "\n".join(["| " + " | ".join(str(c) for c in row) + " |" for row in table[:1]]
                   + ["|" + "---|" * len(head)]
                   + ["| " + " | ".join(str(c) for c in row) + " |" for row in table[1:]])
    print("\nSeconds, CPU / wall (best of %d):\n" % args.repeats)
    print(md)
    with open(os.path.join(args.out, "bench_deform.md"), "w", encoding="utf-8") as fh:
        fh.write(f"Blender {bpy.app.version_string}, tqlbo {tqlbo.__version__}; seconds, CPU / wall, best of {args.repeats}\n\n")
        fh.write(md + "\n")
    with open(os.path.join(args.out, "bench_deform.json"), "w", encoding="utf-8") as fh:
        json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
