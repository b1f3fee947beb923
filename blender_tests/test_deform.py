# SPDX-License-Identifier: GPL-3.0-or-later
"""Laplacian Deform in Blender: bind / unbind / bake, posing through handles (live, animated)
and in Edit Mode, topology changes, save and reload, and errors that must leave the object
unchanged."""

import os

import numpy as np
import pytest
from blender_env import read_positions as positions
from blender_env import read_topology as corner_arrays
from support import assert_unchanged, import_obj, new_mesh_object, snapshot

F32 = 2e-6  # positions go through Blender's float32 storage


def add_caps_group(obj, frac=0.1, name="anchors"):
    """Vertex group with the lowest and highest ``frac`` of the model along y."""
    p = positions(obj.data)
    t = (p[:, 1] - p[:, 1].min()) / np.ptp(p[:, 1])
    idx = np.flatnonzero((t < frac) | (t > 1 - frac)).tolist()
    vg = obj.vertex_groups.new(name=name)
    vg.add(idx, 1.0, 'REPLACE')
    return np.array(idx)


@pytest.fixture
def cactus(bpy):
    obj = import_obj("cactus.obj")
    anchors = add_caps_group(obj)
    return obj, anchors


def reference(tqlbo, rest, mesh, weights, targets, iterations=2):
    cv, fo = corner_arrays(mesh)
    return tqlbo.DeformBinding(rest, cv, fo, weights).solve(targets, iterations=iterations)


def test_bind_records_the_rest_data_and_unbind_restores_it(bpy, run_op, cactus):
    obj, anchors = cactus
    mesh = obj.data
    rest = positions(mesh)
    result, reports = run_op(bpy.ops.object.tq_deform_bind, vertex_group="anchors")
    assert result == {'FINISHED'}
    assert reports and reports[0].startswith("Info: Bound 'cactus': 620 vertices, 123 anchors from 'anchors', 4 handles")
    st = obj.tq_deform
    assert st.bound and st.n_vertices == 620 and st.n_faces == 1236 and st.n_corners == 3708
    assert len(st.connectivity_hash) == 16 and st.n_anchors == len(anchors)
    for name in (".tq_deform_rest", ".tq_deform_weight", ".tq_deform_handle", ".tq_deform_base"):
        assert name in mesh.attributes, name
    handles = [h.target for h in st.handles]
    assert len(handles) == 4 and all(h.parent == obj for h in handles)
    # Move the mesh by hand, then unbind: the rest shape comes back, the handles go.
    mesh.vertices[5].co.x += 1.0
    result, _ = run_op(bpy.ops.object.tq_deform_unbind)
    assert result == {'FINISHED'}
    np.testing.assert_array_equal(positions(mesh), rest)
    assert not st.bound and len(st.handles) == 0
    assert not any("tq_deform_" in a.name for a in mesh.attributes)
    assert not any(o.name.startswith("cactus.handle") for o in bpy.data.objects)


def test_handles_pose_the_mesh_live(bpy, tqlbo, cactus):
    obj, anchors = cactus
    mesh = obj.data
    rest = positions(mesh)
    bpy.ops.object.tq_deform_bind(vertex_group="anchors")
    handles = [h.target for h in obj.tq_deform.handles]
    # Translating every handle translates the whole mesh (the depsgraph handler solves).
    for h in handles:
        h.location.z += 0.25
    bpy.context.view_layer.update()
    np.testing.assert_allclose(positions(mesh), rest + [0, 0, 0.25], atol=F32)
    # Turn the top-right handle: the live update is one warm-started solve; Update Pose gives
    # the full-accuracy pose, equal to a fresh tqlbo binding of the same anchors.
    right = max(handles, key=lambda h: h.location.x)
    centre = np.array(right.location)
    right.rotation_euler.z = -0.8
    bpy.context.view_layer.update()
    k = [h.target for h in obj.tq_deform.handles].index(right)
    group = [i for i in anchors.tolist() if mesh.attributes[".tq_deform_handle"].data[i].value == k]
    c, s = np.cos(-0.8), np.sin(-0.8)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    np.testing.assert_allclose(positions(mesh)[group], (rest[group] + [0, 0, 0.25] - centre) @ rz.T + centre, atol=F32)
    live = positions(mesh)
    assert np.abs(live - rest).max() > 0.1
    assert bpy.ops.object.tq_deform_update() == {'FINISHED'}
    posed = positions(mesh)
    weights = np.zeros(len(rest))
    weights[anchors] = 1
    # The handles' targets: each anchor moved with its handle.
    targets = posed[anchors]
    expect = reference(tqlbo, rest, mesh, weights, targets)
    np.testing.assert_allclose(posed, expect, atol=1e-5)
    # With the ARAP energy (the default) one warm step from the translated pose is 0.079 from the
    # 2-iteration pose on this 1.86-unit cactus (the Laplacian energy: < 0.05).
    assert np.abs(live - posed).max() < 0.1, "the live pose is far from the settled one"
    # Nothing moves while nothing changes (no feedback loop through our own writes).
    bpy.context.view_layer.update()
    np.testing.assert_array_equal(positions(mesh), posed)


def test_animated_handles_follow_frame_changes(bpy, cactus):
    obj, _ = cactus
    mesh = obj.data
    rest = positions(mesh)
    bpy.ops.object.tq_deform_bind(vertex_group="anchors")
    handles = [h.target for h in obj.tq_deform.handles]
    scene = bpy.context.scene
    for h in handles:
        h.keyframe_insert("location", frame=1)
        h.location.x += 0.3
        h.keyframe_insert("location", frame=11)
    scene.frame_set(11)
    np.testing.assert_allclose(positions(mesh), rest + [0.3, 0, 0], atol=F32)
    scene.frame_set(6)  # half way (linear interpolation of the keys is not guaranteed: bezier)
    x6 = positions(mesh)[:, 0] - rest[:, 0]
    assert 0.0 < x6.min() and x6.max() < 0.3 and np.ptp(x6) < 1e-5
    scene.frame_set(1)
    np.testing.assert_allclose(positions(mesh), rest, atol=F32)


def test_edit_mode_anchor_moves_pose_the_rest(bpy, tqlbo, cactus):
    import bmesh

    obj, anchors = cactus
    mesh = obj.data
    rest = positions(mesh)
    bpy.ops.object.tq_deform_bind(vertex_group="anchors", handles=False)
    bpy.ops.object.mode_set(mode='EDIT')
    bm = bmesh.from_edit_mesh(mesh)
    bm.verts.ensure_lookup_table()
    top = [i for i in anchors.tolist() if rest[i, 1] > 0]
    for i in top:
        bm.verts[i].co.x += 0.2
    bmesh.update_edit_mesh(mesh)
    bpy.context.view_layer.update()  # the handler solves and writes into the edit-mesh
    free = np.setdiff1d(np.arange(len(rest)), anchors)
    moved = np.array([bm.verts[i].co[:] for i in free.tolist()])
    assert np.abs(moved - rest[free]).max() > 0.05, "the free vertices did not follow"
    assert bpy.ops.object.tq_deform_update() == {'FINISHED'}
    bpy.ops.object.mode_set(mode='OBJECT')
    posed = positions(mesh)
    targets = rest[anchors].copy()
    targets[np.isin(anchors, top)] += [0.2, 0, 0]
    weights = np.zeros(len(rest))
    weights[anchors] = 1
    np.testing.assert_allclose(posed, reference(tqlbo, rest, mesh, weights, posed[anchors]), atol=1e-5)
    np.testing.assert_allclose(posed[anchors], targets, atol=F32)


def test_topology_changes_are_reported_with_counts_and_hash(bpy, run_op, cactus):
    import bmesh

    obj, _ = cactus
    mesh = obj.data
    bpy.ops.object.tq_deform_bind(vertex_group="anchors", handles=False)
    # Same counts, different faces: reverse the winding of face 0 (its corners 1 and 2 swap).
    loops = mesh.polygons[0].loop_indices
    a, b = mesh.loops[loops[1]].vertex_index, mesh.loops[loops[2]].vertex_index
    mesh.loops[loops[1]].vertex_index, mesh.loops[loops[2]].vertex_index = b, a
    mesh.update()
    before = snapshot(mesh)
    with pytest.raises(RuntimeError, match=r"same counts \(620 vertices, 1236 faces, 3708 corners\).*connectivity hash"):
        bpy.ops.object.tq_deform_update()
    assert_unchanged(before, mesh)
    assert obj.tq_deform.status_is_error and "connectivity hash" in obj.tq_deform.status
    # A deleted face changes the counts.
    bm = bmesh.new()
    bm.from_mesh(mesh)
    bm.faces.ensure_lookup_table()
    bm.faces.remove(bm.faces[3])
    bm.to_mesh(mesh)
    bm.free()
    with pytest.raises(RuntimeError, match=r"faces 1236 → 1235, corners 3708 → 3705"):
        bpy.ops.object.tq_deform_update()


def test_the_binding_survives_save_and_reload(bpy, tqlbo, cactus, tmp_path):
    obj, anchors = cactus
    rest = positions(obj.data)
    bpy.ops.object.tq_deform_bind(vertex_group="anchors")
    h = obj.tq_deform.handles[1].target
    h.location.y += 0.1
    bpy.context.view_layer.update()
    path = str(tmp_path / "bound.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["cactus"]
    assert obj.tq_deform.bound and len(obj.tq_deform.handles) == 4
    h = obj.tq_deform.handles[1].target
    assert h is not None and h.parent == obj
    h.location.y += 0.1  # the first update after loading rebuilds the factor from the file
    bpy.context.view_layer.update()
    assert bpy.ops.object.tq_deform_update() == {'FINISHED'}
    posed = positions(obj.data)
    weights = np.zeros(len(rest))
    weights[anchors] = 1
    np.testing.assert_allclose(posed, reference(tqlbo, rest, obj.data, weights, posed[anchors]), atol=1e-5)
    moved_group = [i for i in anchors.tolist() if obj.data.attributes[".tq_deform_handle"].data[i].value == 1]
    np.testing.assert_allclose(posed[moved_group] - rest[moved_group], [[0, 0.2, 0]] * len(moved_group), atol=F32)
    os.remove(path)


def test_bake_pose_into_a_shape_key(bpy, cactus):
    obj, _ = cactus
    mesh = obj.data
    rest = positions(mesh)
    bpy.ops.object.tq_deform_bind(vertex_group="anchors")
    for h in obj.tq_deform.handles:
        if h.target.location.y > 0:
            h.target.location.x -= 0.2
    bpy.context.view_layer.update()
    pose = positions(mesh)
    assert bpy.ops.object.tq_deform_bake(name="Lean") == {'FINISHED'}
    keys = mesh.shape_keys.key_blocks
    assert keys.keys() == ["Basis", "Lean"] and keys["Lean"].value == 1.0
    co = np.empty(len(rest) * 3, dtype=np.float32)
    keys["Basis"].data.foreach_get("co", co)
    np.testing.assert_array_equal(co.reshape(-1, 3), rest.astype(np.float32))
    keys["Lean"].data.foreach_get("co", co)
    np.testing.assert_array_equal(co.reshape(-1, 3), pose.astype(np.float32))
    np.testing.assert_array_equal(positions(mesh), rest)
    assert not obj.tq_deform.bound and not any(o.name.startswith("cactus.handle") for o in bpy.data.objects)
    # The evaluated mesh shows the pose.
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    np.testing.assert_allclose(positions(ev), pose, atol=F32)


def test_errors_leave_the_object_unchanged(bpy, run_op):
    obj = import_obj("cactus.obj")
    mesh = obj.data
    before = snapshot(mesh)
    # No vertex group at all: the operator is greyed out and says why.
    with pytest.raises(RuntimeError, match="Add a vertex group"):
        bpy.ops.object.tq_deform_bind()
    # An empty group.
    obj.vertex_groups.new(name="empty")
    with pytest.raises(RuntimeError, match="no vertex with a weight above 0"):
        bpy.ops.object.tq_deform_bind(vertex_group="empty")
    # A group that does not exist.
    with pytest.raises(RuntimeError, match="has no vertex group 'nope'"):
        bpy.ops.object.tq_deform_bind(vertex_group="nope")
    # Every vertex an anchor.
    obj.vertex_groups.new(name="all").add(list(range(len(mesh.vertices))), 1.0, 'REPLACE')
    with pytest.raises(RuntimeError, match="every vertex with faces is an anchor"):
        bpy.ops.object.tq_deform_bind(vertex_group="all")
    assert_unchanged(before, mesh)
    assert not obj.tq_deform.bound and len(bpy.data.objects) == 1

    # Two parts, anchors on one only.
    p = positions(mesh)
    cv, fo = corner_arrays(mesh)
    faces = [cv[fo[i]:fo[i + 1]].tolist() for i in range(len(fo) - 1)]
    n = len(p)
    two = new_mesh_object("two", np.vstack([p, p + [2, 0, 0]]).tolist(), [], faces + [[v + n for v in f] for f in faces])
    two.vertex_groups.new(name="a").add(list(range(10)), 1.0, 'REPLACE')
    before = snapshot(two.data)
    with pytest.raises(RuntimeError, match=rf"connected part of {n} vertices \(the one containing vertex {n}\) has no anchor"):
        bpy.ops.object.tq_deform_bind(vertex_group="a")
    assert_unchanged(before, two.data)

    # Shape keys, and Edit Mode.
    two.shape_key_add(name="Basis")
    with pytest.raises(RuntimeError, match="has 1 shape keys"):
        bpy.ops.object.tq_deform_bind(vertex_group="a")
    bpy.ops.object.mode_set(mode='EDIT')
    with pytest.raises(RuntimeError, match="Not available in Edit Mode"):
        bpy.ops.object.tq_deform_bind(vertex_group="a")
    bpy.ops.object.mode_set(mode='OBJECT')
    assert not two.tq_deform.bound and ".tq_deform_rest" not in two.data.attributes


def test_undo_keeps_bindings_consistent(bpy, cactus):
    obj, _ = cactus
    rest = positions(obj.data)
    bpy.ops.ed.undo_push(message="before bind")
    bpy.ops.object.tq_deform_bind(vertex_group="anchors")
    bpy.ops.ed.undo_push(message="bound")
    obj.tq_deform.handles[0].target.location.x += 0.1
    bpy.context.view_layer.update()
    bpy.ops.ed.undo_push(message="posed")
    bpy.ops.ed.undo()  # back to "bound": the mesh is at rest again, the binding still works
    obj = bpy.data.objects["cactus"]
    assert obj.tq_deform.bound
    np.testing.assert_allclose(positions(obj.data), rest, atol=F32)
    assert bpy.ops.object.tq_deform_update() == {'FINISHED'}
    np.testing.assert_allclose(positions(obj.data), rest, atol=F32)
    bpy.ops.ed.undo()  # before the bind
    obj = bpy.data.objects["cactus"]
    assert not obj.tq_deform.bound and ".tq_deform_rest" not in obj.data.attributes
