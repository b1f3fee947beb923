# SPDX-License-Identifier: GPL-3.0-or-later
"""The TQ modifier stack (core/stack.py): a shape key "TQ Result" over the Basis, recomputed
from the Basis by the object's list of Smooth / Enhance modifiers.

Checked against tqlbo.smooth run by hand on the base shape: add, chain, reorder, hide, apply,
apply all, remove (the original shape comes back bit-exactly), live updates (immediate without
a UI, debounced through a timer with one), re-evaluation after Edit Mode edits of the base and
after topology changes, save and reload, and refusals."""

import os

import numpy as np
import pytest
from smooth_support import noisy_quad_cube, positions32, set_group, topology
from support import import_obj, new_mesh_object


@pytest.fixture
def stack(addon_module):
    return addon_module("core.stack")


def _key(obj, name):
    kb = obj.data.shape_keys.key_blocks[name]
    buf = np.empty(len(kb.data) * 3, dtype=np.float32)
    kb.data.foreach_get("co", buf)
    return buf.reshape(-1, 3)


def _base(obj):
    return _key(obj, obj.data.shape_keys.reference_key.name)


def _result(obj):
    return _key(obj, "TQ Result")


def _evaluated(bpy, obj):
    dg = bpy.context.evaluated_depsgraph_get()
    return positions32(obj.evaluated_get(dg).data)


def _smooth(tqlbo, obj, x, **params):
    cv, fo = topology(obj.data)
    full = dict(lambda_factor=0.5, lambda_border=0.0, use_volume_preserve=True)
    full.update(params)
    return tqlbo.smooth(np.asarray(x, dtype=np.float64), cv, fo, **full)


def _same(a, b):
    np.testing.assert_array_equal(np.asarray(a, dtype=np.float32), np.asarray(b, dtype=np.float32))


@pytest.fixture
def spot(bpy):
    return import_obj("spot_quadrangulated.obj")


def test_add_creates_the_carrier_and_the_result(bpy, tqlbo, spot):
    original = positions32(spot.data).copy()
    assert spot.data.shape_keys is None
    assert bpy.ops.object.tq_stack_add(kind='SMOOTH') == {'FINISHED'}
    st = spot.tq_smooth_stack
    assert [m.name for m in st.modifiers] == ["Smooth"]
    keys = spot.data.shape_keys.key_blocks
    assert [k.name for k in keys] == ["Basis", "TQ Result"]
    kb = keys["TQ Result"]
    assert kb.value == 1.0 and kb.relative_key == keys["Basis"]
    assert kb.slider_min < 0.0 and kb.slider_max > 1.0, "blend and extrapolate"
    assert _base(spot).tobytes() == original.tobytes(), "the base shape is never written"
    _same(_result(spot), _smooth(tqlbo, spot, original))
    np.testing.assert_allclose(_evaluated(bpy, spot), _result(spot), atol=1e-6)  # basis + 1·(result − basis)
    # Blending: value 0.5 shows the half-way shape, 2 extrapolates.
    kb.value = 0.5
    np.testing.assert_allclose(_evaluated(bpy, spot), (original + _result(spot)) / 2, atol=1e-6)
    kb.value = 2.0
    np.testing.assert_allclose(_evaluated(bpy, spot), 2 * _result(spot) - original, atol=1e-5)


def test_chain_reorder_hide(bpy, tqlbo, spot):
    base = positions32(spot.data).copy()
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    bpy.ops.object.tq_stack_add(kind='ENHANCE')
    st = spot.tq_smooth_stack
    assert [m.name for m in st.modifiers] == ["Smooth", "Enhance"]
    assert st.modifiers[1].lambda_factor == -30.0 and st.active_index == 1
    smooth_then_enhance = _smooth(tqlbo, spot, _smooth(tqlbo, spot, base), lambda_factor=-30.0)
    _same(_result(spot), smooth_then_enhance)
    # Move Enhance up: the order of the operations changes the result.
    assert bpy.ops.object.tq_stack_move(direction='UP') == {'FINISHED'}
    assert [m.name for m in st.modifiers] == ["Enhance", "Smooth"] and st.active_index == 0
    enhance_then_smooth = _smooth(tqlbo, spot, _smooth(tqlbo, spot, base, lambda_factor=-30.0))
    _same(_result(spot), enhance_then_smooth)
    assert np.abs(smooth_then_enhance - enhance_then_smooth).max() > 1e-4
    # Hide Enhance: only Smooth remains in the result.
    st.modifiers[0].show_viewport = False
    _same(_result(spot), _smooth(tqlbo, spot, base))
    # Moving past the end does nothing.
    st.active_index = 1
    assert bpy.ops.object.tq_stack_move(direction='DOWN') == {'CANCELLED'}


def test_live_parameter_update_is_immediate_without_a_ui(bpy, tqlbo, spot):
    base = positions32(spot.data).copy()
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    mod = spot.tq_smooth_stack.modifiers[0]
    mod.lambda_factor = 3.0
    _same(_result(spot), _smooth(tqlbo, spot, base, lambda_factor=3.0))
    mod.iterations = 2
    mod.use_z = False
    _same(_result(spot), _smooth(tqlbo, spot, base, lambda_factor=3.0, iterations=2, use_z=False))
    mod.laplacian = 'uniform'
    _same(_result(spot), _smooth(tqlbo, spot, base, lambda_factor=3.0, iterations=2, use_z=False,
                                 laplacian="uniform"))


def test_live_update_is_debounced_through_a_timer_with_a_ui(bpy, tqlbo, stack, spot, monkeypatch):
    """With a UI, parameter changes only mark the object and start one timer; the timer
    evaluates once the value rested for DEBOUNCE seconds (here called by hand: headless Blender
    runs no timers)."""
    base = positions32(spot.data).copy()
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    first = _result(spot).copy()
    monkeypatch.setattr(stack, "SYNC_IN_BACKGROUND", False)
    mod = spot.tq_smooth_stack.modifiers[0]
    for lam in (1.0, 2.0, 4.0):  # a slider drag
        mod.lambda_factor = lam
    assert stack.pending() == {spot.name}
    assert bpy.app.timers.is_registered(stack.flush)
    assert _result(spot).tobytes() == first.tobytes(), "nothing evaluated while the value moves"
    wait = stack.flush()
    assert wait is not None and 0 < wait <= stack.DEBOUNCE, "too early: the timer asks to be called again"
    monkeypatch.setattr(stack, "DEBOUNCE", 0.0)
    assert stack.flush() is None
    assert stack.pending() == set()
    _same(_result(spot), _smooth(tqlbo, spot, base, lambda_factor=4.0))
    bpy.app.timers.unregister(stack.flush)


def test_edit_mode_edits_of_the_base_re_evaluate(bpy, tqlbo, spot):
    import bmesh

    bpy.ops.object.tq_stack_add(kind='ENHANCE')
    bpy.ops.object.mode_set(mode='EDIT')
    bm = bmesh.from_edit_mesh(spot.data)
    bm.verts.ensure_lookup_table()
    for v in bm.verts[:50]:
        v.co.z += 0.05
    bmesh.update_edit_mesh(spot.data)
    bpy.ops.object.mode_set(mode='OBJECT')
    bpy.context.view_layer.update()  # the depsgraph handler sees the changed base
    new_base = _base(spot)
    assert np.abs(new_base - positions32(spot.data)).max() == 0
    _same(_result(spot), _smooth(tqlbo, spot, new_base, lambda_factor=-30.0))


def test_script_edits_of_the_basis_re_evaluate(bpy, tqlbo, spot):
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    basis = spot.data.shape_keys.reference_key
    co = _base(spot).copy()
    co[:, 0] *= 1.5
    basis.data.foreach_set("co", co.ravel())
    spot.data.update()
    bpy.context.view_layer.update()
    _same(_result(spot), _smooth(tqlbo, spot, co))


def test_topology_change_is_detected_and_re_evaluated(bpy, tqlbo, spot):
    import bmesh

    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    st = spot.tq_smooth_stack
    before = st.topology
    bpy.ops.object.mode_set(mode='EDIT')
    bm = bmesh.from_edit_mesh(spot.data)
    bm.faces.ensure_lookup_table()
    bmesh.ops.delete(bm, geom=[bm.faces[0], bm.faces[1]], context='FACES_ONLY')
    bmesh.update_edit_mesh(spot.data)
    bpy.ops.object.mode_set(mode='OBJECT')
    bpy.context.view_layer.update()
    assert st.topology != before
    assert "topology changed (2930v 5856e 2928f 11712c → 2930v 5856e 2926f 11704c)" in st.status, st.status
    _same(_result(spot), _smooth(tqlbo, spot, _base(spot)))
    # Same counts, different connectivity (an edge rotated): still detected.
    before = st.topology
    bpy.ops.object.mode_set(mode='EDIT')
    bm = bmesh.from_edit_mesh(spot.data)
    bm.edges.ensure_lookup_table()
    interior = next(e for e in bm.edges if len(e.link_faces) == 2 and all(len(f.verts) == 4 for f in e.link_faces))
    bmesh.ops.rotate_edges(bm, edges=[interior], use_ccw=True)
    bmesh.update_edit_mesh(spot.data)
    bpy.ops.object.mode_set(mode='OBJECT')
    bpy.context.view_layer.update()
    assert st.topology != before and st.topology.split(" ")[:4] == before.split(" ")[:4]
    _same(_result(spot), _smooth(tqlbo, spot, _base(spot)))


def test_apply_first_modifier_bakes_it_into_the_base(bpy, tqlbo, spot, run_op):
    base = positions32(spot.data).copy()
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    bpy.ops.object.tq_stack_add(kind='ENHANCE')
    result, reports = run_op(bpy.ops.object.tq_stack_apply, index=0)
    assert result == {'FINISHED'} and reports == ["Info: Applied modifier 'Smooth' to the base shape of "
                                                  "'spot_quadrangulated'"]
    smoothed = _smooth(tqlbo, spot, base)
    _same(_base(spot), smoothed)
    _same(positions32(spot.data), smoothed)
    assert [m.name for m in spot.tq_smooth_stack.modifiers] == ["Enhance"]
    _same(_result(spot), _smooth(tqlbo, spot, smoothed.astype(np.float32), lambda_factor=-30.0))


def test_apply_a_later_modifier_warns_like_blender(bpy, spot, run_op):
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    bpy.ops.object.tq_stack_add(kind='ENHANCE')
    result, reports = run_op(bpy.ops.object.tq_stack_apply, index=1)
    assert result == {'FINISHED'}
    assert reports == ["Warning: Applied modifier 'Enhance' was not first, result may not be as expected"]


def test_apply_all_and_remove_restore_a_plain_mesh(bpy, tqlbo, spot):
    base = positions32(spot.data).copy()
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    bpy.ops.object.tq_stack_add(kind='ENHANCE')
    expect = _result(spot).copy()
    assert bpy.ops.object.tq_stack_apply_all() == {'FINISHED'}
    assert spot.data.shape_keys is None, "the stack created the Basis, so it removes it with the result"
    assert len(spot.tq_smooth_stack.modifiers) == 0
    _same(positions32(spot.data), expect)
    # Removing every modifier gives back the original shape, bit for bit.
    bpy.ops.object.tq_stack_add(kind='ENHANCE')
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    assert bpy.ops.object.tq_stack_remove() == {'FINISHED'}
    assert bpy.ops.object.tq_stack_remove() == {'FINISHED'}
    assert spot.data.shape_keys is None
    assert positions32(spot.data).tobytes() == expect.tobytes()
    assert not bpy.ops.object.tq_stack_remove.poll()
    del base


def test_other_shape_keys_stay_and_move_with_an_applied_base(bpy, tqlbo, spot):
    spot.shape_key_add(name="Basis", from_mix=False)
    bump = spot.shape_key_add(name="Bump", from_mix=False)
    co = _key(spot, "Bump").copy()
    co[:10] += 0.1
    bump.data.foreach_set("co", co.ravel())
    offset = co - _base(spot)
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    assert [k.name for k in spot.data.shape_keys.key_blocks] == ["Basis", "Bump", "TQ Result"]
    assert bpy.ops.object.tq_stack_apply_all() == {'FINISHED'}
    assert [k.name for k in spot.data.shape_keys.key_blocks] == ["Basis", "Bump"], "the user's Basis stays"
    np.testing.assert_allclose(_key(spot, "Bump") - _base(spot), offset, atol=1e-6)


def test_a_failing_modifier_passes_its_input_through(bpy, tqlbo, spot):
    base = positions32(spot.data).copy()
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    st = spot.tq_smooth_stack
    st.modifiers[0].vertex_group = "missing"
    assert st.modifiers[0].error == "Vertex group 'missing' not found on object 'spot_quadrangulated'"
    assert st.status_level == 'WARNING' and "1 modifier failed (passed through)" in st.status
    _same(_result(spot), _smooth(tqlbo, spot, base))
    st.modifiers[1].lambda_factor = 1e6
    assert "outside the supported range" in st.modifiers[1].error
    _same(_result(spot), base)
    with pytest.raises(RuntimeError, match="Modifier 'Smooth' fails: Vertex group 'missing' not found"):
        bpy.ops.object.tq_stack_apply_all()


def test_vertex_group_weights_and_paint_mode_round_trip(bpy, tqlbo, spot):
    base = positions32(spot.data).copy()
    w = (base[:, 2] > 0.5).astype(float)
    set_group(spot, "top", w)
    bpy.ops.object.tq_stack_add(kind='ENHANCE')
    mod = spot.tq_smooth_stack.modifiers[0]
    mod.vertex_group = "top"
    cv, fo = topology(spot.data)
    expect = tqlbo.smooth(base.astype(np.float64), cv, fo, lambda_factor=-30.0, lambda_border=0.0, weights=w)
    _same(_result(spot), expect)
    assert _result(spot)[w == 0].tobytes() == base[w == 0].tobytes()
    # Weights changed in Weight Paint mode are picked up when returning to Object Mode.
    bpy.ops.object.mode_set(mode='WEIGHT_PAINT')
    bpy.context.view_layer.update()
    spot.vertex_groups["top"].add(list(range(20)), 1.0, 'REPLACE')
    bpy.ops.object.mode_set(mode='OBJECT')
    bpy.context.view_layer.update()
    w2 = w.copy()
    w2[:20] = 1.0
    expect2 = tqlbo.smooth(base.astype(np.float64), cv, fo, lambda_factor=-30.0, lambda_border=0.0, weights=w2)
    _same(_result(spot), expect2)


def test_save_and_reload_keep_parameters_and_result(bpy, tqlbo, stack, spot, tmp_path):
    base = positions32(spot.data).copy()
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    bpy.ops.object.tq_stack_add(kind='ENHANCE')
    st = spot.tq_smooth_stack
    st.modifiers[0].lambda_factor = 2.5
    st.modifiers[0].use_x = False
    st.modifiers[1].iterations = 2
    st.modifiers[1].laplacian = 'cotan'
    st.modifiers[1].name = "Inflate legs"
    st.active_index = 0
    saved = _result(spot).copy()
    signature = st.signature
    path = os.path.join(tmp_path, "stack.blend")
    assert bpy.ops.wm.save_as_mainfile(filepath=path) == {'FINISHED'}
    bpy.ops.wm.read_homefile(use_empty=True)
    assert "spot_quadrangulated" not in bpy.data.objects
    assert bpy.ops.wm.open_mainfile(filepath=path) == {'FINISHED'}
    obj = bpy.data.objects["spot_quadrangulated"]
    st = obj.tq_smooth_stack
    assert [(m.name, m.kind) for m in st.modifiers] == [("Smooth", 'SMOOTH'), ("Inflate legs", 'ENHANCE')]
    m0, m1 = st.modifiers
    assert (m0.lambda_factor, m0.use_x, m1.lambda_factor, m1.iterations, m1.laplacian) == (2.5, False, -30.0, 2,
                                                                                          'cotan')
    assert st.signature == signature and not stack.is_stale(obj), "loaded consistent: nothing recomputed"
    assert _result(obj).tobytes() == saved.tobytes()
    assert _base(obj).tobytes() == base.tobytes()
    # The handlers survived the load: a change after reloading updates the result.
    m1.show_viewport = False
    bpy.context.view_layer.objects.active = obj
    _same(_result(obj), _smooth(tqlbo, obj, base, lambda_factor=2.5, use_x=False))


def test_stale_file_is_re_evaluated_on_load(bpy, tqlbo, stack, spot, tmp_path):
    """A file saved while the stack was out of date (e.g. edited where the add-on was off) is
    brought up to date by the load_post handler."""
    base = positions32(spot.data).copy()
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    stack._busy[0] = True  # change a parameter without the update
    spot.tq_smooth_stack.modifiers[0].lambda_factor = 4.0
    stack._busy[0] = False
    path = os.path.join(tmp_path, "stale.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["spot_quadrangulated"]
    _same(_result(obj), _smooth(tqlbo, obj, base, lambda_factor=4.0))


def test_refusals(bpy, spot):
    # A mesh shared by two objects cannot carry one result per object.
    twin = bpy.data.objects.new("twin", spot.data)
    bpy.context.collection.objects.link(twin)
    with pytest.raises(RuntimeError, match="is used by 2 objects"):
        bpy.ops.object.tq_stack_add()
    bpy.data.objects.remove(twin)
    # Not in Edit Mode.
    bpy.context.view_layer.objects.active = spot
    bpy.ops.object.mode_set(mode='EDIT')
    assert not bpy.ops.object.tq_stack_add.poll()
    bpy.ops.object.mode_set(mode='OBJECT')
    # The operators refuse to smooth the result key itself.
    bpy.ops.object.tq_stack_add()
    spot.active_shape_key_index = 1
    with pytest.raises(RuntimeError, match="holds the TQ modifier stack's result"):
        bpy.ops.object.tq_smooth()
    spot.active_shape_key_index = 0
    assert bpy.ops.object.tq_smooth() == {'FINISHED'}  # smoothing the Basis re-evaluates the stack


def test_stack_is_not_evaluated_in_edit_mode(bpy, spot):
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    st = spot.tq_smooth_stack
    first = _result(spot).copy()
    bpy.ops.object.mode_set(mode='EDIT')
    st.modifiers[0].lambda_factor = 5.0
    assert st.status == "Waiting for Object Mode"
    bpy.ops.object.mode_set(mode='OBJECT')
    bpy.context.view_layer.update()
    assert np.abs(_result(spot) - first).max() > 1e-4


def test_quads_cube_with_open_border(bpy, tqlbo):
    """An open mesh: the Border parameter of a stack modifier works like the operator's."""
    obj = noisy_quad_cube()
    import bmesh

    bm = bmesh.new()
    bm.from_mesh(obj.data)
    bm.faces.ensure_lookup_table()
    bmesh.ops.delete(bm, geom=[bm.faces[0]], context='FACES_ONLY')
    bm.to_mesh(obj.data)
    base = positions32(obj.data).copy()
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    obj.tq_smooth_stack.modifiers[0].lambda_border = 1.0
    _same(_result(obj), _smooth(tqlbo, obj, base, lambda_border=1.0))
    assert bpy.ops.object.tq_stack_update() == {'FINISHED'}
    assert "1 of 1 modifiers" in obj.tq_smooth_stack.status


def test_many_objects_each_keep_their_own_stack(bpy, tqlbo):
    a = new_mesh_object("a", *_tetra())
    b = new_mesh_object("b", *_tetra(scale=2.0))
    for obj in (a, b):
        bpy.context.view_layer.objects.active = obj
        bpy.ops.object.tq_stack_add(kind='SMOOTH')
    a.tq_smooth_stack.modifiers[0].lambda_factor = 1.0
    b.tq_smooth_stack.modifiers[0].lambda_factor = 2.0
    for obj, lam in ((a, 1.0), (b, 2.0)):
        _same(_result(obj), _smooth(tqlbo, obj, _base(obj), lambda_factor=lam))


def _tetra(scale=1.0):
    v = [(1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1), (0.3, 0.2, 0.9)]
    v = [tuple(scale * c for c in p) for p in v]
    faces = [(0, 2, 1), (0, 1, 4), (1, 3, 4), (3, 0, 4), (0, 3, 2), (1, 2, 3)]
    return v, [], faces
