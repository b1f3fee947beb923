#!/usr/bin/env python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: ``tqlbo batch smooth`` throughput, 1 vs 2 local workers and a 2-worker Dask
LocalCluster, against a plain Python loop over ``tqlbo.smooth``.

    .venv/bin/python scripts/bench_batch.py [--out out] [--generated 35] [--iterations 2] [--repeat 1]

Meshes (≥ 50, written as OBJ into a scratch folder first): the shared models; the shared
models after one level of Blender's Catmull-Clark (the bpy module's SUBSURF modifier; the
sword is left out at level 1, 90k vertices would dominate); generated cube spheres of several
resolutions with quads, triangles and a random mix of both, jittered.

Every configuration does the same work per file — read the OBJ, ``tqlbo.smooth`` (λ = 0.5,
``--iterations`` steps), write the OBJ atomically:

* ``loop``: a plain ``for`` loop in this process (``tqlbo.batch.io`` to read and write);
* ``batch -w 1``: ``tqlbo batch`` in this process (the same loop plus the job bookkeeping:
  SHA-256 of the input, sidecar, report);
* ``batch -w 2``: two spawned worker processes, one rayon thread each;
* ``dask 2×1``: ``--scheduler`` on a LocalCluster of 2 worker processes × 1 thread on
  127.0.0.1 (cluster start-up not counted).

Throughput: meshes per minute and vertices per second (input vertices / wall time). "CPU" is
the sum of the jobs' own seconds over the wall time: how busy the workers were. "CPU s" is
the user + system time of every process involved (this one, the pool's reaped workers, the
Dask workers): if 2 workers need about the CPU seconds of 1, the work scales and a wall-time
speedup below 2× comes from the machine (other load, ``CPU / wall`` < 2). Writes
``<out>/bench_batch.md`` and ``.json``. The machine's other load makes the numbers noisy: run
it on a quiet machine for the README table.
"""

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import benchrecord
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT.parent / "shared" / "models"
sys.path.insert(0, str(ROOT / "rust" / "tqlbo-py" / "tests"))


def subdivided(path):
    """One Catmull-Clark level by Blender (bpy module), as a tqlbo.batch.io.Mesh."""
    import bpy
    from tqlbo.batch import io as bio

    m = bio.read_mesh(path)
    me = bpy.data.meshes.new("m")
    me.from_pydata(m.positions.tolist(), [], [f.tolist() for f in m.faces()])
    me.update()
    obj = bpy.data.objects.new("o", me)
    bpy.context.scene.collection.objects.link(obj)
    mod = obj.modifiers.new("cc", "SUBSURF")
    mod.levels = 1
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg).to_mesh()
    n, c, f = len(ev.vertices), len(ev.loops), len(ev.polygons)
    pos = np.empty(n * 3, np.float32)
    ev.vertices.foreach_get("co", pos)
    cv = np.empty(c, np.int32)
    ev.loops.foreach_get("vertex_index", cv)
    fo = np.empty(f + 1, np.int32)
    ev.polygons.foreach_get("loop_start", fo[:-1])
    fo[-1] = c
    out = bio.Mesh(pos.reshape(-1, 3).astype(np.float64), cv, fo)
    obj.evaluated_get(dg).to_mesh_clear()
    bpy.data.objects.remove(obj)
    bpy.data.meshes.remove(me)
    return out


def make_inputs(folder, generated):
    from shapes import cube_sphere
    from tqlbo.batch import io as bio

    folder.mkdir(parents=True, exist_ok=True)
    models = sorted(MODELS.glob("*.obj"))
    for p in models:
        shutil.copy(p, folder / p.name)
    try:
        for p in models:
            if "sword" not in p.name:
                bio.write_mesh(folder / f"{p.stem}_cc1.obj", subdivided(p))
    except ImportError:
        print("bpy not available: no Catmull-Clark levels", file=sys.stderr)
    rng = np.random.default_rng(1)
    splits = ("quads", "triangles", "mixed")
    for i in range(generated):
        n = 8 + 4 * (i % 7)
        p, cv, fo = cube_sphere(n, split=splits[i % 3], seed=i)
        p = p * (1 + 0.02 * rng.standard_normal((len(p), 1)))
        bio.write_mesh(folder / f"gen{i:02d}_{splits[i % 3]}_{n}.obj", bio.Mesh(p, cv, fo))
    files = sorted(folder.glob("*.obj"))
    verts = {f.name: bio.read_mesh(f).n_vertices for f in files}
    return files, verts


def cpu_seconds():
    """User + system CPU seconds of this process and of its reaped children."""
    import resource

    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def worker_cpu(client):
    import resource

    def own():
        r = resource.getrusage(resource.RUSAGE_SELF)
        return r.ru_utime + r.ru_stime

    return sum(client.run(own).values())


def run_loop(files, out, params):
    import tqlbo
    from tqlbo.batch import io as bio

    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    for f in files:
        a = time.perf_counter()
        m = bio.read_mesh(f)
        b = time.perf_counter()
        p = tqlbo.smooth(m.positions, m.corner_verts, m.face_offsets, **params)
        c = time.perf_counter()
        bio.write_mesh(out / f"{f.stem}.smooth.obj", bio.Mesh(p, m.corner_verts, m.face_offsets))
        d = time.perf_counter()
        for k, v in (("read", b - a), ("smooth", c - b), ("write", d - c)):
            PHASES[k] = PHASES.get(k, 0.0) + v
    return time.perf_counter() - t0, None


PHASES = {}


def run_batch_cfg(folder, out, params, **kw):
    from tqlbo.batch import run_batch

    t0 = time.perf_counter()
    res = run_batch("smooth", [folder], out, params, force=True, **kw)
    wall = time.perf_counter() - t0
    bad = [r for r in res.records if r["status"] != "ok"]
    assert not bad, bad[:3]
    return wall, sum(r["seconds"] for r in res.records)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "out"))
    ap.add_argument("--generated", type=int, default=35)
    ap.add_argument("--iterations", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=1, help="runs per configuration (the best is kept)")
    benchrecord.add_argument(ap)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(prefix="tqlbo-bench-batch-"))
    try:
        files, verts = make_inputs(scratch / "in", args.generated)
        total_v = sum(verts.values())
        load0 = " ".join(f"{x:.1f}" for x in os.getloadavg())
        params = {"lambda_factor": 0.5, "iterations": args.iterations}
        print(f"{len(files)} meshes, {total_v} vertices ({min(verts.values())} … {max(verts.values())})",
              file=sys.stderr)
        from distributed import Client, LocalCluster

        configs = [
            ("loop (tqlbo.smooth in a for loop)", lambda o: run_loop(files, o, params)),
            ("batch --workers 1", lambda o: run_batch_cfg(scratch / "in", o, params, workers=1)),
            ("batch --workers 2", lambda o: run_batch_cfg(scratch / "in", o, params, workers=2)),
        ]
        results = []
        def timed(fn, o):
            c0 = cpu_seconds()
            wall, busy = fn(o)
            return wall, busy, cpu_seconds() - c0

        for name, fn in configs:
            best = min((timed(fn, scratch / f"out{k}_{len(results)}") for k in range(args.repeat)),
                       key=lambda x: x[0])
            results.append((name, *best))
            print(f"  {name}: {best[0]:.2f} s", file=sys.stderr)
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None) as cluster, Client(cluster) as client:
            client.run(lambda: os.environ.__setitem__("RAYON_NUM_THREADS", "1"))
            name = "dask LocalCluster 2 workers × 1 thread"
            def on_dask(o):
                c0 = worker_cpu(client) + cpu_seconds()
                wall, busy = run_batch_cfg(scratch / "in", o, params, client=client)
                return wall, busy, worker_cpu(client) + cpu_seconds() - c0

            best = min((on_dask(scratch / f"outd{k}") for k in range(args.repeat)), key=lambda x: x[0])
            results.append((name, *best))
            print(f"  {name}: {best[0]:.2f} s", file=sys.stderr)
        base = results[0][1]
        one = results[1][1]
        rows = []
        for name, wall, busy, cpu in results:
            rows.append({"config": name, "meshes": len(files), "vertices": total_v, "wall_s": wall,
                         "meshes_per_min": 60 * len(files) / wall, "vertices_per_s": total_v / wall,
                         "vs_loop": base / wall, "vs_1_worker": one / wall,
                         "busy": None if busy is None else busy / wall, "cpu_s": cpu, "cpu_per_wall": cpu / wall})
        lines = [f"{len(files)} meshes, {total_v} vertices in total; smooth λ = 0.5, {args.iterations} iterations; "
                 f"{os.cpu_count()} cores", "",
                 f"load average before the run: {load0}", "",
                 "| configuration | wall s | meshes/min | vertices/s | × loop | × 1 worker | job s / wall | CPU s | "
                 "CPU / wall |",
                 "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in rows:
            busy = "" if r["busy"] is None else f"{r['busy']:.2f}"
            lines.append(f"| {r['config']} | {r['wall_s']:.2f} | {r['meshes_per_min']:.0f} | "
                         f"{r['vertices_per_s']:.0f} | {r['vs_loop']:.2f} | {r['vs_1_worker']:.2f} | {busy} | "
                         f"{r['cpu_s']:.1f} | {r['cpu_per_wall']:.2f} |")
        total = sum(PHASES.values())
        lines += ["", "Where the loop's time goes: " + ", ".join(f"{k} {v:.2f} s ({100 * v / total:.0f}%)"
                                                           for k, v in PHASES.items())]
        md = "\n".join(lines) + "\n"
        (out / "bench_batch.md").write_text(md)
        (out / "bench_batch.json").write_text(json.dumps({"rows": rows, "loop_phases_s": PHASES,
                                                          "load_average": load0}, indent=1) + "\n")
        benchrecord.write(args.record, "batch", [
            benchrecord.table("throughput", rows, key=["config"]),
            benchrecord.table("loop phases", [{"phase": k, "seconds": v} for k, v in PHASES.items()], key=["phase"]),
        ], meshes=len(files), vertices=total_v, iterations=args.iterations)
        print(md)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":  # the spawned workers and the LocalCluster re-import this module
    main()
