# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender's own operators on an object with TQ steps (issue 21): each works as on an object
without a step, and the result is what the stack showed — the evaluated mesh equals the stack
done by hand (``stack_support.hand_chain``) within 1e-5 of the diagonal. Also TQ Apply as
Blender's Apply, bad input under a step, and no TQ data left behind."""

import os
import re

import numpy as np
import pytest
from scipy.spatial import cKDTree
from smooth_support import noisy_quad_cube, positions32
from stack_support import assert_shows_its_chain, build_chain, chain_of, diag, evaluated, hand_chain, tq_data_counts
from support import new_mesh_object

CHAIN = [('SUBSURF', 1), ('TQ', 0.5), ('SUBSURF', 1), ('TQ', -20.0), ('MIRROR', None)]


def _object(bpy, name="cube", chain=CHAIN):
    obj = noisy_quad_cube(4, noise=0.02, name=name)
    obj.location.x = 1.5  # Mirror (about the object's origin) keeps the halves apart
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    build_chain(bpy, obj, chain)
    return obj


def _only_selected(bpy, *objs):
    for o in bpy.context.view_layer.objects:
        o.select_set(o in objs)
    bpy.context.view_layer.objects.active = objs[0]


def _world(obj, local):
    m = np.array(obj.matrix_world, dtype=np.float64)
    return (local.astype(np.float64) @ m[:3, :3].T + m[:3, 3]).astype(np.float32)


def test_no_hidden_object_shares_the_mesh(bpy, tqlbo):
    obj = _object(bpy)
    assert obj.data.users == 1
    helpers, meshes, probes = tq_data_counts(bpy)
    assert (helpers, meshes, probes) == (2, 2, [])
    assert all(len(o.data.vertices) > 0 for o in bpy.data.objects if o.get("tq_role") == 'HELPER')
    assert_shows_its_chain(bpy, tqlbo, obj, "as built")


def test_modifier_apply_below_the_steps(bpy, tqlbo, run_op):
    """Blender's Apply of the Mirror below both steps: Blender applies it to the plain mesh (its
    warning: not first) and the stack then shows its new chain."""
    obj = _object(bpy)
    _only_selected(bpy, obj)
    result, reports = run_op(bpy.ops.object.modifier_apply, modifier="MIRROR")
    assert result == {'FINISHED'}
    assert any("not first" in r for r in reports), reports  # Blender's own words, as without a step
    assert [m.type for m in obj.modifiers] == ['SUBSURF', 'NODES', 'SUBSURF', 'NODES']
    assert chain_of(obj) == CHAIN[:-1]
    assert_shows_its_chain(bpy, tqlbo, obj, "Mirror applied")


def test_modifier_apply_above_and_between_the_steps_top_down(bpy, tqlbo):
    """Applying the stack top down with Blender's own Apply — the Subdivision above, the first
    step, the Subdivision between, the second step, the Mirror below — leaves a plain mesh equal
    to what the stack showed."""
    obj = _object(bpy)
    shown = evaluated(bpy, obj)
    _only_selected(bpy, obj)
    for k in range(len(CHAIN)):
        name = obj.modifiers[0].name
        assert bpy.ops.object.modifier_apply(modifier=name) == {'FINISHED'}, name
        bpy.context.evaluated_depsgraph_get()  # the handler forgets an applied step
        assert len(obj.modifiers) == len(CHAIN) - k - 1
        if obj.modifiers:
            assert_shows_its_chain(bpy, tqlbo, obj, f"after applying {name}")
    assert not obj.tq_smooth_stack.modifiers
    assert tq_data_counts(bpy) == (0, 0, [])
    got = positions32(obj.data)
    assert got.shape == shown.shape and np.abs(got - shown).max() < 1e-5 * diag(shown)


@pytest.mark.parametrize("isolate", [False, True])
def test_transform_apply(bpy, tqlbo, isolate):
    """Ctrl+A → Rotation & Scale: the mesh takes the transform and the stack follows at once
    (no stale result); with ``isolate_users`` on a linked duplicate's shared mesh, the object gets
    its own mesh and the duplicate is untouched."""
    obj = _object(bpy, chain=[('SUBSURF', 1), ('TQ', -20.0)])
    obj.rotation_euler = (0.3, 0.2, 0.9)
    obj.scale = (2.0, 2.0, 2.0)
    bpy.context.view_layer.update()
    before = _world(obj, evaluated(bpy, obj))
    other = None
    if isolate:
        other = obj.copy()
        bpy.context.collection.objects.link(other)
        bpy.context.evaluated_depsgraph_get()
        other_before = evaluated(bpy, other)
    _only_selected(bpy, obj)
    assert bpy.ops.object.transform_apply(location=False, rotation=True, scale=True,
                                          isolate_users=isolate) == {'FINISHED'}
    assert obj.data.users == 1
    got = assert_shows_its_chain(bpy, tqlbo, obj, "transform applied")
    # A similarity does not change what the smoothing does: the world-space shape stays.
    assert np.abs(_world(obj, got) - before).max() < 1e-4 * diag(before)
    if isolate:
        assert other.data.users == 1 and other.data != obj.data
        assert evaluated(bpy, other).tobytes() == other_before.tobytes()


def _transform_apply_outcome(bpy, obj, both):
    other = obj.copy()  # a linked duplicate: the mesh has two users
    bpy.context.collection.objects.link(other)
    bpy.context.view_layer.update()
    obj.scale = (2.0, 2.0, 2.0)
    if both:
        _only_selected(bpy, obj, other)
    else:
        _only_selected(bpy, obj)
    try:
        return str(bpy.ops.object.transform_apply(location=False, rotation=True, scale=True)), other
    except RuntimeError as ex:
        return re.sub(r'"[^"]*"', '"NAME"', str(ex)), other


@pytest.mark.parametrize("both", [False, True], ids=["one-user-selected", "both-users-selected"])
def test_transform_apply_on_multi_user_data_as_without_a_step(bpy, tqlbo, both):
    """Ctrl+A on a linked duplicate's shared mesh does what it does without a TQ step: refused
    unless every user is selected (the probe of issue 16 was a user never selected, so Blender
    always refused: "Cannot apply to a multi user")."""
    plain = noisy_quad_cube(4, noise=0.02, name="cube")
    plain.modifiers.new("Sub", 'SUBSURF').levels = 1
    want, _ = _transform_apply_outcome(bpy, plain, both)
    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o)
    obj = _object(bpy, chain=[('SUBSURF', 1), ('TQ', 0.5)])
    got, other = _transform_apply_outcome(bpy, obj, both)
    assert got == want
    assert ("FINISHED" in got) == both, got
    for o in (obj, other):
        assert_shows_its_chain(bpy, tqlbo, o, f"{o.name} after Ctrl+A")


def test_convert_to_mesh(bpy, tqlbo):
    obj = _object(bpy)
    shown = evaluated(bpy, obj)
    _only_selected(bpy, obj)
    assert bpy.ops.object.convert(target='MESH') == {'FINISHED'}
    bpy.context.evaluated_depsgraph_get()
    assert len(obj.modifiers) == 0 and not obj.tq_smooth_stack.modifiers
    assert positions32(obj.data).tobytes() == shown.tobytes()
    assert tq_data_counts(bpy) == (0, 0, [])


def test_join_into_the_stack_and_the_stack_into_another(bpy, tqlbo):
    obj = _object(bpy, chain=[('SUBSURF', 1), ('TQ', -20.0)])
    plain = noisy_quad_cube(3, noise=0.01, name="plain")
    plain.location.x = 4.0
    _only_selected(bpy, obj, plain)
    assert bpy.ops.object.join() == {'FINISHED'}
    assert_shows_its_chain(bpy, tqlbo, obj, "joined into the stack")
    # The stack joined into a plain object: its steps go with its modifiers, helpers included.
    other = noisy_quad_cube(3, noise=0.01, name="other")
    _only_selected(bpy, other, obj)
    assert bpy.ops.object.join() == {'FINISHED'}
    bpy.context.evaluated_depsgraph_get()
    assert "cube" not in bpy.data.objects and len(other.modifiers) == 0
    assert tq_data_counts(bpy) == (0, 0, [])


def test_separate(bpy, tqlbo):
    obj = _object(bpy, chain=[('SUBSURF', 1), ('TQ', -20.0)])
    _only_selected(bpy, obj)
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.mesh.select_all(action='DESELECT')
    bpy.ops.object.mode_set(mode='OBJECT')
    for p in obj.data.polygons:
        p.select = p.center.z > 0.25
    bpy.ops.object.mode_set(mode='EDIT')
    assert bpy.ops.mesh.separate(type='SELECTED') == {'FINISHED'}
    bpy.ops.object.mode_set(mode='OBJECT')
    bpy.context.evaluated_depsgraph_get()
    parts = [o for o in bpy.data.objects if o.type == 'MESH' and not o.get("tq_role")]
    assert len(parts) == 2
    assert parts[0].tq_smooth_stack.modifiers[0].helper != parts[1].tq_smooth_stack.modifiers[0].helper
    for part in parts:
        assert part.data.users == 1
        assert_shows_its_chain(bpy, tqlbo, part, f"separated part {part.name}")


@pytest.mark.parametrize("linked", [False, True])
def test_duplicate_and_make_single_user(bpy, tqlbo, linked):
    obj = _object(bpy)
    _only_selected(bpy, obj)
    assert bpy.ops.object.duplicate(linked=linked) == {'FINISHED'}
    dup = bpy.context.active_object
    assert dup != obj
    bpy.context.evaluated_depsgraph_get()
    assert obj.data.users == (2 if linked else 1)
    assert dup.tq_smooth_stack.modifiers[0].helper != obj.tq_smooth_stack.modifiers[0].helper
    dup.tq_smooth_stack.modifiers[1].lambda_factor = -40.0
    for o in (obj, dup):
        assert_shows_its_chain(bpy, tqlbo, o, f"{o.name}, linked={linked}")
    if linked:
        _only_selected(bpy, dup)
        assert bpy.ops.object.make_single_user(object=True, obdata=True) == {'FINISHED'}
        assert obj.data.users == dup.data.users == 1
        assert_shows_its_chain(bpy, tqlbo, dup, "made single user")


def test_shade_smooth(bpy, tqlbo):
    obj = _object(bpy)
    shown = evaluated(bpy, obj)
    _only_selected(bpy, obj)
    assert bpy.ops.object.shade_smooth() == {'FINISHED'}
    assert all(p.use_smooth for p in obj.data.polygons)
    assert evaluated(bpy, obj).tobytes() == shown.tobytes()


def _obj_vertices(path):
    with open(path) as f:
        return np.array([[float(t) for t in line.split()[1:4]] for line in f if line.startswith("v ")])


def _imported_world(bpy, before):
    out = []
    for o in bpy.data.objects:
        if o.name not in before and o.type == 'MESH':
            out.append(_world(o, positions32(o.data)))
    return np.concatenate(out)


def _same_points(a, b, tol):
    """Every point of ``a`` has one of ``b`` within ``tol`` and the other way round (an exporter
    may split vertices along seams)."""
    assert cKDTree(b).query(a)[0].max() < tol and cKDTree(a).query(b)[0].max() < tol


@pytest.mark.parametrize("fmt", ["obj", "fbx", "gltf"])
def test_export_with_modifiers_applied_is_the_evaluated_mesh(bpy, tqlbo, tmp_path, fmt):
    import addon_utils

    obj = _object(bpy)
    shown = _world(obj, evaluated(bpy, obj))
    _only_selected(bpy, obj)
    path = str(tmp_path / f"out.{'glb' if fmt == 'gltf' else fmt}")
    tol = 1e-5 * diag(shown)
    if fmt == "obj":
        assert bpy.ops.wm.obj_export(filepath=path, apply_modifiers=True, export_selected_objects=True,
                                     forward_axis='Y', up_axis='Z') == {'FINISHED'}
        got = _obj_vertices(path)
        assert len(got) == len(shown)
        _same_points(got, shown, tol)
        return
    module = {"fbx": "io_scene_fbx", "gltf": "io_scene_gltf2"}[fmt]
    addon_utils.enable(module, default_set=True)
    if fmt == "fbx":
        assert bpy.ops.export_scene.fbx(filepath=path, use_selection=True, use_mesh_modifiers=True) == {'FINISHED'}
    else:
        assert bpy.ops.export_scene.gltf(filepath=path, use_selection=True, export_apply=True) == {'FINISHED'}
    before = set(bpy.data.objects.keys())
    if fmt == "fbx":
        bpy.ops.import_scene.fbx(filepath=path)
    else:
        bpy.ops.import_scene.gltf(filepath=path)
    got = _imported_world(bpy, before)
    _same_points(got, shown, tol)
    assert os.path.getsize(path) > 0


# --- TQ Apply as Blender's Apply ------------------------------------------------------------------


def test_tq_apply_refuses_multi_user_data_then_applies_after_make_single_user(bpy, tqlbo):
    obj = _object(bpy, chain=[('TQ', 0.5), ('SUBSURF', 1)])
    other = obj.copy()
    bpy.context.collection.objects.link(other)
    bpy.context.evaluated_depsgraph_get()
    before = positions32(obj.data).copy()
    _only_selected(bpy, obj)
    with pytest.raises(RuntimeError, match="Modifiers cannot be applied to multi-user data"):
        bpy.ops.object.tq_stack_apply(index=0)
    assert positions32(obj.data).tobytes() == before.tobytes() and len(obj.tq_smooth_stack.modifiers) == 1
    shown = evaluated(bpy, obj)
    assert bpy.ops.object.make_single_user(object=True, obdata=True) == {'FINISHED'}
    assert bpy.ops.object.tq_stack_apply(index=0) == {'FINISHED'}
    assert not obj.tq_smooth_stack.modifiers and [m.type for m in obj.modifiers] == ['SUBSURF']
    assert np.abs(evaluated(bpy, obj) - shown).max() < 1e-5 * diag(shown)
    assert evaluated(bpy, other).shape == shown.shape, "the former duplicate keeps its own step"


@pytest.mark.parametrize("group", [False, True], ids=["whole", "vertex-group"])
def test_tq_apply_of_a_step_that_is_not_first_works_on_the_mesh_as_blender_does(bpy, tqlbo, run_op, group):
    """Blender's Apply of a modifier that is not first runs it on the mesh itself, ignoring the
    modifiers above, and says so; TQ Apply of the step under a Subdivision does the same: the
    mesh becomes tqlbo.smooth of the mesh (its vertex group as the mesh holds it)."""
    obj = _object(bpy, chain=[('SUBSURF', 1), ('TQ', 0.5), ('SUBSURF', 1)])
    mesh = obj.data
    p = positions32(mesh).astype(np.float64)
    cv, fo = np.empty(len(mesh.loops), np.int32), np.empty(len(mesh.polygons) + 1, np.int32)
    mesh.attributes[".corner_vert"].data.foreach_get("value", cv)
    mesh.polygons.foreach_get("loop_start", fo[:-1])
    fo[-1] = len(cv)
    weights = None
    if group:
        weights = np.clip((p[:, 0] - p[:, 0].min()) / np.ptp(p[:, 0]), 0.0, 1.0)
        vg = obj.vertex_groups.new(name="ramp")
        for i, w in enumerate(weights):
            vg.add([i], float(w), 'REPLACE')
        weights = weights.astype(np.float32).astype(np.float64)  # a vertex group holds float32
        obj.tq_smooth_stack.modifiers[0].vertex_group = "ramp"
    want = tqlbo.smooth(p, cv, fo, weights=weights, lambda_factor=0.5, lambda_border=0.0, iterations=1,
                        use_volume_preserve=True).astype(np.float32)
    _only_selected(bpy, obj)
    result, reports = run_op(bpy.ops.object.tq_stack_apply, index=0)
    assert result == {'FINISHED'}
    assert any("not first" in r for r in reports), reports  # Blender's own note
    assert not obj.tq_smooth_stack.modifiers and [m.type for m in obj.modifiers] == ['SUBSURF', 'SUBSURF']
    assert np.abs(positions32(obj.data) - want).max() <= 1e-6 * diag(want)
    assert tq_data_counts(bpy)[:2] == (0, 0)


def test_tq_apply_of_a_step_that_is_not_first_on_a_mesh_with_shape_keys_is_refused(bpy, tqlbo):
    obj = _object(bpy, chain=[('SUBSURF', 1), ('TQ', 0.5)])
    obj.shape_key_add(name="Basis")
    shown = evaluated(bpy, obj)
    before = positions32(obj.data).copy()
    _only_selected(bpy, obj)
    with pytest.raises(RuntimeError, match="Modifier cannot be applied to a mesh with shape keys"):
        bpy.ops.object.tq_stack_apply(index=0)
    assert positions32(obj.data).tobytes() == before.tobytes() and len(obj.tq_smooth_stack.modifiers) == 1
    assert evaluated(bpy, obj).tobytes() == shown.tobytes()


def test_tq_apply_is_one_undo_step(bpy, tqlbo):
    obj = _object(bpy, chain=[('TQ', 0.5)])
    before = positions32(obj.data).copy()
    bpy.ops.ed.undo_push(message="before apply")
    assert bpy.ops.object.tq_stack_apply('EXEC_DEFAULT', True, index=0) == {'FINISHED'}
    obj = bpy.data.objects["cube"]
    assert not obj.tq_smooth_stack.modifiers and positions32(obj.data).tobytes() != before.tobytes()
    bpy.ops.ed.undo()
    obj = bpy.data.objects["cube"]
    assert len(obj.tq_smooth_stack.modifiers) == 1 and len(obj.modifiers) == 1
    assert positions32(obj.data).tobytes() == before.tobytes()
    assert_shows_its_chain(bpy, tqlbo, obj, "after undo")


# --- bad input under a step -----------------------------------------------------------------------


def _grid(bpy, n=4):
    verts = [(x * 0.25, y * 0.25, 0.05 * ((x * 7 + y * 3) % 5)) for y in range(n) for x in range(n)]
    faces = [(y * n + x, y * n + x + 1, (y + 1) * n + x + 1, (y + 1) * n + x) for y in range(n - 1) for x in range(n - 1)]
    return new_mesh_object("grid", verts, (), faces)


@pytest.mark.parametrize("value", [float("inf"), float("nan")])
def test_non_finite_coordinate_under_a_step_is_an_error_naming_it(bpy, tqlbo, value):
    obj = _grid(bpy)
    build_chain(bpy, obj, [('SUBSURF', 1), ('TQ', 0.5)])
    assert obj.tq_smooth_stack.status_level == 'INFO'
    co = positions32(obj.data).copy()
    co[5] = (value, 0.0, 0.0)
    obj.data.attributes["position"].data.foreach_set("vector", co.ravel())
    obj.data.update()
    bpy.context.evaluated_depsgraph_get()
    st = obj.tq_smooth_stack
    assert st.status_level == 'ERROR', st.status
    assert "non-finite coordinate" in st.status and "vertex" in st.status and "vertices are bad" in st.status, st.status
    assert "non-finite" in st.modifiers[0].error
    assert len(st.modifiers[0].helper.data.vertices) == 0, "nothing kept for a bad input"
    # The step passes its input through: the evaluated mesh is the Subdivision's output.
    got = evaluated(bpy, obj)
    obj.modifiers[1].show_viewport = False
    passed = evaluated(bpy, obj)
    assert np.array_equal(got, passed, equal_nan=True)
    assert positions32(obj.data).tobytes() == co.tobytes(), "the mesh is as the user left it"


def test_inf_in_the_base_mesh_of_a_new_step_is_refused(bpy, tqlbo):
    obj = _grid(bpy)
    co = positions32(obj.data).copy()
    co[3] = (0.0, float("inf"), 0.0)
    obj.data.attributes["position"].data.foreach_set("vector", co.ravel())
    obj.data.update()
    with pytest.raises(RuntimeError, match="vertex 3 has a non-finite coordinate"):
        bpy.ops.object.tq_stack_add(kind='SMOOTH')
    assert not obj.tq_smooth_stack.modifiers and tq_data_counts(bpy) == (0, 0, [])


def test_wire_only_and_empty_input_is_an_error(bpy, tqlbo):
    obj = new_mesh_object("wire", [(0, 0, 0), (1, 0, 0), (1, 1, 0)], [(0, 1), (1, 2)], ())
    assert bpy.ops.object.tq_stack_add(kind='SMOOTH') == {'FINISHED'}
    st = obj.tq_smooth_stack
    assert st.status_level == 'ERROR' and "has no faces (only 2 loose edges)" in st.status, st.status
    grid = _grid(bpy)
    mask = grid.modifiers.new("Mask", 'MASK')
    grid.vertex_groups.new(name="none")
    mask.vertex_group = "none"
    assert bpy.ops.object.tq_stack_add(kind='SMOOTH') == {'FINISHED'}
    st = grid.tq_smooth_stack
    assert st.status_level == 'ERROR' and "is empty" in st.status, st.status


def test_removing_the_last_step_leaves_no_tq_data(bpy, tqlbo):
    obj = _object(bpy)
    assert tq_data_counts(bpy)[:2] == (2, 2)
    _only_selected(bpy, obj)
    while obj.tq_smooth_stack.modifiers:
        assert bpy.ops.object.tq_stack_remove(index=0) == {'FINISHED'}
    assert tq_data_counts(bpy) == (0, 0, [])
    assert [m.type for m in obj.modifiers] == ['SUBSURF', 'SUBSURF', 'MIRROR']


def test_disabling_the_extension_leaves_no_tq_data_and_enabling_recomputes(bpy, tqlbo, addon_module, tmp_path):
    """Disabled, the extension leaves no helper object or mesh; its steps' node modifiers stay
    where they were and pass their input through (the object shows Blender's modifiers alone).
    Enabled again, the helpers come back and the object shows its stack as before; so does a file
    saved while it was disabled, once opened with it enabled."""
    import addon_utils

    obj = _object(bpy)
    obj_name = obj.name
    shown = evaluated(bpy, obj)
    chain = chain_of(obj)
    types = [m.type for m in obj.modifiers]
    module = addon_module("core.stack").__name__.rsplit(".core", 1)[0]
    addon_utils.disable(module, default_set=True)
    try:
        assert tq_data_counts(bpy) == (0, 0, [])
        assert not hasattr(obj, "tq_smooth_stack")
        assert [m.type for m in obj.modifiers] == types
        plain = hand_chain(bpy, tqlbo, obj.data, [c for c in chain if c[0] != 'TQ'])
        got = evaluated(bpy, obj)
        assert got.shape == plain.shape
        assert np.abs(got - plain).max() <= 1e-5 * diag(plain), "the steps pass their input through"
        bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "disabled.blend"), copy=True)
    finally:
        addon_utils.enable(module, default_set=True)
    assert tq_data_counts(bpy)[:2] == (2, 2)
    st = obj.tq_smooth_stack
    assert [m.error for m in st.modifiers] == ["", ""] and st.status_level == 'INFO', st.status
    again = evaluated(bpy, obj)
    assert np.abs(again - shown).max() <= 1e-6 * diag(shown), "the same result once enabled again"
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "disabled.blend"))
    obj = bpy.data.objects[obj_name]
    assert tq_data_counts(bpy)[:2] == (2, 2) and obj.tq_smooth_stack.status_level == 'INFO', obj.tq_smooth_stack.status
    assert np.abs(evaluated(bpy, obj) - shown).max() <= 1e-6 * diag(shown), "the saved file's stack, computed on load"


def test_inf_in_a_shape_key_under_a_new_step_is_an_error(bpy, tqlbo):
    """The base mesh is finite (so Add accepts it) but a shape key in use puts vertex 7 at
    infinity: the step's status is an ERROR naming it, not "1 step on N vertices" (issue 21)."""
    obj = _grid(bpy)
    obj.shape_key_add(name="Basis")
    key = obj.shape_key_add(name="Far")
    co = positions32(obj.data).copy()
    co[7] = (0.0, 0.0, float("inf"))
    key.data.foreach_set("co", co.ravel())
    key.value = 1.0
    assert bpy.ops.object.tq_stack_add(kind='SMOOTH') == {'FINISHED'}
    st = obj.tq_smooth_stack
    assert st.status_level == 'ERROR', st.status
    assert "vertex 7 has a non-finite coordinate" in st.status and "(1 of 16 vertices are bad)" in st.status, st.status
