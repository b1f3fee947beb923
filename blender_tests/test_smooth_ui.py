# SPDX-License-Identifier: GPL-3.0-or-later
"""The parts of the smoothing UI that headless Blender cannot show: the modal run (progress,
status text, Esc) driven with stand-in window-manager events, and the panel / redo-panel draw
code run against a recording layout that checks every property and operator it is given."""

import numpy as np
import pytest
from modal_support import Context as _Context
from modal_support import Event as _Event
from modal_support import modal_operator
from smooth_support import positions32
from support import assert_unchanged, import_obj, snapshot

# --- a recording layout ------------------------------------------------------------------------


class Layout:
    """Accepts what UILayout accepts; checks that drawn properties and operators exist."""

    def __init__(self, log):
        self.log = log
        self.use_property_split = False
        self.use_property_decorate = True
        self.active = True

    def _sub(self, *args, **kw):
        return Layout(self.log)

    row = column = box = split = _sub

    def separator(self, *args, **kw):
        pass

    def label(self, text="", icon='NONE', **kw):
        self.log.append(("label", text, icon))

    def prop(self, data, name, **kw):
        assert name in data.bl_rna.properties, f"{type(data).__name__} has no property {name!r}"
        self.log.append(("prop", name))

    def prop_search(self, data, name, search_data, search_name, **kw):
        assert name in data.bl_rna.properties, name
        assert search_name in search_data.bl_rna.properties, search_name
        self.log.append(("prop_search", name, search_name))

    def operator(self, idname, **kw):
        import bpy

        module, name = idname.split(".")
        assert hasattr(getattr(bpy.ops, module), name), idname
        self.log.append(("operator", idname))

        class Props:
            pass

        return Props()

    def template_list(self, list_type, list_id, data, prop, active_data, active_prop, **kw):
        import bpy

        assert hasattr(bpy.types, list_type), list_type
        assert prop in data.bl_rna.properties and active_prop in active_data.bl_rna.properties
        self.log.append(("template_list", prop))

    def menu(self, name, **kw):
        import bpy

        assert hasattr(bpy.types, name), name


class Drawn:
    """Stand-in ``self`` for Panel.draw / Operator.draw / UIList.draw_item."""

    def __init__(self, owner=None):
        self.log = []
        self.layout = Layout(self.log)
        if owner is not None:
            for name in owner.bl_rna.properties.keys():
                if name != "rna_type":
                    setattr(self, name, getattr(owner, name))


def test_stack_panel_draws_every_state(bpy, addon_module):
    panel_mod = addon_module("ui.stack_panel")
    Panel, UL = panel_mod.DATA_PT_tq_smooth_stack, panel_mod.TQ_UL_smooth_stack
    obj = import_obj("spot_quadrangulated.obj")
    ctx = bpy.context
    assert Panel.poll(ctx)
    empty = Drawn()
    Panel.draw(empty, ctx)
    assert ("operator", "object.tq_stack_add") in empty.log and ("template_list", "modifiers") in empty.log
    bpy.ops.object.tq_stack_add(kind='SMOOTH')
    bpy.ops.object.tq_stack_add(kind='ENHANCE')
    obj.tq_smooth_stack.modifiers[0].vertex_group = "missing"  # an error line
    bpy.context.evaluated_depsgraph_get()
    full = Drawn()
    Panel.draw(full, ctx)
    drawn = {entry[1] for entry in full.log if entry[0] in ("prop", "prop_search")}
    assert {"lambda_factor", "lambda_border", "iterations", "use_x", "use_volume_preserve", "use_normalized",
            "laplacian", "vertex_group", "invert_vertex_group"} <= drawn
    assert ("operator", "object.tq_stack_apply") in full.log and ("operator", "object.tq_stack_apply_all") in full.log
    assert any(e[0] == "label" and "1 passed through" in e[1] for e in full.log), full.log
    for mod in obj.tq_smooth_stack.modifiers:
        row = Drawn()
        UL.draw_item(row, ctx, row.layout, obj.tq_smooth_stack, mod, 0, obj.tq_smooth_stack, "active_index")
        assert ("prop", "show_viewport") in row.log
        assert any(e[0] == "label" and e[1].startswith("#") for e in row.log), "its position in the stack"
    # The helper deleted by hand: the row and the panel say so; Update recreates it.
    bpy.data.objects.remove(obj.tq_smooth_stack.modifiers[1].helper)
    bpy.context.evaluated_depsgraph_get()
    obj.tq_smooth_stack.active_index = 1
    lost = Drawn()
    Panel.draw(lost, ctx)
    assert any(e[0] == "label" and "helper mesh was deleted" in e[1] for e in lost.log), lost.log
    assert bpy.ops.object.tq_stack_update() == {'FINISHED'}
    assert obj.tq_smooth_stack.modifiers[1].helper is not None


@pytest.mark.parametrize("idname,cls_path", [
    ("object.tq_smooth", ("operators.smooth", "OBJECT_OT_tq_smooth")),
    ("object.tq_enhance", ("operators.smooth", "OBJECT_OT_tq_enhance")),
    ("object.tq_shape_family", ("operators.family", "OBJECT_OT_tq_shape_family")),
])
def test_redo_panels_draw(bpy, addon_module, idname, cls_path):
    cls = getattr(addon_module(cls_path[0]), cls_path[1])
    obj = import_obj("cactus.obj")
    obj.vertex_groups.new(name="g")
    module, name = idname.split(".")
    rna = getattr(getattr(bpy.ops, module), name).get_rna_type()
    me = Drawn()
    for p in rna.properties:
        if p.identifier != "rna_type":
            setattr(me, p.identifier, p.default)
    me.bl_rna = rna
    cls.draw(me, bpy.context)
    drawn = {e[1] for e in me.log if e[0] in ("prop", "prop_search")}
    assert {"lambda_border", "iterations", "use_x", "laplacian", "vertex_group", "invert_vertex_group"} <= drawn
    assert ("lambda_factor" in drawn) == (idname != "object.tq_shape_family")


def test_menu_entries_are_registered_operators(bpy, addon_module):
    menus = addon_module("ui.menus")
    ids = [idname for idname, _, _ in menus.ENTRIES]
    assert {"object.tq_smooth", "object.tq_enhance", "object.tq_shape_family"} <= set(ids)
    for idname in ids:
        module, name = idname.split(".")
        assert hasattr(getattr(bpy.ops, module), name)
    assert "VIEW3D_MT_edit_mesh_vertices" in menus.PARENT_MENUS


# --- the modal run ---------------------------------------------------------------------------------


def _modal_operator(bpy, addon_module, monkeypatch, **params):
    smooth = addon_module("operators.smooth")
    return modal_operator(bpy, addon_module, monkeypatch, smooth._SmoothBase, "object.tq_smooth", verb="Smoothed",
                          **params)


def test_modal_run_steps_reports_progress_and_finishes(bpy, tqlbo, addon_module, monkeypatch):
    obj = import_obj("spot_quadrangulated.obj")
    p0 = positions32(obj.data).copy()
    op = _modal_operator(bpy, addon_module, monkeypatch, lambda_factor=1.0, iterations=3)
    ctx = _Context(bpy)
    assert op.invoke(ctx, _Event('NONE')) == {'RUNNING_MODAL'}
    wm = ctx.window_manager
    assert ("progress_begin", 0, 3) in wm.calls and ("modal_handler_add",) in wm.calls
    assert ctx.workspace.texts[-1] == "Smoothing 'spot_quadrangulated': iteration 1 of 3 — Esc to cancel"
    # Other input is swallowed while running; the mesh is untouched until the last step.
    assert op.modal(ctx, _Event('MOUSEMOVE')) == {'RUNNING_MODAL'}
    assert op.modal(ctx, _Event('TIMER', wm.timer)) == {'RUNNING_MODAL'}
    assert op.modal(ctx, _Event('TIMER', wm.timer)) == {'RUNNING_MODAL'}
    assert positions32(obj.data).tobytes() == p0.tobytes()
    assert ctx.workspace.texts[-1].startswith("Smoothing 'spot_quadrangulated': iteration 3 of 3")
    assert op.modal(ctx, _Event('TIMER', wm.timer)) == {'FINISHED'}
    assert [c for c in wm.calls if c[0] == "progress_update"] == [("progress_update", k) for k in (1, 2, 3)]
    assert ("progress_end",) in wm.calls and ("timer_remove",) in wm.calls and ctx.workspace.texts[-1] is None
    assert op.reports[-1][0] == {'INFO'} and "3 iterations" in op.reports[-1][1]
    # Same result as the direct run.
    from smooth_support import topology

    cv, fo = topology(obj.data)
    expect = tqlbo.smooth(p0.astype(np.float64), cv, fo, lambda_factor=1.0, iterations=3, lambda_border=0.0)
    np.testing.assert_array_equal(positions32(obj.data), expect.astype(np.float32))


def test_modal_escape_cancels_and_leaves_the_mesh_unchanged(bpy, addon_module, monkeypatch):
    obj = import_obj("spot_quadrangulated.obj")
    before = snapshot(obj.data)
    op = _modal_operator(bpy, addon_module, monkeypatch, lambda_factor=1.0, iterations=5)
    ctx = _Context(bpy)
    assert op.invoke(ctx, _Event('NONE')) == {'RUNNING_MODAL'}
    timer = ctx.window_manager.timer
    for _ in range(2):
        assert op.modal(ctx, _Event('TIMER', timer)) == {'RUNNING_MODAL'}
    assert op.modal(ctx, _Event('ESC', value='PRESS')) == {'CANCELLED'}
    assert op.reports[-1] == ({'INFO'}, "Cancelled after 2 of 5 steps; nothing was changed")
    assert ("progress_end",) in ctx.window_manager.calls and ctx.workspace.texts[-1] is None
    assert_unchanged(before, obj.data)


def test_modal_error_is_reported_and_leaves_the_mesh_unchanged(bpy, addon_module, monkeypatch):
    obj = import_obj("spot_quadrangulated.obj")
    before = snapshot(obj.data)
    op = _modal_operator(bpy, addon_module, monkeypatch, lambda_factor=1e6)
    ctx = _Context(bpy)
    assert op.invoke(ctx, _Event('NONE')) == {'RUNNING_MODAL'}
    assert op.modal(ctx, _Event('TIMER', ctx.window_manager.timer)) == {'CANCELLED'}
    assert op.reports[-1][0] == {'ERROR'} and "outside the supported range" in op.reports[-1][1]
    assert_unchanged(before, obj.data)
    # Bad input found before any step: reported by invoke, nothing started.
    obj.vertex_groups.new(name="g")
    op2 = _modal_operator(bpy, addon_module, monkeypatch, vertex_group="nope")
    ctx2 = _Context(bpy)
    assert op2.invoke(ctx2, _Event('NONE')) == {'CANCELLED'}
    assert "Vertex group 'nope' not found" in op2.reports[-1][1] and ctx2.window_manager.calls == []
