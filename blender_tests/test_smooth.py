# SPDX-License-Identifier: GPL-3.0-or-later
"""object.tq_smooth / object.tq_enhance: volume, pinning, axis masks, Edit Mode, shape keys,
step-by-step runs and cancelling, and bad input (a clear report, the mesh bit-for-bit as it was).
The comparison with Blender's own modifier is in test_smooth_blender.py."""

import numpy as np
import pytest
from smooth_support import (
    assert_same_computation,
    cone_volume,
    noisy_icosphere,
    noisy_quad_cube,
    positions,
    positions32,
    set_group,
    topology,
    volume_gradient_bound,
)
from support import assert_unchanged, edited, import_obj, new_mesh_object, snapshot

F32_EPS = 2.0**-24  # unit round-off of float32


@pytest.fixture
def smoothing(addon_module):
    return addon_module("core.smoothing")


# --- volume ---------------------------------------------------------------------------------


def test_enhance_grows_the_volume_without_preservation(bpy):
    obj = import_obj("camel.obj")
    p0 = positions(obj.data)
    cv, fo = topology(obj.data)
    v0 = cone_volume(p0, cv, fo)
    assert bpy.ops.object.tq_enhance(lambda_factor=-30.0, use_volume_preserve=False) == {'FINISHED'}
    assert cone_volume(positions(obj.data), cv, fo, p0.mean(axis=0)) > 1.05 * v0


def test_smooth_shrinks_the_volume_without_preservation(bpy):
    obj = import_obj("camel.obj")
    p0 = positions(obj.data)
    cv, fo = topology(obj.data)
    v0 = cone_volume(p0, cv, fo)
    assert bpy.ops.object.tq_smooth(lambda_factor=5.0, use_volume_preserve=False) == {'FINISHED'}
    assert cone_volume(positions(obj.data), cv, fo) < 0.99 * v0


@pytest.mark.parametrize("lam,iterations", [(-30.0, 1), (-100.0, 2), (5.0, 3)])
def test_volume_preservation_to_1e_9_and_to_float32_round_off_once_written(bpy, tqlbo, smoothing, lam, iterations):
    """The float64 positions the operator computes keep the volume to 1e-9 (relative). Written
    to Blender they are rounded to float32, which moves the volume by at most 2⁻²⁴ · Σ|∂V/∂x||x|
    (first order; ~1e-7 relative here): 1e-9 cannot be asked of the written mesh, but that
    bound can, and it is ~10⁵ times tighter than the volume change without preservation."""
    obj = import_obj("camel.obj")
    p0 = positions(obj.data)
    cv, fo = topology(obj.data)
    v0 = cone_volume(p0, cv, fo)
    params = dict(lambda_factor=lam, iterations=iterations, use_volume_preserve=True)
    # What the operator computes (its own task, step by step as in a modal run) ...
    target = smoothing.read_target(obj)
    task = smoothing.SmoothTask(tqlbo, target, _op_params(bpy, **params))
    computed = task.run()
    assert abs(cone_volume(computed, cv, fo) - v0) <= 1e-9 * abs(v0)
    # ... and what it writes.
    assert bpy.ops.object.tq_smooth(**params) == {'FINISHED'}
    written = positions(obj.data)
    assert_same_computation(written, computed)  # two runs on the camel (19.5k faces)
    bound = F32_EPS * volume_gradient_bound(computed, cv, fo)
    err = abs(cone_volume(written, cv, fo) - v0)
    assert err <= bound, (err / abs(v0), bound / abs(v0))
    free = tqlbo.smooth(p0, cv, fo, use_volume_preserve=False, **{k: v for k, v in params.items()
                                                                    if k != "use_volume_preserve"})
    assert abs(cone_volume(free, cv, fo) - v0) > 1e4 * bound


def _defaults(bpy):
    """The operator's default parameters (as a dict of property name -> default)."""
    props = bpy.ops.object.tq_smooth.get_rna_type().properties
    return {p.identifier: p.default for p in props if p.identifier != "rna_type"}


def _op_params(bpy, **overrides):
    d = _defaults(bpy)
    d.update(overrides)
    return d


# --- pinning and axis masks -----------------------------------------------------------------


@pytest.mark.parametrize("preserve", [False, True])
def test_zero_weights_and_masked_axes_stay_bit_identical(bpy, preserve):
    obj = import_obj("spot_quadrangulated.obj")
    p0 = positions32(obj.data).copy()
    w = np.where(p0[:, 0] > 0.1, 0.0, 0.3 + 0.7 * (np.arange(len(p0)) % 7) / 6.0)
    assert 100 < np.count_nonzero(w == 0) < len(p0) - 100
    set_group(obj, "mask", w)
    assert bpy.ops.object.tq_smooth(lambda_factor=2.0, iterations=2, use_volume_preserve=preserve,
                                    vertex_group="mask", use_y=False) == {'FINISHED'}
    p1 = positions32(obj.data)
    pinned = w == 0
    assert p1[pinned].tobytes() == p0[pinned].tobytes()
    assert p1[:, 1].tobytes() == p0[:, 1].tobytes()
    moved = p1[~pinned][:, [0, 2]] != p0[~pinned][:, [0, 2]]
    assert moved.sum() > 1000


def test_invert_vertex_group(bpy, tqlbo):
    obj = import_obj("spot_quadrangulated.obj")
    p0 = positions32(obj.data).copy()
    w = (p0[:, 2] > 0.5).astype(float)
    set_group(obj, "top", w)
    assert bpy.ops.object.tq_smooth(lambda_factor=2.0, vertex_group="top", invert_vertex_group=True) == {'FINISHED'}
    p1 = positions32(obj.data)
    assert p1[w == 1].tobytes() == p0[w == 1].tobytes()  # inverted weight 0
    assert np.abs(p1[w == 0] - p0[w == 0]).max() > 1e-4


# --- Edit Mode -------------------------------------------------------------------------------


def _select(obj, mask):
    """Select exactly the vertices in ``mask`` (and the edges and faces between them, so that
    entering Edit Mode does not flush a face selection back onto other vertices)."""
    mesh = obj.data
    mask = mask.astype(bool)
    mesh.vertices.foreach_set("select", mask)
    ev = np.empty(len(mesh.edges) * 2, dtype=np.int32)
    mesh.edges.foreach_get("vertices", ev)
    mesh.edges.foreach_set("select", mask[ev.reshape(-1, 2)].all(axis=1))
    mesh.polygons.foreach_set("select", np.array([mask[list(f.vertices)].all() for f in mesh.polygons], dtype=bool))
    mesh.update()


def test_edit_mode_moves_only_the_selection_and_the_result_survives_leaving_it(bpy, tqlbo):
    import bmesh

    obj = import_obj("spot_quadrangulated.obj")
    p0 = positions32(obj.data).copy()
    sel = p0[:, 1] > 0.0
    assert 200 < sel.sum() < len(p0) - 200
    _select(obj, sel)
    bpy.ops.object.mode_set(mode='EDIT')
    assert bpy.ops.object.tq_smooth(lambda_factor=3.0, use_volume_preserve=False) == {'FINISHED'}
    assert obj.mode == 'EDIT'
    bm = bmesh.from_edit_mesh(obj.data)
    in_edit = np.array([v.co[:] for v in bm.verts], dtype=np.float32)
    assert in_edit[~sel].tobytes() == p0[~sel].tobytes()
    assert np.abs(in_edit[sel] - p0[sel]).max() > 1e-3
    bpy.ops.object.mode_set(mode='OBJECT')
    p1 = positions32(obj.data)
    assert p1.tobytes() == in_edit.tobytes(), "leaving Edit Mode must keep the smoothed edit-mesh"
    # The same as the API with the selection as weights.
    cv, fo = topology(obj.data)
    expect = tqlbo.smooth(p0.astype(np.float64), cv, fo, lambda_factor=3.0, use_volume_preserve=False,
                          lambda_border=0.0, weights=sel.astype(float))
    np.testing.assert_array_equal(p1, expect.astype(np.float32))


def test_edit_mode_smooth_can_be_undone(bpy):
    import bmesh

    obj = import_obj("spot_quadrangulated.obj")
    p0 = positions32(obj.data).copy()
    _select(obj, np.ones(len(p0), dtype=bool))
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.ed.undo_push(message="before smoothing")
    # Called from Python an operator pushes an undo step only when asked (undo=True), as from the UI.
    assert bpy.ops.object.tq_smooth('EXEC_DEFAULT', True, lambda_factor=3.0) == {'FINISHED'}
    bm = bmesh.from_edit_mesh(obj.data)
    assert np.abs(np.array([v.co[:] for v in bm.verts]) - p0).max() > 1e-3
    bpy.ops.ed.undo()
    obj = bpy.context.active_object  # undo may rebuild Python references
    bm = bmesh.from_edit_mesh(obj.data)
    assert np.array([v.co[:] for v in bm.verts], dtype=np.float32).tobytes() == p0.tobytes()
    bpy.ops.object.mode_set(mode='OBJECT')


def test_edit_mode_with_nothing_selected_is_refused(bpy):
    obj = noisy_icosphere(bpy)
    _select(obj, np.zeros(len(obj.data.vertices), dtype=bool))
    bpy.ops.object.mode_set(mode='EDIT')
    before = positions32(obj.data).tobytes()
    with pytest.raises(RuntimeError, match="No vertices selected"):
        bpy.ops.object.tq_smooth()
    bpy.ops.object.mode_set(mode='OBJECT')
    assert positions32(obj.data).tobytes() == before


# --- shape keys --------------------------------------------------------------------------------


def test_object_mode_smooths_the_active_shape_key(bpy):
    obj = noisy_quad_cube()
    basis = obj.shape_key_add(name="Basis", from_mix=False)
    bump = obj.shape_key_add(name="Bump", from_mix=False)
    co = np.empty(len(bump.data) * 3, dtype=np.float32)
    bump.data.foreach_get("co", co)
    co = co.reshape(-1, 3)
    co[0] += 0.5
    bump.data.foreach_set("co", co.ravel())
    b0 = np.array([k.co[:] for k in basis.data], dtype=np.float32)
    k0 = np.array([k.co[:] for k in bump.data], dtype=np.float32)
    # Active key "Bump": only it changes.
    obj.active_shape_key_index = 1
    assert bpy.ops.object.tq_smooth(lambda_factor=1.0) == {'FINISHED'}
    k1 = np.array([k.co[:] for k in bump.data], dtype=np.float32)
    assert np.array([k.co[:] for k in basis.data], dtype=np.float32).tobytes() == b0.tobytes()
    assert np.abs(k1 - k0).max() > 1e-3
    # Active key Basis: the Basis and the mesh change, and "Bump" moves along (its offset kept).
    obj.active_shape_key_index = 0
    assert bpy.ops.object.tq_smooth(lambda_factor=1.0) == {'FINISHED'}
    b2 = np.array([k.co[:] for k in basis.data], dtype=np.float32)
    k2 = np.array([k.co[:] for k in bump.data], dtype=np.float32)
    assert np.abs(b2 - b0).max() > 1e-3
    np.testing.assert_allclose(k2 - b2, k1 - b0, atol=1e-6)
    assert positions32(obj.data).tobytes() == b2.tobytes()


# --- step by step, cancelling ----------------------------------------------------------------


def test_step_by_step_equals_one_call(bpy, tqlbo, smoothing):
    """The modal run (one iteration per timer tick, the first step's volume reference passed on)
    gives the multi-iteration result."""
    obj = import_obj("spot_quadrangulated.obj")
    p0, (cv, fo) = positions(obj.data), topology(obj.data)
    params = _op_params(bpy, lambda_factor=-15.0, iterations=3)
    task = smoothing.SmoothTask(tqlbo, smoothing.read_target(obj), params)
    assert task.total == 3
    while not task.step():
        pass
    whole = tqlbo.smooth(p0, cv, fo, lambda_factor=-15.0, iterations=3, lambda_border=0.0)
    assert np.abs(task.positions - whole).max() <= 1e-12 * np.abs(p0).max()
    assert bpy.ops.object.tq_smooth(lambda_factor=-15.0, iterations=3) == {'FINISHED'}
    np.testing.assert_array_equal(positions32(obj.data), task.positions.astype(np.float32))


def test_cancel_leaves_the_mesh_unchanged(bpy, tqlbo, smoothing):
    """What Esc does in the modal operator: some steps run, then cancel — nothing was written."""
    obj = import_obj("spot_quadrangulated.obj")
    before = snapshot(obj.data)
    task = smoothing.SmoothTask(tqlbo, smoothing.read_target(obj), _op_params(bpy, lambda_factor=1.0, iterations=4))
    assert task.step() is False
    assert task.step() is False
    assert np.abs(task.positions - positions(obj.data)).max() > 1e-4  # work was done ...
    task.cancel()
    assert_unchanged(before, obj.data)  # ... but nothing written


def test_the_topology_is_kept_between_runs(bpy, tqlbo, addon_module):
    """A second run (a redo-panel tweak) on the same topology reuses the Smoother; a topology
    change builds a new one; results always equal a fresh tqlbo.smooth."""
    import bmesh

    kept = addon_module("core.cache").smoothers
    obj = import_obj("spot_quadrangulated.obj")
    assert bpy.ops.object.tq_smooth(lambda_factor=1.0) == {'FINISHED'}
    first = kept.values()[-1]
    p1 = positions(obj.data)
    cv, fo = topology(obj.data)
    assert bpy.ops.object.tq_smooth(lambda_factor=-5.0) == {'FINISHED'}
    assert kept.values()[-1] is first
    np.testing.assert_array_equal(positions32(obj.data),
                                  tqlbo.smooth(p1, cv, fo, lambda_factor=-5.0, lambda_border=0.0).astype(np.float32))
    with edited(obj) as bm:
        bmesh.ops.delete(bm, geom=[bm.faces[3]], context='FACES_ONLY')
    p2 = positions(obj.data)
    cv, fo = topology(obj.data)
    assert bpy.ops.object.tq_smooth(lambda_factor=1.0) == {'FINISHED'}
    assert kept.values()[-1] is not first and first not in kept.values()
    np.testing.assert_array_equal(positions32(obj.data),
                                  tqlbo.smooth(p2, cv, fo, lambda_factor=1.0, lambda_border=0.0).astype(np.float32))


def test_invoke_runs_directly_without_a_ui(bpy):
    obj = noisy_icosphere(bpy)
    p0 = positions(obj.data)
    assert bpy.ops.object.tq_smooth('INVOKE_DEFAULT', lambda_factor=1.0) == {'FINISHED'}
    assert np.abs(positions(obj.data) - p0).max() > 1e-4


def test_laplacian_kinds(bpy):
    results = {}
    for kind in ("tqlbo", "cotan", "uniform", "polygon"):
        bpy.ops.wm.read_homefile(use_empty=True)
        obj = import_obj("penguin_control_mesh.obj")
        assert bpy.ops.object.tq_smooth(lambda_factor=1.0, laplacian=kind) == {'FINISHED'}
        results[kind] = positions(obj.data)
    assert np.abs(results["tqlbo"] - results["uniform"]).max() > 1e-3
    assert np.abs(results["tqlbo"] - results["polygon"]).max() > 1e-4


# --- bad input: a clear report, CANCELLED, the mesh bit-for-bit as it was --------------------


def _refused(bpy, obj, pattern, op=None, **params):
    before = snapshot(obj.data)
    with pytest.raises(RuntimeError, match=pattern):
        (op or bpy.ops.object.tq_smooth)(**params)
    assert_unchanged(before, obj.data)


def test_empty_mesh(bpy):
    _refused(bpy, new_mesh_object("empty"), r"^Error: Mesh 'empty' is empty")


def test_only_loose_edges(bpy):
    obj = new_mesh_object("wire", [(0, 0, 0), (1, 0, 0), (1, 1, 0)], [(0, 1), (1, 2)])
    _refused(bpy, obj, r"^Error: Mesh 'wire' has no faces \(only 2 loose edges\)")
    _refused(bpy, obj, r"^Error: Mesh 'wire' has no faces", op=bpy.ops.object.tq_enhance)


def test_a_non_manifold_fan_alone_has_nothing_to_smooth(bpy):
    """Three triangles on one edge: every vertex is on a non-manifold or open edge, which are
    smoothed as boundary curves only with Border ≠ 0."""
    obj = new_mesh_object("fan", [(0, 0, 0), (0, 0, 1), (1, 0, 0.5), (-0.5, 0.8, 0.5), (-0.5, -0.8, 0.5)], [],
                          [(0, 1, 2), (0, 1, 3), (1, 0, 4)])
    _refused(bpy, obj, r"Nothing to smooth on 'fan': all 5 vertices that could move are on boundary or "
                       r"non-manifold edges \(this mesh has 1 non-manifold edges\) and Border is 0")
    # With Border the fan's open edges are smoothed as curves.
    assert bpy.ops.object.tq_smooth(lambda_border=1.0) == {'FINISHED'}


def test_a_non_manifold_fin_is_reported_and_kept_in_place(bpy, run_op):
    """A closed mesh with a fin on one of its edges: smoothed, with a warning; the fin's
    vertices (on open or non-manifold edges) stay put with Border = 0."""
    ico = noisy_icosphere(bpy, subdivisions=3)
    p = positions(ico.data)
    faces = [tuple(f.vertices) for f in ico.data.polygons]
    a, b = faces[0][0], faces[0][1]
    tip = (p[a] + p[b]) / 2 + 0.5 * (p[a] + p[b])
    obj = new_mesh_object("fin", np.vstack([p, tip]).tolist(), [], faces + [(a, b, len(p))])
    before = positions32(obj.data).copy()
    result, reports = run_op(bpy.ops.object.tq_smooth, lambda_factor=1.0)
    assert result == {'FINISHED'}
    assert any(r.startswith("Warning:") and "1 non-manifold edges treated as boundary" in r for r in reports), reports
    after = positions32(obj.data)
    for v in (a, b, len(p)):
        assert after[v].tobytes() == before[v].tobytes()
    assert np.abs(after - before).max() > 1e-3


def test_only_zero_area_faces(bpy):
    """A closed tetrahedron squashed onto a line: every face has zero area."""
    obj = new_mesh_object("flat", [(0, 0, 0), (1, 0, 0), (2, 0, 0), (3, 0, 0)], [],
                          [(0, 1, 2), (0, 2, 3), (0, 3, 1), (1, 3, 2)])
    _refused(bpy, obj, r"Nothing to smooth on 'flat': 4 of 4 faces have zero area")


def test_some_zero_area_faces_do_not_break_smoothing(bpy):
    ico = noisy_icosphere(bpy, subdivisions=3)
    p = positions(ico.data)
    faces = [tuple(f.vertices) for f in ico.data.polygons]
    a, b, c = faces[5]
    p[c] = (p[a] + p[b]) / 2  # face 5 collapses to a segment
    obj = new_mesh_object("collapsed", p.tolist(), [], faces)
    assert bpy.ops.object.tq_smooth(lambda_factor=1.0) == {'FINISHED'}
    assert np.isfinite(positions(obj.data)).all()


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_non_finite_coordinate(bpy, value):
    obj = import_obj("spot_control_mesh.obj")
    co = positions32(obj.data).copy()
    co[17, 1] = value
    obj.data.vertices.foreach_set("co", co.ravel())
    obj.data.update()
    _refused(bpy, obj, r"vertex 17 has a non-finite coordinate")
    _refused(bpy, obj, r"vertex 17 has a non-finite coordinate", op=bpy.ops.object.tq_enhance)


@pytest.mark.parametrize("lam", [1e6, -1e6])
def test_huge_lambda(bpy, lam):
    obj = noisy_icosphere(bpy)
    _refused(bpy, obj, r"lambda_factor = -?1e6 is outside the supported range ±1e5", lambda_factor=lam)
    _refused(bpy, obj, r"lambda_border = -?1e6 is outside the supported range", lambda_border=lam)


def test_missing_vertex_group(bpy):
    obj = noisy_icosphere(bpy)
    obj.vertex_groups.new(name="present")
    _refused(bpy, obj, r"^Error: Vertex group 'absent' not found on object 'ico'", vertex_group="absent")


def test_all_weights_zero(bpy):
    obj = noisy_icosphere(bpy)
    obj.vertex_groups.new(name="empty")
    _refused(bpy, obj, r"Nothing to smooth on 'ico': every vertex has weight 0 in vertex group 'empty'",
             vertex_group="empty")


def test_zero_lambda_and_border(bpy):
    obj = noisy_icosphere(bpy)
    _refused(bpy, obj, r"Nothing to smooth on 'ico': Lambda and Border are both 0", lambda_factor=0.0)


def test_no_axis(bpy):
    obj = noisy_icosphere(bpy)
    _refused(bpy, obj, r"X, Y and Z are all disabled", use_x=False, use_y=False, use_z=False)


def test_not_a_mesh_and_wrong_mode(bpy):
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    bpy.context.collection.objects.link(cam)
    bpy.context.view_layer.objects.active = cam
    with pytest.raises(RuntimeError, match="'cam' is a camera, not a mesh"):
        bpy.ops.object.tq_smooth()
    obj = noisy_icosphere(bpy)
    bpy.ops.object.mode_set(mode='SCULPT')
    with pytest.raises(RuntimeError, match="Not available in Sculpt Mode"):
        bpy.ops.object.tq_enhance()
    bpy.ops.object.mode_set(mode='OBJECT')
    assert obj.mode == 'OBJECT'
