# SPDX-License-Identifier: GPL-3.0-or-later
"""The Enhance tool's feel, headless (issue 12, items 2 and 3): the scene's brush settings
(defaults, ranges), F / Shift+F ``wm.radial_control`` entries in the tool's keymap whose data
paths resolve to those settings, the hover operator, pen pressure scaling strength and radius
of the dab, and mouse-move coalescing: the real ``modal`` driven with stand-in events gives one
solve per timer tick, for the newest cursor position, however many moves were queued.
"""

from types import SimpleNamespace

import pytest


@pytest.fixture
def tool(addon_module):
    return addon_module("tools.brush_tool")


def ev(type, value='NOTHING', x=0, y=0, pressure=1.0):
    return SimpleNamespace(type=type, value=value, mouse_region_x=x, mouse_region_y=y, pressure=pressure)


def test_settings_defaults_and_ranges(bpy, tool, addon_module):
    schema = addon_module("core.schema")
    s = bpy.context.scene.tq_enhance_brush
    props = s.bl_rna.properties
    assert (s.radius_unit, s.radius_px, s.strength) == ('VIEW', 60, schema.DEFAULT_STRENGTH)
    assert s.radius == pytest.approx(0.1)
    assert not s.use_pressure_strength and not s.use_pressure_radius
    assert (props["radius_px"].hard_min, props["radius_px"].hard_max) == (1, 5000)
    assert props["radius"].hard_min > 0.0
    assert (props["strength"].hard_min, props["strength"].hard_max, props["strength"].soft_max) == (0.0, 1e6, 100.0)
    s.radius_px = 0
    assert s.radius_px == 1
    s.strength = -5.0
    assert s.strength == 0.0
    # The stroke keeps direction, falloff, symmetry and Face Sets; size and strength are the scene's.
    stroke = bpy.ops.sculpt.tq_enhance_stroke.get_rna_type().properties
    assert {"direction", "falloff", "use_symmetry", "use_automask_face_sets"} <= set(stroke.keys())
    assert "radius_px" not in stroke.keys() and "strength" not in stroke.keys()
    assert stroke["use_automask_face_sets"].default is False
    dab = bpy.ops.sculpt.tq_enhance_dab.get_rna_type().properties
    assert dab["use_automask_face_sets"].default is False and dab["face_set"].default == 0


def test_radial_control_keymap_items_point_at_the_settings(bpy, tool):
    items = {(kmi[0], kmi[1]["type"], kmi[1].get("shift", False)): kmi[2] for kmi in tool.VIEW3D_T_tq_enhance.bl_keymap}
    radius = items[("wm.radial_control", 'F', False)]["properties"]
    strength = items[("wm.radial_control", 'F', True)]["properties"]
    assert dict(radius)["data_path_primary"] == tool.RADIUS_PATH == "scene.tq_enhance_brush.radius_px"
    assert dict(strength)["data_path_primary"] == tool.STRENGTH_PATH == "scene.tq_enhance_brush.strength"
    assert ("sculpt.tq_enhance_hover", 'MOUSEMOVE', False) in items
    assert ("sculpt.tq_enhance_stroke", 'LEFTMOUSE', False) in items
    # radial_control resolves its path from the context: the paths must reach the settings.
    s = bpy.context.scene.tq_enhance_brush
    s.radius_px, s.strength = 77, 12.5
    assert bpy.context.path_resolve(tool.RADIUS_PATH) == 77
    assert bpy.context.path_resolve(tool.STRENGTH_PATH) == 12.5
    # The keymap Blender builds from bl_keymap (lazily in the UI; here as the toolbar does it):
    # real keymap items with the operator's real properties.
    from bl_ui.space_toolsystem_common import ToolSelectPanelHelper

    cls = ToolSelectPanelHelper._tool_class_from_space_type('VIEW_3D')
    cls.register_ensure()  # "needed when key-map data is needed in background mode"
    kcs = bpy.context.window_manager.keyconfigs
    name = f"{cls.keymap_prefix} Sculpt, Enhance"
    km = kcs.addon.keymaps.get(name) or kcs.default.keymaps.get(name)
    assert km is not None, name
    radial = {(kmi.type, kmi.shift): kmi.properties.data_path_primary for kmi in km.keymap_items
              if kmi.idname == "wm.radial_control"}
    assert radial == {('F', False): tool.RADIUS_PATH, ('F', True): tool.STRENGTH_PATH}
    assert {kmi.idname for kmi in km.keymap_items} >= {"sculpt.tq_enhance_stroke", "sculpt.tq_enhance_hover"}


def test_pressure_scales_strength_and_radius(tool):
    f = tool.pressure_scaled
    assert f(-10.0, 60.0, 0.5, False, False) == (-10.0, 60.0)
    assert f(-10.0, 60.0, 0.5, True, False) == (-5.0, 60.0)
    assert f(-10.0, 60.0, 0.25, False, True) == (-10.0, 15.0)
    assert f(-10.0, 60.0, 0.25, True, True) == (-2.5, 15.0)
    assert f(-10.0, 60.0, 1.7, True, True) == (-10.0, 60.0)  # clamped to 1
    assert f(-10.0, 60.0, 0.0, True, True) == (0.0, 0.6)  # a radius stays positive


def _stub_stroke(tool, settings, sign=-1.0):
    """The modal's state without Blender's modal handler: its real methods, stand-in effects."""
    op = tool.SCULPT_OT_tq_enhance_stroke
    calls = SimpleNamespace(update=[], commit=[], ray=0)
    stub = SimpleNamespace(
        _events=tool.StrokeEvents(), _mouse=(0, 0), _pressure=1.0, _settings=settings, _sign=sign, _hit=None,
        stroke_method='DRAG_DOT',
        _session=SimpleNamespace(restore=lambda: None),
    )
    stub._take_sample = lambda: op._take_sample(stub)
    stub._dab_size = lambda: op._dab_size(stub)
    stub._update = lambda context: calls.update.append((stub._mouse, stub._pressure, stub._dab_size()))

    def ray_cast(context):
        calls.ray += 1
        return ("hit", stub._mouse)

    stub._ray_cast = ray_cast
    stub._commit = lambda context: calls.commit.append(stub._hit) or {'FINISHED'}
    stub._cleanup = lambda context: None
    stub._fail = lambda context, ex: (_ for _ in ()).throw(ex)
    context = SimpleNamespace(area=SimpleNamespace(tag_redraw=lambda: None))
    return (lambda event: op.modal(stub, context, event)), calls


def test_queued_moves_give_one_solve_for_the_newest_position(bpy, tool):
    s = bpy.context.scene.tq_enhance_brush
    s.strength, s.radius_px, s.use_pressure_strength, s.use_pressure_radius = 20.0, 80, True, True
    modal, calls = _stub_stroke(tool, s)
    for k in range(50):
        kind = 'INBETWEEN_MOUSEMOVE' if k % 2 else 'MOUSEMOVE'
        assert modal(ev(kind, x=k, y=2 * k, pressure=0.5 + k / 100)) == {'RUNNING_MODAL'}
    assert calls.update == [], "a mouse move must not solve"
    assert modal(ev('TIMER')) == {'RUNNING_MODAL'}
    assert len(calls.update) == 1
    (mouse, pressure, (strength, radius_px, _)) = calls.update[0]
    assert mouse == (49, 98) and pressure == pytest.approx(0.99)
    # Pressure scales the dab the solve runs: strength and radius.
    assert strength == pytest.approx(-20.0 * 0.99) and radius_px == pytest.approx(80 * 0.99)
    # A tick without a new sample solves nothing.
    modal(ev('TIMER'))
    assert len(calls.update) == 1
    # Release commits at the newest sample, even if no tick solved it yet.
    modal(ev('MOUSEMOVE', x=7, y=8, pressure=1.0))
    assert modal(ev('LEFTMOUSE', 'RELEASE')) == {'FINISHED'}
    assert calls.commit == [("hit", (7, 8))] and len(calls.update) == 1


def test_pressure_toggles_off_ignore_the_pen(bpy, tool):
    s = bpy.context.scene.tq_enhance_brush
    s.strength, s.radius_px, s.use_pressure_strength, s.use_pressure_radius = 20.0, 80, False, False
    modal, calls = _stub_stroke(tool, s, sign=1.0)
    modal(ev('MOUSEMOVE', x=3, y=4, pressure=0.2))
    modal(ev('TIMER'))
    assert calls.update[0][2][:2] == (20.0, 80.0)


def test_escape_cancels(bpy, tool):
    modal, calls = _stub_stroke(tool, bpy.context.scene.tq_enhance_brush)
    modal(ev('MOUSEMOVE', x=3, y=4))
    assert modal(ev('ESC', 'PRESS')) == {'CANCELLED'}
    assert calls.update == [] and calls.commit == []
