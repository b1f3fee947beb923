# SPDX-License-Identifier: GPL-3.0-or-later
"""object.tq_skeleton and object.tq_skeleton_preview inside Blender: the edge mesh, the armature
(bone chains along branches, cycles cut and reported), parenting with skeleton or automatic
weights, the contraction preview, the modal run on the common task runner (stand-in events:
steps, progress, input blocked, Esc and Blender's cancel leaving everything as it was), and bad
input (error report, mesh unchanged)."""

import math
import re

import numpy as np
import pytest
from modal_support import Context, Event, modal_operator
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


# --- the modal run (operators/modal.py's runner, driven with stand-in events) -------------------


def _skeleton_modal(bpy, addon_module, monkeypatch, **params):
    op_cls = addon_module("operators.skeleton").OBJECT_OT_tq_skeleton
    return modal_operator(bpy, addon_module, monkeypatch, op_cls, "object.tq_skeleton", **params)


def _scene_counts(bpy):
    return len(bpy.data.objects), len(bpy.data.meshes), len(bpy.data.armatures)


def _skeleton_nodes(bpy, name):
    sk = bpy.data.objects[name].data
    co = np.empty(len(sk.vertices) * 3, dtype=np.float32)
    sk.vertices.foreach_get("co", co)
    edges = np.empty(len(sk.edges) * 2, dtype=np.int32)
    sk.edges.foreach_get("vertices", edges)
    return co, edges


def test_modal_skeleton_steps_blocks_input_and_equals_execute(bpy, addon_module, monkeypatch, run_op):
    obj = torus_object(bpy, "tm", 48, 16)
    before, counts = snapshot(obj.data), _scene_counts(bpy)
    op = _skeleton_modal(bpy, addon_module, monkeypatch, parenting='SKELETON')
    ctx = Context(bpy)
    assert op.invoke(ctx, Event('NONE')) == {'RUNNING_MODAL'}
    wm = ctx.window_manager
    assert ("progress_begin", 0, 31) in wm.calls and ("modal_handler_add",) in wm.calls
    assert ctx.workspace.texts[-1] == "Skeleton of 'tm': starting — Esc to cancel"
    # Input is swallowed (the old skeleton modal passed it through: the mesh could be edited).
    for kind in ('MOUSEMOVE', 'LEFTMOUSE', 'G', 'TAB'):
        assert op.modal(ctx, Event(kind, value='PRESS')) == {'RUNNING_MODAL'}
    assert op.modal(ctx, Event('TIMER', object())) == {'RUNNING_MODAL'}  # another operator's timer
    assert wm.progress() == []
    ticks = 0
    while (result := op.modal(ctx, Event('TIMER', wm.timer))) == {'RUNNING_MODAL'}:
        ticks += 1
        assert _scene_counts(bpy) == counts, "nothing is created before the last step"
        assert_unchanged(before, obj.data)
        assert ctx.workspace.texts[-1].startswith(("Skeleton of 'tm': contraction iteration",
                                                   "Skeleton of 'tm': surgery and refinement"))
    assert result == {'FINISHED'}, op.reports
    progress = wm.progress()
    assert progress == sorted(progress) and progress[-1] == 31 and len(progress) == ticks + 1
    assert ticks >= 3 and any(t.startswith("Skeleton of 'tm': surgery") for t in ctx.workspace.texts if t)
    assert ("progress_end",) in wm.calls and ("timer_remove",) in wm.calls and ctx.workspace.texts[-1] is None
    level, message = op.reports[-1]
    assert level == {'INFO'} and message.startswith("'tm': 1 component") and "1 cycles" in message
    assert _scene_counts(bpy) == (counts[0] + 2, counts[1] + 1, counts[2] + 1)
    assert bpy.data.objects["tm"].parent == bpy.data.objects["tm.rig"]
    assert_unchanged(before, obj.data)
    # execute() (headless, scripts, the redo panel): the same steps, the same skeleton and report.
    bpy.data.objects.remove(bpy.data.objects["tm.rig"])
    modal_nodes = _skeleton_nodes(bpy, "tm.skeleton")
    bpy.data.objects.remove(bpy.data.objects["tm.skeleton"])
    obj.modifiers.clear()
    obj.parent = None
    result, reports = run_op(bpy.ops.object.tq_skeleton, parenting='SKELETON')
    assert result == {'FINISHED'}
    executed_nodes = _skeleton_nodes(bpy, "tm.skeleton.001")
    assert all(np.array_equal(a, b) for a, b in zip(modal_nodes, executed_nodes))
    assert reports[0].split(" | ")[:3] == ("Info: " + message).split(" | ")[:3]


def test_modal_skeleton_escape_leaves_everything_as_it_was(bpy, addon_module, monkeypatch):
    obj = import_obj("hand_lowres_open.obj")
    before, counts = snapshot(obj.data), _scene_counts(bpy)
    groups, modifiers = len(obj.vertex_groups), len(obj.modifiers)
    op = _skeleton_modal(bpy, addon_module, monkeypatch, parenting='SKELETON')
    ctx = Context(bpy)
    assert op.invoke(ctx, Event('NONE')) == {'RUNNING_MODAL'}
    timer = ctx.window_manager.timer
    for _ in range(2):
        assert op.modal(ctx, Event('TIMER', timer)) == {'RUNNING_MODAL'}
    assert op.modal(ctx, Event('ESC', value='PRESS')) == {'CANCELLED'}
    assert op.reports[-1] == ({'INFO'}, "Cancelled after 2 of 31 steps; nothing was changed")
    assert ("progress_end",) in ctx.window_manager.calls and ctx.workspace.texts[-1] is None
    assert _scene_counts(bpy) == counts and obj.parent is None
    assert (len(obj.vertex_groups), len(obj.modifiers)) == (groups, modifiers)
    assert_unchanged(before, obj.data)
    # Blender ending the run (a file loaded, the window closed) is a cancel too.
    op = _skeleton_modal(bpy, addon_module, monkeypatch)
    ctx = Context(bpy)
    assert op.invoke(ctx, Event('NONE')) == {'RUNNING_MODAL'}
    assert op.modal(ctx, Event('TIMER', ctx.window_manager.timer)) == {'RUNNING_MODAL'}
    op.cancel(ctx)
    assert ("timer_remove",) in ctx.window_manager.calls and ("progress_end",) in ctx.window_manager.calls
    assert _scene_counts(bpy) == counts
    assert_unchanged(before, obj.data)


def test_modal_skeleton_errors_are_reported(bpy, addon_module, monkeypatch):
    # Bad input found when the task is built: reported by invoke, nothing started.
    obj = import_obj("spot_control_mesh.obj")
    co = np.empty(len(obj.data.vertices) * 3, dtype=np.float32)
    obj.data.vertices.foreach_get("co", co)
    co[3 * 5] = np.nan
    obj.data.vertices.foreach_set("co", co)
    obj.data.update()
    op = _skeleton_modal(bpy, addon_module, monkeypatch)
    ctx = Context(bpy)
    assert op.invoke(ctx, Event('NONE')) == {'CANCELLED'}
    assert op.reports[-1][0] == {'ERROR'} and "Mesh 'spot_control_mesh'" in op.reports[-1][1]
    assert "vertex 5 has a non-finite coordinate" in op.reports[-1][1] and ctx.window_manager.calls == []
    # The object removed by a script while the contraction runs: an error, nothing created.
    torus_object(bpy, "gone", 32, 12)
    counts = _scene_counts(bpy)
    op = _skeleton_modal(bpy, addon_module, monkeypatch)
    ctx = Context(bpy)
    assert op.invoke(ctx, Event('NONE')) == {'RUNNING_MODAL'}
    assert op.modal(ctx, Event('TIMER', ctx.window_manager.timer)) == {'RUNNING_MODAL'}
    bpy.data.objects.remove(bpy.data.objects["gone"])
    while (result := op.modal(ctx, Event('TIMER', ctx.window_manager.timer))) == {'RUNNING_MODAL'}:
        pass
    assert result == {'CANCELLED'}
    assert op.reports[-1] == ({'ERROR'}, "The mesh object was removed during the extraction")
    assert _scene_counts(bpy) == (counts[0] - 1, counts[1], counts[2])
