# SPDX-License-Identifier: GPL-3.0-or-later
"""TQ weights beside Blender's bone heat on the skeleton's armature (``object.tq_parent_weights``
and ``parent_set(type='ARMATURE_AUTO')``), a limb bone turned by 75°: the table and the renders
of ``scripts/bench_weights.py`` (weight heat maps and the bent limb, ours left) into
``out/weights/``."""

import os

import bench_weights


def section_weights(job, models=("camel.obj", "hand_lowres_open.obj")):
    """Heat maps and the bent limb, ours beside Blender's, for the camel and the hand."""
    bpy = job.bpy
    out = os.path.join(job.out_dir, "weights")
    os.makedirs(out, exist_ok=True)
    rows = []
    for name in models:
        if name not in job.model_files:
            continue
        obj = job.load_model(name)
        bpy.ops.object.tq_skeleton(parenting='NONE', create_mesh=False)
        bench_weights.run_case(bpy, name, obj, bpy.data.objects[f"{obj.name}.rig"], rows, pictures=out)
    text = bench_weights.table(rows)
    print("\n## Weights (object.tq_parent_weights vs bone heat, 75° bend)\n")
    print(text)
    md = os.path.join(out, "weights.md")
    with open(md, "w", encoding="utf-8") as fh:
        fh.write(f"# TQ weights vs bone heat (tqlbo {job.tqlbo.__version__}, Blender {job.bpy.app.version_string})\n\n"
                 f"{text}\n")
    ours = [r for r in rows if r["weights"] == "TQ weights"]
    job.manifest["weights_ok"] = bool(ours) and all(r["unweighted"] == 0 for r in ours)
    stems = [os.path.splitext(m)[0] for m in models if m in job.model_files]
    return [md] + [os.path.join(out, f"weights_{s}_{k}.png") for s in stems for k in ("weights", "bent")]
