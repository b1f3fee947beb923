# SPDX-License-Identifier: GPL-3.0-or-later
"""The Enhance brush refuses, with a message naming the reason and the mesh left exactly as it
was, where Blender's own brushes would edit something else than the base positions (issue 12,
item 5): Dynamic Topology, a Multiresolution modifier at a sculpt level > 0, editing a shape key
other than the basis, a non-mesh object. With the basis key active it edits the basis as
Blender does (the other keys keep their offsets).
"""

import numpy as np
import pytest
from support import assert_unchanged, import_obj, snapshot
from test_brush import dab, positions, sculpt, world


def key_co(kb):
    co = np.empty(len(kb.data) * 3, dtype=np.float32)
    kb.data.foreach_get("co", co)
    return co.reshape(-1, 3)


def test_non_mesh_object_is_refused_by_poll(bpy):
    if bpy.context.object is not None and bpy.context.object.mode != 'OBJECT':
        bpy.ops.object.mode_set(mode='OBJECT')
    bpy.ops.object.empty_add()
    with pytest.raises(RuntimeError, match="not a mesh"):
        bpy.ops.sculpt.tq_enhance_dab(location=(0, 0, 0), radius=1.0)


def _shape(mesh):
    """The mesh independent of its vertex order: every vertex's position (bit-exact) and every
    face as the cycle of its corners' positions, sorted. Dyntopo's round trip keeps the geometry
    but not always the order (Blender 4.2 alternates between two vertex orders)."""
    co = np.frombuffer(snapshot(mesh)["positions"], dtype=np.float32).reshape(-1, 3)
    keys = [row.tobytes() for row in co]
    faces = []
    for poly in mesh.polygons:
        cycle = [keys[v] for v in poly.vertices]
        start = min(range(len(cycle)), key=cycle.__getitem__)
        faces.append(tuple(cycle[start:] + cycle[:start]))
    return sorted(keys), sorted(faces)


def test_dynamic_topology_is_refused(bpy):
    obj = sculpt(bpy, import_obj("spot_control_mesh.obj"))
    # Dyntopo triangulates the mesh when it is turned on: compare against a round trip.
    bpy.ops.sculpt.dynamic_topology_toggle()
    bpy.ops.sculpt.dynamic_topology_toggle()
    before = _shape(obj.data)
    bpy.ops.sculpt.dynamic_topology_toggle()
    assert obj.use_dynamic_topology_sculpting
    with pytest.raises(RuntimeError, match="Dynamic Topology"):
        bpy.ops.sculpt.tq_enhance_dab(location=(0, 0, 0), radius=1.0, strength=-10.0)
    bpy.ops.sculpt.dynamic_topology_toggle()
    assert not obj.use_dynamic_topology_sculpting
    assert _shape(obj.data) == before


def test_multires_above_level_zero_is_refused(bpy):
    obj = import_obj("spot_control_mesh.obj")
    bpy.context.view_layer.objects.active = obj
    mod = obj.modifiers.new("Multires", 'MULTIRES')
    bpy.ops.object.multires_subdivide(modifier=mod.name, mode='CATMULL_CLARK')
    assert mod.sculpt_levels == 1
    sculpt(bpy, obj)
    before = snapshot(obj.data)
    base = positions(obj.data)
    c = world(obj, base[5])
    with pytest.raises(RuntimeError, match=r"Multiresolution.*sculpt level 1"):
        bpy.ops.sculpt.tq_enhance_dab(location=c, radius=0.3, strength=-10.0)
    assert_unchanged(before, obj.data)
    # At sculpt level 0 Blender sculpts the base mesh too: the brush works.
    mod.sculpt_levels = 0
    assert bpy.ops.sculpt.tq_enhance_dab(location=c, radius=0.3, strength=-10.0) == {'FINISHED'}
    assert not np.array_equal(positions(obj.data), base)


def test_non_basis_shape_key_is_refused_basis_is_edited_with_offsets_kept(bpy):
    obj = import_obj("spot_control_mesh.obj")
    bpy.context.view_layer.objects.active = obj
    basis = obj.shape_key_add(name="Basis")
    key = obj.shape_key_add(name="Smile", from_mix=False)
    base = positions(obj.data)
    offset = np.zeros_like(base)
    offset[::2, 2] = 0.05
    key.data.foreach_set("co", (base + offset).reshape(-1))
    key.value = 0.0
    obj.active_shape_key_index = 1
    sculpt(bpy, obj)
    before = snapshot(obj.data)
    c = world(obj, base[5])
    with pytest.raises(RuntimeError, match="shape key 'Smile'"):
        bpy.ops.sculpt.tq_enhance_dab(location=c, radius=0.3, strength=-20.0)
    assert_unchanged(before, obj.data)
    assert np.array_equal(key_co(obj.data.shape_keys.key_blocks["Smile"]), base + offset)
    # The basis active: the dab edits the basis; the relative key keeps its offset.
    obj.active_shape_key_index = 0
    assert dab(bpy, location=c, radius=0.3, strength=-20.0) == {'FINISHED'}
    after = positions(obj.data)
    assert not np.array_equal(after, base)
    kb = obj.data.shape_keys.key_blocks
    assert np.array_equal(key_co(kb["Basis"]), after)
    assert np.allclose(key_co(kb["Smile"]) - after, offset, atol=1e-6)
    # What Blender evaluates (the key mix) is what the brush wrote.
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    assert np.array_equal(positions(ev), after)
    assert basis.name == "Basis"
