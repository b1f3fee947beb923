# SPDX-License-Identifier: GPL-3.0-or-later
"""Laplacian Deform through the add-on (Bind, move a handle, Update Pose) on two real models,
rendered before and after (``out/deform_*.png``, docs/deform.md's images), and how well the
solved vertices keep their detail against a linear blend (``out/deform.md``)."""

import os
import time

import numpy as np

from . import render
from .tables import markdown


def _render(job, filename, cam_loc, cam_rot, ortho):
    """Workbench, vertex colours, 480 × 480, an orthographic camera at ``cam_loc``/``cam_rot``."""
    bpy = job.bpy
    scene = bpy.context.scene
    render.ortho_camera(bpy, scene, cam_loc, cam_rot, ortho, name="deform_cam")
    render.workbench(scene, (480, 480), color_type='VERTEX')
    return render.still(bpy, scene, os.path.join(job.out_dir, filename))


def section_deform(job):
    """Laplacian Deform: pose two real models through the add-on (Bind, move a handle, Update
    Pose) and render each before and after — the cactus of thesis Fig. 5-5 (the right arm turned
    70°) and Spot (head lowered 35°); anchors blue, the solved vertices yellow."""
    from mathutils import Matrix, Vector

    bpy = job.bpy
    mesh_io = job.addon("core.mesh_io")
    written, rows = [], []
    # Regions, pivots and axes in the OBJ files' frame (y up): the importer keeps the vertex
    # coordinates and rotates the object, so the object's rotation is cleared for the renders.
    poses = (
        # model, moved / fixed anchor predicates (OBJ frame), pivot, axis, degrees, camera (Blender frame)
        ("cactus.obj",
         lambda q: (q[:, 0] > 0.24) & (q[:, 1] > 0.2),
         lambda q: (q[:, 1] < -0.5) | ((q[:, 1] > 0.35) & (np.abs(q[:, 0]) < 0.12)) | ((q[:, 0] < -0.24) & (q[:, 1] > 0.2)),
         (0.27, 0.0, 0.0), (0.0, 0.0, 1.0), -70.0, ((0.0, -0.1, 3.0), (0.0, 0.0, 0.0)), 1.7),
        ("spot_quadrangulated.obj",
         lambda q: (q[:, 2] < -0.3) & (q[:, 1] > 0.25),
         lambda q: (q[:, 1] < -0.45) | (q[:, 2] > 0.55),
         (0.0, 0.3, -0.15), (1.0, 0.0, 0.0), -35.0, ((3.0, 0.1, 0.2), (0.0, np.pi / 2, 0.0)), 2.3),
    )
    for name, moved_of, fixed_of, pivot, axis, degrees, (cam_loc, cam_rot), ortho in poses:
        obj = job.load_model(name)
        obj.rotation_euler = (0.0, 0.0, 0.0)
        mesh = obj.data
        p = mesh_io.read_positions(mesh)
        moved, fixed = moved_of(p), fixed_of(p) & ~moved_of(p)
        anchors = np.flatnonzero(moved | fixed)
        obj.vertex_groups.new(name="anchors").add(anchors.tolist(), 1.0, 'REPLACE')
        _deform_colour(mesh, moved | fixed)
        before = _render(job, f"deform_{name[:-4]}_before.png", cam_loc, cam_rot, ortho)
        t0 = time.perf_counter()
        assert bpy.ops.object.tq_deform_bind(vertex_group="anchors", handles=True) == {'FINISHED'}
        t_bind = time.perf_counter() - t0
        # The handle of the moved group: turn it about the pivot.
        handle_of = np.empty(len(p), dtype=np.int32)
        mesh.attributes[".tq_deform_handle"].data.foreach_get("value", handle_of)
        k = int(np.bincount(handle_of[moved]).argmax())
        handle = obj.tq_deform.handles[k].target
        centre = Vector(pivot)
        turn = Matrix.Translation(centre) @ Matrix.Rotation(np.radians(degrees), 4, Vector(axis)) @ Matrix.Translation(-centre)
        handle.matrix_basis = turn @ handle.matrix_basis
        t0 = time.perf_counter()
        assert bpy.ops.object.tq_deform_update() == {'FINISHED'}
        t_pose = time.perf_counter() - t0
        x = mesh_io.read_positions(mesh)
        after = _render(job, f"deform_{name[:-4]}_after.png", cam_loc, cam_rot, ortho)
        pair = render.side_by_side(bpy, [before, after], os.path.join(job.out_dir, f"deform_{name[:-4]}.png"))
        written += [before, after, pair]
        # Detail preservation: |δ| change of the solved vertices, ours vs a linear blend of the
        # moved group's rotation (weight by distance to the moved/fixed anchors).
        free = ~(moved | fixed)
        rot = np.array(turn)[:3, :3]
        piv = np.array(pivot)
        d_m = np.min(np.linalg.norm(p[:, None, :] - p[moved][None, :, :], axis=2), axis=1)
        d_f = np.min(np.linalg.norm(p[:, None, :] - p[fixed][None, :, :], axis=2), axis=1)
        wgt = np.where(moved, 1.0, np.where(fixed, 0.0, d_f / (d_f + d_m)))
        lin = p + wgt[:, None] * ((p - piv) @ rot.T + piv - p)
        cv, fo = mesh_io.read_corner_verts(mesh), mesh_io.read_face_offsets(mesh)
        rows.append({
            "model": name, "vertices": len(p), "anchors": len(anchors), "bind_s": t_bind, "pose_s": t_pose,
            "max_displacement": float(np.abs(x - p).max()),
            "delta_change_ours": _deform_delta_change(job.tqlbo, p, x, cv, fo, free),
            "delta_change_linear": _deform_delta_change(job.tqlbo, p, lin, cv, fo, free),
        })
    table = [["model", "vertices", "anchors", "bind s", "pose s", "|δ| change ours", "|δ| change linear blend"]]
    for r in rows:
        table.append([r["model"], r["vertices"], r["anchors"], f"{r['bind_s']:.3f}", f"{r['pose_s']:.3f}",
                      f"{r['delta_change_ours']:.3f}", f"{r['delta_change_linear']:.3f}"])
    print("\n## Laplacian Deform: posed models\n")
    print(markdown(table))
    md = os.path.join(job.out_dir, "deform.md")
    with open(md, "w", encoding="utf-8") as fh:
        fh.write("# Laplacian Deform (main job)\n\n" + markdown(table) + "\n")
    job.manifest["deform_ok"] = all(r["delta_change_ours"] < 0.5 * r["delta_change_linear"] for r in rows)
    return written + [md]


def _deform_colour(mesh, is_anchor):
    """Point colour attribute: anchors blue, the rest yellow (as in the thesis' figures)."""
    attr = mesh.color_attributes.new("deform_anchors", 'FLOAT_COLOR', 'POINT')
    col = np.where(is_anchor[:, None], [[0.15, 0.35, 0.95, 1.0]], [[0.95, 0.8, 0.2, 1.0]]).astype(np.float32)
    attr.data.foreach_set("color", col.reshape(-1))
    mesh.color_attributes.active_color = attr


def _deform_delta_change(tqlbo, rest, x, cv, fo, free):
    """Mean relative change of |C(x) x| (operator re-assembled on the posed mesh) over ``free``."""
    def mags(p):
        rows, cols, vals, _ = tqlbo.laplacian(p, cv, fo)
        d = np.zeros_like(p)
        np.add.at(d, rows, vals[:, None] * p[cols])
        return np.linalg.norm(d, axis=1)

    a, b = mags(rest), mags(x)
    return float(np.abs(b - a)[free].sum() / a[free].sum())
