# SPDX-License-Identifier: GPL-3.0-or-later
"""Smoothing through the add-on's operators, rendered: a noisy scan smoothed, the camel's Enhance
family (thesis Fig. 3-8), a mixed triangle / quad / n-gon mesh next to Blender's own Laplacian
Smooth. Renders in ``out/``, 800 px copies in ``out/docs-images/`` (docs/smooth.md's images)."""

import os
import time

import numpy as np

from . import render
from .tables import markdown

IMAGE_WIDTH = 1600  # out/*.png; out/docs-images/ gets DOC_WIDTH wide copies
DOC_WIDTH = 800
COLORS = {"before": (0.70, 0.71, 0.74, 1.0), "ours": (0.82, 0.63, 0.45, 1.0), "blender": (0.55, 0.68, 0.86, 1.0)}


def _render(job, objects, path, azimuth=-30.0, elevation=15.0, width=IMAGE_WIDTH, doc_copy=None):
    """Workbench render of ``objects`` (studio light, cavity, smooth shading, object colours)
    through an orthographic camera framed around them, flattened onto white; the image's
    height follows the content. ``doc_copy``: also a DOC_WIDTH wide copy with that name in
    ``<out>/docs-images/`` (the ones worth showing are copied by hand into docs/images/)."""
    bpy = job.bpy
    scene = bpy.context.scene
    render.workbench(scene, light='STUDIO', color_type='OBJECT', cavity=True, cavity_type='WORLD', transparent=True,
                     color_mode='RGBA')
    for ob in objects:
        if ob.type == 'MESH' and hasattr(ob.data, "shade_smooth"):
            ob.data.shade_smooth()
    render.frame_view(bpy, scene, objects, azimuth, elevation, width)
    render.still(bpy, scene, path)
    img = render.flatten_on_white(bpy, path)
    written = [path]
    if doc_copy:
        docs = os.path.join(job.out_dir, "docs-images")
        os.makedirs(docs, exist_ok=True)
        written.append(render.scaled_copy(bpy, img, DOC_WIDTH, os.path.join(docs, doc_copy)))
    bpy.data.images.remove(img)
    return written


def section_smooth_scan(job, model="spot_quadrangulated.obj", noise=0.25, lambda_factor=1.0, iterations=2):
    """A noisy scan: a real model with Gaussian noise of ``noise`` × its mean edge length in every
    coordinate, smoothed by the operator; before / after render, and the error to the clean
    model along its normals."""
    mesh_io = job.addon("core.mesh_io")
    obj = job.load_model(model)
    clean, cv, fo = mesh_io.read_mesh(obj.data)
    nxt = np.arange(len(cv)) + 1
    nxt[fo[1:] - 1] = fo[:-1]
    edge = float(np.linalg.norm(clean[cv] - clean[cv[nxt]], axis=1).mean())
    normals = np.empty(len(clean) * 3, dtype=np.float32)
    obj.data.vertex_normals.foreach_get("vector", normals)
    normals = normals.reshape(-1, 3).astype(np.float64)
    original = render.copy_object(job.bpy, obj, "original", COLORS["before"])
    mesh_io.write_positions(obj.data, clean + np.random.default_rng(7).normal(0.0, noise * edge, clean.shape))
    obj.color = COLORS["before"]
    after = render.copy_object(job.bpy, obj, "smoothed", COLORS["ours"])
    render.activate(job.bpy, after)
    t0 = time.perf_counter()
    result = job.bpy.ops.object.tq_smooth(lambda_factor=lambda_factor, iterations=iterations)
    seconds = time.perf_counter() - t0

    def normal_rms(x):
        return float(np.sqrt(np.mean(np.einsum("ij,ij->i", x - clean, normals) ** 2)))

    err_noisy = normal_rms(mesh_io.read_positions(obj.data))
    err_smooth = normal_rms(mesh_io.read_positions(after.data))
    print(f"\n## Smoothing a noisy scan ({model}, noise σ = {noise:g} × mean edge {edge:.4g})\n")
    print(f"object.tq_smooth λ = {lambda_factor:g}, {iterations} iterations: {sorted(result)[0]} in {seconds:.3f} s; "
          f"RMS distance to the clean model along its normals {err_noisy:.4g} → {err_smooth:.4g} "
          f"({err_smooth / err_noisy:.2f}×)")
    azimuth, elevation = -55.0, 10.0
    row = [original, obj, after]
    labels = render.place_in_row(job.bpy, row, ["original", f"noise σ = {noise:g} × edge",
                                f"TQ Smooth λ = {lambda_factor:g}, ×{iterations}"], azimuth, elevation)
    paths = _render(job, row + labels, os.path.join(job.out_dir, "smooth_scan.png"), azimuth, elevation,
                       doc_copy="smooth_scan.png")
    job.manifest["smooth_scan_ok"] = result == {'FINISHED'} and err_smooth < err_noisy
    return paths


def section_enhance_family(job, lambdas=(0.0, -30.0, -100.0, -400.0)):
    """The camel's Enhance family (thesis Fig. 3-8): λ = 0, −30, −100, −400 side by side, volume
    preserved (the operator's default)."""
    bpy = job.bpy
    base = job.load_model("camel.obj")
    base.color = COLORS["before"]
    objs, rows = [base], []
    for lam in lambdas[1:]:
        ob = render.copy_object(job.bpy, base, f"camel {lam:g}", COLORS["ours"])
        render.activate(job.bpy, ob)
        t0 = time.perf_counter()
        res = bpy.ops.object.tq_enhance(lambda_factor=lam)
        rows.append([f"{lam:g}", sorted(res)[0], f"{time.perf_counter() - t0:.3f}"])
        objs.append(ob)
    print("\n## Enhance family of the camel (thesis Fig. 3-8), volume preserved\n")
    print(markdown([["λ", "object.tq_enhance", "seconds"]] + rows))
    azimuth, elevation = -90.0, 6.0
    labels = render.place_in_row(job.bpy, objs, [f"λ = {lam:g}" for lam in lambdas], azimuth, elevation, gap=0.02)
    paths = _render(job, objs + labels, os.path.join(job.out_dir, "enhance_camel_family.png"), azimuth, elevation,
                       doc_copy="enhance_camel_family.png")
    job.manifest["enhance_family_ok"] = all(r[1] == "FINISHED" for r in rows)
    return paths


def section_smooth_mixed(job, model="mixed_faring_hybrid_open.obj", lambda_factor=2.0, lambda_border=1.0,
                         iterations=2):
    """Before / after on a mixed triangle / quad / n-gon model with open, jagged rims (Border
    smooths them as curves), next to Blender's own Laplacian Smooth with the same parameters."""
    bpy = job.bpy
    mesh_io = job.addon("core.mesh_io")
    obj = job.load_model(model)
    _, _, fo = mesh_io.read_mesh(obj.data)
    obj.color = COLORS["before"]
    ours = render.copy_object(job.bpy, obj, "ours", COLORS["ours"])
    theirs = render.copy_object(job.bpy, obj, "blender", COLORS["blender"])
    params = dict(lambda_factor=lambda_factor, lambda_border=lambda_border, iterations=iterations,
                  use_volume_preserve=False)
    render.activate(job.bpy, ours)
    t0 = time.perf_counter()
    result = bpy.ops.object.tq_smooth(**params)
    seconds = time.perf_counter() - t0
    mod = theirs.modifiers.new("Laplacian Smooth", 'LAPLACIANSMOOTH')
    for k, v in params.items():
        setattr(mod, k, v)
    tris, quads, ngons = mesh_io.count_faces_by_size(fo)
    print(f"\n## Mixed mesh ({model}: {tris} triangles, {quads} quads, {ngons} n-gons, open)\n")
    print(f"object.tq_smooth {params}: {sorted(result)[0]} in {seconds:.3f} s "
          "(left: original, middle: ours, right: Blender's Laplacian Smooth, same parameters)")
    azimuth, elevation = 0.0, 12.0
    labels = render.place_in_row(job.bpy, [obj, ours, theirs], ["original", "TQ Smooth", "Blender Laplacian Smooth"], azimuth,
                     elevation)
    paths = _render(job, [obj, ours, theirs] + labels, os.path.join(job.out_dir, "smooth_mixed.png"), azimuth,
                       elevation, doc_copy="smooth_mixed.png")
    job.manifest["smooth_mixed_ok"] = result == {'FINISHED'}
    return paths


def _stack_object(job, base, name, color, levels, lambda_factor, group=None):
    """A copy of ``base`` with Subdivision Surface (``levels``) then a TQ Enhance step."""
    bpy = job.bpy
    ob = bpy.data.objects.new(name, base.data.copy())
    bpy.context.scene.collection.objects.link(ob)
    ob.matrix_world = base.matrix_world.copy()  # the OBJ importer's axis conversion
    ob.color = color
    sub = ob.modifiers.new("Subdivision", 'SUBSURF')
    sub.levels = sub.render_levels = levels
    render.activate(bpy, ob)
    if lambda_factor is not None:
        bpy.ops.object.tq_stack_add(kind='ENHANCE')
        mod = ob.tq_smooth_stack.modifiers[0]
        mod.lambda_factor = lambda_factor
        if group:
            mod.vertex_group = group
    return ob


def section_stack(job, model="spot_control_mesh.obj", levels=3, lambda_factor=-100.0,
                  family_model="camel.obj", family_levels=1, family=(1, 12, 24, 36, 48)):
    """The thesis's modifier workflow (Fig. 3-5c, 3-1) as a live stack: the coarse cage, then
    Catmull-Clark subdivision, then a TQ Enhance step — on the whole shape and weighted by a
    vertex group painted on the cage (its front 40 %) that the subdivision interpolates; and the
    camel's family (Fig. 3-8) as an animation, λ keyed from 0 to −240 over 48 frames, rendered
    headless with ``render(animation=True)``."""
    bpy = job.bpy
    stack = job.addon("core.stack")
    base = job.load_model(model)
    p = np.array([v.co[:] for v in base.data.vertices])
    axis = int(np.argmax(np.ptp(p, axis=0)))  # the body's long axis
    head = [i for i in range(len(p)) if p[i, axis] > np.percentile(p[:, axis], 60)]
    vg = base.vertex_groups.new(name="front")
    vg.add(head, 1.0, 'REPLACE')
    base.color = COLORS["before"]
    cage = base
    for md in list(cage.modifiers):
        cage.modifiers.remove(md)
    subdiv = _stack_object(job, base, "Subdivision", COLORS["before"], levels, None)
    whole = _stack_object(job, base, "Subdivision → Enhance", COLORS["ours"], levels, lambda_factor)
    weighted = _stack_object(job, base, "Subdivision → Enhance (head)", COLORS["ours"], levels, lambda_factor,
                             group="front")
    for ob in (whole, weighted):
        stack.evaluate_now(ob)
    row = [cage, subdiv, whole, weighted]
    azimuth, elevation = -60.0, 12.0
    labels = render.place_in_row(bpy, row, ["coarse cage", f"Subdivision ×{levels}",
                                            f"→ TQ Enhance λ = {lambda_factor:g}", "→ weighted: cage's front 40 %"],
                                 azimuth, elevation, gap=0.08)
    paths = _render(job, row + labels, os.path.join(job.out_dir, "stack_subdivision_enhance.png"), azimuth,
                    elevation, doc_copy="stack_subdivision_enhance.png")
    job.manifest["stack_ok"] = all(not m.error for ob in (whole, weighted) for m in ob.tq_smooth_stack.modifiers)

    # The family as an animation: λ keyed 0 → −240 over 48 frames, frames rendered headless.
    base = job.load_model(family_model)
    base.hide_render = True
    anim = _stack_object(job, base, "family", COLORS["ours"], family_levels, 0.0)
    mod = anim.tq_smooth_stack.modifiers[0]
    mod.keyframe_insert("lambda_factor", frame=1)
    mod.lambda_factor = -240.0
    mod.keyframe_insert("lambda_factor", frame=48)
    scene = bpy.context.scene
    scene.frame_set(48)
    render.workbench(scene, light='STUDIO', color_type='OBJECT', cavity=True, cavity_type='WORLD', transparent=True,
                     color_mode='RGBA')
    anim.data.shade_smooth()
    render.frame_view(bpy, scene, [anim], -90.0, 6.0, 400)
    frames = []
    t0 = time.perf_counter()
    for f in family:
        scene.frame_start = scene.frame_end = f
        scene.render.filepath = os.path.join(job.out_dir, "stack_family_")
        bpy.ops.render.render(animation=True)
        path = os.path.join(job.out_dir, f"stack_family_{f:04d}.png")
        bpy.data.images.remove(render.flatten_on_white(bpy, path))
        frames.append(path)
    seconds = time.perf_counter() - t0
    strip = render.side_by_side(bpy, frames, os.path.join(job.out_dir, "stack_family.png"))
    docs = os.path.join(job.out_dir, "docs-images")
    os.makedirs(docs, exist_ok=True)
    img = bpy.data.images.load(strip)
    paths.append(render.scaled_copy(bpy, img, DOC_WIDTH, os.path.join(docs, "stack_family.png")))
    bpy.data.images.remove(img)
    print("\n## The TQ stack: Subdivision → Enhance, and the family as an animation\n")
    print(f"{family_model} + Subdivision ×{family_levels}: {len(frames)} frames (λ keyed 0 → −240 over 48) rendered with "
          f"render(animation=True) in {seconds:.1f} s")
    return paths + frames + [strip]
