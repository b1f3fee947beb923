#!/usr/bin/env python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: an animated λ through the λ-family (``Smoother.smooth(..., family=True)``) against
the ordinary solve (``family=False``), in one process.

    .venv/bin/python scripts/bench_family.py [--levels 1] [--frames 48] [--out out]

Mesh: ``sword_quad_dominant`` from ../shared/models (22k vertices) after ``--levels`` of
Blender's own Catmull-Clark (a SUBSURF modifier applied in bpy; 1 level: ~90k vertices, the
thesis's Fig. 3-1 setting). Parameters: λ from −5 to −240 over ``--frames`` frames (the
thesis's 48-shape family), one iteration, Border 0, normalized, volume preservation on, the
TQLBO operator; one ``tqlbo.Smoother`` per column, kept across the frames (as the add-on keeps
it), so ``family=False`` re-uses its symbolic analysis.

Rows: ``family=False`` per frame; ``family=True`` on the first pass (snapshots computed on
demand: the first frames pay for them); ``family=True`` on a second sweep of never-seen λs
(midway between the first pass's frames, so every window already exists); and the largest
difference of the two results over the first pass, as a fraction of the bounding-box
diagonal. Prints the machine's load (``uptime``) beside the table — wall-clock numbers on a
shared machine are noisy. Writes ``<out>/bench_family.md`` with ``--out``.
"""

import argparse
import os
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "blender_tests"))

import benchrecord  # noqa: E402
import blender_env  # noqa: E402

PARAMS = dict(iterations=1, lambda_border=0.0, use_normalized=True, use_volume_preserve=True)


def sword(levels):
    """The sword's positions and topology after ``levels`` of Blender's Catmull-Clark."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    obj = blender_env.import_obj(os.path.join(ROOT, "..", "shared", "models", "sword_quad_dominant.obj"))
    if levels:
        mod = obj.modifiers.new("cc", 'SUBSURF')
        mod.subdivision_type = 'CATMULL_CLARK'
        mod.levels = levels
        with bpy.context.temp_override(object=obj, active_object=obj):
            bpy.ops.object.modifier_apply(modifier=mod.name)
    cv, fo = blender_env.read_topology(obj.data)
    return blender_env.read_positions(obj.data), cv, fo


def sweep(smoother, V, lambdas, **kw):
    times, outs, solvers = [], [], []
    for lam in lambdas:
        t0 = time.perf_counter()
        out, rep = smoother.smooth(V, lambda_factor=float(lam), return_report=True, **PARAMS, **kw)
        times.append(time.perf_counter() - t0)
        outs.append(out)
        solvers.append(rep["solver"])
    return np.array(times) * 1e3, outs, solvers


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", type=int, default=1)
    ap.add_argument("--frames", type=int, default=48)
    ap.add_argument("--out", default=None)
    benchrecord.add_argument(ap)
    args = ap.parse_args(argv)

    import tqlbo

    V, cv, fo = sword(args.levels)
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    lambdas = np.linspace(-5.0, -240.0, args.frames)
    midway = 0.5 * (lambdas[1:] + lambdas[:-1])

    ordinary = tqlbo.Smoother(V, cv, fo)
    t_ord, out_ord, solv_ord = sweep(ordinary, V, lambdas)
    family = tqlbo.Smoother(V, cv, fo)
    t_first, out_fam, solv_fam = sweep(family, V, lambdas, family=True)
    snapshots = family.family_snapshots
    t_new, _, solv_new = sweep(family, V, midway, family=True)
    err = max(np.abs(a - b).max() for a, b in zip(out_fam, out_ord)) / diag

    def row(name, t, solvers):
        kinds = ", ".join(f"{s} {solvers.count(s)}" for s in sorted(set(solvers)))
        return (f"| {name} | {len(t)} | {np.mean(t):.1f} | {np.median(t):.1f} | {np.max(t):.1f} | "
                f"{np.sum(t) / 1e3:.2f} | {kinds} |")

    load = subprocess.run(["uptime"], check=False, capture_output=True, text=True).stdout.strip()
    lines = [
        f"λ-family vs ordinary solve: sword, {args.levels} Catmull-Clark level(s), {len(V)} vertices; "
        f"λ = −5 … −240 over {args.frames} frames, one iteration, Border 0, volume preservation on",
        "",
        f"load: {load}",
        "",
        "| run | frames | mean ms | median ms | max ms | total s | solver |",
        "|---|---|---|---|---|---|---|",
        row("family=False (kept analysis)", t_ord, solv_ord),
        row(f"family=True, first pass ({snapshots} snapshots made)", t_first, solv_fam),
        row("family=True, never-seen λ (midway, windows known)", t_new, solv_new),
        "",
        f"largest difference family=True vs family=False over the first pass: {err:.2e} of the bounding-box diagonal",
    ]
    text = "\n".join(lines)
    print(text)

    def record_row(name, t, solvers):
        return {"run": name, "frames": len(t), "mean_ms": float(np.mean(t)), "median_ms": float(np.median(t)),
                "max_ms": float(np.max(t)), "total_s": float(np.sum(t) / 1e3)}

    benchrecord.write(args.record, "family", [
        benchrecord.table("frames", [record_row("family=False", t_ord, solv_ord),
                                     record_row("family=True first pass", t_first, solv_fam),
                                     record_row("family=True never-seen", t_new, solv_new)], key=["run"]),
        benchrecord.table("accuracy", [{"vertices": len(V), "snapshots": snapshots, "largest_difference": err}],
                          key=["vertices"]),
    ], vertices=len(V), levels=args.levels, frames=args.frames)
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "bench_family.md"), "w") as fh:
            fh.write(text + "\n")


if __name__ == "__main__":
    main()
