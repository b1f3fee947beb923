# SPDX-License-Identifier: GPL-3.0-or-later
"""The Enhance tool's *Space* stroke (issue 12, item 2, optional): dabs every ``spacing`` % of
the on-screen radius along the cursor's path, each on the result of the previous ones, released
as one undo step. Each dab is exactly a ``sculpt.tq_enhance_dab`` on the mesh as the previous
dabs left it (tested bit for bit, with masks and hidden vertices); the modal's own methods
place the dabs at the spacing, cap them per tick, and commit one undo step.
"""

from types import SimpleNamespace

import numpy as np
import pytest
from support import import_obj
from test_brush import dab, diag, positions, sculpt, world
from test_brush_masks import set_attribute


@pytest.fixture
def brush(addon_module):
    return addon_module("tools.brush")


@pytest.fixture
def tool(addon_module):
    return addon_module("tools.brush_tool")


def test_space_properties_defaults_and_ranges(bpy, tool):
    props = bpy.ops.sculpt.tq_enhance_stroke.get_rna_type().properties
    assert props["stroke_method"].default == 'DRAG_DOT'
    assert {i.identifier for i in props["stroke_method"].enum_items} == {'DRAG_DOT', 'SPACE'}
    sp = props["spacing"]
    assert (sp.default, sp.hard_min, sp.hard_max, sp.subtype) == (tool.SPACING_DEFAULT, 1, 500, 'PERCENTAGE')


def test_space_dabs_add_up_like_sequential_operator_dabs(bpy, tqlbo, brush):
    obj = sculpt(bpy, import_obj("camel.obj"))
    mesh = obj.data
    base = positions(mesh)
    rng = np.random.default_rng(5)
    set_attribute(mesh, ".sculpt_mask", 'POINT', 'FLOAT', rng.choice(np.array([0, 0.4, 1], np.float32), len(base)))
    set_attribute(mesh, ".hide_vert", 'POINT', 'BOOLEAN', rng.random(len(base)) < 0.03)
    bpy.ops.ed.undo_push(message="protection")
    r = 0.08 * diag(base)
    path = [world(obj, base[v]) + 1e-3 for v in (2500, 2510, 2530)]
    session = brush.DabSession(obj, tqlbo, interactive=True, overlay=True)
    dabs = []
    for point in path:
        loc, rad, strength = brush.as_operator_values(point, r, -15.0)
        centre, radius = brush.local_sphere(obj, loc, rad)
        assert session.accumulate(centre, radius, strength) > 0
        dabs.append((loc, rad, strength))
    assert positions(mesh).tobytes() == base.tobytes(), "the overlay shows the stroke, the mesh is untouched"
    result = session.accumulated()
    ov = session.overlay
    assert ov.positions.tobytes() == result[ov.vertices].tobytes()
    changed = np.flatnonzero(np.any(result != base, axis=1))
    assert np.isin(changed, ov.vertices).all()
    session.restore()
    session.close()
    # The same dabs one after the other through the operator: bit for bit the stroke's result.
    for loc, rad, strength in dabs:
        assert dab(bpy, location=loc, radius=rad, strength=strength) == {'FINISHED'}
    after = positions(bpy.context.active_object.data)
    assert after.tobytes() == result.tobytes()
    # And not one dab: the dabs added up.
    bpy.ops.ed.undo()
    bpy.ops.ed.undo()
    bpy.ops.ed.undo()
    assert positions(bpy.context.active_object.data).tobytes() == base.tobytes()
    assert dab(bpy, location=dabs[-1][0], radius=r, strength=-15.0) == {'FINISHED'}
    assert not np.array_equal(positions(bpy.context.active_object.data), result)


def _space_stub(bpy, tool, brush, tqlbo, obj, spacing, overlay):
    """The stroke operator's state with its real Space methods; the viewport ray cast stands in:
    cursor x (pixels) walks along the camel's back, 1 px = 1 % of the path."""
    op = tool.SCULPT_OT_tq_enhance_stroke
    base = positions(obj.data)
    a, b = world(obj, base[2500]), world(obj, base[2600])
    r = 0.05 * diag(base)
    stub = SimpleNamespace(
        _obj=obj, _session=brush.DabSession(obj, tqlbo, interactive=True, overlay=overlay), _hit=None,
        _settings=bpy.context.scene.tq_enhance_brush, _events=tool.StrokeEvents(), _pressure=1.0, _mouse=(0.0, 0.0),
        _screen_radius=50.0, _last_dab_mouse=None, falloff='SMOOTH', use_symmetry=False,
        use_automask_face_sets=False, stroke_method='SPACE', spacing=spacing,
    )
    stub._hit_at = lambda *args: op._hit_at(stub, *args)
    rays = []

    def ray_cast(context):
        rays.append(tuple(stub._mouse))
        t = stub._mouse[0] / 100.0
        return stub._hit_at(a + t * (b - a), r, -20.0, None)

    stub._ray_cast = ray_cast
    stub._space_update = lambda context: op._space_update(stub, context)
    stub._commit_space = lambda context: op._commit_space(stub, context)
    stub._cleanup = lambda context: stub._session.close()
    return op, stub, rays, base


@pytest.mark.parametrize("overlay", [True, False])
def test_space_stroke_spacing_cap_and_one_undo_step(bpy, tqlbo, brush, tool, overlay):
    obj = sculpt(bpy, import_obj("camel.obj"))
    op, stub, rays, base = _space_stub(bpy, tool, brush, tqlbo, obj, spacing=10, overlay=overlay)
    ctx = bpy.context
    op._update(stub, ctx)  # the press: one dab under the cursor
    assert rays == [(0.0, 0.0)]
    stub._mouse = (23.0, 0.0)  # 10 % of a 50 px radius: a dab every 5 px
    op._update(stub, ctx)
    assert rays[1:] == [(5.0, 0.0), (10.0, 0.0), (15.0, 0.0), (20.0, 0.0)]
    stub._mouse = (24.0, 0.0)  # the spacing is not reached: no dab
    op._update(stub, ctx)
    assert len(rays) == 5 and stub._events.pending is None
    stub._mouse = (200.0, 0.0)  # a flick: at most MAX_DABS_PER_TICK now, the rest next tick
    op._update(stub, ctx)
    assert len(rays) == 5 + tool.MAX_DABS_PER_TICK and stub._events.pending is not None
    assert stub._last_dab_mouse == (20.0 + 5.0 * tool.MAX_DABS_PER_TICK, 0.0)
    if overlay:
        assert positions(obj.data).tobytes() == base.tobytes()
    result = stub._session.accumulated()
    assert op._commit(stub, ctx) == {'FINISHED'}
    after = positions(bpy.context.active_object.data)
    assert after.tobytes() == result.tobytes() and np.any(after != base)
    bpy.ops.ed.undo()  # one step for the whole stroke
    assert positions(bpy.context.active_object.data).tobytes() == base.tobytes()
