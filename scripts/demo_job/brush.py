# SPDX-License-Identifier: GPL-3.0-or-later
"""The Enhance brush: one dab on the camel's front leg through ``sculpt.tq_enhance_dab``, rendered
before and after next to the same added volume pushed along the normals (``out/brush_*.png``,
the README's ``docs/images/brush_camel_leg.png``)."""

import os
import time

import blender_env
import numpy as np

from . import render


def section_brush(job, strength=-150.0):
    """Enhance brush: one dab on the camel's front leg (thesis Fig. 3-10), rendered before and after,
    next to the same added volume pushed along the normals (what Blender's Inflate brush does)."""
    bpy = job.bpy
    mesh_io = job.addon("core.mesh_io")
    obj = job.load_model("camel.obj")
    sub = obj.modifiers.new("Subdivision", 'SUBSURF')
    sub.levels = 1
    bpy.ops.object.modifier_apply(modifier=sub.name)  # 58,610 vertices, quads
    bpy.ops.object.shade_smooth()
    mesh = obj.data
    m = np.array(obj.matrix_world, dtype=np.float64)
    base = mesh_io.read_positions32(mesh)
    world = base.astype(np.float64) @ m[:3, :3].T + m[:3, 3]
    # The upper front leg (Blender's Z up, the camel along Y, head at -Y).
    target = np.array([0.04, -0.03, -0.16])
    centre = world[np.argmin(np.linalg.norm(world - target, axis=1))]
    radius = 0.085
    normals = np.empty(len(base) * 3, dtype=np.float32)
    mesh.vertex_normals.foreach_get("vector", normals)
    normals = normals.reshape(-1, 3).astype(np.float64) @ m[:3, :3].T

    bpy.ops.object.mode_set(mode='SCULPT')
    t0 = time.perf_counter()
    status = bpy.ops.sculpt.tq_enhance_dab(location=centre, radius=radius, strength=strength)
    seconds = time.perf_counter() - t0
    enhanced = mesh_io.read_positions32(mesh)
    bpy.ops.object.mode_set(mode='OBJECT')
    moved = int(np.count_nonzero(np.any(enhanced != base, axis=1)))

    def volume(p):
        cv, _ = blender_env.read_topology(mesh)
        q = p.astype(np.float64)[cv].reshape(-1, 4, 3)  # all quads after subdivision
        t1 = np.einsum("ij,ij->i", q[:, 0], np.cross(q[:, 1], q[:, 2]))
        t2 = np.einsum("ij,ij->i", q[:, 0], np.cross(q[:, 2], q[:, 3]))
        return abs((t1 + t2).sum()) / 6.0

    dv = volume(enhanced) - volume(base)
    # Normal inflation with the same falloff, scaled to add the same volume.
    d = np.linalg.norm(world - centre, axis=1) / radius
    w = np.where(d < 1, 1 - d * d * (3 - 2 * d), 0.0)
    unit = base + (normals * w[:, None]) @ np.linalg.inv(m[:3, :3]).T * 1e-3
    scale = dv / (volume(unit.astype(np.float32)) - volume(base)) * 1e-3
    inflated = (base + (normals * (scale * w)[:, None]) @ np.linalg.inv(m[:3, :3]).T).astype(np.float32)

    scene = bpy.context.scene
    render.workbench(scene, (420, 560), transparent=False, light='STUDIO', color_type='SINGLE',
                     single_color=(0.8, 0.72, 0.55), cavity=True)
    # Looking along -X at the leg's side.
    render.ortho_camera(bpy, scene, (1.0, centre[1], centre[2] - 0.03), (np.pi / 2, 0.0, np.pi / 2), 0.34,
                        name="BrushCam")
    frames = []
    for label, p in (("original", base), ("normals", inflated), ("enhance", enhanced)):
        mesh_io.write_positions32(mesh, p)
        frames.append(render.still(bpy, scene, os.path.join(job.out_dir, f"brush_{label}.png")))
    mesh_io.write_positions32(mesh, base)
    combined = os.path.join(job.out_dir, "brush_camel_leg.png")
    render.side_by_side(bpy, frames, combined, gap=6)
    summary = os.path.join(job.out_dir, "brush.md")
    with open(summary, "w", encoding="utf-8") as fh:
        fh.write(
            f"Enhance dab on camel CC1 ({len(base):,} vertices): centre {tuple(np.round(centre, 3))}, radius {radius}, "
            f"strength {strength}: {status}, {moved} vertices moved in {seconds * 1e3:.1f} ms "
            f"(operator, includes reading and writing the mesh); added volume {dv:.3e} "
            f"(the normal-inflation frame adds the same).\n"
        )
    print("\n## Enhance brush\n")
    print(open(summary, encoding="utf-8").read())
    job.manifest["brush_ok"] = status == {'FINISHED'} and moved > 0 and dv > 0
    return frames + [combined, summary]
