#!/usr/bin/env python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: our ``object.tq_smooth`` against Blender's own Laplacian Smooth modifier, in one process.

    .venv/bin/python scripts/bench_smooth.py [--zip dist/tq_laplacian-<v>.zip] [--levels 0 1 2 3]
                                             [--skip-blender-above N] [--out out]

Mesh: ``sword_quad_dominant`` from ../shared/models (22k vertices, 348 triangles + quads) and the
same after 1, 2, 3 levels of Blender's own Catmull-Clark (a SUBSURF modifier applied): ~90k,
~358k, ~1.4M vertices. Same parameters for both: λ = 1, Border = 0, one iteration, normalized,
volume preservation on, all axes (ours: the TQLBO operator, the default).

* ours: wall time of the whole operator call ``bpy.ops.object.tq_smooth(...)`` — reading the
  mesh into numpy, the Rust call, writing back, the report — on a fresh topology, and once more
  on the kept topology (what a redo-panel tweak costs); then the same steps timed one by
  one (read, topology setup = ``tqlbo.Smoother``, smoothing = assembly + solve + volume,
  write-back) to show where the time goes, the smoothing call split by the core's own clock
  (``Smoother._phase_seconds``: ``core_start`` — copy, centroid, volume; ``core_assembly`` —
  operator and mass; ``core_systems`` — row scales, blocks, right-hand sides; ``core_solve`` —
  CG or Cholesky; ``core_step`` — moving the vertices, volume preservation); plus
  ``tqlbo.laplacian`` alone (pattern and assembly, a yardstick).
* Blender: wall time of evaluating the object with a LAPLACIANSMOOTH modifier through the
  depsgraph (its own copy in and out included), on the same positions.
* scale: every corner triangle of the sword is smaller than 1e-5 (it is ~1 unit long), so
  Blender's modifier would lock every vertex (its absolute 1e-5 threshold) and return at once
  without smoothing. Each mesh is therefore scaled up (by a power of ten) until its smallest
  corner triangle and edge are at least 100× that threshold; ours is scale-invariant, so this
  changes nothing for it. The table gives the scale and the largest difference of the two
  results (the sword's 348 triangles among quads make them differ slightly, see docs/smooth.md).
* memory: the peak resident set size during the run minus the resident size before it
  (``VmHWM`` after resetting it through ``/proc/self/clear_refs``, so the peak is exact and no
  sampling thread is needed — Blender's evaluation holds the GIL). The probe first returns
  freed heap to the OS (``malloc_trim``), so the measured run also pays for faulting in fresh
  pages (~15 ms at 90k vertices): ours is timed in separate runs without the probe, and its
  memory in one extra run. Blender's single run carries the probe (< 1% of its time).

Blender's solver grows like n^1.4 (0.7 s at 22k, 6 s at 90k, 34 s at 358k on this elongated
model); ``--skip-blender-above N`` skips it above N vertices for quick runs.
Writes ``<out>/bench_smooth.md`` and ``<out>/bench_smooth.json``.
"""

import argparse
import json
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "blender_tests"))

import benchrecord  # noqa: E402
import blender_env  # noqa: E402

MODEL = "sword_quad_dominant.obj"
PARAMS = dict(lambda_factor=1.0, lambda_border=0.0, iterations=1, use_normalized=True, use_volume_preserve=True,
              use_x=True, use_y=True, use_z=True)


def rss_kb(field="VmRSS"):
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return 0


def _malloc_trim():
    """Give freed heap back to the OS, so memory freed by an earlier run is not silently reused
    (which would hide part of the next run's peak)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


class PeakMemory:
    """Peak RSS above the starting RSS during a ``with`` block, in MB."""

    def __enter__(self):
        import gc

        gc.collect()
        _malloc_trim()
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")  # resets VmHWM to the current RSS
        self.base = rss_kb()
        return self

    def __exit__(self, *exc):
        self.peak_mb = (rss_kb("VmHWM") - self.base) / 1024.0
        return False


def timed(f):
    t0 = time.perf_counter()
    out = f()
    return time.perf_counter() - t0, out


def subdivided(bpy, obj, levels):
    if levels == 0:
        return obj
    mod = obj.modifiers.new("cc", 'SUBSURF')
    mod.subdivision_type = 'CATMULL_CLARK'
    mod.levels = levels
    with bpy.context.temp_override(object=obj, active_object=obj):
        bpy.ops.object.modifier_apply(modifier=mod.name)
    return obj


def blender_scale(mesh):
    """The power of ten that puts the mesh's smallest corner triangle and edge at ≥ 1e-3."""
    p = blender_env.read_positions(mesh)
    cv, fo = blender_env.read_topology(mesh)
    nxt = np.arange(len(cv)) + 1
    nxt[fo[1:] - 1] = fo[:-1]
    prv = np.empty_like(nxt)
    prv[nxt] = np.arange(len(nxt))
    a, b, c = p[cv], p[cv[nxt]], p[cv[prv]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).min()
    edge = np.linalg.norm(b - a, axis=1).min()
    need = max(np.sqrt(1e-3 / max(area, 1e-300)), 1e-3 / max(edge, 1e-300), 1.0)
    return float(10.0 ** np.ceil(np.log10(need)))


def read32(mesh):
    return blender_env.read_positions(mesh, np.float32)


write32 = blender_env.write_positions


def ours_operator(bpy, obj, measure_memory=False):
    """Wall time of one operator call (or, with ``measure_memory``, its peak memory: the probe
    returns freed heap to the OS first, so that run also pays for faulting in fresh pages and
    is not used for the time)."""
    if not measure_memory:
        t, result = timed(lambda: bpy.ops.object.tq_smooth(**PARAMS))
        assert result == {'FINISHED'}, result
        return t, None
    with PeakMemory() as mem:
        _, result = timed(lambda: bpy.ops.object.tq_smooth(**PARAMS))
    assert result == {'FINISHED'}, result
    return None, mem.peak_mb


def ours_phases(bpy, tqlbo, smoothing, mesh_io, obj):
    """The operator's steps one by one (same code paths), best of 2."""
    best = None
    for _ in range(2):
        original = read32(obj.data).copy()
        row = {}
        row["read"], target = timed(lambda: smoothing.read_target(obj))
        row["setup"], smoother = timed(lambda: tqlbo.Smoother(target.positions, target.corner_verts,
                                                              target.face_offsets, laplacian="tqlbo"))
        kw = {k: v for k, v in PARAMS.items()}
        row["smooth"], (x, report) = timed(lambda: smoother.smooth(target.positions, return_report=True, **kw))
        # Inside the smoothing call (the core's own clock, see Smoother._phase_seconds).
        for k, sec in smoother._phase_seconds().items():
            row[f"core_{k}"] = sec
        row["write"], _ = timed(lambda: smoothing.write_target(target, x))
        row["report"], _ = timed(lambda: smoothing.warnings_for(target, report))
        row["assembly"], _ = timed(lambda: tqlbo.laplacian(target.positions, target.corner_verts, target.face_offsets,
                                                           kind="tqlbo"))
        row["solver"] = report["solver"]
        row["cg_iterations"] = report["cg_iterations"]
        write32(obj.data, original)
        total = sum(row[k] for k in ("read", "setup", "smooth", "write", "report"))
        if best is None or total < best[0]:
            best = (total, row)
    return best[1]


def blender_modifier(bpy, obj):
    mod = obj.modifiers.new("Blender Laplacian Smooth", 'LAPLACIANSMOOTH')
    for name, value in PARAMS.items():
        setattr(mod, name, value)
    try:
        with PeakMemory() as mem:
            def run():
                dg = bpy.context.evaluated_depsgraph_get()
                return read32(obj.evaluated_get(dg).data).copy()

            t, out = timed(run)
    finally:
        obj.modifiers.remove(mod)
    return t, mem.peak_mb, out


def markdown(rows):
    head = ["mesh", "vertices", "faces", "scale", "ours (operator) s", "ours again s", "Blender s", "speed-up",
            "ours peak MB",
            "Blender peak MB", "max difference / diagonal"]
    out = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
    for r in rows:
        b = r.get("blender_s")
        out.append("| " + " | ".join([
            r["mesh"], f"{r['vertices']:,}", f"{r['faces']:,}", f"{r['scale']:g}", f"{r['ours_s']:.3f}",
            f"{r['ours_again_s']:.3f}",
            f"{b:.2f}" if b is not None else "—",
            f"{b / r['ours_s']:.0f}×" if b is not None else "—",
            f"{r['ours_mb']:.0f}", f"{r['blender_mb']:.0f}" if b is not None else "—",
            f"{r['diff']:.1e}" if b is not None else "—",
        ]) + " |")
    out.append("")
    head2 = ["mesh", "vertices", "read", "topology setup", "smooth (assembly + solve + volume)", "write-back",
             "report checks", "sum", "assembly alone", "solver"]
    out.append("| " + " | ".join(head2) + " |")
    out.append("|" + "|".join(["---"] + ["---:"] * (len(head2) - 2) + ["---"]) + "|")
    for r in rows:
        p = r["phases"]
        total = sum(p[k] for k in ("read", "setup", "smooth", "write", "report"))
        solver = p["solver"] + (f" ({p['cg_iterations']} it.)" if p["solver"] == "cg" else "")
        out.append("| " + " | ".join([
            r["mesh"], f"{r['vertices']:,}"] + [f"{p[k]:.3f}" for k in ("read", "setup", "smooth", "write", "report")]
            + [f"{total:.3f}", f"{p['assembly']:.3f}", solver]) + " |")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--zip", help="extension zip (default: the one in dist/)")
    ap.add_argument("--levels", type=int, nargs="+", default=[0, 1, 2, 3], help="Catmull-Clark levels to run")
    ap.add_argument("--skip-blender-above", type=int, default=500_000,
                    help="run Blender's modifier only up to this many vertices (default 500000)")
    ap.add_argument("--repeat", type=int, default=3, help="runs of ours per mesh, best taken (default 3)")
    ap.add_argument("--out", default=os.path.join(ROOT, "out"))
    benchrecord.add_argument(ap)
    args = ap.parse_args(argv)

    with blender_env.bench_blender(ROOT, args.zip, args.out) as env:
        bpy, tqlbo = env.bpy, env.tqlbo
        import importlib

        smoothing = importlib.import_module(f"{blender_env.ADDON_MODULE}.core.smoothing")
        mesh_io = importlib.import_module(f"{blender_env.ADDON_MODULE}.core.mesh_io")
        models = os.path.join(ROOT, "..", "shared", "models")
        print(f"# Laplacian smoothing: object.tq_smooth (tqlbo {tqlbo.__version__}) vs Blender "
              f"{bpy.app.version_string} LAPLACIANSMOOTH, {os.cpu_count()} cores")
        print(f"# parameters: {PARAMS}")
        load = "load average %.1f %.1f %.1f" % os.getloadavg()
        print(f"# ours: best of {args.repeat}; Blender: one run; {load} at the start")
        rows = []
        for level in args.levels:
            bpy.ops.wm.read_homefile(use_empty=True)
            obj = blender_env.import_obj(os.path.join(models, MODEL))
            subdivided(bpy, obj, level)
            mesh = obj.data
            scale = blender_scale(mesh)
            write32(mesh, read32(mesh) * np.float32(scale))
            n, f = len(mesh.vertices), len(mesh.polygons)
            name = "sword" + (f" + CC×{level}" if level else "")
            print(f"\n## {name}: {n:,} vertices, {f:,} faces, scaled ×{scale:g}", flush=True)
            original = read32(mesh).copy()
            diag = float(np.linalg.norm(original.max(0) - original.min(0)))
            firsts, agains, mb_ours = [], [], None
            smoothing.forget_kept()
            _, mb_ours = ours_operator(bpy, obj, measure_memory=True)  # peak memory of a first call
            write32(mesh, original)
            for _ in range(args.repeat):  # best of: the machine is shared
                smoothing.forget_kept()
                t, _ = ours_operator(bpy, obj)
                firsts.append(t)
                ours = read32(mesh).copy()
                write32(mesh, original)
                t, _ = ours_operator(bpy, obj)  # a redo-panel tweak: the topology is kept
                agains.append(t)
                # Same result (the core is bit-reproducible since issue 23; the float32 round trip is checked to round-off).
                assert np.abs(read32(mesh) - ours).max() <= 1e-6 * diag
                write32(mesh, original)
            smoothing.forget_kept()
            t_ours, t_again = min(firsts), min(agains)
            print(f"ours: {t_ours:.3f} s, peak +{mb_ours:.0f} MB; again on the kept topology {t_again:.3f} s", flush=True)
            write32(mesh, original)
            phases = ours_phases(bpy, tqlbo, smoothing, mesh_io, obj)
            print("ours by phase: " + ", ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}"
                                                for k, v in phases.items()), flush=True)
            row = dict(mesh=name, vertices=n, faces=f, scale=scale, ours_s=t_ours, ours_again_s=t_again, ours_mb=mb_ours,
                       phases=phases)
            if n <= args.skip_blender_above:
                write32(mesh, original)
                t_b, mb_b, theirs = blender_modifier(bpy, obj)
                moved = float(np.mean(np.any(theirs != original, axis=1)))
                row.update(blender_s=t_b, blender_mb=mb_b, diff=float(np.abs(theirs - ours).max() / diag),
                           blender_moved=moved)
                print(f"Blender: {t_b:.2f} s, peak +{mb_b:.0f} MB, speed-up {t_b / t_ours:.0f}×, "
                      f"max difference {row['diff']:.1e} of the diagonal, {100 * moved:.1f}% of its vertices moved",
                      flush=True)
            rows.append(row)
        table = markdown(rows)
        print("\n" + table)
        print("load average %.1f %.1f %.1f at the end" % os.getloadavg())
        with open(os.path.join(args.out, "bench_smooth.md"), "w", encoding="utf-8") as fh:
            fh.write(f"# object.tq_smooth vs Blender {bpy.app.version_string} LAPLACIANSMOOTH "
                     f"({os.cpu_count()} cores, {load} at the start)\n\nParameters: {PARAMS}; ours best of "
                     f"{args.repeat}, Blender one run\n\n{table}\n")
        with open(os.path.join(args.out, "bench_smooth.json"), "w", encoding="utf-8") as fh:
            json.dump(rows, fh, indent=1)
        for row in rows:
            if "blender_s" in row:
                row["speedup"] = row["blender_s"] / row["ours_s"]
        benchrecord.write(args.record, "smooth", [benchrecord.table("smooth", rows, key=["mesh"])],
                          params=PARAMS, repeat=args.repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
