#!/usr/bin/env python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: scrubbing an animated λ through a TQ Enhance step vs Blender's own Laplacian Smooth
modifier animated the same way, in one process.

    .venv/bin/python scripts/bench_stack.py [--zip dist/tq_laplacian-<v>.zip] [--frames 48]
                                            [--blender-frames 3] [--out out]

Mesh: ``sword_quad_dominant`` (22k vertices) with a Subdivision Surface modifier (level 1) above
the smoothing step: ~90k evaluated vertices. λ is keyed from 0 (frame 1) to −240 (frame 48),
thesis Fig. 3-1; Border 0, one iteration, volume preservation on. The mesh is scaled ×1000 so
Blender's absolute 1e-5 locking threshold does not freeze it (ours is scale-invariant).

Rows, each the mean per frame over frames visited in a shuffled order:

* The floor: one evaluation of the object with its SUBSURF (the mesh tagged, the depsgraph
  evaluated). A keyed λ alone does not make Blender re-evaluate the object's modifiers on a
  frame change; the helper written after it does (one floor). A frame whose input is captured
  pays one more (the stage); Blender's modifier one.
* TQ step, first pass: every frame once, each a never-seen λ, three ways — a full solve per
  frame (the λ-family switched off: the kept Smoother saves the pattern and the solver analysis,
  the solve is new); the λ-family on demand (``family=True``: exact snapshots on a fixed λ ladder
  made as the frames need them, then a reduced-basis solve); and after the background precompute
  of the keyed frames (its duration is printed under the table). "TQ step alone" is the add-on's
  own time in the frame handler (stage evaluation, reads, topology comparison, digest,
  smoothing, helper write, the final evaluation), from the stack's stats; "its CPU" the same calls' CPU time on Blender's main thread
  (``time.thread_time``: what other processes on a loaded machine barely change; the solver's
  worker threads are not in it).
* TQ step, scrubbing again: the same frames in another order (results kept by input digest),
  as in issue 21 (the input captured by a stage evaluation) and as now (the kept input stands
  for it when nothing under the step is animated, ``core/stack/inputs.py``).
* Blender LAPLACIANSMOOTH below the same SUBSURF, λ keyed the same way (``--blender-frames``
  frames only: it takes seconds per frame at this size).

Writes ``<out>/bench_stack.md``.
"""

import argparse
import importlib
import os
import random
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "blender_tests"))

import benchrecord  # noqa: E402
import blender_env  # noqa: E402

MODEL = "sword_quad_dominant.obj"
FLOOR = "one evaluation of the Subdivision (the floor)"


def _setup(bpy, models, scale=1000.0):
    bpy.ops.wm.read_homefile(use_empty=True)
    obj = blender_env.import_obj(os.path.join(models, MODEL))
    obj.data.transform(__import__("mathutils").Matrix.Scale(scale, 4))
    obj.data.update()
    sub = obj.modifiers.new("Sub", 'SUBSURF')
    sub.levels = sub.render_levels = 1
    return obj


def _key(owner, path, frames):
    setattr(owner, path, 0.0)
    owner.keyframe_insert(path, frame=1)
    setattr(owner, path, -240.0)
    owner.keyframe_insert(path, frame=frames)


def _scrub(bpy, order):
    scene = bpy.context.scene
    t0 = time.perf_counter()
    for f in order:
        scene.frame_set(f)
    return (time.perf_counter() - t0) / len(order)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--zip", help="extension zip (default: the one in dist/)")
    ap.add_argument("--frames", type=int, default=48)
    ap.add_argument("--blender-frames", type=int, default=3)
    ap.add_argument("--out", default=os.path.join(ROOT, "out"))
    benchrecord.add_argument(ap)
    args = ap.parse_args(argv)
    with blender_env.bench_blender(ROOT, args.zip, args.out) as env:
        bpy = env.bpy
        stack = importlib.import_module(f"{blender_env.ADDON_MODULE}.core.stack")
        models = os.path.join(ROOT, "..", "shared", "models")
        rng = random.Random(7)
        frames = list(range(1, args.frames + 1))
        first, again = frames[:], frames[:]
        rng.shuffle(first)
        rng.shuffle(again)
        lines = [f"# TQ stack scrubbing: Blender {bpy.app.version_string}, {os.cpu_count()} cores, "
                 "load average %.1f %.1f %.1f at the start" % os.getloadavg()]

        obj = _setup(bpy, models)
        dg = bpy.context.evaluated_depsgraph_get()
        n = len(obj.evaluated_get(dg).data.vertices)
        # The floor: one evaluation of the Subdivision (mesh tagged, depsgraph evaluated). A
        # frame of the TQ step pays about three: the probe, the object, the object again after
        # the helper was written.
        # (Reading the vertices forces the subdivision: as the last modifier Blender defers it
        # to GPU subdivision and the evaluated mesh is computed on first access.)
        t0 = time.perf_counter()
        for _ in first:
            obj.data.update()
            dg = bpy.context.evaluated_depsgraph_get()
            assert len(obj.evaluated_get(dg).data.vertices) == n
        base = (time.perf_counter() - t0) / len(first)
        rows = [(FLOOR, len(first), base, None, None)]

        bpy.context.view_layer.objects.active = obj
        scene = bpy.context.scene
        scene.frame_start, scene.frame_end = 1, args.frames
        bpy.ops.object.tq_stack_add(kind='ENHANCE')
        mod = obj.tq_smooth_stack.modifiers[0]
        mod.use_volume_preserve = True
        _key(mod, "lambda_factor", args.frames)
        compute, switches = importlib.import_module(f"{stack.__name__}.compute"), stack.state.switches
        evaluate, cpu = compute.evaluate, [0.0]

        def timed(*args, **kwargs):
            c0 = time.thread_time()
            try:
                return evaluate(*args, **kwargs)
            finally:
                cpu[0] += time.thread_time() - c0

        def fresh():
            """Forget every result and Smoother (its λ-family too): the next frames are never-seen."""
            stack.stop_prefetch(wait=True)
            stack.prefetch._prefetched.clear()
            stack.results.clear()
            stack.state.memo.clear()
            stack.cache.smoothers.clear()

        def scrub(label, order):
            spent = []
            cpu[0] = 0.0
            t0 = time.perf_counter()
            for f in order:
                scene.frame_set(f)
                spent.append(stack.state.stats["last_seconds"])
            rows.append((label, len(order), (time.perf_counter() - t0) / len(order), sum(spent) / len(spent),
                         cpu[0] / len(order)))

        compute.evaluate = timed  # on_frame calls it through the module
        try:
            # 1. Every frame a full solve (the kept Smoother: pattern and solver analysis only).
            switches.update(family=False, prefetch=False)
            fresh()
            scene.frame_set(0)
            scrub("TQ step, first pass, a full solve per frame", first)
            # 2. The λ-family computed on demand (snapshots as the frames need them).
            switches["family"] = True
            fresh()
            scene.frame_set(0)
            scrub("TQ step, first pass, λ-family on demand", first)
            # 3. The λ-family with the background precompute, started by the first evaluation.
            switches["prefetch"] = True
            fresh()
            t0 = time.perf_counter()
            scene.frame_set(0)
            stack.wait_prefetch()
            precompute = time.perf_counter() - t0
            scrub("TQ step, first pass, after the background precompute", first)
            # Frames seen before, as in issue 21 (the input captured by a stage evaluation), then
            # as now (the kept input stands for it: core/stack/inputs.py).
            switches["reuse_input"] = False
            scrub("TQ step, scrubbing again, input captured (as in issue 21)", again)
            switches["reuse_input"] = True
            scrub("TQ step, scrubbing again", again)
        finally:
            compute.evaluate = evaluate
            switches.update(family=True, prefetch=True, reuse_input=True)

        obj = _setup(bpy, models)
        lap = obj.modifiers.new("Laplacian", 'LAPLACIANSMOOTH')
        lap.lambda_border = 0.0
        lap.iterations = 1
        lap.use_volume_preserve = True
        _key(lap, "lambda_factor", args.frames)
        order = first[: args.blender_frames]
        rows.append(("Blender LAPLACIANSMOOTH", len(order), _scrub(bpy, order), None, None))

        lines.append(f"# {MODEL} ×1000 + SUBSURF level 1: {n:,} evaluated vertices; λ keyed 0 → −240 over "
                     f"{args.frames} frames, frames in shuffled order")
        lines.append("")
        lines.append("| row | frames | per frame (ms) | above the floor (ms) | TQ step alone (ms) | its CPU (ms) |")
        lines.append("|---|---:|---:|---:|---:|---:|")
        for label, count, per, alone, alone_cpu in rows:
            extra = "—" if label == FLOOR else f"{1000 * (per - base):.1f}"
            lines.append(f"| {label} | {count} | {1000 * per:.1f} | {extra} | "
                         f"{'—' if alone is None else f'{1000 * alone:.1f}'} | "
                         f"{'—' if alone_cpu is None else f'{1000 * alone_cpu:.1f}'} |")
        lines.append("")
        lines.append(f"The background precompute of the {args.frames} keyed frames took {precompute:.2f} s "
                     "(started by the first evaluation; the viewport stays usable meanwhile).")
        text = "\n".join(lines)
        print(text)
        with open(os.path.join(args.out, "bench_stack.md"), "w") as fh:
            fh.write(text + "\n")
        table = [{"row": label, "frames": count, "per_frame_ms": 1000 * per,
                  "above_floor_ms": None if label == FLOOR else 1000 * (per - base),
                  "step_alone_ms": None if alone is None else 1000 * alone,
                  "step_cpu_ms": None if alone_cpu is None else 1000 * alone_cpu}
                 for label, count, per, alone, alone_cpu in rows]
        benchrecord.write(args.record, "stack", [
            benchrecord.table("frames", table, key=["row"]),
            benchrecord.table("precompute", [{"vertices": n, "precompute_s": precompute}], key=["vertices"]),
        ], vertices=n, frames=args.frames)
        blender_env.shutdown(bpy)


if __name__ == "__main__":
    main()
