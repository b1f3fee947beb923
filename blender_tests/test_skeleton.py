# SPDX-License-Identifier: GPL-3.0-or-later
"""object.tq_skeleton and object.tq_skeleton_preview inside Blender: the edge mesh, the armature
(bone chains along branches, cycles cut and reported), parenting with skeleton or automatic
weights, the contraction preview, and bad input (error report, mesh unchanged)."""

import math
import re

import numpy as np
import pytest
from support import assert_unchanged, import_obj, new_mesh_object, snapshot


def torus_object(bpy, name="torus", major=64, minor=20):
    bpy.ops.mesh.primitive_torus_add(major_segments=major, minor_segments=minor, major_radius=1.0, minor_radius=0.3)
    obj = bpy.context.active_object
    obj.name = name
    return obj


def degrees(mesh):
    deg = np.zeros(len(mesh.vertices), dtype=int)
    for e in mesh.edges:
        deg[e.vertices[0]] += 1
        deg[e.vertices[1]] += 1
    return deg


def test_torus_gives_a_cycle_mesh_and_a_cut_armature(bpy, run_op):
    obj = torus_object(bpy)  # quads
    before = snapshot(obj.data)
    result, reports = run_op(bpy.ops.object.tq_skeleton, bone_length=0.05)
    assert result == {'FINISHED'}
    assert len(reports) == 1 and reports[0].startswith("Info: 'torus': 1 component"), reports
    assert "0 ends, 0 junctions, 1 cycles" in reports[0]
    assert "1 cycle cut at one edge for the armature" in reports[0]
    assert_unchanged(before, obj.data)
    sk = bpy.data.objects["torus.skeleton"]
    assert len(sk.data.polygons) == 0 and len(sk.data.edges) == len(sk.data.vertices)
    assert set(degrees(sk.data)) == {2}
    co = np.array([v.co[:] for v in sk.data.vertices])
    dev = np.hypot(np.hypot(co[:, 0], co[:, 1]) - 1.0, co[:, 2])
    assert np.median(dev) < 0.03 * 0.3 and dev.max() < 0.1 * 0.3
    rig = bpy.data.objects["torus.rig"]
    bones = rig.data.bones
    # One chain around the circle: exactly one root, every other bone has a parent.
    roots = [b for b in bones if b.parent is None]
    assert len(roots) == 1 and len(bones) >= 10
    # bone_length 5% of the bbox diagonal (~2.7): bones ~0.13 long; the circle is 2π long.
    lengths = [b.length for b in bones]
    assert 0.05 < np.median(lengths) < 0.3
    assert abs(sum(lengths) - 2 * math.pi) < 0.15 * 2 * math.pi


def test_hand_model_rig_with_skeleton_weights(bpy, run_op):
    obj = import_obj("hand_lowres_open.obj")
    result, reports = run_op(bpy.ops.object.tq_skeleton, parenting='SKELETON')
    assert result == {'FINISHED'}
    assert "1 boundary loop closed virtually" in reports[0], reports
    ends = int(re.search(r"(\d+) ends", reports[0])[1])
    assert ends >= 6  # five fingers and the wrist
    rig = bpy.data.objects[f"{obj.name}.rig"]
    assert obj.parent == rig
    assert any(m.type == 'ARMATURE' and m.object == rig for m in obj.modifiers)
    names = {b.name for b in rig.data.bones}
    assert names == {g.name for g in obj.vertex_groups}
    # Every vertex is weighted, weights sum to 1.
    sums = np.zeros(len(obj.data.vertices))
    for v in obj.data.vertices:
        sums[v.index] = sum(g.weight for g in v.groups)
    np.testing.assert_allclose(sums, 1.0, atol=1e-6)
    # Posing a bone moves the mesh (the modifier is live).
    depsgraph = bpy.context.evaluated_depsgraph_get()
    rest = np.array([v.co[:] for v in obj.evaluated_get(depsgraph).data.vertices])
    leaf_bone = next(b for b in rig.pose.bones if not b.children)
    leaf_bone.rotation_mode = 'XYZ'
    leaf_bone.rotation_euler = (0.0, 0.0, 1.0)
    bpy.context.view_layer.update()
    depsgraph = bpy.context.evaluated_depsgraph_get()
    posed = np.array([v.co[:] for v in obj.evaluated_get(depsgraph).data.vertices])
    moved = np.linalg.norm(posed - rest, axis=1) > 1e-6
    assert 0 < moved.sum() < len(moved)


def test_automatic_weights_parenting(bpy, run_op):
    obj = import_obj("cactus.obj")
    result, reports = run_op(bpy.ops.object.tq_skeleton, parenting='AUTO', create_mesh=False)
    assert result == {'FINISHED'}, reports
    rig = bpy.data.objects[f"{obj.name}.rig"]
    assert obj.parent == rig
    assert len(obj.vertex_groups) == len(rig.data.bones)
    assert f"{obj.name}.skeleton" not in bpy.data.objects


def test_quad_model_and_bone_names(bpy, run_op):
    obj = import_obj("spot_quadrangulated.obj")
    result, reports = run_op(bpy.ops.object.tq_skeleton)
    assert result == {'FINISHED'}
    rig = bpy.data.objects[f"{obj.name}.rig"]
    for b in rig.data.bones:
        assert re.fullmatch(r"(Limb|Spine|Loop)\d\d\.\d\d\d(\.L|\.R)?", b.name), b.name
    assert "0 cycles" in reports[0]


def test_invoke_without_a_window_runs_execute(bpy, run_op):
    torus_object(bpy, "t4", 32, 12)
    result, reports = run_op(lambda: bpy.ops.object.tq_skeleton('INVOKE_DEFAULT'))
    assert result == {'FINISHED'} and "1 cycles" in reports[0], reports
    assert "t4.rig" in bpy.data.objects


def test_contraction_preview(bpy, run_op):
    obj = torus_object(bpy, "t2")
    before = snapshot(obj.data)
    result, reports = run_op(bpy.ops.object.tq_skeleton_preview, iterations=2)
    assert result == {'FINISHED'}
    assert reports[0].startswith("Info: 't2.contracted': contracted by 2 iterations"), reports
    assert_unchanged(before, obj.data)
    prev = bpy.data.objects["t2.contracted"]
    assert len(prev.data.vertices) == len(obj.data.vertices) and len(prev.data.polygons) == len(obj.data.polygons)
    co = np.array([v.co[:] for v in prev.data.vertices])
    thick = np.abs(co[:, 2]).max()
    assert thick < 0.3  # the tube got thinner


def test_two_objects_components(bpy, run_op):
    # Two separate tori in one mesh: two components, two cycles, two chains.
    torus_object(bpy, "double")
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.mesh.select_all(action='SELECT')
    bpy.ops.mesh.duplicate_move(TRANSFORM_OT_translate={"value": (4.0, 0.0, 0.0)})
    bpy.ops.object.mode_set(mode='OBJECT')
    result, reports = run_op(bpy.ops.object.tq_skeleton)
    assert result == {'FINISHED'}
    assert "2 components" in reports[0] and "2 cycles" in reports[0] and "2 cycles cut" in reports[0], reports


# --- bad input --------------------------------------------------------------------------------


def test_empty_and_wire_meshes_are_refused(bpy):
    for name, verts, edges in (("empty", [], []), ("wire", [(0, 0, 0), (1, 0, 0)], [(0, 1)])):
        obj = new_mesh_object(name, verts, edges)
        before = snapshot(obj.data)
        with pytest.raises(RuntimeError, match=f"Error: Mesh '{name}'"):
            bpy.ops.object.tq_skeleton()
        assert_unchanged(before, obj.data)
        assert f"{name}.skeleton" not in bpy.data.objects and f"{name}.rig" not in bpy.data.objects


def test_non_finite_coordinate_is_refused_and_nothing_is_created(bpy):
    obj = import_obj("spot_control_mesh.obj")
    mesh = obj.data
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    co[3 * 5] = np.nan
    mesh.vertices.foreach_set("co", co)
    mesh.update()
    before = snapshot(mesh)
    n_objects = len(bpy.data.objects)
    with pytest.raises(RuntimeError, match=r"vertex 5 has a non-finite coordinate"):
        bpy.ops.object.tq_skeleton()
    assert_unchanged(before, mesh)
    assert len(bpy.data.objects) == n_objects


def test_parenting_needs_the_armature(bpy):
    torus_object(bpy, "t3")
    with pytest.raises(RuntimeError, match="Parent Mesh needs Armature"):
        bpy.ops.object.tq_skeleton(create_armature=False, parenting='SKELETON')


def test_menu_lists_the_skeleton_operators(bpy, addon_module):
    menus = addon_module("ui.menus")
    ids = [e[0] for e in menus.ENTRIES]
    assert "object.tq_skeleton" in ids and "object.tq_skeleton_preview" in ids
