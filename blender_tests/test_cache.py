# SPDX-License-Identifier: GPL-3.0-or-later
"""The one cache of native objects (``core/cache.py``): the Smoother the operators, the family
and the TQ stack share; invalidation on a topology change; the bounds; cleared on file load and
unregister (the Enhance brush's cache with it)."""

import numpy as np
import pytest
from smooth_support import positions32, topology
from support import edited, import_obj


@pytest.fixture
def cache(addon_module):
    c = addon_module("core.cache")
    c.clear()
    return c


def _kept_for(cache, mesh):
    """The Smoothers kept for ``mesh``, by kind."""
    return {key[1]: value for key, value in cache.smoothers.items() if key[0] == mesh.session_uid}


def test_operator_family_and_stack_share_one_smoother(bpy, cache):
    obj = import_obj("spot_quadrangulated.obj")
    assert bpy.ops.object.tq_smooth(lambda_factor=0.5) == {'FINISHED'}
    (smoother,) = _kept_for(cache, obj.data).values()
    assert bpy.ops.object.tq_enhance(lambda_factor=-5.0) == {'FINISHED'}
    assert bpy.ops.object.tq_shape_family(lambda_end=-10.0, steps=2) == {'FINISHED'}
    assert len(cache.smoothers) == 1
    # The stack smooths the evaluated mesh of the modifiers above its step: its own entry per
    # object and step (the same topology here, but in general not the mesh's).
    assert bpy.ops.object.tq_stack_add(kind='ENHANCE') == {'FINISHED'}
    assert _kept_for(cache, obj.data) == {"tqlbo": smoother}
    assert [k for k, _ in cache.smoothers.items() if k[0] == "stack"] == [("stack", obj.session_uid, 0, "tqlbo")]
    # Another kind is another entry.
    obj.tq_smooth_stack.modifiers[0].laplacian = 'cotan'
    bpy.context.evaluated_depsgraph_get()
    assert ("stack", obj.session_uid, 0, "cotan") in dict(cache.smoothers.items()) and len(cache.smoothers) == 3
    # Linked duplicates share their mesh's entry.
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=3)
    ico = bpy.context.active_object
    assert bpy.ops.object.tq_smooth(lambda_factor=0.5) == {'FINISHED'}
    (ico_smoother,) = _kept_for(cache, ico.data).values()
    assert bpy.ops.object.duplicate(linked=True) == {'FINISHED'}
    twin = bpy.context.active_object
    assert twin != ico and twin.data == ico.data
    assert bpy.ops.object.tq_smooth(lambda_factor=0.5) == {'FINISHED'}
    assert _kept_for(cache, ico.data) == {"tqlbo": ico_smoother} and len(cache.smoothers) == 4


def test_a_topology_change_invalidates_the_kept_smoother(bpy, tqlbo, cache):
    import bmesh

    obj = import_obj("spot_quadrangulated.obj")
    assert bpy.ops.object.tq_smooth(lambda_factor=0.5) == {'FINISHED'}
    first = _kept_for(cache, obj.data)["tqlbo"]
    assert first.n_vertices == len(obj.data.vertices)
    # Same counts, other faces: only the hash tells.
    with edited(obj) as bm:
        face = bm.faces[10]
        verts = list(face.verts)
        bm.faces.remove(face)
        bm.faces.new(verts[1:] + verts[:1])  # the same quad, corners rotated
    p, (cv, fo) = positions32(obj.data).astype(np.float64), topology(obj.data)
    assert bpy.ops.object.tq_smooth(lambda_factor=0.5) == {'FINISHED'}
    second = _kept_for(cache, obj.data)["tqlbo"]
    assert second is not first and len(cache.smoothers) == 1  # replaced, not added
    np.testing.assert_array_equal(positions32(obj.data), tqlbo.smooth(p, cv, fo, lambda_factor=0.5,
                                                                      lambda_border=0.0).astype(np.float32))
    # The stack's entry (per object and step) is replaced on the next topology change too.
    assert bpy.ops.object.tq_stack_add(kind='SMOOTH') == {'FINISHED'}
    key = ("stack", obj.session_uid, 0, "tqlbo")
    kept = dict(cache.smoothers.items())[key]
    with edited(obj) as bm:
        bmesh.ops.delete(bm, geom=[bm.faces[3]], context='FACES_ONLY')
    bpy.context.view_layer.update()
    third = dict(cache.smoothers.items())[key]
    assert third is not kept and third.n_vertices == len(obj.data.vertices) and len(cache.smoothers) == 2
    assert _kept_for(cache, obj.data)["tqlbo"] is second


def test_the_cache_is_bounded(bpy, cache, monkeypatch):
    objs = []
    for k in range(cache.MAX_ENTRIES + 2):
        bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2, location=(3.0 * k, 0.0, 0.0))
        objs.append(bpy.context.active_object)
        assert bpy.ops.object.tq_smooth(lambda_factor=0.5) == {'FINISHED'}
    assert len(cache.smoothers) == cache.MAX_ENTRIES
    assert [bool(_kept_for(cache, o.data)) for o in objs] == [False, False] + [True] * cache.MAX_ENTRIES
    # The vertex budget: the newest entry always stays, older ones go once the sum is over.
    monkeypatch.setattr(cache.smoothers, "max_size", len(objs[0].data.vertices) + 1)
    bpy.context.view_layer.objects.active = objs[0]
    assert bpy.ops.object.tq_smooth(lambda_factor=0.5) == {'FINISHED'}
    assert len(cache.smoothers) == 1 and _kept_for(cache, objs[0].data)


def test_cleared_on_file_load_and_unregister(bpy, cache, addon_module, tmp_path):
    brush = addon_module("tools.brush")
    obj = import_obj("cactus.obj")
    assert bpy.ops.object.tq_smooth(lambda_factor=0.5) == {'FINISHED'}
    path = str(tmp_path / "kept.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.object.mode_set(mode='SCULPT')
    assert bpy.ops.sculpt.tq_enhance_dab(location=obj.matrix_world @ obj.data.vertices[0].co, radius=0.2) == {'FINISHED'}
    bpy.ops.object.mode_set(mode='OBJECT')
    assert len(cache.smoothers) == 1 and len(brush._BRUSHES) == 1
    bpy.ops.wm.open_mainfile(filepath=path)
    assert len(cache.smoothers) == 0 and len(brush._BRUSHES) == 0
    assert bpy.ops.object.tq_smooth(lambda_factor=0.5) == {'FINISHED'}
    bpy.ops.wm.read_homefile(use_empty=True)
    assert len(cache.smoothers) == 0
    # Unregistering removes the handler and frees everything kept.
    import_obj("cactus.obj")
    assert bpy.ops.object.tq_smooth(lambda_factor=0.5) == {'FINISHED'}
    cache.unregister()
    try:
        assert len(cache.smoothers) == 0 and cache.on_load_post not in bpy.app.handlers.load_post
    finally:
        cache.register()
    assert cache.on_load_post in bpy.app.handlers.load_post
