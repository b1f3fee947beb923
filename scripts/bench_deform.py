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

ARAP section (same process, no Blender needed; ``--arap-only`` skips the Blender part): our
``DeformBinding(energy="arap")`` against libigl's ``arap_precomputation`` / ``arap_solve``
(spokes and rims) on the same triangle meshes — camel (9,770 vertices), spot triangulated and
Loop-subdivided twice (``igl.loop``, 46,850 vertices: issue 23's ~50k) and the sword
triangulated and Loop-subdivided once (~89k vertices); same anchors as above, the
far end turned 40° and pushed sideways. Bind = our constructor / libigl's precomputation; one
iteration = (time of 11 − time of 1 iterations) / 10, plain local/global steps on both sides
(ours with ``accelerate=False, guidance=False``), wall time, best of ``--repeats``; ``speedup``
is libigl's wall time per iteration over ours. ``phases_ms``: our plain step split into its
phases (``DeformBinding._arap_phase_seconds``: positions from the displacements, covariances,
polar decompositions, right-hand side, triangular solves; wall ms per step, best of the
repeats). Quality
table: edge strain ``|l/l₀ − 1|`` (median, p99, over all edges) and the mean relative change of
the differential-coordinate magnitudes ``|C(x) x|`` over the free vertices, for ours (both
energies, defaults), libigl's ARAP (same iteration counts) and a linear blend of the far
end's rigid motion (weight by distance to the nearest fixed / moved anchor), on bends of the
shared triangle models and of a thin flat plate bent 60° out of its plane, after 2 (the add-on's
default) and 20 iterations.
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

import benchrecord  # noqa: E402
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


# --- ARAP: ours against libigl -------------------------------------------------------------

def _rotation(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def read_obj_triangles(path):
    v, tris = [], []
    for line in open(path):
        t = line.split()
        if t and t[0] == "v":
            v.append([float(x) for x in t[1:4]])
        elif t and t[0] == "f":
            c = [int(x.split("/")[0]) - 1 for x in t[1:]]
            tris.extend([c[0], c[i], c[i + 1]] for i in range(1, len(c) - 1))
    return np.array(v, dtype=np.float64), np.array(tris, dtype=np.int64)


def flat_plate(nx=120, ny=40, length=3.0, width=1.0):
    """A thin flat plate (triangulated grid) in the xy plane."""
    x, y = np.meshgrid(np.linspace(0, length, nx + 1), np.linspace(0, width, ny + 1))
    v = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    i = np.arange(nx)[None, :] + (nx + 1) * np.arange(ny)[:, None]
    q = np.stack([i, i + 1, i + nx + 2, i + nx + 1], -1).reshape(-1, 4)
    return v, np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]]).astype(np.int64)


def arap_pose(v, frac=0.08, deg=40.0, axis_offset=2, push=0.05):
    """Anchors at both ends of the longest axis; the far end turned by ``deg`` about the axis
    ``(longest + axis_offset) % 3`` through its centre and pushed sideways by ``push`` × diagonal."""
    ax = int(np.argmax(np.ptp(v, 0)))
    t = (v[:, ax] - v[:, ax].min()) / np.ptp(v[:, ax])
    w = ((t < frac) | (t > 1 - frac)).astype(np.float64)
    b = np.flatnonzero(w > 0)
    far = t[b] > 0.5
    diag = float(np.linalg.norm(np.ptp(v, 0)))
    r = _rotation(np.eye(3)[(ax + axis_offset) % 3], np.radians(deg))
    piv = v[b[far]].mean(0)
    shift = push * diag * np.eye(3)[(ax + 1) % 3]
    bc = v[b].copy()
    bc[far] = (bc[far] - piv) @ r.T + piv + shift
    return w, b, bc, far, (r, piv, shift), diag


def _best_wall(fn, repeats):
    """(wall, CPU) seconds, each the best of ``repeats``, and the last result."""
    best_w, best_c, out = float("inf"), float("inf"), None
    for _ in range(repeats):
        with Clock() as c:
            out = fn()
        best_w, best_c = min(best_w, c.wall), min(best_c, c.cpu)
    return np.array([best_w, best_c]), out


def _flat_args(v, f):
    return v, f.astype(np.int32).ravel(), np.arange(0, 3 * len(f) + 1, 3, dtype=np.int32)


def bench_arap(tqlbo, models, repeats):
    import igl

    meshes = [("camel.obj", *read_obj_triangles(os.path.join(models, "camel.obj")))]
    v, f = read_obj_triangles(os.path.join(models, "spot_quadrangulated.obj"))
    meshes.append(("spot (triangulated, Loop ×2)", *igl.loop(v, f, 2)))
    v, f = read_obj_triangles(os.path.join(models, "sword_quad_dominant.obj"))
    meshes.append(("sword (triangulated, Loop ×1)", *igl.loop(v, f, 1)))
    rows = []
    for name, v, f0 in meshes:
        f = np.ascontiguousarray(f0, dtype=np.int64)
        w, b, bc, *_ = arap_pose(v)
        p, cv, fo = _flat_args(v, f)
        t_bind, ours = _best_wall(
            lambda: tqlbo.DeformBinding(p, cv, fo, w, energy="arap", accelerate=False, guidance=False), repeats)
        t1, _ = _best_wall(lambda: ours.solve(bc, iterations=1), repeats)
        t11, x_ours = _best_wall(lambda: ours.solve(bc, iterations=11), repeats)

        def igl_bind():
            d = igl.ARAPData()
            d.energy = igl.ARAP_ENERGY_TYPE_SPOKES_AND_RIMS
            igl.arap_precomputation(v, f, 3, b, d)
            return d

        t_ibind, d = _best_wall(igl_bind, repeats)

        def igl_solve(k):
            d.max_iter = k
            return igl.arap_solve(bc, d, v.copy())

        i1, _ = _best_wall(lambda: igl_solve(1), repeats)
        i11, x_igl = _best_wall(lambda: igl_solve(11), repeats)
        it_ours, it_igl = (t11 - t1) / 10, (i11 - i1) / 10
        # Where an iteration goes (wall ms per plain step, each phase the best of the repeats).
        phases = {}
        for _ in range(repeats):
            for k, sec in ours._arap_phase_seconds(bc, 11).items():
                phases[k] = min(phases.get(k, float("inf")), 1e3 * sec / 11)
        t_bind, t_ibind, t1, i1, it_ours, it_igl = (x.tolist() for x in (t_bind, t_ibind, t1, i1, it_ours, it_igl))
        diag = float(np.linalg.norm(np.ptp(v, 0)))
        row = {"mesh": name, "vertices": len(v), "anchors": len(b), "ours_bind": t_bind, "igl_bind": t_ibind,
               "ours_iter": it_ours, "igl_iter": it_igl, "ours_1": t1, "igl_1": i1,
               "diff_11": float(np.abs(x_ours - x_igl).max() / diag), "factor_nnz": ours.info["factor_nnz"],
               "speedup": it_igl[0] / it_ours[0], "phases_ms": phases}
        print("  arap:", json.dumps(row), flush=True)
        rows.append(row)
    head = ["mesh", "vertices", "anchors", "ours bind (s)", "libigl precompute (s)", "ours per iteration (ms)",
            "libigl per iteration (ms)", "per iteration vs libigl", "ours − libigl after 11 (of diagonal)"]

    def wc(pair, scale=1.0, digits=3):
        return f"{scale * pair[0]:.{digits}f} / {scale * pair[1]:.{digits}f}"

    body = [[r["mesh"], r["vertices"], r["anchors"], wc(r["ours_bind"]), wc(r["igl_bind"]),
             wc(r["ours_iter"], 1e3, 1), wc(r["igl_iter"], 1e3, 1),
             f"{r['igl_iter'][0] / r['ours_iter'][0]:.1f}× / {r['igl_iter'][1] / r['ours_iter'][1]:.1f}×",
             f"{r['diff_11']:.1e}"] for r in rows]
    return rows, _md(head, body)


def _edges(f):
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0)


def quality(v, f, b, x):
    import igl

    e = _edges(f)
    l0 = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    l1 = np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1)
    strain = np.abs(l1 / l0 - 1)
    free = np.ones(len(v), dtype=bool)
    free[b] = False
    d0 = np.linalg.norm(igl.cotmatrix(v, f) @ v, axis=1)
    d1 = np.linalg.norm(igl.cotmatrix(x, f) @ x, axis=1)
    return float(np.median(strain)), float(np.percentile(strain, 99)), float(np.abs(d1 - d0)[free].sum() / d0[free].sum())


def linear_blend(v, b, far, motion):
    from scipy.spatial import cKDTree

    r, piv, shift = motion
    d_fix = cKDTree(v[b[~far]]).query(v)[0]
    d_mov = cKDTree(v[b[far]]).query(v)[0]
    t = d_fix / np.maximum(d_fix + d_mov, 1e-300)
    t[b[~far]], t[b[far]] = 0.0, 1.0
    rigid = (v - piv) @ r.T + piv + shift
    return v + t[:, None] * (rigid - v)


def quality_table(tqlbo, models, iterations=(2, 20)):
    import igl

    cases = [(m, *read_obj_triangles(os.path.join(models, m)), dict(deg=60.0)) for m in
             ("camel.obj", "cactus.obj", "hand_lowres_open.obj")]
    cases.append(("flat plate 120×40, bent 60° out of plane", *flat_plate(), dict(deg=60.0, axis_offset=1, push=0.0)))
    head = ["case", "method", "strain median", "strain p99", "|δ| change"]
    body, rows = [], []
    for name, v, f, pose in cases:
        w, b, bc, far, motion, _ = arap_pose(v, **pose)
        p, cv, fo = _flat_args(v, f)
        results = {}
        d = igl.ARAPData()
        d.energy = igl.ARAP_ENERGY_TYPE_SPOKES_AND_RIMS
        igl.arap_precomputation(v, f, 3, b, d)
        for its in iterations:
            for energy in ("laplacian", "arap"):
                ours = tqlbo.DeformBinding(p, cv, fo, w, energy=energy)
                results[f"ours, {energy}, {its} it"] = ours.solve(bc, iterations=its)
            d.max_iter = its
            results[f"libigl ARAP, {its} it"] = igl.arap_solve(bc, d, v.copy())
        results["linear blend"] = linear_blend(v, b, far, motion)
        for method, x in results.items():
            med, p99, dch = quality(v, f, b, x)
            rows.append({"case": name, "method": method, "median": med, "p99": p99, "delta": dch})
            body.append([name, method, f"{med:.4f}", f"{p99:.4f}", f"{dch:.4f}"])
        print("  quality:", name, flush=True)
    return rows, _md(head, body)


def _md(head, body):
    return "\n".join(["| " + " | ".join(str(c) for c in head) + " |", "|" + "---|" * len(head)]
                     + ["| " + " | ".join(str(c) for c in r) + " |" for r in body])


def run_arap(tqlbo, args):
    print("\nARAP: ours against libigl (wall / process CPU, best of %d)" % args.repeats, flush=True)
    rows, md = bench_arap(tqlbo, args.models, args.repeats)
    print(md)
    qrows, qmd = quality_table(tqlbo, args.models)
    print("\nQuality (edge strain |l/l0 - 1|, mean relative |δ| change of the free vertices):\n")
    print(qmd)
    with open(os.path.join(args.out, "bench_deform_arap.md"), "w", encoding="utf-8") as fh:
        fh.write(f"tqlbo {tqlbo.__version__}, {os.cpu_count()} cores\n\n{md}\n\n{qmd}\n")
    with open(os.path.join(args.out, "bench_deform_arap.json"), "w", encoding="utf-8") as fh:
        json.dump({"timing": rows, "quality": qrows}, fh, indent=1)
    return [benchrecord.table("arap", rows, key=["mesh"]), benchrecord.table("arap quality", qrows, key=["case", "method"])]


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
    ap.add_argument("--arap-only", action="store_true", help="only the ARAP section (no Blender)")
    ap.add_argument("--no-arap", action="store_true", help="skip the ARAP section")
    benchrecord.add_argument(ap)
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    if args.arap_only:
        import tqlbo

        benchrecord.write(args.record, "deform", run_arap(tqlbo, args), repeats=args.repeats)
        return 0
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
    tables = [benchrecord.table("deform", rows, key=["mesh"])]
    if not args.no_arap:
        tables += run_arap(tqlbo, args)
    benchrecord.write(args.record, "deform", tables, repeats=args.repeats, sizes=args.sizes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
