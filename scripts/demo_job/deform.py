# SPDX-License-Identifier: GPL-3.0-or-later
"""Laplacian Deform through the add-on (Bind, move a handle, Update Pose) on two real models,
rendered before and after (``out/deform_*.png``, docs/deform.md's images), and how well the
solved vertices keep their detail against a linear blend (``out/deform.md``); one bend of a thin
plate with both energies side by side (``out/deform_energies.png``)."""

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


def _edge_strain(rest, x, cv, fo):
    """Median and 99th percentile of |l/l₀ − 1| over the face edges."""
    nxt = np.arange(len(cv)) + 1
    nxt[fo[1:] - 1] = fo[:-1]
    a, b = cv, cv[nxt]
    l0 = np.linalg.norm(rest[a] - rest[b], axis=1)
    strain = np.abs(np.linalg.norm(x[a] - x[b], axis=1) / l0 - 1.0)
    return float(np.median(strain)), float(np.percentile(strain, 99))


def _mid_line(rest, x):
    """The posed vertices on the plate's middle row (y = 0), in order of x."""
    row = np.flatnonzero(np.abs(rest[:, 1]) < 1e-6)
    return x[row[np.argsort(rest[row, 0])]]


def _sharpest_turn(rest, x):
    """Largest angle (degrees) between successive segments of the middle row: a crease."""
    d = np.diff(_mid_line(rest, x), axis=0)
    d /= np.linalg.norm(d, axis=1)[:, None]
    return float(np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", d[1:], d[:-1]), -1.0, 1.0))).max())


def _mid_line_length(rest, x):
    return float(np.linalg.norm(np.diff(_mid_line(rest, x), axis=0), axis=1).sum())


def section_deform_energies(job, degrees=60.0, iterations=2):
    """One bend, both energies: a thin plate (120 × 40 quads, 4 × 1.33 units), anchors the 8 %
    of its vertices at either end, the right end's handle turned ``degrees`` out of the plane
    about the inner edge of its anchors — bound with ``energy='ARAP'`` (the default) and
    ``'LAPLACIAN'``, same anchors, same handle motion, the add-on's default ``iterations``, side
    by side in one labelled image, with the edge strain, the sharpest turn along the middle row
    and that row's length. ARAP keeps edge lengths (the plate keeps its length) but, a membrane
    energy with no bending term, folds the plate where it meets the turned anchors; the Laplacian
    energy keeps the rotated curvature, so the bend is spread smoothly — and the plate stretched."""
    from mathutils import Matrix, Vector

    from .smooth import COLORS, _render

    bpy = job.bpy
    mesh_io = job.addon("core.mesh_io")
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=120, y_subdivisions=40, size=4.0)
    plate = bpy.context.active_object
    plate.scale = (1.0, 1.0 / 3.0, 1.0)
    bpy.ops.object.transform_apply(scale=True)
    rest, cv, fo = mesh_io.read_mesh(plate.data)
    x0 = rest[:, 0]
    cut = np.quantile(x0, [0.08, 0.92])
    ends = np.flatnonzero((x0 <= cut[0]) | (x0 >= cut[1]))
    plate.vertex_groups.new(name="anchors").add(ends.tolist(), 1.0, 'REPLACE')
    objs, labels, rows = [], [], []
    for energy, label, colour in (('ARAP', "ARAP (default)", COLORS["ours"]),
                                  ('LAPLACIAN', "Laplacian", COLORS["blender"])):
        ob = render.copy_object(bpy, plate, f"plate {energy}", colour)
        render.activate(bpy, ob)
        assert bpy.ops.object.tq_deform_bind(vertex_group="anchors", energy=energy, iterations=iterations,
                                             handles=True) == {'FINISHED'}
        assert ob.tq_deform.energy == energy
        handle_of = np.empty(len(rest), dtype=np.int32)
        ob.data.attributes[".tq_deform_handle"].data.foreach_get("value", handle_of)
        k = int(handle_of[np.argmax(x0)])
        handle = ob.tq_deform.handles[k].target
        pivot = Vector((float(cut[1]), 0.0, 0.0))
        turn = (Matrix.Translation(pivot) @ Matrix.Rotation(np.radians(-degrees), 4, 'Y')
                @ Matrix.Translation(-pivot))
        handle.matrix_basis = turn @ handle.matrix_basis
        t0 = time.perf_counter()
        assert bpy.ops.object.tq_deform_update() == {'FINISHED'}
        seconds = time.perf_counter() - t0
        x = mesh_io.read_positions(ob.data)
        med, p99 = _edge_strain(rest, x, cv, fo)
        crease = _sharpest_turn(rest, x)
        length = _mid_line_length(rest, x)
        rows.append([label, f"{med:.4f}", f"{p99:.4f}", f"{crease:.1f}°", f"{length:.3f}", f"{seconds:.3f}"])
        objs.append(ob)
        labels.append(f"{label}: p99 strain {p99:.3f}, sharpest turn {crease:.0f}°")
    plate.hide_render = True
    print(f"\n## Laplacian Deform: one bend, both energies (plate {len(rest)} vertices, right end turned "
          f"{degrees:g}° out of plane, {iterations} iterations)\n")
    print(markdown([["energy", "edge strain median", "edge strain p99", "sharpest turn between mid-line segments",
                     "mid-line length (rest 4)", "Update Pose s"]] + rows))
    azimuth, elevation = 0.0, 20.0
    texts = render.place_in_row(bpy, objs, labels, azimuth, elevation, gap=0.08)
    floor = min(float(render.world_points(bpy, ob)[:, 2].min()) for ob in objs)
    for t in texts:  # the helper sizes labels by the content's height: a bent plate is flat
        t.data.size = 0.16
        t.location.z = floor - 0.35
    paths = _render(job, objs + texts, os.path.join(job.out_dir, "deform_energies.png"), azimuth, elevation,
                    doc_copy="deform_energies.png")
    strain = {r[0]: float(r[2]) for r in rows}
    job.manifest["deform_energies_ok"] = strain["ARAP (default)"] < 0.5 * strain["Laplacian"]
    return paths
