# SPDX-License-Identifier: GPL-3.0-or-later
"""The Enhance sculpt brush in Blender: ``sculpt.tq_enhance_dab`` (what the Drag Dot tool commits)
and ``DabSession`` (what the tool previews), headless in Sculpt Mode.

Only vertices inside the sphere move and the result is exactly the core's; rim vertices stay
bit-exact; inflation adds volume and smoothing removes it; the mesh's X mirror gives an exactly
mirrored dab; undo restores the positions bit-exactly and redo re-applies them; n-gons,
boundaries and non-manifold parts work; a dab that hits nothing changes nothing; bad input is
reported and leaves the mesh alone; the tool is registered for Sculpt Mode.
"""

import numpy as np
import pytest
from blender_env import read_positions, read_topology
from support import assert_unchanged, import_obj, new_mesh_object, snapshot


@pytest.fixture
def brush(addon_module):
    return addon_module("tools.brush")


def positions(mesh):
    return read_positions(mesh, np.float32)


def sculpt(bpy, obj):
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode='SCULPT')
    assert obj.mode == 'SCULPT'
    # Background Blender starts with undo disabled until the first explicit push.
    bpy.ops.ed.undo_push(message="start")
    return obj


def dab(bpy, **props):
    """``sculpt.tq_enhance_dab`` as the tool commits it: with an undo push. (A plain ``bpy.ops``
    call from Python pushes no undo step; the second positional argument asks for one.)"""
    return bpy.ops.sculpt.tq_enhance_dab('EXEC_DEFAULT', True, **props)


def world(obj, p):
    """Object-space point(s) -> world space (the operator takes world coordinates; Blender's OBJ
    importer puts its axis conversion into the object's matrix)."""
    m = np.array(obj.matrix_world, dtype=np.float64)
    return np.asarray(p, dtype=np.float64) @ m[:3, :3].T + m[:3, 3]


def volume(p, mesh):
    total = 0.0
    for poly in mesh.polygons:
        v = [p[i].astype(np.float64) for i in poly.vertices]
        for k in range(1, len(v) - 1):
            total += np.dot(v[0], np.cross(v[k], v[k + 1])) / 6.0
    return total


def diag(p):
    return float(np.linalg.norm(p.max(0) - p.min(0)))


def test_tool_and_operators_are_registered(bpy, addon_module):
    from bl_ui.space_toolsystem_common import ToolSelectPanelHelper

    tool_cls = ToolSelectPanelHelper._tool_class_from_space_type('VIEW_3D')
    ids = []
    for item in tool_cls._tools['SCULPT']:
        # ToolDef is a namedtuple; a group of tools is a plain tuple of them.
        group = (item,) if hasattr(item, "idname") else item if isinstance(item, tuple) else ()
        ids += [t.idname for t in group if hasattr(t, "idname")]
    assert addon_module("tools.brush_tool").TOOL_IDNAME in ids
    assert hasattr(bpy.ops.sculpt, "tq_enhance_dab") and hasattr(bpy.ops.sculpt, "tq_enhance_stroke")
    # The modal stroke needs a 3D Viewport: its poll says so instead of failing later.
    obj = sculpt(bpy, import_obj("spot_control_mesh.obj"))
    assert obj.mode == 'SCULPT'
    with pytest.raises(RuntimeError, match="3D Viewport"):
        bpy.ops.sculpt.tq_enhance_stroke('INVOKE_DEFAULT')


def test_dab_moves_only_inside_matches_core_and_keeps_rim(bpy, run_op, tqlbo, brush):
    obj = sculpt(bpy, import_obj("camel.obj"))
    mesh = obj.data
    base = positions(mesh)
    assert np.allclose(np.array(obj.matrix_world.to_scale()), 1.0)  # a rotation: radii are the same
    c = base[2500].astype(np.float64)
    r = 0.1 * diag(base)
    result, reports = run_op(bpy.ops.sculpt.tq_enhance_dab, location=world(obj, c), radius=r, strength=-20.0)
    assert result == {'FINISHED'}, reports
    after = positions(mesh)
    d = np.linalg.norm(base.astype(np.float64) - c, axis=1)
    moved = np.any(after != base, axis=1)
    assert moved.sum() > 100
    assert not moved[d >= r].any(), "a vertex at or beyond the rim moved"
    # Exactly the core's dab, rounded to float32 once.
    cv, fo = read_topology(mesh)
    # What the operator dabs with: its float32 properties, moved into object space.
    c_local, r_local = brush.local_sphere(obj, world(obj, c).astype(np.float32), float(np.float32(r)))
    ref = tqlbo.EnhanceBrush(base, cv, fo).apply(base.astype(np.float64), c_local, r_local, strength=-20.0).astype(np.float32)
    assert np.array_equal(after, ref)


def test_inflation_adds_volume_smoothing_removes_it(bpy):
    obj = sculpt(bpy, import_obj("camel.obj"))
    name = obj.name
    mesh = obj.data
    base = positions(mesh)
    top = world(obj, base[np.argmax(world(obj, base)[:, 2])])  # the hump (highest point)
    r = 0.1 * diag(base)
    v0 = abs(volume(base, mesh))
    assert dab(bpy, location=top, radius=r, strength=-50.0) == {'FINISHED'}
    v_enh = abs(volume(positions(mesh), mesh))
    bpy.ops.ed.undo()
    mesh = bpy.data.objects[name].data  # undo replaced the Python references
    assert np.array_equal(positions(mesh), base)
    assert dab(bpy, location=top, radius=r, strength=50.0) == {'FINISHED'}
    v_smooth = abs(volume(positions(mesh), mesh))
    assert v_smooth < v0 < v_enh, (v_smooth, v0, v_enh)


def _mirror_grid(bpy, n=20):
    """A quad grid z = exp(-x² - y²) on x, y = i/n, exactly symmetric in x (float32 too)."""
    idx = np.arange(-n, n + 1)
    xs = idx / n
    verts = [(x, y, float(np.exp(-x * x - 2 * y * y))) for y in xs for x in xs]
    w = len(xs)
    faces = [(j * w + i, j * w + i + 1, (j + 1) * w + i + 1, (j + 1) * w + i) for j in range(w - 1) for i in range(w - 1)]
    obj = new_mesh_object("MirrorGrid", verts, (), faces)
    p = positions(obj.data)
    key = {tuple(q): k for k, q in enumerate(p.tolist())}
    partner = np.array([key[(-q[0] + 0.0, q[1], q[2])] for q in p.tolist()])
    return obj, partner


def test_symmetric_dab_mirrors_exactly(bpy):
    obj, partner = _mirror_grid(bpy)
    sculpt(bpy, obj)
    mesh = obj.data
    base = positions(mesh)
    loc = (0.15, 0.1, float(np.exp(-0.15**2 - 2 * 0.1**2)))  # near the mirror plane: spheres overlap
    mesh.use_mirror_x = False
    assert dab(bpy, location=loc, radius=0.5, strength=-30.0) == {'FINISHED'}
    one_sided = positions(mesh)
    mirrored = one_sided[partner] * np.array([-1, 1, 1], dtype=np.float32)
    assert np.abs(one_sided - mirrored).max() > 1e-3, "without symmetry the dab should be one-sided"
    bpy.ops.ed.undo()
    mesh = bpy.context.active_object.data
    assert np.array_equal(positions(mesh), base)
    mesh.use_mirror_x = True
    assert dab(bpy, location=loc, radius=0.5, strength=-30.0) == {'FINISHED'}
    after = positions(mesh)
    mirrored = after[partner] * np.array([-1, 1, 1], dtype=np.float32)
    assert np.abs(after - base).max() > 1e-3
    # Symmetric to rounding in the core (~1e-15), so bit-exact after float32 rounding except
    # where a value sits on a rounding boundary: at most one float32 ulp (1e-12 near zero).
    ulp = np.maximum(np.spacing(np.abs(after).astype(np.float32)), 1e-12)
    assert np.all(np.abs(after - mirrored) <= ulp), np.abs(after - mirrored).max()
    # use_symmetry=False ignores the mesh's flag.
    bpy.ops.ed.undo()
    mesh = bpy.context.active_object.data
    assert dab(bpy, location=loc, radius=0.5, strength=-30.0, use_symmetry=False) == {'FINISHED'}
    assert np.array_equal(positions(mesh), one_sided)


def test_undo_restores_bit_exact_and_redo_reapplies(bpy):
    obj = sculpt(bpy, import_obj("sword_quad_dominant.obj"))
    name = obj.name
    base = positions(obj.data)
    c = world(obj, base[7000])
    assert dab(bpy, location=c, radius=0.05 * diag(base), strength=-25.0) == {'FINISHED'}
    after = positions(bpy.data.objects[name].data)
    assert not np.array_equal(after, base)
    bpy.ops.ed.undo()
    obj = bpy.data.objects[name]
    assert obj.mode == 'SCULPT'
    assert positions(obj.data).tobytes() == base.tobytes()
    bpy.ops.ed.redo()
    assert positions(bpy.data.objects[name].data).tobytes() == after.tobytes()


@pytest.mark.parametrize("model", ["mixed_faring_hybrid_open.obj", "hand_lowres_open.obj", "spot_control_mesh.obj"])
def test_ngons_and_boundaries(bpy, model):
    obj = sculpt(bpy, import_obj(model))
    base = positions(obj.data)
    r = 0.3 * diag(base)
    for v in (0, len(base) // 2):
        for s in (-40.0, 40.0):
            assert bpy.ops.sculpt.tq_enhance_dab(location=world(obj, base[v]), radius=r, strength=s) == {'FINISHED'}
    after = positions(obj.data)
    assert np.isfinite(after).all() and not np.array_equal(after, base)


def test_non_manifold_loose_and_wire_parts(bpy):
    verts = [(0, 0, 0), (0, 0, 1), (1, 0, 0), (1, 0, 1), (-1, 0, 0), (-1, 0, 1), (0, 1, 0), (0, 1, 1),
             (0.5, -0.5, 0.5), (2, 0, 0), (2, 1, 0)]
    faces = [(0, 2, 3, 1), (0, 1, 5, 4), (0, 6, 7, 1)]  # three quads on one edge
    obj = sculpt(bpy, new_mesh_object("Fin", verts, [(9, 10)], faces))  # + loose vertex 8, wire edge 9–10
    base = positions(obj.data)
    assert bpy.ops.sculpt.tq_enhance_dab(location=(0, 0, 0.5), radius=5.0, strength=-20.0) == {'FINISHED'}
    after = positions(obj.data)
    assert np.isfinite(after).all()
    assert np.array_equal(after[8:], base[8:]), "loose and wire vertices have no faces: they must stay"
    assert not np.array_equal(after[:8], base[:8])


def test_dab_that_hits_nothing_does_nothing(bpy):
    obj = sculpt(bpy, import_obj("spot_quadrangulated.obj"))
    before = snapshot(obj.data)
    assert bpy.ops.sculpt.tq_enhance_dab(location=(100.0, 100.0, 100.0), radius=0.5, strength=-10.0) == {'CANCELLED'}
    assert bpy.ops.sculpt.tq_enhance_dab(location=(0.0, 0.0, 0.0), radius=10.0, strength=0.0) == {'CANCELLED'}
    assert_unchanged(before, obj.data)


def test_bad_input_is_reported_and_leaves_the_mesh(bpy):
    obj = import_obj("spot_control_mesh.obj")
    with pytest.raises(RuntimeError, match=r"Sculpt Mode|Not available"):
        bpy.ops.sculpt.tq_enhance_dab(location=(0, 0, 0), radius=1.0)
    sculpt(bpy, obj)
    before = snapshot(obj.data)
    with pytest.raises(RuntimeError, match="radius must be positive"):
        bpy.ops.sculpt.tq_enhance_dab(location=(0, 0, 0), radius=0.0)
    with pytest.raises(RuntimeError, match="strength"):
        bpy.ops.sculpt.tq_enhance_dab(location=(0, 0, 0), radius=1.0, strength=float("nan"))
    assert_unchanged(before, obj.data)


def test_drag_dot_session_restores_previous_preview(bpy, brush, tqlbo):
    """What the modal does on press / drag / Esc, without the modal."""
    obj = sculpt(bpy, import_obj("camel.obj"))
    mesh = obj.data
    base = positions(mesh)
    r = 0.08 * diag(base)
    a, b = base[1000].astype(float), base[6000].astype(float)
    session = brush.DabSession(obj, tqlbo, interactive=True)  # as the modal: a stroke grid
    assert session.preview(a, r, -20.0) > 0
    at_a = positions(mesh)
    assert session.preview(b, r, -20.0) > 0
    at_b = positions(mesh)
    session.restore()
    session.close()
    assert np.array_equal(positions(mesh), base)
    # The preview at b shows exactly a single one-shot dab at b (the one at a was restored first).
    fresh = brush.DabSession(obj, tqlbo)
    fresh.preview(b, r, -20.0)
    assert np.array_equal(positions(mesh), at_b)
    assert not np.array_equal(at_a, at_b)
    fresh.restore()
    assert np.array_equal(positions(mesh), base)


def test_topology_change_rebuilds_the_cached_brush(bpy, brush):
    obj = sculpt(bpy, import_obj("spot_control_mesh.obj"))
    base = positions(obj.data)
    c = world(obj, base[5])
    assert bpy.ops.sculpt.tq_enhance_dab(location=c, radius=0.3, strength=-10.0) == {'FINISHED'}
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.mesh.select_all(action='SELECT')
    bpy.ops.mesh.subdivide()
    bpy.ops.object.mode_set(mode='SCULPT')
    assert len(obj.data.vertices) > len(base)
    assert bpy.ops.sculpt.tq_enhance_dab(location=c, radius=0.3, strength=-10.0) == {'FINISHED'}
    assert np.isfinite(positions(obj.data)).all()
