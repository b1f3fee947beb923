#!/usr/bin/env python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: one λ change of a TQ Enhance step under a Subdivision (the λ slider, a value never
seen before) against Blender's own Subdivision re-evaluation of the same mesh, in one process,
with the time broken down.

    .venv/bin/python scripts/bench_stack_lambda.py [--zip dist/tq_laplacian-<v>.zip]
                                                   [--cases torus spot] [--changes 8] [--quick]

Cases (``--quick``: the same cages at lower levels):

* ``torus``: a 27,456-quad torus cage (156 × 176, bumped) under Subdivision level 2: 439,296
  vertices (the issue's 438k case);
* ``spot``: ``spot_quadrangulated`` (2,928 quads) under Subdivision level 4: 749,570 vertices.

Rows, each the median over ``--changes`` rounds (λ −30.37, −30.74, …: never seen before); every
round runs each row once, in turn, so that all rows sample the same moments of a shared
machine's load; "× the floor" is the median of each round's ratio to that round's floor:

* *Blender's Subdivision re-evaluation (the floor)*: a twin of the object without a TQ step (the
  same cage and Subdivision, in the same scene), its mesh tagged and the depsgraph evaluated (the
  evaluated vertices read: Blender defers the last
  Subdivision to the GPU otherwise). A λ change makes Blender re-evaluate the object's stack
  (an ID property of the object changed), so this is paid by any add-on's step.
* *… with the TQ step's node group, nothing computed*: the same with the step present and the
  add-on's handlers held off: the node group's share.
* *one λ change*: *input captured* (the stage evaluation of issue 21 forced, as before), *the
  kept input* (no stage evaluation: what a headless script gets) and *the kept input, computed
  ahead* (solved in the property's callback, before Blender's own re-evaluation shows it: what
  the slider gets in an interactive session; forced on here). Each is the whole
  ``lambda_factor = λ`` + depsgraph evaluation, then its phases from the stack's timers
  (``state.times``): stage evaluation (*capture*), *read* (positions, topology, weights),
  *digest*, *solve* (``Smoother.smooth``: assembly + solve), helper *write*, and the *final*
  evaluation that shows the result. "Blender's own" is what is left: the re-evaluation Blender
  made before the add-on's handler ran (≈ the floor).
* *the solve alone*: ``Smoother.smooth`` on the same input with a new λ, the operator kept
  (what a λ change pays), and with a freshly assembled operator (positions moved by one ulp),
  with the CG iteration counts.

Prints a markdown table per case; ``--record`` hands them to ``scripts/bench``.
"""

import argparse
import importlib
import os
import statistics
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "blender_tests"))

import benchrecord  # noqa: E402
import blender_env  # noqa: E402

PHASES = ("capture", "read", "digest", "solve", "write", "final")


def _torus(bpy, nu, nv, name="cage"):
    """A closed quad torus cage with bumps (nu × nv quads)."""
    u = np.linspace(0, 2 * np.pi, nu, endpoint=False)[:, None]
    v = np.linspace(0, 2 * np.pi, nv, endpoint=False)[None, :]
    r = 0.35 + 0.02 * np.sin(7 * u) * np.cos(5 * v) + 0.01 * np.sin(23 * u + 11 * v)
    x = (1.0 + r * np.cos(v)) * np.cos(u)
    y = (1.0 + r * np.cos(v)) * np.sin(u)
    z = r * np.sin(v) * np.ones_like(u)
    verts = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = i * nv + j, ((i + 1) % nu) * nv + j
    c, d = ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv
    faces = np.stack([a, b, c, d], axis=-1).reshape(-1, 4)
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts.tolist(), [], faces.tolist())
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _setup(bpy, models, case, quick):
    bpy.ops.wm.read_homefile(use_empty=True)
    if case == "torus":
        obj, level = _torus(bpy, 156, 176), (1 if quick else 2)
    else:
        obj, level = blender_env.import_obj(os.path.join(models, "spot_quadrangulated.obj")), (2 if quick else 4)
    sub = obj.modifiers.new("Sub", 'SUBSURF')
    sub.levels = sub.render_levels = level
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    return obj, level


def _evaluated_count(bpy, obj):
    dg = bpy.context.evaluated_depsgraph_get()
    return len(obj.evaluated_get(dg).data.vertices)


def _median_ms(values):
    return 1000.0 * statistics.median(values)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--zip", help="extension zip (default: the one in dist/)")
    ap.add_argument("--cases", nargs="+", default=["torus", "spot"], choices=["torus", "spot"])
    ap.add_argument("--changes", type=int, default=8, help="λ changes per row")
    ap.add_argument("--quick", action="store_true", help="lower Subdivision levels (47k–110k vertices)")
    ap.add_argument("--out", default=os.path.join(ROOT, "out"))
    benchrecord.add_argument(ap)
    args = ap.parse_args(argv)
    models = os.path.join(ROOT, "..", "shared", "models")
    with blender_env.bench_blender(ROOT, args.zip, args.out) as env:
        bpy = env.bpy
        stack = importlib.import_module(f"{blender_env.ADDON_MODULE}.core.stack")
        state = stack.state
        lines = [f"# TQ step λ change: Blender {bpy.app.version_string}, {os.cpu_count()} cores, "
                 "load average %.1f %.1f %.1f at the start" % os.getloadavg()]
        tables, lam = [], [-30.0]

        def new_lambda():
            lam[0] -= 0.37
            return lam[0]

        for case in args.cases:
            obj, level = _setup(bpy, models, case, args.quick)
            n = _evaluated_count(bpy, obj)
            label = f"{case} cage ({len(obj.data.polygons):,} faces) + Subdivision {level}: {n:,} vertices"
            # The floor on a twin without a TQ step (same cage, same Subdivision), in the same scene.
            twin = bpy.data.objects.new("twin", obj.data.copy())
            bpy.context.scene.collection.objects.link(twin)
            twin.modifiers.new("Sub", 'SUBSURF').levels = level
            bpy.ops.object.tq_stack_add(kind='ENHANCE')
            mod = obj.tq_smooth_stack.modifiers[0]
            stack.evaluate_now(obj)
            kept = state.inputs[(obj.session_uid, 0)]
            smoother = [v for k, v in stack.cache.smoothers.items() if k[0] == "stack"][-1]
            x = kept.x32.astype(np.float64)
            nudged = x.copy()
            nudged[0, 0] = np.nextafter(x[0, 0], np.inf)
            opts = dict(lambda_border=0.0, iterations=1, use_volume_preserve=True, return_report=True)

            def reevaluate(ob, count):
                ob.data.update()
                assert _evaluated_count(bpy, ob) == count

            def held_off():  # Blender alone, with the step's node group: the add-on's handlers held off
                state.busy[0] = True
                try:
                    reevaluate(obj, n)
                finally:
                    state.busy[0] = False

            def change(reuse, ahead, krylov=True):
                def run():
                    state.switches.update(reuse_input=reuse, ahead=ahead, krylov=krylov)
                    mod.lambda_factor = new_lambda()
                    assert _evaluated_count(bpy, obj) == n
                return run

            def solve(positions, krylov=False):
                def run():
                    _, rep = smoother.smooth(positions, lambda_factor=new_lambda(), krylov=krylov, **opts)
                    its[krylov].append(rep["cg_iterations"])
                return run

            def back_to_the_input():  # untimed: the Smoother's kept operator is the input's again
                smoother.smooth(x, lambda_factor=new_lambda(), **opts)

            its = {False: [], True: []}  # CG iterations, or the Krylov steps used
            configs = [  # (row, run, phases timed, untimed after)
                ("Blender's Subdivision re-evaluation (the floor)", lambda: reevaluate(twin, n), False, None),
                ("… with the TQ step's node group, nothing computed", held_off, False, None),
                ("one λ change, input captured (as in issue 21)", change(False, False), True, None),
                ("one λ change, the kept input (headless scripts)", change(True, False), True, None),
                ("one λ change, the kept input, computed ahead, CG (before the Krylov basis)", change(True, True, False),
                 True, None),
                ("one λ change, the kept input, computed ahead (interactive sessions)", change(True, True), True, None),
                ("the solve alone, operator assembled", solve(nudged), False, back_to_the_input),
                ("the solve alone, operator kept", solve(x), False, None),
                ("the solve alone, Krylov basis kept", solve(x, True), False, None),
            ]
            samples = {c[0]: [] for c in configs}
            phases = {c[0]: {p: [] for p in PHASES} for c in configs}
            for round_ in range(args.changes + 1):  # round 0 warms up and is dropped
                for name, run, timed, after in configs:
                    state.times.clear()
                    t0 = time.perf_counter()
                    run()
                    spent = time.perf_counter() - t0
                    if round_:
                        samples[name].append(spent)
                        if timed:
                            for p in PHASES:
                                phases[name][p].append(state.times.get(p, 0.0))
                    if after is not None:
                        after()
            state.switches.update(reuse_input=True, ahead=None, krylov=True)
            floor_s = samples[configs[0][0]]
            rows = []
            for name, _run, timed, _after in configs:
                row = dict(row=name, ms=_median_ms(samples[name]),
                           ratio=statistics.median(t / f for t, f in zip(samples[name], floor_s)))
                if timed:
                    row.update({f"{p}_ms": _median_ms(phases[name][p]) for p in PHASES})
                    row["blender_ms"] = row["ms"] - sum(row[f"{p}_ms"] for p in PHASES)
                if name.startswith("the solve alone"):
                    row["cg_iterations"] = int(statistics.median(its["Krylov" in name]))
                rows.append(row)
            bpy.data.objects.remove(twin)

            lines += ["", f"## {label}", "",
                      "| row | per change (ms) | × the floor | capture | read | digest | solve | write | final "
                      "| Blender's own | CG its |",
                      "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
            for r in rows:
                cells = [f"{r[f'{p}_ms']:.1f}" if f"{p}_ms" in r else "—" for p in PHASES]
                cells.append(f"{r['blender_ms']:.1f}" if "blender_ms" in r else "—")
                cells.append(str(r.get("cg_iterations", "—")))
                lines.append(f"| {r['row']} | {r['ms']:.1f} | {r['ratio']:.2f} | " + " | ".join(cells) + " |")
            for r in rows:
                r["case"], r["vertices"] = case, n
            tables.append(benchrecord.table(f"lambda_{case}", rows, key=["row"]))
        text = "\n".join(lines)
        print(text)
        with open(os.path.join(args.out, "bench_stack_lambda.md"), "w") as fh:
            fh.write(text + "\n")
        benchrecord.write(args.record, "stack_lambda", tables, changes=args.changes, quick=args.quick)
        blender_env.shutdown(bpy)


if __name__ == "__main__":
    main()
