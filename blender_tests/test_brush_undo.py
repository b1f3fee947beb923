# SPDX-License-Identifier: GPL-3.0-or-later
"""Undo of the Enhance tool (issue 12, item 6): one stroke — a press, many drag previews, the
release — is one undo step (a Global one), and undoing it restores the pre-stroke positions bit
for bit; consecutive strokes are one step each; mixed with Blender's own Sculpt steps (Mesh
Filter here) every undo and redo lands on the right positions — which needs the base step the
commit pushes after a foreign change (``push_undo_base``). The modal's own ``_commit`` runs on a
real ``DabSession`` (only the event loop is left out).
"""

from types import SimpleNamespace

import numpy as np
import pytest
from support import import_obj
from test_brush import dab, diag, positions, sculpt, world


@pytest.fixture
def tool(addon_module):
    return addon_module("tools.brush_tool")


def run_stroke(bpy, tool, brush, tqlbo, obj, centres_local, r_local, strength):
    """Press + drag previews at ``centres_local`` + release through the modal's ``_commit``."""
    op = tool.SCULPT_OT_tq_enhance_stroke
    session = brush.DabSession(obj, tqlbo, interactive=True)
    for c in centres_local:
        assert session.preview(c, r_local, strength) > 0
    last = centres_local[-1]
    loc_world = tuple(world(obj, last))
    stub = SimpleNamespace(
        _obj=obj, _session=session, _timer=None, _handle=None, falloff='SMOOTH', use_symmetry=True, stroke_method='DRAG_DOT',
        # (world location, world radius, local centre, local radius, face set, signed strength)
        _hit=(loc_world, r_local, last, r_local, None, strength),
    )
    stub._cleanup = lambda context: op._cleanup(stub, context)
    return op._commit(stub, bpy.context)


def _state(bpy):
    return positions(bpy.context.active_object.data).tobytes()


def test_one_stroke_is_one_undo_step(bpy, tool, addon_module, tqlbo):
    brush = addon_module("tools.brush")
    obj = sculpt(bpy, import_obj("camel.obj"))
    name = obj.name
    base = positions(obj.data)
    r = 0.06 * diag(base)
    states = [base.tobytes()]
    for centres in ((1000, 1010, 1020, 1100, 1200), (4000, 4100), (2500,)):
        obj = bpy.data.objects[name]
        p = positions(obj.data)
        path = [p[i].astype(np.float64) for i in centres]
        assert run_stroke(bpy, tool, brush, tqlbo, obj, path, r, -20.0) == {'FINISHED'}
        states.append(_state(bpy))
        assert states[-1] != states[-2]
    # Previews pushed nothing: one undo goes back exactly one stroke.
    bpy.ops.ed.undo()
    assert _state(bpy) == states[2]
    bpy.ops.ed.redo()
    assert _state(bpy) == states[3]
    # One undo per stroke, back to the first stroke's pre-stroke positions.
    for k in (2, 1, 0):
        bpy.ops.ed.undo()
        assert _state(bpy) == states[k], k
        assert bpy.data.objects[name].mode == 'SCULPT'
    for k in (1, 2, 3):
        bpy.ops.ed.redo()
        assert _state(bpy) == states[k], k


def test_mixed_with_blenders_sculpt_steps(bpy, tool, addon_module, tqlbo, capfd):
    """Enhance stroke, Blender's Mesh Filter (a Sculpt step), Enhance stroke: every undo and
    redo lands on one of the states in order, bit-exact. The stroke after the filter pushes one
    base step (an undo press that changes nothing visible)."""
    brush = addon_module("tools.brush")
    obj = sculpt(bpy, import_obj("spot_quadrangulated.obj"))
    s0 = _state(bpy)
    p = positions(obj.data)
    assert run_stroke(bpy, tool, brush, tqlbo, obj, [p[5].astype(np.float64)], 0.3, -20.0) == {'FINISHED'}
    s1 = _state(bpy)
    assert bpy.ops.sculpt.mesh_filter('EXEC_DEFAULT', True, type='INFLATE', strength=0.05) == {'FINISHED'}
    s2 = _state(bpy)
    obj = bpy.context.active_object
    p = positions(obj.data)
    capfd.readouterr()
    assert run_stroke(bpy, tool, brush, tqlbo, obj, [p[50].astype(np.float64)], 0.3, -20.0) == {'FINISHED'}
    s3 = _state(bpy)
    assert len({s0, s1, s2, s3}) == 4
    bpy.context.window_manager.print_undo_steps()
    steps = capfd.readouterr().out
    names = [line.split("name='")[1].rstrip("'") for line in steps.splitlines() if "name='" in line]
    kinds = [line.split("type='")[1].split("'")[0] for line in steps.splitlines() if "type='" in line]
    assert kinds[-3:] == ["Sculpt", "Global Undo", "Global Undo"], steps
    assert names[-2:] == ["Enhance: before stroke", "TQ Laplacian: Enhance Dab"], steps
    # Undo: the second stroke, its base step, the filter, the first stroke.
    expected_undo = [s2, s2, s1, s0]
    got = []
    for _ in expected_undo:
        bpy.ops.ed.undo()
        got.append(_state(bpy))
    assert got == expected_undo
    expected_redo = [s1, s2, s2, s3]
    got = []
    for _ in expected_redo:
        bpy.ops.ed.redo()
        got.append(_state(bpy))
    assert got == expected_redo


def test_without_the_base_step_blender_loses_the_undo(bpy, capfd):
    """Why ``push_undo_base`` exists — Blender's behaviour, not ours: a Global step right after a
    Sculpt step restores nothing on undo, and the next undo jumps over both. If this starts to
    fail, Blender fixed it and the base step can go."""
    obj = sculpt(bpy, import_obj("spot_quadrangulated.obj"))
    s0 = _state(bpy)
    assert bpy.ops.sculpt.mesh_filter('EXEC_DEFAULT', True, type='INFLATE', strength=0.05) == {'FINISHED'}
    obj = bpy.context.active_object
    p = positions(obj.data)
    assert dab(bpy, location=world(obj, p[50]), radius=0.3, strength=-20.0) == {'FINISHED'}
    s2 = _state(bpy)
    bpy.ops.ed.undo()
    assert _state(bpy) == s2, "undoing the Global step after a Sculpt step restored the positions"
    bpy.ops.ed.undo()
    assert _state(bpy) == s0
