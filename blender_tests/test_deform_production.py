# SPDX-License-Identifier: GPL-3.0-or-later
"""Laplacian Deform in production (issue 11): deterministic frames (any order, after a reload,
in headless renders), baking for farms, data hygiene (renames, duplicates, hidden attributes,
old files, the extension disabled), and the defects found when it was tried as a user would.

Set-up of the issue: a 40 x 8 grid of size 4, anchors |x| > 1.85 in group "A", bound with
handles; ``h`` is the handle with the largest x.

What is compared: the add-on solves in float64 and stores float32 in the mesh. The float64
solution it keeps (``session.last_solution``) must equal a cold ``tqlbo`` solve of the same
targets (computed here from the handles' evaluated matrices) to 1e-9 of the diagonal, and the
mesh must hold that solution rounded to float32 (half a float32 ulp of the stored value, plus
the 1e-9). Frames evaluated twice must give bit-identical float32 meshes.
"""

import math
import os

import numpy as np
import pytest
from blender_env import read_positions as positions
from blender_env import read_topology as corner_arrays

ITERATIONS = 2  # the binding's default


@pytest.fixture
def grid(bpy):
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=40, y_subdivisions=8, size=4)
    obj = bpy.context.active_object
    p = positions(obj.data)
    anchors = np.flatnonzero(np.abs(p[:, 0]) > 1.85)
    obj.vertex_groups.new(name="A").add(anchors.tolist(), 1.0, 'REPLACE')
    assert bpy.ops.object.tq_deform_bind(vertex_group="A") == {'FINISHED'}
    return obj


def right_handle(obj):
    return max((h.target for h in obj.tq_deform.handles), key=lambda t: t.location.x)


def handle_attr(mesh):
    # (the name before issue 11 too, so these tests can be run against the old add-on)
    return mesh.attributes.get(".tq_deform_handle") or mesh.attributes["tq_deform_handle"]


def handle_targets(obj, rest):
    """Anchor targets from the handles' evaluated matrices (computed here, not by the add-on)."""
    import bpy

    dg = bpy.context.evaluated_depsgraph_get()
    mesh = obj.data
    n = len(mesh.vertices)
    of = np.empty(n, dtype=np.int32)
    handle_attr(mesh).data.foreach_get("value", of)
    # (np.array of a mathutils.Matrix is float32: convert before inverting)
    inv = np.linalg.inv(np.array(obj.evaluated_get(dg).matrix_world, dtype=np.float64))
    t = rest.copy()
    for k, h in enumerate(obj.tq_deform.handles):
        m = inv @ np.array(h.target.evaluated_get(dg).matrix_world, dtype=np.float64) @ np.linalg.inv(
            np.array(h.rest_matrix, dtype=np.float64).reshape(4, 4))
        if np.abs(m - np.eye(4)).max() < 1e-6:
            m = np.eye(4)  # an untouched handle: the float32 matrices' noise is snapped (documented)
        rows = of == k
        t[rows] = rest[rows] @ m[:3, :3].T + m[:3, 3]
    return t[of >= 0]


def cold_reference(tqlbo, obj, rest, binding=None):
    if binding is None:
        cv, fo = corner_arrays(obj.data)
        w = np.zeros(len(rest))
        w[anchor_indices(obj)] = 1
        binding = tqlbo.DeformBinding(rest, cv, fo, w)
    return binding.solve(handle_targets(obj, rest), iterations=ITERATIONS), binding


def anchor_indices(obj):
    of = np.empty(len(obj.data.vertices), dtype=np.int32)
    handle_attr(obj.data).data.foreach_get("value", of)
    return np.flatnonzero(of >= 0)


def assert_float32_of(stored, exact):
    """``stored`` (float32 read from the mesh) is ``exact`` rounded to float32: the add-on's float64
    solution is within 1e-9 of the diagonal of ``exact`` (checked separately), and rounding it to
    float32 moves each value by at most half a float32 ulp of the stored value."""
    diag = float(np.linalg.norm(np.ptp(exact, axis=0)))
    half_ulp = 0.5 * np.spacing(np.abs(stored).astype(np.float32)).astype(np.float64)
    err = np.abs(stored - exact)
    excess = err - (half_ulp + 1e-9 * diag)
    assert (excess <= 0).all(), (f"stored positions differ from the cold solve by {err.max():.3g} "
                                 f"(more than float32 rounding by {excess.max():.3g})")


def key_rotation(bpy, h, frames=20, angle=-120.0):
    h.rotation_euler.y = 0.0
    h.keyframe_insert("rotation_euler", index=1, frame=1)
    h.rotation_euler.y = math.radians(angle)
    h.keyframe_insert("rotation_euler", index=1, frame=frames)
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = 1, frames


def check_frame(bpy, tqlbo, addon_module, obj, rest, binding, frame):
    session = addon_module("deform.session")
    ref, _ = cold_reference(tqlbo, obj, rest, binding)
    assert_float32_of(positions(obj.data), ref)
    last, cold = session.last_solution(obj)
    diag = float(np.linalg.norm(np.ptp(rest, axis=0)))
    assert cold, f"frame {frame}: the pose is a warm-started preview"
    assert np.abs(last - ref).max() <= 1e-9 * diag, f"frame {frame}: {np.abs(last - ref).max() / diag:.3g} of the diagonal"
    assert_float32_of(positions(obj.data), ref)
    return ref


def test_frames_are_exact_in_any_order_after_a_reload_and_in_headless_renders(bpy, tqlbo, addon_module, grid, tmp_path):
    """Defect 1 (history-dependent poses in Live Solve Fast) and deliverable 2."""
    obj = grid
    scene = bpy.context.scene
    rest = positions(obj.data)
    h = right_handle(obj)
    key_rotation(bpy, h)
    scene.frame_set(1)
    path = str(tmp_path / "anim.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    _, binding = cold_reference(tqlbo, obj, rest)
    poses = {}
    for f in range(1, 21):  # in order
        scene.frame_set(f)
        poses[f] = check_frame(bpy, tqlbo, addon_module, obj, rest, binding, f)
    assert np.abs(poses[15] - rest).max() > 0.5, "the keyed rotation did not bend the grid"
    for f in range(20, 0, -1):  # backwards, back to rest
        scene.frame_set(f)
        np.testing.assert_array_equal(positions(obj.data), poses[f].astype(np.float32))
    assert_float32_of(positions(obj.data), rest)
    # Reopen and jump (the issue: stepping 1→15 vs jumping to 15 differed by 0.095 units).
    for order in ([15], [7, 19, 2, 15]):
        bpy.ops.wm.open_mainfile(filepath=path)
        obj = bpy.data.objects["Grid"]
        for f in order:
            bpy.context.scene.frame_set(f)
            check_frame(bpy, tqlbo, addon_module, obj, rest, binding, f)
            np.testing.assert_array_equal(positions(obj.data), poses[f].astype(np.float32))
    # An unrelated depsgraph update after opening does not move the saved pose.
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["Grid"]
    before = positions(obj.data)
    bpy.data.objects.new("unrelated", None)
    bpy.context.view_layer.update()
    np.testing.assert_array_equal(positions(obj.data), before)

    # Headless animation render (Workbench, tiny): every rendered frame's mesh is the cold pose,
    # and the file is left at the pose of its current frame (rest, frame 1), not the last frame.
    scene = bpy.context.scene
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    scene.collection.objects.link(cam)
    cam.location = (0, -9, 6)
    cam.rotation_euler = (math.radians(55), 0, 0)
    scene.camera = cam
    scene.render.engine = 'BLENDER_WORKBENCH'
    scene.render.resolution_x = scene.render.resolution_y = 48
    scene.render.filepath = str(tmp_path / "frame_")
    seen = {}

    def record(sc, *_args):
        session = addon_module("deform.session")
        seen[sc.frame_current] = (positions(bpy.data.objects["Grid"].data), session.last_solution(bpy.data.objects["Grid"]))

    bpy.app.handlers.render_post.append(record)
    try:
        scene.frame_set(1)
        bpy.ops.render.render(animation=True)
        for f in (17, 4):  # a farm node rendering single frames, out of order
            scene.frame_start = scene.frame_end = f
            bpy.ops.render.render(animation=True)
    finally:
        bpy.app.handlers.render_post.remove(record)
    assert sorted(seen) == list(range(1, 21))
    diag = float(np.linalg.norm(np.ptp(rest, axis=0)))
    for f, (stored, (last, cold)) in seen.items():
        assert cold and np.abs(last - poses[f]).max() <= 1e-9 * diag, f"rendered frame {f}"
        assert_float32_of(stored, poses[f])
    assert len([n for n in os.listdir(tmp_path) if n.startswith("frame_")]) == 20
    assert scene.frame_current == 1
    assert_float32_of(positions(bpy.data.objects["Grid"].data), rest)
    # What the render *drew* is that pose: the same mesh written by hand (Live off, no handler
    # involved) renders the same pixels; frame 1 (rest) looks different.
    obj = bpy.data.objects["Grid"]
    obj.tq_deform.live = False
    scene.frame_start, scene.frame_end = 1, 20
    scene.frame_set(15)
    obj.data.attributes["position"].data.foreach_set("vector", poses[15].astype(np.float32).ravel())
    obj.data.update()
    scene.render.filepath = str(tmp_path / "still15.png")
    bpy.ops.render.render(write_still=True)

    def pixels(name):
        img = bpy.data.images.load(str(tmp_path / name))
        px = np.array(img.pixels[:])
        bpy.data.images.remove(img)
        return px

    still = pixels("still15.png")
    np.testing.assert_array_equal(pixels("frame_0015.png"), still)
    assert np.abs(pixels("frame_0001.png") - still).max() > 0.1


def test_a_settled_drag_equals_the_cold_pose(bpy, tqlbo, addon_module, grid, monkeypatch):
    """Only an interactive drag may warm-start (Fast); the settle replaces it by the cold pose."""
    frame_eval, session = addon_module("core.frame_eval"), addon_module("deform.session")
    obj = grid
    rest = positions(obj.data)
    monkeypatch.setattr(frame_eval, "interactive", lambda: True)  # as if a window were open
    h = right_handle(obj)
    for step in range(1, 6):
        h.rotation_euler.y = math.radians(-20.0 * step)
        bpy.context.view_layer.update()
    last, cold = session.last_solution(obj)
    ref, _ = cold_reference(tqlbo, obj, rest)
    assert not cold and np.abs(last - ref).max() > 1e-6, "the drag preview should be the warm-started solve"
    session.settle(obj)  # what the idle timer does once the motion stops
    last, cold = session.last_solution(obj)
    assert cold and np.abs(last - ref).max() <= 1e-9 * 4
    assert_float32_of(positions(obj.data), ref)
    # A frame change never keeps a preview, even when nothing moved since.
    h.rotation_euler.y = math.radians(-110.0)
    bpy.context.view_layer.update()
    assert not session.last_solution(obj)[1]
    bpy.context.scene.frame_set(bpy.context.scene.frame_current)
    assert session.last_solution(obj)[1]


def duplicate(bpy, obj, linked):
    bpy.ops.object.select_all(action='DESELECT')
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.duplicate(linked=linked)
    return bpy.context.active_object


@pytest.mark.parametrize("linked", [True, False])
def test_a_duplicate_is_a_copy_not_a_second_driver(bpy, grid, linked, tmp_path):
    """Defect 2: a linked duplicate bound two objects to one mesh (and a plain one followed the
    original's handles after a reload)."""
    obj = grid
    h = right_handle(obj)
    h.location.z += 0.3
    bpy.context.view_layer.update()
    posed = positions(obj.data)
    dup = duplicate(bpy, obj, linked)
    assert (dup.data == obj.data) == linked
    dup.location.x += 3.5  # moving the duplicate must not pose the shared mesh
    bpy.context.view_layer.update()
    np.testing.assert_array_equal(positions(obj.data), posed)
    assert dup.tq_deform.status_is_error and "is a copy" in dup.tq_deform.status
    dup_before = positions(dup.data)
    # The original keeps posing; the copy does not follow (its own mesh, when not linked).
    h.location.z += 0.3
    bpy.context.view_layer.update()
    assert obj.tq_deform.status.startswith("Posed") and np.abs(positions(obj.data) - posed).max() > 0.2
    if not linked:
        np.testing.assert_array_equal(positions(dup.data), dup_before)
    path = str(tmp_path / "dup.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj, dup = bpy.data.objects["Grid"], bpy.data.objects["Grid.001"]
    posed = positions(obj.data)
    dup_before = positions(dup.data)
    dup.location.x += 3.5  # after the reload too (the issue: it dragged the original's mesh)
    bpy.context.view_layer.update()
    np.testing.assert_array_equal(positions(obj.data), posed)
    np.testing.assert_array_equal(positions(dup.data), dup_before)
    right_handle(obj).location.z -= 0.6
    bpy.context.view_layer.update()
    assert np.abs(positions(obj.data) - posed).max() > 0.2, "the original stopped posing after the reload"
    if not linked:
        np.testing.assert_array_equal(positions(dup.data), dup_before)
    # Unbinding the copy leaves the original bound with its rest data and handles.
    bpy.context.view_layer.objects.active = dup
    assert bpy.ops.object.tq_deform_unbind() == {'FINISHED'}
    assert obj.tq_deform.bound and ".tq_deform_rest" in obj.data.attributes
    assert all(h.target is not None for h in obj.tq_deform.handles)
    right_handle(obj).location.z += 0.6
    bpy.context.view_layer.update()
    np.testing.assert_allclose(positions(obj.data), posed, atol=2e-6)


def test_a_linked_duplicate_of_a_handleless_binding_poses_neither(bpy, tmp_path):
    """Without handles nothing says which object is the original: neither poses (the same
    outcome whatever the iteration order), and each says why."""
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=40, y_subdivisions=8, size=4)
    obj = bpy.context.active_object
    p = positions(obj.data)
    obj.vertex_groups.new(name="A").add(np.flatnonzero(np.abs(p[:, 0]) > 1.85).tolist(), 1.0, 'REPLACE')
    bpy.ops.object.tq_deform_bind(vertex_group="A", handles=False)
    dup = duplicate(bpy, obj, True)
    for o in (obj, dup):
        bpy.context.view_layer.objects.active = o
        with pytest.raises(RuntimeError, match=r"is bound in 2 objects \('Grid', 'Grid.001'; a linked duplicate\?\)"):
            bpy.ops.object.tq_deform_update()
    bpy.context.view_layer.objects.active = dup
    bpy.ops.object.tq_deform_unbind()
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.object.tq_deform_update() == {'FINISHED'}


def test_renaming_the_object_and_a_handle_keeps_posing(bpy, grid):
    """Defect 3: renaming silently stopped posing (name caches and the handles' name mark)."""
    obj = grid
    h = right_handle(obj)
    obj.name = "Renamed"
    h.name = "my handle"
    before = positions(obj.data)
    h.location.z += 0.4
    bpy.context.view_layer.update()
    assert np.abs(positions(obj.data) - before).max() > 0.3
    assert obj.tq_deform.status.startswith("Posed") and not obj.tq_deform.status_is_error
    assert "tq_deform_handle_of" not in h and h.tq_deform.handle_owner == obj
    n_objects = len(bpy.data.objects)
    assert bpy.ops.object.tq_deform_unbind() == {'FINISHED'}
    assert len(bpy.data.objects) == n_objects - 2, "unbind left the handle empties behind"


def test_all_negative_scale_keeps_handle_translations(bpy, grid):
    """Defect 4: ``_extent`` divided by max(obj.scale) (negative), so every move looked like noise."""
    obj = grid
    obj.scale = (-1, -1, -1)
    bpy.context.view_layer.update()
    h = right_handle(obj)
    before = positions(obj.data)
    h.location.z += 0.25
    bpy.context.view_layer.update()
    moved = positions(obj.data) - before
    rows = anchor_indices(obj)
    right = rows[before[rows, 0] > 0]
    np.testing.assert_allclose(moved[right], [[0, 0, 0.25]] * len(right), atol=2e-6)


def test_shape_keys_after_bind_are_refused(bpy, grid):
    """Defect 5: the TQ stack and the family operator added shape keys that hid the pose."""
    obj = grid
    with pytest.raises(RuntimeError, match="is bound for Laplacian Deform: shape keys would hide its pose"):
        bpy.ops.object.tq_stack_add(kind='SMOOTH')
    with pytest.raises(RuntimeError, match="is bound for Laplacian Deform"):
        bpy.ops.object.tq_shape_family()
    assert obj.data.shape_keys is None
    # Keys added by Blender itself: the status says so and nothing is written.
    obj.shape_key_add(name="Basis")
    before = positions(obj.data)
    right_handle(obj).location.z += 0.3
    bpy.context.view_layer.update()
    np.testing.assert_array_equal(positions(obj.data), before)
    assert obj.tq_deform.status_is_error and "got 1 shape keys after Bind" in obj.tq_deform.status


def test_a_deleted_handle_is_reported_and_the_mesh_kept(bpy, grid):
    """Defect 6 (deleting a posed handle snapped its anchors back silently) and the bad-input line."""
    obj = grid
    h = right_handle(obj)
    h.location.z += 0.3
    bpy.context.view_layer.update()
    posed = positions(obj.data)
    bpy.data.objects.remove(h, do_unlink=True)
    bpy.context.view_layer.update()
    bpy.context.scene.frame_set(3)
    np.testing.assert_array_equal(positions(obj.data), posed)
    st = obj.tq_deform
    assert st.status_is_error and "was deleted: its" in st.status and "left as it was" in st.status
    with pytest.raises(RuntimeError, match="was deleted"):
        bpy.ops.object.tq_deform_update()


def test_bad_input_leaves_the_mesh_as_it_was(bpy, grid, tmp_path):
    """NaN from a driver, topology changed since bind, anchors removed: a status, nothing written."""
    import bmesh

    obj = grid
    h = right_handle(obj)
    h.location.z += 0.2
    bpy.context.view_layer.update()
    posed = positions(obj.data)
    # NaN reaching a handle (Blender 5.0 replaces a driver's NaN result by 0 itself, printing
    # "driver ... evaluates to 'nan'"; a script or an imported keyframe can still set one).
    h.location.z = float("nan")
    bpy.context.view_layer.update()
    bpy.context.scene.frame_set(2)
    np.testing.assert_array_equal(positions(obj.data), posed)
    assert obj.tq_deform.status_is_error and "non-finite transform" in obj.tq_deform.status
    h.location.z = 0.5
    bpy.context.view_layer.update()
    assert not obj.tq_deform.status_is_error
    posed = positions(obj.data)
    # Topology changed since bind (a face deleted): the frame change reports it.
    bm = bmesh.new()
    bm.from_mesh(obj.data)
    bm.faces.ensure_lookup_table()
    bm.faces.remove(bm.faces[5])
    bm.to_mesh(obj.data)
    bm.free()
    before = positions(obj.data)
    h.location.z += 0.1
    bpy.context.scene.frame_set(4)
    np.testing.assert_array_equal(positions(obj.data), before)
    assert "the topology changed since bind" in obj.tq_deform.status
    # Anchors removed: the saved anchor weights are gone (say, an attribute cleanup after a reload).
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=40, y_subdivisions=8, size=4)
    obj = bpy.context.active_object
    p = positions(obj.data)
    obj.vertex_groups.new(name="A").add(np.flatnonzero(np.abs(p[:, 0]) > 1.85).tolist(), 1.0, 'REPLACE')
    bpy.ops.object.tq_deform_bind(vertex_group="A")
    path = str(tmp_path / "anchors.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["Grid"]
    obj.data.attributes.remove(obj.data.attributes[".tq_deform_weight"])
    before = positions(obj.data)
    right_handle(obj).location.z += 0.3
    bpy.context.view_layer.update()
    np.testing.assert_array_equal(positions(obj.data), before)
    assert obj.tq_deform.status_is_error and "lost the attribute '.tq_deform_weight'" in obj.tq_deform.status


def _disabled(bpy):
    import addon_utils
    import blender_env

    class Off:
        def __enter__(self):
            addon_utils.disable(blender_env.ADDON_MODULE, default_set=True)
            return self

        def __exit__(self, *exc):
            addon_utils.enable(blender_env.ADDON_MODULE, default_set=True)
            assert blender_env.ADDON_MODULE in bpy.context.preferences.addons

    return Off()


def test_bake_range_plays_without_the_extension(bpy, grid, tmp_path, capfd):
    """Deliverable 4: the baked point cache gives the live frames with the extension disabled."""
    obj = grid
    scene = bpy.context.scene
    key_rotation(bpy, right_handle(obj), frames=12, angle=-90.0)
    live = {}
    for f in range(1, 13):
        scene.frame_set(f)
        live[f] = positions(obj.data).astype(np.float32)
    scene.frame_set(5)
    cache = str(tmp_path / "grid.pc2")
    assert bpy.ops.object.tq_deform_bake_range(frame_start=1, frame_end=12, filepath=cache) == {'FINISHED'}
    assert obj.modifiers[0].type == 'MESH_CACHE' and not obj.tq_deform.live
    assert os.path.getsize(cache) == 32 + 12 * len(obj.data.vertices) * 12
    np.testing.assert_array_equal(positions(obj.data), live[5])  # back at the frame it started from
    path = str(tmp_path / "baked.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    with _disabled(bpy):
        capfd.readouterr()
        bpy.ops.wm.open_mainfile(filepath=path)
        obj = bpy.data.objects["Grid"]
        assert not hasattr(obj, "tq_deform")
        for f in (12, 3, 7, 1, 9):
            bpy.context.scene.frame_set(f)
            ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
            np.testing.assert_array_equal(positions(ev, np.float32), live[f], err_msg=f"frame {f}")
        err = capfd.readouterr().err
        assert "Error" not in err and "Traceback" not in err, err
    # A relative path needs a saved file; a missing folder is named.
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=4, y_subdivisions=4, size=4)
    small = bpy.context.active_object
    small.vertex_groups.new(name="A").add([0, 1], 1.0, 'REPLACE')
    bpy.ops.object.tq_deform_bind(vertex_group="A")
    with pytest.raises(RuntimeError, match="save the file first"):
        bpy.ops.object.tq_deform_bake_range(filepath="//x.pc2")
    with pytest.raises(RuntimeError, match="does not exist"):
        bpy.ops.object.tq_deform_bake_range(filepath=str(tmp_path / "nope" / "x.pc2"))
    assert len(small.modifiers) == 0


def test_a_bound_file_opens_cleanly_without_the_extension(bpy, grid, tmp_path, capfd):
    obj = grid
    right_handle(obj).location.z += 0.4
    bpy.context.view_layer.update()
    posed = positions(obj.data)
    path = str(tmp_path / "bound.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    with _disabled(bpy):
        capfd.readouterr()
        bpy.ops.wm.open_mainfile(filepath=path)
        obj = bpy.data.objects["Grid"]
        np.testing.assert_array_equal(positions(obj.data), posed)
        bpy.context.scene.frame_set(7)
        ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
        np.testing.assert_array_equal(positions(ev), posed)
        err = capfd.readouterr().err
        assert "Error" not in err and "Traceback" not in err, err
    # Enabled again, the same file poses on.
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["Grid"]
    right_handle(obj).location.z -= 0.4
    bpy.context.view_layer.update()
    assert np.abs(positions(obj.data) - posed).max() > 0.3


def test_attributes_are_hidden_and_old_files_migrate(bpy, grid, tmp_path):
    """Internal attributes carry Blender's leading dot; files with the old names, the name mark on
    the handles and the bind id as a custom property still pose, and are migrated."""
    obj = grid
    mesh = obj.data
    assert not [a.name for a in mesh.attributes if a.name.startswith("tq_")]
    # Make it look like a file of the previous version.
    for name in (".tq_deform_rest", ".tq_deform_weight", ".tq_deform_handle", ".tq_deform_base"):
        mesh.attributes[name].name = name[1:]
    obj["tq_deform_bind_id"] = obj.tq_deform.bind_id
    obj.tq_deform.bind_id = ""
    for h in obj.tq_deform.handles:
        h.target["tq_deform_handle_of"] = obj.name
        h.target.tq_deform.handle_owner = None
    path = str(tmp_path / "old.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["Grid"]
    before = positions(obj.data)
    right_handle(obj).location.z += 0.3
    bpy.context.view_layer.update()
    assert np.abs(positions(obj.data) - before).max() > 0.2 and not obj.tq_deform.status_is_error
    names = {a.name for a in obj.data.attributes}
    assert {".tq_deform_rest", ".tq_deform_weight", ".tq_deform_handle", ".tq_deform_base"} <= names
    assert not names & {"tq_deform_rest", "tq_deform_weight", "tq_deform_handle", "tq_deform_base"}
    assert obj.tq_deform.bind_id and "tq_deform_bind_id" not in obj
    assert all(h.target.tq_deform.handle_owner == obj for h in obj.tq_deform.handles)


def test_renders_write_only_when_blender_allows_it(bpy, addon_module, grid, monkeypatch):
    """With an interface thread, a render writes the pose only with the interface locked (the
    documented rule); unlocked, nothing is written and the panel note says why."""
    frame_eval, session = addon_module("core.frame_eval"), addon_module("deform.session")
    obj = grid
    scene = bpy.context.scene
    key_rotation(bpy, right_handle(obj), frames=10, angle=-60.0)
    scene.frame_set(1)
    rest = positions(obj.data)
    monkeypatch.setattr(frame_eval, "headless", lambda: False)
    monkeypatch.setattr(frame_eval, "rendering", lambda: True)
    assert scene.render.use_lock_interface, "Bind turns the render lock on"
    scene.render.use_lock_interface = False
    scene.frame_set(6)
    np.testing.assert_array_equal(positions(obj.data), rest)
    assert "Lock Interface" in session.note(obj)
    scene.render.use_lock_interface = True
    scene.frame_set(6)
    assert np.abs(positions(obj.data) - rest).max() > 0.2  # the frame's pose was written (0.29 with ARAP)
    # No depsgraph-update writes while a render runs, whatever the lock.
    before = positions(obj.data)
    right_handle(obj).location.z += 0.5
    bpy.context.view_layer.update()
    np.testing.assert_array_equal(positions(obj.data), before)


def test_undo_of_a_pose_restores_that_exact_pose(bpy, tqlbo, addon_module, grid):
    """Defect 1 (last symptom): undo restored a different pose."""
    obj = grid
    rest = positions(obj.data)
    bpy.ops.ed.undo_push(message="bound")
    h = right_handle(obj)
    h.rotation_euler.y = math.radians(-70)
    bpy.context.view_layer.update()
    pose_a = positions(obj.data)
    bpy.ops.ed.undo_push(message="pose A")
    h.rotation_euler.y = math.radians(-20)
    bpy.context.view_layer.update()
    bpy.ops.ed.undo_push(message="pose B")
    bpy.ops.ed.undo()
    obj = bpy.data.objects["Grid"]
    np.testing.assert_array_equal(positions(obj.data), pose_a)
    bpy.context.view_layer.update()
    assert bpy.ops.object.tq_deform_update() == {'FINISHED'}
    ref, _ = cold_reference(tqlbo, obj, rest)
    assert_float32_of(positions(obj.data), ref)
    np.testing.assert_array_equal(positions(obj.data), pose_a)


def test_frames_are_exact_on_a_real_model_in_any_order(bpy, tqlbo, addon_module):
    """The determinism rule on the thesis's cactus (Fig. 5-5): the top handles turn 70° over 10
    frames; frames out of order and repeated give the cold solve of their own pose."""
    from support import import_obj

    obj = import_obj("cactus.obj")
    p = positions(obj.data)
    t = (p[:, 1] - p[:, 1].min()) / np.ptp(p[:, 1])
    obj.vertex_groups.new(name="caps").add(np.flatnonzero((t < 0.1) | (t > 0.9)).tolist(), 1.0, 'REPLACE')
    assert bpy.ops.object.tq_deform_bind(vertex_group="caps") == {'FINISHED'}
    rest = positions(obj.data)
    top = [h.target for h in obj.tq_deform.handles if h.target.location.y > 0]
    for h in top:
        h.keyframe_insert("rotation_euler", index=2, frame=1)
        h.rotation_euler.z = math.radians(-70)
        h.keyframe_insert("rotation_euler", index=2, frame=10)
    scene = bpy.context.scene
    _, binding = cold_reference(tqlbo, obj, rest)
    seen = {}
    for f in (10, 3, 7, 1, 4, 10, 3):
        scene.frame_set(f)
        x = check_frame(bpy, tqlbo, addon_module, obj, rest, binding, f)
        if f in seen:
            np.testing.assert_array_equal(positions(obj.data), seen[f])
        seen[f] = positions(obj.data)
    assert np.abs(seen[10] - rest).max() > 0.1
    assert x is not None


def test_the_panel_draws_every_state(bpy, addon_module, grid, tmp_path):
    from test_smooth_ui import Drawn

    Panel = addon_module("ui.deform").DATA_PT_tq_deform
    obj = grid
    ctx = bpy.context

    def labels():
        d = Drawn()
        Panel.draw(d, ctx)
        return d.log, [e[1] for e in d.log if e[0] == "label"]

    log, text = labels()
    assert ("operator", "object.tq_deform_bake_range") in log and ("prop", "live_solve") in log
    assert not any("Lock Interface" in t for t in text)
    bpy.context.scene.render.use_lock_interface = False
    assert any("Lock Interface" in t for t in labels()[1])
    dup = duplicate(bpy, obj, True)
    dup.location.x += 1
    bpy.context.view_layer.update()
    assert any("is a copy" in t for t in labels()[1])
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.tq_deform_bake_range(frame_start=1, frame_end=3, filepath=str(tmp_path / "p.pc2"))
    assert any(t.startswith("Baked 1–3") for t in labels()[1])
    bpy.ops.object.tq_deform_unbind()
    log, _ = labels()
    assert ("operator", "object.tq_deform_bind") in log


def _edge_strain_p99(obj, rest, x):
    cv, fo = corner_arrays(obj.data)
    nxt = np.arange(len(cv)) + 1
    nxt[fo[1:] - 1] = fo[:-1]
    l0 = np.linalg.norm(rest[cv] - rest[cv[nxt]], axis=1)
    return float(np.percentile(np.abs(np.linalg.norm(x[cv] - x[cv[nxt]], axis=1) / l0 - 1.0), 99))


def test_the_energy_reaches_the_binding_and_a_change_rebuilds_it(bpy, tqlbo, addon_module, grid, tmp_path):
    """The Energy setting (ARAP default / Laplacian): Bind passes it to ``tqlbo.DeformBinding``,
    changing it on a bound object rebuilds the binding and re-poses with it (no re-bind by hand),
    it is saved with the file, and each pose equals a cold solve of a fresh binding of that
    energy. The two energies give clearly different bends (ARAP keeps edge lengths better)."""
    session = addon_module("deform.session")
    obj = grid
    st = obj.tq_deform
    rest = positions(obj.data)
    diag = float(np.linalg.norm(np.ptp(rest, axis=0)))
    assert st.energy == 'ARAP' and session.cached(obj).binding.info["energy"] == "arap"
    h = right_handle(obj)
    h.rotation_euler.y = math.radians(-60)
    bpy.context.view_layer.update()
    cv, fo = corner_arrays(obj.data)
    w = np.zeros(len(rest))
    w[anchor_indices(obj)] = 1
    targets = handle_targets(obj, rest)
    ref = {e: tqlbo.DeformBinding(rest, cv, fo, w, energy=e).solve(targets, iterations=ITERATIONS)
           for e in ("arap", "laplacian")}
    poses = {}
    for energy in ('ARAP', 'LAPLACIAN', 'ARAP', 'LAPLACIAN'):
        st.energy = energy  # a script's change: no operator, no explicit update call but the depsgraph's
        bpy.context.view_layer.update()
        b = session.cached(obj).binding
        assert b.info["energy"] == energy.lower()
        last, cold = session.last_solution(obj)
        assert cold
        err = np.abs(last - ref[energy.lower()]).max() / diag
        assert err <= 1e-9, f"{energy}: {err:.3g} of the diagonal from the cold solve"
        assert_float32_of(positions(obj.data), ref[energy.lower()])
        assert st.status.startswith("Posed") and not st.status_is_error, st.status
        poses.setdefault(energy, positions(obj.data))
        np.testing.assert_array_equal(positions(obj.data), poses[energy])  # back and forth: the same pose
    apart = np.abs(poses['ARAP'] - poses['LAPLACIAN']).max() / diag
    assert apart > 0.01, f"the energies give the same pose ({apart:.3g} of the diagonal apart)"
    s_arap, s_lap = _edge_strain_p99(obj, rest, poses['ARAP']), _edge_strain_p99(obj, rest, poses['LAPLACIAN'])
    assert s_arap < 0.7 * s_lap, (s_arap, s_lap)

    # Saved with the file; the rebuilt binding after loading has the saved energy.
    path = str(tmp_path / "energy.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["Grid"]
    assert obj.tq_deform.energy == 'LAPLACIAN'
    assert bpy.ops.object.tq_deform_update() == {'FINISHED'}
    assert session.cached(obj).binding.info["energy"] == "laplacian"
    assert_float32_of(positions(obj.data), ref["laplacian"])

    # Bind itself with the Laplacian energy.
    assert bpy.ops.object.tq_deform_unbind() == {'FINISHED'}
    assert bpy.ops.object.tq_deform_bind(vertex_group="A", energy='LAPLACIAN') == {'FINISHED'}
    assert obj.tq_deform.energy == 'LAPLACIAN' and session.cached(obj).binding.info["energy"] == "laplacian"
