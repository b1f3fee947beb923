# SPDX-License-Identifier: GPL-3.0-or-later
"""object.tq_shape_family (thesis §3.6): shape keys per λ, optionally after Blender's own
Catmull-Clark subdivision with the vertex groups carried through it."""

import itertools

import numpy as np
import pytest
from smooth_support import assert_same_computation, positions32, set_group, topology
from support import assert_unchanged, import_obj, new_mesh_object, snapshot


@pytest.fixture
def smoothing(addon_module):
    return addon_module("core.smoothing")


def _keys(obj):
    return [k.name for k in obj.data.shape_keys.key_blocks]


def _key(obj, name):
    kb = obj.data.shape_keys.key_blocks[name]
    buf = np.empty(len(kb.data) * 3, dtype=np.float32)
    kb.data.foreach_get("co", buf)
    return buf.reshape(-1, 3)


def _weights(obj, name):
    idx = obj.vertex_groups[name].index
    w = np.zeros(len(obj.data.vertices))
    for v in obj.data.vertices:
        for g in v.groups:
            if g.group == idx:
                w[v.index] = g.weight
    return w


def _cube(bpy):
    bpy.ops.mesh.primitive_cube_add(size=2.0)
    obj = bpy.context.active_object
    p = positions32(obj.data)
    set_group(obj, "top", (p[:, 2] > 0).astype(float))
    return obj


def test_keys_names_and_members(bpy, tqlbo, run_op):
    obj = import_obj("camel.obj")
    base = positions32(obj.data).copy()
    cv, fo = topology(obj.data)
    result, reports = run_op(bpy.ops.object.tq_shape_family, lambda_start=0.0, lambda_end=-240.0, steps=48)
    assert result == {'FINISHED'}
    names = _keys(obj)
    assert names[0] == "Basis" and len(names) == 1 + 49
    assert names[1:4] == ["TQ λ=0.0", "TQ λ=-5.0", "TQ λ=-10.0"] and names[-1] == "TQ λ=-240.0"
    assert reports == ["Info: Created 49 shape keys 'TQ λ=0.0' … 'TQ λ=-240.0' on 'camel', in " + reports[0].split(", in ")[1]]
    keys = obj.data.shape_keys.key_blocks
    assert all(k.value == 0.0 and k.relative_key == keys["Basis"] for k in keys[1:])
    assert _key(obj, "Basis").tobytes() == base.tobytes()
    assert _key(obj, "TQ λ=0.0").tobytes() == base.tobytes(), "λ = 0 is the base shape"
    for lam in (-5.0, -100.0, -240.0):
        expect = tqlbo.smooth(base.astype(np.float64), cv, fo, lambda_factor=lam, lambda_border=0.0)
        assert_same_computation(_key(obj, f"TQ λ={lam:.1f}"), expect)  # the camel: 19.5k faces
    # Inflation grows monotonically with |λ| (measured as the distance from the base).
    dist = [np.abs(_key(obj, n) - base).max() for n in names[1:]]
    assert all(b > a for a, b in itertools.pairwise(dist))


def test_running_again_overwrites_the_keys(bpy):
    obj = import_obj("cactus.obj")
    bpy.ops.object.tq_shape_family(lambda_end=-50.0, steps=5)
    first = _key(obj, "TQ λ=-50.0").copy()
    bpy.ops.object.tq_shape_family(lambda_end=-50.0, steps=5, use_volume_preserve=False)
    assert len(_keys(obj)) == 1 + 6
    assert np.abs(_key(obj, "TQ λ=-50.0") - first).max() > 1e-4


def test_key_names_get_more_decimals_when_needed(smoothing):
    lams = smoothing.family_lambdas(0.0, -0.3, 6)
    assert lams == pytest.approx([0.0, -0.05, -0.1, -0.15, -0.2, -0.25, -0.3])
    assert smoothing.family_key_names(lams) == ["TQ λ=0.00", "TQ λ=-0.05", "TQ λ=-0.10", "TQ λ=-0.15",
                                                 "TQ λ=-0.20", "TQ λ=-0.25", "TQ λ=-0.30"]


def test_subdivision_is_blenders_and_carries_the_weights(bpy, tqlbo):
    obj = _cube(bpy)
    # Blender's own Catmull-Clark on a copy, as reference.
    ref = obj.copy()
    ref.data = obj.data.copy()
    bpy.context.collection.objects.link(ref)
    mod = ref.modifiers.new("cc", 'SUBSURF')
    mod.levels = 2
    with bpy.context.temp_override(object=ref, active_object=ref):
        bpy.ops.object.modifier_apply(modifier="cc")
    coarse_w = _weights(obj, "top")
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.object.tq_shape_family(use_subdivide=True, levels=2, lambda_end=-20.0, steps=2,
                                          vertex_group="top") == {'FINISHED'}
    assert len(obj.data.vertices) == len(ref.data.vertices) == 98
    assert _key(obj, "Basis").tobytes() == positions32(ref.data).tobytes()
    w = _weights(obj, "top")
    np.testing.assert_array_equal(w, _weights(ref, "top"))
    # Blender interpolates the weights: the coarse vertices keep theirs, the new ones blend.
    np.testing.assert_array_equal(w[:8], coarse_w)
    base = _key(obj, "Basis")
    assert set(np.round(w[np.abs(base[:, 2]) < 1e-6], 6)) == {0.5}
    assert ((w > 0) & (w < 1)).sum() > 20
    # The weights drive the members: weight-0 vertices stay put, the rest moves.
    cv, fo = topology(obj.data)
    for lam in (-10.0, -20.0):
        member = _key(obj, f"TQ λ={lam:.1f}")
        assert member[w == 0].tobytes() == base[w == 0].tobytes()
        assert np.abs(member[w > 0] - base[w > 0]).max() > 1e-3
        expect = tqlbo.smooth(base.astype(np.float64), cv, fo, lambda_factor=lam, lambda_border=0.0, weights=w)
        np.testing.assert_array_equal(member, expect.astype(np.float32))


def test_subdividing_a_mesh_with_shape_keys_is_refused(bpy):
    obj = _cube(bpy)
    obj.shape_key_add(name="Basis")
    before = snapshot(obj.data)
    with pytest.raises(RuntimeError, match="Cannot subdivide 'Cube': it has shape keys"):
        bpy.ops.object.tq_shape_family(use_subdivide=True)
    assert_unchanged(before, obj.data)


def test_cancel_leaves_object_and_file_unchanged(bpy, tqlbo, smoothing):
    """Esc after two members: the subdivided copy is thrown away, nothing is left behind."""
    obj = _cube(bpy)
    before = snapshot(obj.data)
    counts = (len(bpy.data.objects), len(bpy.data.meshes))
    params = dict(smoothing.params_of(_Defaults()), lambda_factor=0.0)
    task = smoothing.FamilyTask(tqlbo, bpy.context, obj, params, smoothing.family_lambdas(0, -30, 3), levels=2)
    assert task.total == 4 and len(task.target.positions) == 98
    assert (len(bpy.data.objects), len(bpy.data.meshes)) == (counts[0] + 1, counts[1] + 1)  # the temporary copy
    assert task.step() is False and task.step() is False
    task.cancel()
    assert (len(bpy.data.objects), len(bpy.data.meshes)) == counts
    assert obj.data.shape_keys is None
    assert_unchanged(before, obj.data)


def test_bad_input(bpy):
    obj = new_mesh_object("wire", [(0, 0, 0), (1, 0, 0)], [(0, 1)])
    before = snapshot(obj.data)
    with pytest.raises(RuntimeError, match="Mesh 'wire' has no faces"):
        bpy.ops.object.tq_shape_family()
    with pytest.raises(RuntimeError, match="Mesh 'wire' has no faces"):
        bpy.ops.object.tq_shape_family(use_subdivide=True)
    assert_unchanged(before, obj.data)
    assert len(bpy.data.objects) == 1
    obj = _cube(bpy)
    before = snapshot(obj.data)
    with pytest.raises(RuntimeError, match="Vertex group 'nope' not found"):
        bpy.ops.object.tq_shape_family(use_subdivide=True, vertex_group="nope")
    with pytest.raises(RuntimeError, match="lambda_factor = -5e5 is outside the supported range"):
        bpy.ops.object.tq_shape_family(lambda_end=-1e6, steps=2)
    assert_unchanged(before, obj.data)
    assert obj.data.shape_keys is None and len(bpy.data.objects) == 2  # wire + cube, no leftovers
    bpy.ops.object.mode_set(mode='EDIT')
    assert not bpy.ops.object.tq_shape_family.poll()
    bpy.ops.object.mode_set(mode='OBJECT')


class _Defaults:
    """The family operator's default smoothing parameters."""

    lambda_border = 0.0
    iterations = 1
    use_volume_preserve = True
    use_normalized = True
    use_x = use_y = use_z = True
    update_curvature = True
    laplacian = "tqlbo"
    vertex_group = ""
    invert_vertex_group = False
