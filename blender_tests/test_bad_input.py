# SPDX-License-Identifier: GPL-3.0-or-later
"""The add-on half of the bad-input suite (issue 15): every operator × a matrix of bad meshes and
wild parameters. Each case either raises ``RuntimeError`` (an ERROR report) with a message that
names the culprit and leaves the object bit-identical — positions, shape keys, attributes, vertex
groups, custom properties — or, where the input is legitimately accepted, finishes with finite
output. Plus the regressions of items 7 (``tq_stack_add`` on a NaN mesh) and 8 (Edit Mode
smoothing of hidden-but-selected vertices). The core half is rust/tqlbo/tests/bad_input.rs and
rust/tqlbo-py/tests/test_bad_input.py."""

import math

import numpy as np
import pytest
from support import new_mesh_object

# --- one snapshot of everything an operator could change --------------------------------------


def _raw(collection, prop, dtype, per_item):
    buf = np.empty(len(collection) * per_item, dtype=dtype)
    collection.foreach_get(prop, buf)
    return buf.tobytes()


_ATTR_VALUE = {  # data_type -> (foreach property, dtype, components)
    'FLOAT': ("value", np.float32, 1), 'INT': ("value", np.int32, 1), 'BOOLEAN': ("value", bool, 1),
    'FLOAT_VECTOR': ("vector", np.float32, 3), 'FLOAT2': ("vector", np.float32, 2),
    'FLOAT_COLOR': ("color", np.float32, 4), 'BYTE_COLOR': ("color", np.float32, 4),
    'INT8': ("value", np.int32, 1), 'INT32_2D': ("value", np.int32, 2), 'QUATERNION': ("value", np.float32, 4),
}


def _idprops(owner):
    out = {}
    for k in owner.keys():
        v = owner[k]
        out[k] = repr(v.to_dict() if hasattr(v, "to_dict") else v.to_list() if hasattr(v, "to_list") else v)
    return out


def snapshot(obj):
    """Bit-exact state of ``obj`` and its mesh (NaN-safe: raw bytes)."""
    me = obj.data
    snap = {
        "positions": _raw(me.vertices, "co", np.float32, 3),
        "edges": _raw(me.edges, "vertices", np.int32, 2),
        "corner_verts": _raw(me.loops, "vertex_index", np.int32, 1),
        "loop_starts": _raw(me.polygons, "loop_start", np.int32, 1),
        "attributes": {},
        "shape_keys": None,
        "vertex_groups": [],
        "object_props": _idprops(obj),
        "mesh_props": _idprops(me),
        "modifiers": [(m.name, m.type) for m in obj.modifiers],
        "stack": len(obj.tq_smooth_stack.modifiers),
        "objects": sorted(o.name for o in obj.users_scene[0].objects) if obj.users_scene else [],
    }
    for a in me.attributes:
        prop, dtype, k = _ATTR_VALUE.get(a.data_type, (None, None, 0))
        data = _raw(a.data, prop, dtype, k) if prop else b""
        snap["attributes"][a.name] = (a.domain, a.data_type, data)
    if me.shape_keys is not None:
        snap["shape_keys"] = [(kb.name, kb.relative_key.name, kb.value, kb.mute, _raw(kb.data, "co", np.float32, 3))
                              for kb in me.shape_keys.key_blocks]
    for g in obj.vertex_groups:
        w = []
        for v in me.vertices:
            for e in v.groups:
                if e.group == g.index:
                    w.append((v.index, e.weight))
        snap["vertex_groups"].append((g.name, tuple(w)))
    return snap


def assert_same(before, obj):
    after = snapshot(obj)
    changed = [k for k in before if before[k] != after[k]]
    assert not changed, f"'{obj.name}' changed: {', '.join(changed)}"


def _positions(obj):
    return np.frombuffer(_raw(obj.data.vertices, "co", np.float32, 3), dtype=np.float32).reshape(-1, 3)


def _set_positions(obj, p):
    obj.data.vertices.foreach_set("co", np.ascontiguousarray(p, dtype=np.float32).ravel())
    obj.data.update()


# --- bad meshes --------------------------------------------------------------------------------


def _grid(name="bad", n=6):
    """A bumpy n×n quad grid closed into a box-like shell is overkill: an open grid of quads with
    one vertex group covering one edge row (for bind) and a few custom properties."""
    verts = [(i / n, j / n, 0.05 * math.sin(3 * i + 2 * j)) for j in range(n + 1) for i in range(n + 1)]
    faces = [(j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i)
             for j in range(n) for i in range(n)]
    return new_mesh_object(name, verts, (), faces)


def _decorate(obj):
    """Vertex group, custom properties, an extra attribute: things that must survive untouched."""
    g = obj.vertex_groups.new(name="anchors")
    n = len(obj.data.vertices)
    if n:
        g.add([0, 1, 2], 1.0, 'REPLACE')
        g.add([n - 1], 0.5, 'REPLACE')
    obj["note"] = "keep me"
    obj.data["mesh_note"] = 3
    if n:
        a = obj.data.attributes.new("tq_test_attr", 'FLOAT', 'POINT')
        a.data.foreach_set("value", np.arange(n, dtype=np.float32))
    return obj


def bad_nan():
    obj = _decorate(_grid())
    p = _positions(obj).copy()
    p[3, 1] = np.nan
    _set_positions(obj, p)
    return obj


def bad_inf():
    obj = _decorate(_grid())
    p = _positions(obj).copy()
    p[3, 2] = np.inf
    _set_positions(obj, p)
    return obj


def bad_huge_scale():
    # ×1e80 does not fit Blender's float32 coordinates: it arrives as inf.
    obj = _decorate(_grid())
    with np.errstate(over="ignore"):
        _set_positions(obj, (_positions(obj).astype(np.float64) * 1e80).astype(np.float32))
    return obj


def bad_empty():
    return _decorate(new_mesh_object("bad"))


def bad_loose():
    return _decorate(new_mesh_object("bad", [(0, 0, 0), (1, 0, 0), (0, 1, 0), (1, 1, 1)]))


def bad_ngon():
    n = 3000  # above tqlbo's 2048 corners per face
    verts = [(math.cos(2 * math.pi * k / n), math.sin(2 * math.pi * k / n), 0.0) for k in range(n)]
    return _decorate(new_mesh_object("bad", verts, (), [tuple(range(n))]))


def zero_area():
    # Every face degenerate (collinear corners): accepted, nothing can move.
    verts = [(float(i), 0.0, 0.0) for i in range(6)]
    return _decorate(new_mesh_object("bad", verts, (), [(0, 1, 2), (2, 3, 4), (1, 2, 3, 4), (3, 4, 5)]))


# name -> (maker, regex the error must match, or None when the input is legitimately accepted)
MESHES = {
    "nan": (bad_nan, r"vertex 3.*non-finite|non-finite.*vertex 3"),
    "inf": (bad_inf, r"vertex 3.*non-finite|non-finite.*vertex 3"),
    "x1e80": (bad_huge_scale, r"non-finite|range"),
    "empty": (bad_empty, r"empty|no (vertices|faces)"),
    "loose": (bad_loose, r"no faces|loose"),
    "ngon": (bad_ngon, r"face 0 has 3000 corners"),
    "zero_area": (zero_area, None),
}


# --- the operators -----------------------------------------------------------------------------


def _op(bpy, path):
    mod, name = path.split(".")
    return getattr(getattr(bpy.ops, mod), name)


# name -> (operator, properties, mode, extra allowed outcome). Properties go past their soft
# limits where the property allows ("wild" cases are separate rows).
OPERATORS = {
    "smooth": ("object.tq_smooth", {}, 'OBJECT'),
    "smooth_edit": ("object.tq_smooth", {}, 'EDIT'),
    "enhance": ("object.tq_enhance", {}, 'OBJECT'),
    "shape_family": ("object.tq_shape_family", {}, 'OBJECT'),
    "stack_add": ("object.tq_stack_add", {}, 'OBJECT'),
    "check_mesh": ("object.tq_check_mesh", {}, 'OBJECT'),
    "deform_bind": ("object.tq_deform_bind", {"vertex_group": "anchors"}, 'OBJECT'),
    "skeleton": ("object.tq_skeleton", {}, 'OBJECT'),
    "skeleton_preview": ("object.tq_skeleton_preview", {}, 'OBJECT'),
    "enhance_dab": ("sculpt.tq_enhance_dab", {"location": (0.5, 0.5, 0.0), "radius": 0.4, "strength": -5.0}, 'SCULPT'),
}

# Operators that only inspect: they may finish on bad input (reporting it) but must not change it.
INSPECTORS = {"check_mesh"}
# The TQ stack is a live modifier: like Blender's own, it may be added to a mesh it cannot process
# yet (the entry passes the shape through and shows the problem as a WARNING in its status), as long
# as the report names the culprit and nothing non-finite is written. NaN / inf bases are refused
# outright (issue 15 item 7): a shape key cannot hold them.
LIVE = {"stack_add"}


def _enter(bpy, obj, mode):
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    if mode == 'EDIT':
        bpy.ops.object.mode_set(mode='EDIT')
        bpy.ops.mesh.select_all(action='SELECT')
    elif mode == 'SCULPT':
        bpy.ops.object.mode_set(mode='SCULPT')


def _leave(bpy, obj):
    if obj.mode != 'OBJECT':
        bpy.ops.object.mode_set(mode='OBJECT')


def _finite_everywhere(obj):
    assert np.isfinite(_positions(obj)).all(), "non-finite positions written"
    if obj.data.shape_keys is not None:
        for kb in obj.data.shape_keys.key_blocks:
            co = np.frombuffer(_raw(kb.data, "co", np.float32, 3), dtype=np.float32)
            assert np.isfinite(co).all(), f"non-finite coordinates in shape key '{kb.name}'"


@pytest.mark.parametrize("mesh_case", list(MESHES))
@pytest.mark.parametrize("op_case", list(OPERATORS))
def test_bad_mesh_is_refused_by_name_and_left_bit_identical(bpy, capfd, mesh_case, op_case):
    maker, culprit = MESHES[mesh_case]
    path, props, mode = OPERATORS[op_case]
    obj = maker()
    if mode == 'EDIT' and mesh_case == "empty":
        pytest.skip("nothing to select in an empty mesh")
    _enter(bpy, obj, mode)
    op = _op(bpy, path)
    if not op.poll():
        _leave(bpy, obj)
        pytest.skip(f"{path} is not offered for this input (poll is False): nothing can change")
    if mode == 'EDIT':
        bpy.ops.object.mode_set(mode='OBJECT')  # snapshot the synced mesh
        before = snapshot(obj)
        bpy.ops.object.mode_set(mode='EDIT')
    else:
        before = snapshot(obj)
    error = None
    capfd.readouterr()
    try:
        result = op('EXEC_DEFAULT', **props)
    except RuntimeError as ex:
        error = str(ex)
        result = None
    reports = capfd.readouterr().out
    _leave(bpy, obj)
    obj = bpy.data.objects["bad"]
    if culprit is None:
        # Legitimately accepted input: finishes (or refuses by name) and writes nothing non-finite.
        _finite_everywhere(obj)
        return
    import re

    if error is None and op_case in LIVE and result == {'FINISHED'}:
        assert re.search(culprit, reports, re.IGNORECASE), f"{path} on {mesh_case}: no report names the culprit: {reports!r}"
        _finite_everywhere(obj)
        return
    if error is None:
        assert op_case in INSPECTORS or result == {'CANCELLED'}, (
            f"{path} accepted the {mesh_case} mesh ({result})")
    else:
        assert re.search(culprit, error, re.IGNORECASE), f"{path} on {mesh_case}: {error!r} does not name the culprit"
    assert_same(before, obj)


WILD = [
    ("object.tq_smooth", {"lambda_factor": 1e300}),
    ("object.tq_smooth", {"lambda_factor": -1e300}),
    ("object.tq_smooth", {"lambda_border": 1e300}),
    ("object.tq_enhance", {"lambda_factor": -1e300}),
    ("object.tq_smooth", {"iterations": 10**9, "lambda_factor": 0.1}),
]


@pytest.mark.parametrize("path, props", WILD, ids=[f"{p}-{next(iter(k))}={v}" for p, k in WILD for v in [next(iter(k.values()))]])
def test_wild_parameters_are_clamped_or_refused_and_never_non_finite(bpy, path, props):
    obj = _decorate(_grid())
    before = snapshot(obj)
    try:
        _op(bpy, path)('EXEC_DEFAULT', **props)
    except RuntimeError as ex:
        assert any(k in str(ex) for k in props) or "lambda" in str(ex).lower(), str(ex)
        assert_same(before, obj)
        return
    _finite_everywhere(obj)


# --- item 7: the stack on a NaN mesh -----------------------------------------------------------


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_stack_add_on_a_non_finite_mesh_changes_nothing_and_reports_once(bpy, capfd, bad):
    obj = _decorate(_grid())
    p = _positions(obj).copy()
    p[5, 0] = bad
    _set_positions(obj, p)
    before = snapshot(obj)
    capfd.readouterr()
    with pytest.raises(RuntimeError, match="vertex 5 has a non-finite coordinate"):
        bpy.ops.object.tq_stack_add(kind='SMOOTH')
    assert_same(before, obj)
    assert obj.data.shape_keys is None and len(obj.tq_smooth_stack.modifiers) == 0
    # Later updates must not raise from depsgraph_update_post either.
    for _ in range(3):
        obj.location.x += 0.1
        obj.data.update()
        bpy.context.view_layer.update()
    err = capfd.readouterr().err
    assert "Traceback" not in err, err


def test_a_stack_whose_base_becomes_non_finite_reports_instead_of_raising(bpy, capfd):
    obj = _grid()
    assert bpy.ops.object.tq_stack_add(kind='SMOOTH') == {'FINISHED'}
    helper = obj.tq_smooth_stack.modifiers[0].helper
    assert len(helper.data.vertices) == len(obj.data.vertices)
    base = np.frombuffer(_raw(obj.data.vertices, "co", np.float32, 3), dtype=np.float32).copy()
    base[4] = np.nan
    capfd.readouterr()
    obj.data.vertices.foreach_set("co", base)
    obj.data.update()
    bpy.context.view_layer.update()
    stack = obj.tq_smooth_stack
    assert stack.status_level == 'ERROR' and "vertex 1 has a non-finite coordinate" in stack.status, stack.status
    assert "non-finite" in stack.modifiers[0].error
    assert len(helper.data.vertices) == 0, "the step passes its input through"
    assert "Traceback" not in capfd.readouterr().err


# --- item 8: hidden but selected vertices in Edit Mode -----------------------------------------


def _hide_in_edit_mode(bpy, obj, hidden):
    """Everything selected, then ``hidden`` vertices hidden by script through bmesh's ``hide``
    flag without deselecting them (``hide_set`` would deselect; a script or add-on may not)."""
    import bmesh

    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.mesh.select_all(action='SELECT')
    bm = bmesh.from_edit_mesh(obj.data)
    bm.verts.ensure_lookup_table()
    for v in bm.verts:
        if hidden[v.index]:
            v.hide = True
    bmesh.update_edit_mesh(obj.data)
    assert sum(v.select and v.hide for v in bm.verts) == int(hidden.sum())


@pytest.mark.parametrize("op", ["tq_smooth", "tq_enhance"])
def test_edit_mode_smoothing_never_moves_hidden_vertices_even_if_selected(bpy, op):
    bpy.ops.mesh.primitive_monkey_add()
    obj = bpy.context.active_object
    p0 = _positions(obj).copy()
    hidden = p0[:, 2] > 0.0
    _hide_in_edit_mode(bpy, obj, hidden)
    getattr(bpy.ops.object, op)('EXEC_DEFAULT', lambda_factor=2.0 if op == "tq_smooth" else -2.0)
    bpy.ops.object.mode_set(mode='OBJECT')
    p1 = _positions(obj)
    assert p1[hidden].tobytes() == p0[hidden].tobytes(), (
        f"{int((p1[hidden] != p0[hidden]).any(axis=1).sum())} of {int(hidden.sum())} hidden vertices moved")
    assert np.abs(p1[~hidden] - p0[~hidden]).max() > 1e-4, "the visible selection should move"


def test_edit_mode_with_every_selected_vertex_hidden_is_refused(bpy):
    bpy.ops.mesh.primitive_monkey_add()
    obj = bpy.context.active_object
    me = obj.data
    before = _positions(obj).tobytes()
    _hide_in_edit_mode(bpy, obj, np.ones(len(me.vertices), dtype=bool))
    with pytest.raises(RuntimeError, match=r"No vertices selected.*hidden"):
        bpy.ops.object.tq_smooth()
    bpy.ops.object.mode_set(mode='OBJECT')
    assert _positions(obj).tobytes() == before


# --- operators that act on earlier state: the input turns bad after a good start ---------------


def _poison(obj, v=4):
    """NaN into vertex ``v`` of the base shape (the reference key if any, else the mesh)."""
    me = obj.data
    if me.shape_keys is not None:
        kb = me.shape_keys.reference_key
        co = np.frombuffer(_raw(kb.data, "co", np.float32, 3), dtype=np.float32).copy()
        co[3 * v + 1] = np.nan
        kb.data.foreach_set("co", co)
    p = _positions(obj).copy()
    p[v, 1] = np.nan
    _set_positions(obj, p)


@pytest.mark.parametrize("path", ["object.tq_stack_apply", "object.tq_stack_apply_all", "object.tq_stack_update"])
def test_stack_operators_on_a_base_that_turned_non_finite(bpy, path):
    obj = _decorate(_grid())
    assert bpy.ops.object.tq_stack_add(kind='SMOOTH') == {'FINISHED'}
    _poison(obj)
    bpy.context.view_layer.update()
    before = snapshot(obj)
    op = _op(bpy, path)
    if not op.poll():
        return
    try:
        op('EXEC_DEFAULT')
    except RuntimeError as ex:
        assert "vertex 4" in str(ex) and "non-finite" in str(ex), str(ex)
        assert_same(before, obj)
        return
    # Accepted (e.g. apply of a stack whose result was kept): nothing non-finite beyond the base's own NaN.
    if obj.data.shape_keys is not None:
        for kb in obj.data.shape_keys.key_blocks:
            if kb.name == "TQ Result":
                co = np.frombuffer(_raw(kb.data, "co", np.float32, 3), dtype=np.float32)
                assert np.isfinite(co).all(), "non-finite result key"


@pytest.mark.parametrize("path", ["object.tq_deform_update", "object.tq_deform_bake"])
def test_deform_operators_on_a_mesh_that_turned_non_finite(bpy, path):
    obj = _decorate(_grid())
    assert bpy.ops.object.tq_deform_bind(vertex_group="anchors", handles=False) == {'FINISHED'}
    _poison(obj, 20)
    before = snapshot(obj)
    op = _op(bpy, path)
    if not op.poll():
        return
    try:
        result = op('EXEC_DEFAULT')
    except RuntimeError as ex:
        assert "vertex 20" in str(ex) or "non-finite" in str(ex), str(ex)
        assert_same(before, obj)
        return
    assert result == {'CANCELLED'} or np.isfinite(_positions(obj)[np.arange(len(obj.data.vertices)) != 20]).all()
    if obj.data.shape_keys is not None:
        for kb in obj.data.shape_keys.key_blocks:
            if kb.name == "Pose":
                co = np.frombuffer(_raw(kb.data, "co", np.float32, 3), dtype=np.float32)
                assert np.isfinite(co).all(), "non-finite Pose key baked"
