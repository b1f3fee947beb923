# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark of the Enhance brush: per-dab latency against the number of vertices in the dab.

    .venv/bin/python scripts/bench_brush.py [--zip dist/tq_laplacian-<v>.zip] [--out out] [--quick]

Runs inside Blender (the venv's ``bpy``) with the extension installed in an isolated user
folder, like ``main_job.py``. Models (made here with Blender's Subdivision Surface modifier,
Catmull-Clark, applied):

* spot_quadrangulated.obj (2,930 vertices, quads) at levels 1, 2, 3: 11,714 / 46,850 / 187,394;
* camel.obj (9,770 vertices, triangles) at level 3: 937,346 vertices (quads after subdivision).

For each model and dab size k (500 … 50,000 free vertices; the radius is the distance to the
k-th nearest vertex of a fixed centre vertex):

* **core** — ``tqlbo.EnhanceBrush.dab`` alone (median of repeats), split into the sphere scan,
  the assembly and the solve as the core reports them; and ``stroke_dab`` (the same dab on a
  stroke's positions, found through the stroke grid instead of a scan — what the tool uses);
* **drag** — what the Drag Dot tool does per mouse move, in Sculpt Mode: ``DabSession.preview``
  = core + restore the previous preview and write all positions (``foreach_set``) +
  ``mesh.update()``, then the depsgraph evaluation Blender runs before redrawing
  (``evaluated_depsgraph_get()``); the GPU redraw itself cannot be timed headless;
* **dab op** — a one-shot ``sculpt.tq_enhance_dab`` worth of work (``apply_dab``): read the
  positions (``foreach_get``), check the topology fingerprint, core, write, update.

The thesis (Fig. 3-11, C/C++ inside Blender, AMD quad-core 2.4 GHz) reports 800 vertices in
0.1 s and 2,600 in 0.5 s. Targets here: ≤ 5 ms core at 5k, ≤ 16 ms per drag event at 164k.
Prints markdown tables, writes ``<out>/bench_brush.{md,json}`` and the plot
``docs/images/brush_latency.png`` (matplotlib, if installed).

``--frames`` instead measures drag frames for a 5,000-vertex dab (issue 12, item 4): what each
way of showing the preview costs (all positions written with and without ``mesh.update()``, in
Object and Sculpt Mode — the difference is the PBVH rebuild —, the region written through RNA,
the shape-key path, the GPU overlay's geometry, batch and draw), then the drag frame with and
without symmetry, masked and unmasked, writing the mesh against the overlay
(``<out>/bench_brush_frames.{md,json}``). Headless Blender allows the GPU module only after a
render has made a GPU context, so a tiny Workbench render comes first; the draw then runs on
software OpenGL. ``--picture`` renders ``docs/images/brush_masked.png`` (Workbench).
"""

import argparse
import json
import os
import shutil
import statistics
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "blender_tests"))

import benchrecord  # noqa: E402
import blender_env  # noqa: E402

MODELS_DIR = os.path.normpath(os.path.join(ROOT, "..", "shared", "models"))
SIZES = (500, 1000, 2000, 5000, 10000, 20000, 50000)
THESIS = ((800, 0.1), (2600, 0.5))


def median_time(fn, repeats):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def make_model(bpy, name, levels):
    bpy.ops.wm.read_homefile(use_empty=True)
    obj = blender_env.import_obj(os.path.join(MODELS_DIR, name))
    if levels:
        mod = obj.modifiers.new("Subdivision", 'SUBSURF')
        mod.levels = levels
        mod.render_levels = levels
        bpy.ops.object.modifier_apply(modifier=mod.name)
    return obj


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--zip", help="extension zip (default: newest dist/tq_laplacian-*.zip)")
    ap.add_argument("--out", default=os.path.join(ROOT, "out"))
    ap.add_argument("--quick", action="store_true", help="small models only, fewer repeats")
    ap.add_argument("--strength", type=float, default=-10.0)
    ap.add_argument("--frames", action="store_true",
                    help="only the drag-frame tables (preview options; symmetry x mask x mesh write / overlay)")
    ap.add_argument("--picture", action="store_true", help="only the masked / unmasked dab picture (docs/images)")
    benchrecord.add_argument(ap)
    args = ap.parse_args(argv)
    zip_path = blender_env.extension_zip(ROOT, args.zip)
    os.makedirs(args.out, exist_ok=True)
    user_dir = os.path.join(args.out, "blender-user-bench")
    shutil.rmtree(user_dir, ignore_errors=True)  # a fresh user folder: the zip's own wheel, not an older one
    env = blender_env.start_blender(os.path.abspath(zip_path), user_dir)
    bpy, tqlbo = env.bpy, env.tqlbo
    import importlib

    import numpy as np

    brush_mod = importlib.import_module(f"{blender_env.ADDON_MODULE}.tools.brush")
    mesh_io = importlib.import_module(f"{blender_env.ADDON_MODULE}.core.mesh_io")

    models = [("spot_quadrangulated.obj", 1), ("spot_quadrangulated.obj", 2)]
    if not args.quick:
        models += [("spot_quadrangulated.obj", 3), ("camel.obj", 3)]
    repeats = 3 if args.quick else 7
    lam = args.strength
    load = os.getloadavg()
    print(f"load average at start: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (2 cores, shared)")
    if args.picture:
        return masked_picture(bpy, brush_mod, mesh_io, args.out)
    if args.frames:
        return frame_tables(bpy, tqlbo, brush_mod, mesh_io, models, repeats, lam, args.out)

    rows = []
    solver_rows = []
    for name, levels in models:
        obj = make_model(bpy, name, levels)
        label = f"{name.split('_')[0].split('.')[0]} CC{levels}"
        bpy.ops.object.mode_set(mode='SCULPT')
        mesh = obj.data
        n = len(mesh.vertices)
        base = mesh_io.read_positions(mesh)
        cv, fo = mesh_io.read_corner_verts(mesh), mesh_io.read_face_offsets(mesh)
        t0 = time.perf_counter()
        brush = tqlbo.EnhanceBrush(base, cv, fo)
        t_build = time.perf_counter() - t0
        centre_vertex = n // 3
        c = base[centre_vertex]
        dist = np.sort(np.linalg.norm(base - c, axis=1))
        session = brush_mod.DabSession(obj, tqlbo, interactive=True)  # as the modal: a stroke grid
        t_stroke = session.timings["stroke"]
        print(f"\n{label}: {n} vertices, {len(fo) - 1} faces; brush build {t_build * 1e3:.0f} ms, "
              f"stroke grid {t_stroke * 1e3:.0f} ms")
        for k in SIZES:
            if k > n // 3:
                continue
            r = 0.5 * (dist[k - 1] + dist[k])  # k vertices strictly inside
            stats = []

            def core():
                brush.dab(base, c, r, strength=lam)
                stats.append(brush.stats)

            t_core = median_time(core, repeats)
            sstats = []
            brush.begin_stroke(base)

            def core_stroke():
                brush.stroke_dab(c, r, strength=lam)
                sstats.append(brush.stats)

            t_core_stroke = median_time(core_stroke, repeats)
            brush.end_stroke()
            free = stats[-1]["free"]
            med = {key: statistics.median(s[key] for s in stats) for key in ("t_find", "t_assemble", "t_solve")}
            drag_parts = []

            def drag():
                session.preview(c, r, lam)
                t = time.perf_counter()
                bpy.context.evaluated_depsgraph_get()  # what Blender does before it redraws
                drag_parts.append(dict(session.timings, eval=time.perf_counter() - t))

            t_drag = median_time(drag, repeats)
            session.restore()
            op_parts = []

            def op():
                s = brush_mod.DabSession(obj, tqlbo)
                s.preview(c, r, lam)
                op_parts.append(dict(s.timings))
                s.restore()

            t_op = median_time(op, max(3, repeats // 2))
            dp = {key: statistics.median(p[key] for p in drag_parts) for key in ("core", "write", "update", "eval")}
            opp = {key: statistics.median(p[key] for p in op_parts) for key in ("read", "topology", "core", "write", "update")}
            row = dict(
                model=label, n=n, k=free, core_ms=t_core * 1e3, find_ms=med["t_find"] * 1e3,
                stroke_core_ms=t_core_stroke * 1e3, stroke_find_ms=statistics.median(s["t_find"] for s in sstats) * 1e3,
                stroke_grid_ms=t_stroke * 1e3,
                assemble_ms=med["t_assemble"] * 1e3, solve_ms=med["t_solve"] * 1e3, solver=stats[-1]["solver"],
                iterations=stats[-1]["iterations"], drag_ms=t_drag * 1e3,
                drag_write_ms=dp["write"] * 1e3, drag_update_ms=(dp["update"] + dp["eval"]) * 1e3,
                op_ms=t_op * 1e3, op_read_ms=opp["read"] * 1e3, op_topology_ms=opp["topology"] * 1e3,
                build_ms=t_build * 1e3,
            )
            rows.append(row)
            print(
                f"  k={free:6d}  core {row['core_ms']:7.2f} ms (find {row['find_ms']:.2f}, asm {row['assemble_ms']:.2f}, "
                f"stroke core {row['stroke_core_ms']:.2f} find {row['stroke_find_ms']:.2f}, "
                f"solve {row['solve_ms']:.2f} {row['solver']} {row['iterations']} it)  drag {row['drag_ms']:7.2f} ms "
                f"(write {row['drag_write_ms']:.2f}, update {row['drag_update_ms']:.2f})  dab op {row['op_ms']:7.2f} ms "
                f"(read {row['op_read_ms']:.2f}, topology {row['op_topology_ms']:.2f})",
                flush=True,
            )
            if levels == 3 and name.startswith("spot"):
                for solver in ("cholesky", "pcg"):
                    for s_lam in (-10.0, -100.0):
                        t = median_time(lambda: brush.dab(base, c, r, strength=s_lam, solver=solver), max(3, repeats // 2))
                        solver_rows.append(dict(k=free, solver=solver, strength=s_lam, ms=t * 1e3, it=brush.stats["iterations"]))
        bpy.ops.object.mode_set(mode='OBJECT')
        brush = session = None  # free this model's brush before the next one is built
        brush_mod.clear_cache()

    md = [
        f"Per-dab latency, strength λ = {lam:g} (solver 'auto'), median of {repeats}; load average at start "
        f"{load[0]:.1f} on 2 shared cores.",
        "",
        "| model | vertices | dab vertices | core ms (scan) | scan / assemble / solve ms | solver (it) "
        "| core ms (stroke grid) | grid query ms | drag event ms | write / update+eval ms | dab op ms "
        "| read / topology check ms | vertices/s (drag) |",
        "|---|---:|---:|---:|---|---|---:|---:|---:|---|---:|---|---:|",
    ]
    for r in rows:
        md.append(
            f"| {r['model']} | {r['n']:,} | {r['k']:,} | {r['core_ms']:.2f} | {r['find_ms']:.2f} / {r['assemble_ms']:.2f} / "
            f"{r['solve_ms']:.2f} | {r['solver']} ({r['iterations']}) | {r['stroke_core_ms']:.2f} | {r['stroke_find_ms']:.2f} "
            f"| {r['drag_ms']:.2f} | {r['drag_write_ms']:.2f} / "
            f"{r['drag_update_ms']:.2f} | {r['op_ms']:.2f} | {r['op_read_ms']:.2f} / {r['op_topology_ms']:.2f} | "
            f"{r['k'] / (r['drag_ms'] / 1e3):,.0f} |"
        )
    md += ["", "Thesis (Fig. 3-11): " + ", ".join(f"{k} vertices in {t} s ({k / t:,.0f} vertices/s)" for k, t in THESIS)]
    if solver_rows:
        md += ["", "Solver comparison on spot CC3 (core only, ms, PCG iterations in brackets):", "",
               "| dab vertices | Cholesky λ=−10 | PCG λ=−10 | Cholesky λ=−100 | PCG λ=−100 |", "|---:|---:|---:|---:|---:|"]
        by_k = {}
        for s in solver_rows:
            by_k.setdefault(s["k"], {})[(s["solver"], s["strength"])] = s
        for k, d in by_k.items():
            cell = lambda key: f"{d[key]['ms']:.2f}" + (f" ({d[key]['it']})" if key[0] == "pcg" else "")  # noqa: E731
            cells = " | ".join(cell((solver, s)) for s in (-10.0, -100.0) for solver in ("cholesky", "pcg"))
            md.append(f"| {k:,} | {cells} |")
    builds = {r["model"]: (r["build_ms"], r["stroke_grid_ms"]) for r in rows}
    md += ["", "Brush set-up (once per topology) and stroke grid (once per stroke, at the press): "
           + ", ".join(f"{m} {b:.0f} ms / {g:.0f} ms" for m, (b, g) in builds.items())]
    text = "\n".join(md)
    print("\n" + text)
    with open(os.path.join(args.out, "bench_brush.md"), "w") as fh:
        fh.write(text + "\n")
    with open(os.path.join(args.out, "bench_brush.json"), "w") as fh:
        json.dump({"rows": rows, "solvers": solver_rows, "load": load, "strength": lam}, fh, indent=1)
    benchrecord.write(args.record, "brush", [benchrecord.table("dab", rows, key=["model", "k"]),
                                             benchrecord.table("solvers", solver_rows, key=["k", "solver", "strength"])],
                      strength=lam, quick=args.quick)
    if not args.quick:  # the docs' plot shows the full set of models, never a quick run's two
        plot(rows, os.path.join(ROOT, "docs", "images", "brush_latency.png"))


# --- drag frames: what a frame costs with each way of showing the preview (issue 12, item 4) ----

FRAME_K = 5000  # vertices in the dab (the thesis's parts average 1,800; 5k is a large dab)


def set_mask(mesh, mask):
    """The sculpt mask ``mask`` (per vertex), or none when ``mask`` is None."""
    attr = mesh.attributes.get(".sculpt_mask")
    if mask is not None:
        attr = attr or mesh.attributes.new(".sculpt_mask", 'FLOAT', 'POINT')
        attr.data.foreach_set("value", mask)
    elif attr is not None:
        mesh.attributes.remove(attr)


def mirror_axis(base, centre, r):
    """The object axis whose mirror plane maps the dab centre back onto the surface (the model's
    symmetry plane), or 0."""
    import numpy as np

    best, axis = np.inf, 0
    for ax in range(3):
        m = centre.copy()
        m[ax] = -m[ax]
        d = float(np.min(np.linalg.norm(base - m, axis=1)))
        if d < best:
            best, axis = d, ax
    return axis


def overlay_draw(gpu, overlay_mod, overlay, offscreen, matrix):
    """Draw the overlay into ``offscreen`` and wait for it (a one-pixel read-back)."""
    import mathutils

    with offscreen.bind():
        fb = gpu.state.active_framebuffer_get()
        fb.clear(color=(0.0, 0.0, 0.0, 0.0), depth=1.0)
        overlay_mod.draw(overlay, mathutils.Matrix.Identity(4), mathutils.Matrix.Identity(4), matrix)
        fb.read_color(0, 0, 1, 1, 4, 0, 'FLOAT')


def frame_tables(bpy, tqlbo, brush_mod, mesh_io, models, repeats, lam, out):
    """Per model, a FRAME_K-vertex dab: (1) what each way of showing a preview costs, (2) the
    drag frame with and without symmetry, masked and unmasked, writing the mesh vs the overlay."""
    import importlib

    import mathutils
    import numpy as np

    overlay_mod = importlib.import_module(f"{blender_env.ADDON_MODULE}.tools.brush_overlay")
    load = os.getloadavg()
    option_rows, frame_rows = [], []
    for name, levels in models:
        obj = make_model(bpy, name, levels)
        gpu = blender_env.init_gpu(bpy, out)
        label = f"{name.split('_')[0].split('.')[0]} CC{levels}"
        mesh = obj.data
        n = len(mesh.vertices)
        base = mesh_io.read_positions(mesh)
        c = base[n // 3].copy()
        dist = np.sort(np.linalg.norm(base - c, axis=1))
        r = 0.5 * (dist[FRAME_K - 1] + dist[FRAME_K])
        lo, hi = base.min(0), base.max(0)
        s = 2.0 / float(np.linalg.norm(hi - lo))
        mid = (lo + hi) / 2
        # An orthographic view of the whole model from +Z, depth inside the clip range.
        view_proj = mathutils.Matrix(((s, 0, 0, -s * mid[0]), (0, s, 0, -s * mid[1]), (0, 0, -s / 2, s / 2 * mid[2]),
                                      (0, 0, 0, 1)))
        offscreen = gpu.types.GPUOffScreen(1280, 720) if gpu is not None else None
        print(f"\n{label}: {n:,} vertices; dab of {FRAME_K} vertices; GPU module: {gpu is not None}", flush=True)

        def evaluate():
            bpy.context.evaluated_depsgraph_get()

        # (1) Preview options, Object and Sculpt Mode, no mask, no symmetry.
        session = brush_mod.DabSession(obj, tqlbo, interactive=True)
        idx, newp = session.brush.stroke_dab(c, r, strength=lam)
        moved = base.astype(np.float32)
        moved[idx] = newp.astype(np.float32)
        flats = [base.astype(np.float32).reshape(-1), moved.reshape(-1)]
        session.close()
        t = {}
        for mode in ('OBJECT', 'SCULPT'):
            bpy.ops.object.mode_set(mode=mode)
            mesh = obj.data
            attr = mesh.attributes["position"]
            flip = [0]

            def full_write(update=True):
                flip[0] ^= 1
                attr.data.foreach_set("vector", flats[flip[0]])
                if update:
                    mesh.update()
                evaluate()

            t[f"full {mode}"] = median_time(full_write, repeats)
            if mode == 'SCULPT':
                t["full no update SCULPT"] = median_time(lambda: full_write(False), repeats)
                data = attr.data
                region = [(int(i), tuple(moved[i])) for i in idx]
                region_back = [(int(i), tuple(base[i].astype(np.float32))) for i in idx]

                def region_write():
                    flip[0] ^= 1
                    for i, p in (region if flip[0] else region_back):
                        data[i].vector = p
                    mesh.update()
                    evaluate()

                t["region SCULPT"] = median_time(region_write, max(3, repeats // 2))
            attr.data.foreach_set("vector", flats[0])
            mesh.update()
        # Shape-key path: the basis key written, the mesh updated (as ShapeKeyWriter does).
        bpy.ops.object.mode_set(mode='OBJECT')
        obj.shape_key_add(name="Basis")
        bpy.ops.object.mode_set(mode='SCULPT')
        mesh = obj.data
        key = mesh.shape_keys.reference_key

        def key_write():
            flip[0] ^= 1
            key.data.foreach_set("co", flats[flip[0]])
            mesh.attributes["position"].data.foreach_set("vector", flats[flip[0]])
            mesh.update()
            evaluate()

        t["shape key SCULPT"] = median_time(key_write, repeats)
        bpy.ops.object.mode_set(mode='OBJECT')
        obj.shape_key_clear()
        mesh = obj.data
        mesh.attributes["position"].data.foreach_set("vector", flats[0])
        mesh.update()
        bpy.ops.object.mode_set(mode='SCULPT')
        mesh = obj.data
        # Overlay: its geometry (numpy), the batch (GPU upload), a draw (software GL here).
        session = brush_mod.DabSession(obj, tqlbo, interactive=True, overlay=True)
        t_setup = session.timings["overlay_setup"]
        ov = session.overlay
        t["overlay geometry"] = median_time(lambda: ov.update(idx, newp.astype(np.float32)), repeats)
        if gpu is not None:
            def build():
                ov._batch = None
                ov.batch()

            t["overlay batch"] = median_time(build, repeats)
            t["overlay draw"] = median_time(lambda: overlay_draw(gpu, overlay_mod, ov, offscreen, view_proj), repeats)
        session.close()
        t["core"] = median_time(lambda: session.brush.dab(base, c, r, strength=lam), repeats)
        option_rows.append(dict(model=label, n=n, k=len(idx), overlay_setup_ms=t_setup * 1e3,
                                **{k: v * 1e3 for k, v in t.items()}))
        print("  " + ", ".join(f"{k} {v * 1e3:.2f} ms" for k, v in t.items()), flush=True)

        # (2) Drag frames: symmetry x mask x (mesh write | overlay).
        axis = mirror_axis(base, c, r)
        rng = np.random.default_rng(1)
        # A mask as a sculptor paints one: full on a band through the dab, partial around it.
        band = np.abs(base[:, (axis + 1) % 3] - c[(axis + 1) % 3]) / r
        mask = np.clip(1.5 - 3.0 * band, 0.0, 1.0).astype(np.float32)
        mask[rng.random(n) < 0.02] = 0.5
        for sym in (False, True):
            for masked in (False, True):
                mesh = obj.data
                for ax, a in enumerate("xyz"):
                    setattr(mesh, f"use_mirror_{a}", sym and ax == axis)
                set_mask(mesh, mask if masked else None)
                for preview in ("mesh", "overlay"):
                    session = brush_mod.DabSession(obj, tqlbo, interactive=True, overlay=preview == "overlay")
                    parts = []
                    jitter = [0]

                    def frame():
                        jitter[0] += 1
                        cc = c + (1e-4 * r * (jitter[0] % 2))  # a new cursor position every frame
                        t0 = time.perf_counter()
                        moved_count = session.preview(cc, r, lam)
                        t1 = time.perf_counter()
                        if preview == "overlay" and gpu is not None:
                            session.overlay.batch()
                            overlay_draw(gpu, overlay_mod, session.overlay, offscreen, view_proj)
                        t2 = time.perf_counter()
                        evaluate()
                        t3 = time.perf_counter()
                        parts.append(dict(session.timings, gpu=t2 - t1, eval=t3 - t2, preview=t1 - t0,
                                          moved=moved_count, free=session.brush.stats["free"]))

                    t_frame = median_time(frame, repeats)
                    session.restore()
                    session.close()
                    med = {k: statistics.median(p[k] for p in parts) for k in ("core", "write", "update", "gpu", "eval")}
                    best = min(p["preview"] + p["gpu"] + p["eval"] for p in parts)
                    row = dict(model=label, n=n, symmetry=sym, masked=masked, preview=preview, frame_ms=t_frame * 1e3,
                               best_ms=best * 1e3,
                               free=parts[-1]["free"], moved=parts[-1]["moved"], **{f"{k}_ms": v * 1e3 for k, v in med.items()})
                    frame_rows.append(row)
                    print(f"  sym {sym!s:5} mask {masked!s:5} {preview:7}: frame {row['frame_ms']:7.2f} ms (core {row['core_ms']:.2f}, "
                          f"write/geometry {row['write_ms']:.2f}, update {row['update_ms']:.2f}, gpu {row['gpu_ms']:.2f}, "
                          f"eval {row['eval_ms']:.2f}; free {row['free']}, moved {row['moved']})", flush=True)
        if offscreen is not None:
            offscreen.free()
        bpy.ops.object.mode_set(mode='OBJECT')
        session = None
        brush_mod.clear_cache()

    md = [f"Preview options for a {FRAME_K:,}-vertex dab (ms, median of {repeats}; λ = {lam:g}; load average "
          f"{load[0]:.1f} on 2 shared cores). *full*: `foreach_set` of all positions + `mesh.update()` + the "
          "depsgraph evaluation Blender runs before a redraw; *no update*: the same without `mesh.update()`; "
          "*region*: only the dab's vertices written one by one through RNA; *shape key*: the basis key and the "
          "positions written (the shape-key path); *overlay*: its geometry (numpy), the GPU batch, one draw into a "
          "1280×720 offscreen (software OpenGL, llvmpipe, here).", "",
          "| model | vertices | core | full, Object Mode | full, Sculpt Mode | of which PBVH rebuild and sculpt eval | "
          "no update | region (RNA) | shape key | overlay geometry / batch / draw | overlay set-up (press) |",
          "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|"]
    for o in option_rows:
        gpu_cells = (f"{o['overlay geometry']:.2f} / {o.get('overlay batch', float('nan')):.2f} / "
                     f"{o.get('overlay draw', float('nan')):.2f}")
        md.append(f"| {o['model']} | {o['n']:,} | {o['core']:.2f} | {o['full OBJECT']:.2f} | {o['full SCULPT']:.2f} | "
                  f"{o['full SCULPT'] - o['full OBJECT']:.2f} | {o['full no update SCULPT']:.2f} | {o['region SCULPT']:.2f} | "
                  f"{o['shape key SCULPT']:.2f} | {gpu_cells} | {o['overlay_setup_ms']:.0f} |")
    md += ["", f"Drag frame (event → what is drawn) for a {FRAME_K:,}-vertex dab, ms: *mesh* = core + write all positions + "
           "update + Blender's evaluation; *overlay* = core + overlay geometry + batch + draw (software GL) + "
           "Blender's evaluation (nothing to evaluate: the mesh is not touched). Symmetry mirrors across the "
           "model's plane (two regions); the mask is 1 on a band through the dab (fixed vertices) and partial "
           "around it.", "",
           "Each cell: median **frame** [best of the repeats, the least disturbed by the load] (its parts, medians).",
           "",
           "| model | vertices | symmetry | mask | free | mesh: frame [best] (core / write / update+eval) | "
           "overlay: frame [best] (core / geometry / batch+draw) |", "|---|---:|---|---|---:|---|---|"]
    by = {}
    for f in frame_rows:
        by.setdefault((f["model"], f["n"], f["symmetry"], f["masked"]), {})[f["preview"]] = f
    for (model, n, sym, masked), d in by.items():
        m, o = d["mesh"], d["overlay"]
        md.append(f"| {model} | {n:,} | {'X mirror' if sym else 'off'} | {'yes' if masked else 'no'} | {o['free']:,} | "
                  f"**{m['frame_ms']:.1f}** [{m['best_ms']:.1f}] ({m['core_ms']:.1f} / {m['write_ms']:.1f} / "
                  f"{m['update_ms'] + m['eval_ms']:.1f}) | **{o['frame_ms']:.1f}** [{o['best_ms']:.1f}] ({o['core_ms']:.1f} / "
                  f"{o['write_ms']:.1f} / {o['gpu_ms']:.1f}) |")
    text = "\n".join(md)
    print("\n" + text)
    with open(os.path.join(out, "bench_brush_frames.md"), "w") as fh:
        fh.write(text + "\n")
    with open(os.path.join(out, "bench_brush_frames.json"), "w") as fh:
        json.dump({"options": option_rows, "frames": frame_rows, "load": load, "strength": lam, "k": FRAME_K}, fh, indent=1)
    return 0


def masked_picture(bpy, brush_mod, mesh_io, out):
    """docs/images/brush_masked.png: the camel's leg, original with the mask shown, an unmasked dab
    and the same dab with the mask (Workbench, headless)."""
    import numpy as np

    demo = importlib_demo()
    render = demo.render
    obj = make_model(bpy, "camel.obj", 1)
    bpy.ops.object.shade_smooth()
    mesh = obj.data
    m = np.array(obj.matrix_world, dtype=np.float64)
    base = mesh_io.read_positions32(mesh)
    world = base.astype(np.float64) @ m[:3, :3].T + m[:3, 3]
    target = np.array([0.04, -0.03, -0.16])  # the upper front leg (as the demo's brush section)
    centre = world[np.argmin(np.linalg.norm(world - target, axis=1))]
    radius, strength = 0.085, -150.0
    # The mask: the front half of the leg (toward -Y, the head), feathered over 0.02.
    mask = np.clip((centre[1] - world[:, 1]) / 0.02 + 0.5, 0.0, 1.0).astype(np.float32)
    mask *= np.clip((1.8 * radius - np.linalg.norm(world - centre, axis=1)) / (0.6 * radius), 0.0, 1.0).astype(np.float32)
    mesh.color_attributes.new("mask shown", 'FLOAT_COLOR', 'POINT')
    tan = np.array([0.8, 0.72, 0.55, 1.0], dtype=np.float32)
    dark = np.array([0.25, 0.25, 0.3, 1.0], dtype=np.float32)
    bpy.ops.object.mode_set(mode='SCULPT')
    results = {}
    for label, use_mask in (("unmasked", False), ("masked", True)):
        set_mask(mesh, mask if use_mask else None)
        status = bpy.ops.sculpt.tq_enhance_dab(location=centre, radius=radius, strength=strength)
        assert status == {'FINISHED'}, status
        results[label] = mesh_io.read_positions32(mesh)
        mesh_io.write_positions32(mesh, base)
    bpy.ops.object.mode_set(mode='OBJECT')
    mesh = obj.data
    scene = bpy.context.scene
    render.workbench(scene, (420, 560), transparent=False, light='STUDIO', color_type='VERTEX', cavity=True)
    render.ortho_camera(bpy, scene, (1.0, centre[1], centre[2] - 0.03), (np.pi / 2, 0.0, np.pi / 2), 0.34,
                        name="BrushCam")
    frames = []
    for label, p, shown in (("original", base, mask), ("unmasked", results["unmasked"], np.zeros_like(mask)),
                            ("masked", results["masked"], mask)):
        col = tan[None, :] * (1 - shown[:, None]) + dark[None, :] * shown[:, None]
        mesh.color_attributes["mask shown"].data.foreach_set("color", col.astype(np.float32).reshape(-1))
        mesh.color_attributes.active_color = mesh.color_attributes["mask shown"]
        mesh_io.write_positions32(mesh, p)
        frames.append(render.still(bpy, scene, os.path.join(out, f"brush_mask_{label}.png")))
    path = os.path.join(ROOT, "docs", "images", "brush_masked.png")
    render.side_by_side(bpy, frames, path, gap=6)
    moved = {k: int(np.count_nonzero(np.any(v != base, axis=1))) for k, v in results.items()}
    masked_moved = int(np.count_nonzero(np.any(results["masked"][mask == 1.0] != base[mask == 1.0], axis=1)))
    print(f"wrote {path}: vertices moved {moved}; masked (mask 1) vertices moved: {masked_moved}")
    return 0


def importlib_demo():
    """scripts/demo_job (its render helpers)."""
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    import demo_job.render  # noqa: F401

    return sys.modules["demo_job"]


def plot(rows, path):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot (pip install matplotlib)")
        return
    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=110)
    models = list(dict.fromkeys(r["model"] for r in rows))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, m in enumerate(models):
        rs = [r for r in rows if r["model"] == m]
        ks = [r["k"] for r in rs]
        label = f"{m} ({rs[0]['n'] / 1e3:.0f}k)"
        ax.plot(ks, [r["stroke_core_ms"] for r in rs], "-o", color=colors[i], ms=3, label=f"{label} core")
        ax.plot(ks, [r["drag_ms"] for r in rs], "--s", color=colors[i], ms=3, label=f"{label} drag event")
    ax.plot([k for k, _ in THESIS], [t * 1e3 for _, t in THESIS], "k^", label="thesis (Fig. 3-11)")
    ax.axhline(16.7, color="grey", lw=0.8, ls=":")
    ax.text(520, 18, "60 fps", color="grey", fontsize=8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("vertices inside the dab")
    ax.set_ylabel("latency per dab (ms)")
    ax.set_title("Enhance brush: latency per dab")
    ax.legend(fontsize=6.5, ncol=2)
    ax.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fig.savefig(path)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
