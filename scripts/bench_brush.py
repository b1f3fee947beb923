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
"""

import argparse
import glob
import json
import os
import shutil
import statistics
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "blender_tests"))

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
    args = ap.parse_args(argv)
    zip_path = args.zip or max(glob.glob(os.path.join(ROOT, "dist", "tq_laplacian-*.zip")), key=os.path.getmtime)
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
    plot(rows, os.path.join(ROOT, "docs", "images", "brush_latency.png"))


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
