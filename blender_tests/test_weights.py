# SPDX-License-Identifier: GPL-3.0-or-later
"""object.tq_parent_weights (Ctrl+P → With TQ Weights) and the skeleton's parenting='TQ' inside
Blender: groups per deform bone named after it (the user's other groups kept, same-named ones
replaced and reported), the Armature modifier where Blender puts it, the parent, one undo
step, the posed mesh following the bones, save/reload, the extension disabled, a linked
duplicate, and bad input (a report, nothing changed, no empty groups left behind)."""

import importlib
import math

import blender_env
import numpy as np
import pytest
from support import assert_unchanged, new_mesh_object, snapshot


def tube(bpy, name="arm", length=2.0, r=0.2, nu=16, nv=20):
    verts = [(length * j / nv, r * math.cos(2 * math.pi * i / nu), r * math.sin(2 * math.pi * i / nu))
             for j in range(nv + 1) for i in range(nu)]
    faces = [(j * nu + i, j * nu + (i + 1) % nu, (j + 1) * nu + (i + 1) % nu, (j + 1) * nu + i)
             for j in range(nv) for i in range(nu)]
    c0, c1 = len(verts), len(verts) + 1
    verts += [(0.0, 0.0, 0.0), (length, 0.0, 0.0)]
    faces += [(c0, (i + 1) % nu, i) for i in range(nu)] + [(c1, nv * nu + i, nv * nu + (i + 1) % nu) for i in range(nu)]
    return new_mesh_object(name, verts, (), faces)


def rig(bpy, name="rig", deform=(True, True, False)):
    """Three bones along x: upper, lower and a non-deforming control bone."""
    arm = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, arm)
    bpy.context.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode='EDIT')
    bones = []
    for k, (head, tail, name_) in enumerate((((0.1, 0, 0), (1.0, 0, 0), "upper"), ((1.0, 0, 0), (1.9, 0, 0), "lower"),
                                              ((0.0, 0, 1.0), (0.0, 0, 1.5), "control"))):
        eb = arm.edit_bones.new(name_)
        eb.head, eb.tail = head, tail
        eb.use_deform = deform[k]
        bones.append(eb)
    bones[1].parent = bones[0]
    bones[1].use_connect = True
    bpy.ops.object.mode_set(mode='OBJECT')
    return obj


def group_weights(obj, name):
    """The add-on's own reader (``core.mesh_io.vertex_group_weights``)."""
    return importlib.import_module(f"{blender_env.ADDON_MODULE}.core.mesh_io").vertex_group_weights(obj, name)


def evaluated_positions(bpy, obj):
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    me = ev.to_mesh()
    P = np.array([v.co[:] for v in me.vertices])
    ev.to_mesh_clear()
    return P


def test_parent_with_tq_weights_like_automatic_weights(bpy, run_op):
    mesh = tube(bpy)
    mine = mesh.vertex_groups.new(name="mine")
    mine.add([0, 1, 2], 0.25, 'REPLACE')
    old = mesh.vertex_groups.new(name="lower")  # named after a bone: replaced
    old.add(list(range(len(mesh.data.vertices))), 0.9, 'REPLACE')
    arm = rig(bpy)
    before = snapshot(mesh.data)
    blender_env.select_only([mesh, arm], arm)
    result, reports = run_op(bpy.ops.object.tq_parent_weights)
    assert result == {'FINISHED'}
    assert len(reports) == 1 and reports[0].startswith("Info: Parented 'arm' to 'rig' with TQ weights: 2 deform bones")
    assert "replaced the weights of 1 existing group named after bones" in reports[0]
    assert_unchanged(before, mesh.data)
    names = [g.name for g in mesh.vertex_groups]
    assert names == ["mine", "lower", "upper"], "the user's groups keep their place; no group for the control bone"
    np.testing.assert_allclose(group_weights(mesh, "mine")[:4], [0.25, 0.25, 0.25, 0.0])
    up, low = group_weights(mesh, "upper"), group_weights(mesh, "lower")
    assert np.abs(up + low - 1.0).max() < 1e-6, "every vertex weighted, rows summing to 1"
    x = np.array([v.co.x for v in mesh.data.vertices])
    assert up[x < 0.3].min() > 0.98 and low[x > 1.7].min() > 0.98
    assert low[x < 0.3].max() < 0.02, "the old 0.9 weights of 'lower' are gone"
    mods = [m for m in mesh.modifiers if m.type == 'ARMATURE']
    assert len(mods) == 1 and mods[0].object == arm and mods[0].use_vertex_groups
    assert mods[0].use_deform_preserve_volume, "dual quaternions (docs/skeleton.md)"
    assert mesh.parent == arm
    # Posed: the lower half follows 'lower' turned by 90° about z at the joint; the upper stays.
    pb = arm.pose.bones["lower"]
    pb.rotation_mode = 'XYZ'
    pb.rotation_euler = (0.0, 0.0, math.radians(90))
    bpy.context.view_layer.update()
    P = evaluated_positions(bpy, mesh)
    rest = np.array([v.co[:] for v in mesh.data.vertices])
    tip = len(rest) - 1  # the centre of the far cap, (2, 0, 0)
    assert np.abs(P[x < 0.3] - rest[x < 0.3]).max() < 0.02  # heat diffusion's tail: 'lower' < 0.5 % there
    assert abs(P[tip, 0] - 1.0) < 0.05 and abs(abs(P[tip, 1]) - 1.0) < 0.05, P[tip]


def test_the_groups_hold_exactly_the_weights_and_nothing_else(bpy):
    """The bulk write (float attributes turned into groups by Blender's attribute_convert, the
    object hidden meanwhile): every group holds tqlbo.skin_weights' column bit for bit, only its
    non-zero weights are stored, and the object's selection, visibility, attributes and active
    attribute are as they were."""
    tqlbo = importlib.import_module("tqlbo")
    mesh = tube(bpy)
    colour = mesh.data.color_attributes.new("paint", 'FLOAT_COLOR', 'POINT')
    mesh.data.attributes.active = colour
    arm = rig(bpy)
    blender_env.select_only([mesh, arm], arm)
    before = snapshot(mesh.data)
    bpy.ops.object.tq_parent_weights()
    assert_unchanged(before, mesh.data)
    assert mesh.select_get() and not mesh.hide_viewport and not mesh.hide_get()
    assert mesh.data.attributes.active.name == "paint"
    mesh_io = importlib.import_module(f"{blender_env.ADDON_MODULE}.core.mesh_io")
    P, cv, fo = mesh_io.read_mesh(mesh.data)
    bones = [arm.data.bones["upper"], arm.data.bones["lower"]]
    heads = np.array([b.head_local[:] for b in bones])
    tails = np.array([b.tail_local[:] for b in bones])
    want = tqlbo.skin_weights(P, cv, fo, heads, tails)
    for b, name in enumerate(("upper", "lower")):
        np.testing.assert_array_equal(group_weights(mesh, name).astype(np.float32), want[:, b])
    stored = sum(len(v.groups) for v in mesh.data.vertices)
    assert stored == np.count_nonzero(want), "no zero weights stored"
    assert 0 < np.count_nonzero(want[:, 0] * want[:, 1]), "the joint is shared (the test sees blending)"


def test_one_undo_step_and_save_reload(bpy, tmp_path):
    mesh = tube(bpy)
    arm = rig(bpy)
    blender_env.select_only([mesh, arm], arm)
    bpy.ops.ed.undo_push(message="before")  # background Blender: undo starts with the first push
    bpy.ops.object.tq_parent_weights('EXEC_DEFAULT', True)  # as the UI calls it: with its undo push
    assert len(bpy.data.objects["arm"].vertex_groups) == 2
    bpy.ops.ed.undo()
    mesh = bpy.data.objects["arm"]  # undo replaced the Python references
    assert len(mesh.vertex_groups) == 0 and mesh.parent is None and len(mesh.modifiers) == 0
    bpy.ops.ed.redo()
    mesh = bpy.data.objects["arm"]
    assert len(mesh.vertex_groups) == 2 and mesh.parent == bpy.data.objects["rig"]
    path = str(tmp_path / "weights.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    mesh = bpy.data.objects["arm"]
    assert [g.name for g in mesh.vertex_groups] == ["upper", "lower"]
    assert mesh.parent == bpy.data.objects["rig"] and mesh.modifiers[0].type == 'ARMATURE'


def test_the_armature_modifier_goes_where_blender_puts_it(bpy):
    mesh, theirs = tube(bpy), tube(bpy, "theirs")
    for o in (mesh, theirs):
        o.modifiers.new("Bevel", 'BEVEL')
        o.modifiers.new("Subdivision", 'SUBSURF')
    arm = rig(bpy)
    blender_env.select_only([theirs, arm], arm)
    bpy.ops.object.parent_set(type='ARMATURE_AUTO')
    blender_env.select_only([mesh, arm], arm)
    bpy.ops.object.tq_parent_weights()
    blender = [(m.type, getattr(m, "object", None)) for m in theirs.modifiers]
    assert [(m.type, getattr(m, "object", None)) for m in mesh.modifiers] == blender, "the stack Ctrl+P makes"
    assert [m.type for m in mesh.modifiers].count('ARMATURE') == 1
    # Again: the existing modifier on this armature is reused, the groups refilled.
    bpy.ops.object.tq_parent_weights()
    assert [m.type for m in mesh.modifiers].count('ARMATURE') == 1
    assert [g.name for g in mesh.vertex_groups] == ["upper", "lower"]


def test_several_meshes_at_once(bpy):
    a, b = tube(bpy, "a"), tube(bpy, "b", length=1.0)
    arm = rig(bpy)
    blender_env.select_only([a, b, arm], arm)
    bpy.ops.object.tq_parent_weights(max_influences=1)
    for o in (a, b):
        assert o.parent == arm and len(o.vertex_groups) == 2
        w = group_weights(o, "upper") + group_weights(o, "lower")
        assert np.abs(w - 1.0).max() < 1e-6
        assert set(np.unique(group_weights(o, "upper"))) <= {0.0, 1.0}


def test_no_deform_bones_is_refused_and_changes_nothing(bpy):
    mesh = tube(bpy)
    arm = rig(bpy, deform=(False, False, False))
    before = snapshot(mesh.data)
    blender_env.select_only([mesh, arm], arm)
    with pytest.raises(RuntimeError, match="Armature 'rig' has no deform bones"):
        bpy.ops.object.tq_parent_weights()
    assert_unchanged(before, mesh.data)
    assert len(mesh.vertex_groups) == 0 and mesh.parent is None and len(mesh.modifiers) == 0


def test_an_infinite_coordinate_is_refused_and_changes_nothing(bpy):
    mesh = tube(bpy)
    other = tube(bpy, "ok")
    co = np.array([v.co[:] for v in mesh.data.vertices], dtype=np.float32)
    co[5, 1] = np.inf  # foreach_set: the ``co`` property would clamp it to FLT_MAX
    mesh.data.vertices.foreach_set("co", co.ravel())
    mesh.data.update()
    arm = rig(bpy)
    before = snapshot(mesh.data)
    blender_env.select_only([other, mesh, arm], arm)
    with pytest.raises(RuntimeError, match=r"Mesh 'arm': vertex 5 has a non-finite coordinate"):
        bpy.ops.object.tq_parent_weights()
    assert_unchanged(before, mesh.data)
    for o in (mesh, other):
        assert len(o.vertex_groups) == 0 and o.parent is None and len(o.modifiers) == 0, "all or nothing"


def test_nothing_selected_or_no_armature_says_why(bpy):
    mesh = tube(bpy)
    arm = rig(bpy)
    blender_env.select_only([arm], arm)
    with pytest.raises(RuntimeError, match="Select one or more meshes"):
        bpy.ops.object.tq_parent_weights()
    blender_env.select_only([mesh], mesh)
    with pytest.raises(RuntimeError, match="active object must be an armature"):
        bpy.ops.object.tq_parent_weights()
    assert len(mesh.vertex_groups) == 0


def test_the_skeleton_parents_with_tq_weights_by_default(bpy, run_op):
    bpy.ops.mesh.primitive_cylinder_add(vertices=24, depth=3.0, radius=0.3)
    obj = bpy.context.active_object
    obj.name = "cyl"
    result, reports = run_op(bpy.ops.object.tq_skeleton, create_mesh=False)
    assert result == {'FINISHED'}, reports
    rig_obj = bpy.data.objects["cyl.rig"]
    assert obj.parent == rig_obj
    assert {g.name for g in obj.vertex_groups} == {b.name for b in rig_obj.data.bones}
    total = sum(group_weights(obj, g.name) for g in obj.vertex_groups)
    assert np.abs(total - 1.0).max() < 1e-6
    # Without an armature there is nothing to parent: no error for the default.
    result, _ = run_op(bpy.ops.object.tq_skeleton, create_armature=False)
    assert result == {'FINISHED'}


def test_the_menus_offer_tq_weights(bpy, addon_module):
    menus = addon_module("ui.menus")
    assert "object.tq_parent_weights" in [e[0] for e in menus.ENTRIES]
    assert menus.parent_menu_func in bpy.types.VIEW3D_MT_object_parent._dyn_ui_initialize()
    entries = menus._PARENT_BY_TYPE['ARMATURE']
    auto = [e for e in entries if e is not None].index(("   With Automatic Weights", 'ARMATURE_AUTO', False))
    assert entries[auto + 1] is None, "With TQ Weights right after With Automatic Weights"
    assert hasattr(bpy.types, "VIEW3D_MT_tq_parent_set")


def test_the_rig_works_without_the_extension_and_for_a_linked_duplicate(bpy, tmp_path):
    """What the operator leaves is Blender's own data (groups, an Armature modifier, a parent):
    a saved file poses the same with the extension disabled, and Alt+D's linked duplicate (same
    mesh, its own modifier) follows the rig too."""
    from test_deform_production import _disabled

    mesh = tube(bpy)
    arm = rig(bpy)
    blender_env.select_only([mesh, arm], arm)
    bpy.ops.object.tq_parent_weights()
    blender_env.select_only([mesh], mesh)
    bpy.ops.object.duplicate_move_linked()
    twin = bpy.context.active_object
    assert twin.data == mesh.data and twin.modifiers[0].object == arm
    pb = arm.pose.bones["lower"]
    pb.rotation_mode = 'XYZ'
    pb.rotation_euler = (0.0, 0.0, math.radians(60))
    bpy.context.view_layer.update()
    posed = evaluated_positions(bpy, mesh)
    offset = np.array(twin.matrix_world.translation) - np.array(mesh.matrix_world.translation)
    np.testing.assert_allclose(evaluated_positions(bpy, twin), posed, atol=1e-5)
    assert np.abs(offset).max() < 1e-6  # duplicate_move_linked without a move: the same place
    path = str(tmp_path / "posed.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    with _disabled(bpy):
        bpy.ops.wm.open_mainfile(filepath=path)
        again = evaluated_positions(bpy, bpy.data.objects["arm"])
    np.testing.assert_allclose(again, posed, atol=1e-5)
