# SPDX-License-Identifier: GPL-3.0-or-later
"""The add-on half of the bad-input suite (issue 15): every operator × a matrix of bad meshes and
wild parameters. The operators are every one of the add-on (``rna_snapshot.json``; a test fails
when one is added without a row), each prepared on a good mesh (a stack entry, a binding) that is
then made bad: a NaN / inf / out-of-range coordinate, no geometry, loose edges only, a face above
the corner limit, zero-area faces, duplicate vertices, a non-manifold fin. Each case either raises
``RuntimeError`` (an ERROR report) with a message that names the culprit and leaves the object
bit-identical — positions, shape keys, attributes, vertex groups, custom properties — or, where the
input is legitimately accepted (degenerate but valid geometry; housekeeping such as removing a
stack entry; the live stack's documented WARNING), finishes with finite output. Plus the
regressions of items 7 (``tq_stack_add`` on a NaN mesh) and 8 (Edit Mode smoothing of
hidden-but-selected vertices). The core half is rust/tqlbo/tests/bad_input.rs and
rust/tqlbo-py/tests/{test_bad_input,test_bad_input_matrix}.py."""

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
    """The user's custom properties, not the add-on's registered ones (``tq_deform``,
    ``tq_smooth_stack``: the add-on's own state, where e.g. ``tq_deform.status`` reports a refusal;
    the stack's length is the snapshot's ``stack``). Blender 5.0 keeps registered properties out
    of ``keys()``; 4.2 and 4.5 list them, created (empty) on their first access."""
    out = {}
    rna = owner.bl_rna.properties
    for k in owner.keys():
        if k in rna:
            continue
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


# --- the good mesh every case starts from -----------------------------------------------------


def _grid(name="bad", n=6):
    """A bumpy open n×n quad grid (``_decorate`` adds a vertex group, custom properties and an
    attribute)."""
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


# --- bad meshes: each a change of a good, decorated grid -----------------------------------------
#
# Every case starts from the same decorated grid; the operator's own preparation (a stack entry,
# a binding) runs on it while it is good, then the case makes it bad (so operators that act on
# earlier state meet the bad mesh too), and only then is the snapshot taken.


def _set_coordinate(obj, v, k, value):
    """Coordinate ``k`` of vertex ``v`` := ``value``, in the mesh and in its base shape key."""
    me = obj.data
    if me.shape_keys is not None:
        kb = me.shape_keys.reference_key
        co = np.frombuffer(_raw(kb.data, "co", np.float32, 3), dtype=np.float32).copy()
        co[3 * v + k] = value
        kb.data.foreach_set("co", co)
    p = _positions(obj).copy()
    p[v, k] = value
    _set_positions(obj, p)


def _set_all(obj, p):
    """Every position := ``p``, in the mesh and its base shape key."""
    me = obj.data
    if me.shape_keys is not None:
        me.shape_keys.reference_key.data.foreach_set("co", np.ascontiguousarray(p, dtype=np.float32).ravel())
    _set_positions(obj, p)


def _rebuild(obj, edit):
    """Applies ``edit(bm)`` to the mesh through bmesh (shape keys and attributes carried along)."""
    import bmesh

    bm = bmesh.new()
    bm.from_mesh(obj.data)
    edit(bm)
    bm.to_mesh(obj.data)
    bm.free()
    obj.data.update()


def _nan(obj):
    _set_coordinate(obj, 2, 1, np.nan)  # vertex 2: an anchor of the deform rows


def _inf(obj):
    _set_coordinate(obj, 2, 2, np.inf)


def _huge(obj):
    # ×1e80 does not fit Blender's float32 coordinates: it arrives as inf.
    with np.errstate(over="ignore"):
        _set_all(obj, (_positions(obj).astype(np.float64) * 1e80).astype(np.float32))


def _empty(obj):
    import bmesh

    _rebuild(obj, lambda bm: bmesh.ops.delete(bm, geom=list(bm.verts), context='VERTS'))


def _loose_edges(obj):
    import bmesh

    _rebuild(obj, lambda bm: bmesh.ops.delete(bm, geom=list(bm.faces), context='FACES_ONLY'))


def _zero_area(obj):
    # Every face collinear (all vertices on the x axis): accepted, nothing can move.
    p = _positions(obj).copy()
    p[:, 1:] = 0.0
    _set_all(obj, p)


def _duplicates(obj):
    # The second row of vertices onto the first: coincident vertices, zero-length edges.
    p = _positions(obj).copy()
    p[N + 1:2 * (N + 1)] = p[:N + 1]
    _set_all(obj, p)


def _non_manifold(obj):
    # A fin: one more face on an inner edge (three faces share it).
    def fin(bm):
        bm.verts.ensure_lookup_table()
        a, b = bm.verts[N + 2], bm.verts[N + 3]
        c = bm.verts.new((0.5, 0.5, 1.0))
        bm.faces.new((a, b, c))

    _rebuild(obj, fin)


def _ngon(obj):
    n = 3000  # above tqlbo's 2048 corners per face

    def big(bm):
        import bmesh

        bmesh.ops.delete(bm, geom=list(bm.verts), context='VERTS')
        vs = [bm.verts.new((math.cos(2 * math.pi * k / n), math.sin(2 * math.pi * k / n), 0.0)) for k in range(n)]
        bm.faces.new(vs)

    _rebuild(obj, big)
    obj.vertex_groups["anchors"].add([0, 1, 2], 1.0, 'REPLACE')  # the group's members went with the old vertices


N = 6  # the grid's side, in faces

# name -> (change, regex every refusal must match, or None when the input is legitimately accepted:
# then the operator may finish, and must write nothing non-finite). A refusal of a stateful
# operator (a binding, a stack) may instead name the topology change that the case made.
_TOPO = r"|topology|changed|bind again"
MESHES = {
    "nan": (_nan, r"vertex 2.*non-finite|non-finite.*vertex 2"),
    "inf": (_inf, r"vertex 2.*non-finite|non-finite.*vertex 2"),
    "x1e80": (_huge, r"non-finite|range"),
    "empty": (_empty, r"empty|no (vertices|faces)|nothing" + _TOPO),
    "loose_edges": (_loose_edges, r"no faces|loose|nothing" + _TOPO),
    "ngon": (_ngon, r"face 0 has 3000 corners" + _TOPO),
    "zero_area": (_zero_area, None),
    "duplicates": (_duplicates, None),
    "non_manifold": (_non_manifold, None),
}


# --- the operators: every one of the add-on (rna_snapshot.json) -----------------------------------


def _op(bpy, path):
    mod, name = path.split(".")
    return getattr(getattr(bpy.ops, mod), name)


def _stacked(bpy, obj):
    assert bpy.ops.object.tq_stack_add(kind='SMOOTH') == {'FINISHED'}


def _stacked_twice(bpy, obj):
    _stacked(bpy, obj)
    assert bpy.ops.object.tq_stack_add(kind='ENHANCE') == {'FINISHED'}


def _bound(bpy, obj):
    assert bpy.ops.object.tq_deform_bind(vertex_group="anchors", handles=False) == {'FINISHED'}


def _rigged(bpy, obj):
    """An armature of two deform bones across the grid, for Parent with TQ Weights."""
    arm = bpy.data.armatures.new("bad.rig")
    rig = bpy.data.objects.new("bad.rig", arm)
    bpy.context.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode='EDIT')
    for k, (head, tail) in enumerate((((0.1, 0.5, 0.0), (0.5, 0.5, 0.0)), ((0.5, 0.5, 0.0), (0.9, 0.5, 0.0)))):
        eb = arm.edit_bones.new(f"b{k}")
        eb.head, eb.tail = head, tail
    bpy.ops.object.mode_set(mode='OBJECT')
    bpy.context.view_layer.objects.active = obj


# case -> (operator, properties, mode, preparation on the good mesh or None); mode 'PARENT':
# the mesh and its armature selected, the armature active (Ctrl+P's context).
OPERATORS = {
    "smooth": ("object.tq_smooth", {}, 'OBJECT', None),
    "smooth_edit": ("object.tq_smooth", {}, 'EDIT', None),
    "enhance": ("object.tq_enhance", {}, 'OBJECT', None),
    "shape_family": ("object.tq_shape_family", {}, 'OBJECT', None),
    "check_mesh": ("object.tq_check_mesh", {}, 'OBJECT', None),
    "skeleton": ("object.tq_skeleton", {}, 'OBJECT', None),
    "skeleton_preview": ("object.tq_skeleton_preview", {}, 'OBJECT', None),
    "enhance_dab": ("sculpt.tq_enhance_dab", {"location": (0.5, 0.5, 0.0), "radius": 0.4, "strength": -5.0}, 'SCULPT', None),
    "stack_add": ("object.tq_stack_add", {}, 'OBJECT', None),
    "stack_update": ("object.tq_stack_update", {}, 'OBJECT', _stacked),
    "stack_apply": ("object.tq_stack_apply", {}, 'OBJECT', _stacked),
    "stack_apply_all": ("object.tq_stack_apply_all", {}, 'OBJECT', _stacked),
    "stack_move": ("object.tq_stack_move", {"direction": 'UP'}, 'OBJECT', _stacked_twice),
    "stack_remove": ("object.tq_stack_remove", {}, 'OBJECT', _stacked),
    "deform_bind": ("object.tq_deform_bind", {"vertex_group": "anchors", "handles": False}, 'OBJECT', None),
    "deform_update": ("object.tq_deform_update", {}, 'OBJECT', _bound),
    "deform_bake": ("object.tq_deform_bake", {}, 'OBJECT', _bound),
    "deform_bake_range": ("object.tq_deform_bake_range", {"frame_start": 1, "frame_end": 2}, 'OBJECT', _bound),
    "deform_unbind": ("object.tq_deform_unbind", {}, 'OBJECT', _bound),
    "parent_weights": ("object.tq_parent_weights", {}, 'PARENT', _rigged),
}
# Not in the matrix, with the reason (test_every_operator_has_a_row checks the two lists cover all):
NOT_IN_MATRIX = {
    # Modal, needs a 3D Viewport and mouse events (poll is False headless); its commit is
    # sculpt.tq_enhance_dab, which is in the matrix. Its refusals: test_brush_refusals.py.
    "sculpt.tq_enhance_stroke": "modal: commits through sculpt.tq_enhance_dab",
    "sculpt.tq_enhance_hover": "modal: draws the brush circle, changes no data",
}

# Operators that only inspect: they may finish on bad input (reporting it) but must not change it.
INSPECTORS = {"check_mesh"}
# Housekeeping that must work whatever the mesh holds (removing or reordering a stack entry,
# unbinding): they finish, and whatever they write back (the base shape, the rest shape) adds no
# non-finite coordinate the mesh did not have — or, when finishing would write a non-finite base
# back (removing the last stack entry restores the base shape), refuse by name like any other.
HOUSEKEEPING = {"stack_move", "stack_remove", "deform_unbind"}
# The TQ stack is a live modifier: like Blender's own, it may be added to a mesh it cannot process
# yet (the entry passes the shape through and shows the problem as a WARNING in its status), as long
# as the report names the culprit and nothing non-finite is written. NaN / inf bases are refused
# outright (issue 15 item 7): a shape key cannot hold them.
LIVE = {"stack_add", "stack_update"}
# Skinning weights have an answer without faces (every loose vertex takes its nearest bone), so a
# mesh of loose edges is legitimately accepted there.
ACCEPTS_LOOSE = {"parent_weights"}


def test_every_operator_has_a_row(bpy):
    import json
    import os

    with open(os.path.join(os.path.dirname(__file__), "rna_snapshot.json"), encoding="utf-8") as fh:
        snapshot_ops = {k for k in json.load(fh) if "." in k}
    registered = {f"{mod}.{name}" for mod in ("object", "sculpt", "mesh", "wm", "view3d")
                  for name in dir(getattr(bpy.ops, mod)) if name.startswith("tq_")}
    rows = {path for path, *_ in OPERATORS.values()}
    missing = (snapshot_ops | registered) - rows - set(NOT_IN_MATRIX)
    assert not missing, f"operators without a row in the bad-input matrix: {sorted(missing)}"


def _enter(bpy, obj, mode):
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    if mode == 'EDIT':
        bpy.ops.object.mode_set(mode='EDIT')
        bpy.ops.mesh.select_all(action='SELECT')
    elif mode == 'SCULPT':
        bpy.ops.object.mode_set(mode='SCULPT')
    elif mode == 'PARENT':
        rig = bpy.data.objects[f"{obj.name}.rig"]
        rig.select_set(True)
        bpy.context.view_layer.objects.active = rig


def _leave(bpy, obj):
    if obj.mode != 'OBJECT':
        bpy.ops.object.mode_set(mode='OBJECT')


def _non_finite(obj):
    """How many non-finite coordinates the mesh and its shape keys hold."""
    count = int((~np.isfinite(_positions(obj))).sum())
    if obj.data.shape_keys is not None:
        for kb in obj.data.shape_keys.key_blocks:
            co = np.frombuffer(_raw(kb.data, "co", np.float32, 3), dtype=np.float32)
            count += int((~np.isfinite(co)).sum())
    return count


def _finite_everywhere(obj):
    assert _non_finite(obj) == 0, "non-finite coordinates written"


@pytest.mark.parametrize("mesh_case", list(MESHES))
@pytest.mark.parametrize("op_case", list(OPERATORS))
def test_bad_mesh_is_refused_by_name_and_left_bit_identical(bpy, capfd, tmp_path, mesh_case, op_case):
    import re

    change, culprit = MESHES[mesh_case]
    path, props, mode, prepare = OPERATORS[op_case]
    if path == "object.tq_deform_bake_range":
        props = dict(props, filepath=str(tmp_path / "cache.pc2"))
    obj = _decorate(_grid())
    if prepare is not None:
        prepare(bpy, obj)
    change(obj)
    bpy.context.view_layer.update()
    if mode == 'EDIT' and not len(obj.data.vertices):
        pytest.skip("nothing to select in an empty mesh")
    non_finite_before = _non_finite(obj)
    _enter(bpy, obj, mode)
    if mode == 'EDIT':  # entering Edit Mode adds the selection attributes: snapshot the synced mesh
        bpy.ops.object.mode_set(mode='OBJECT')
        before = snapshot(obj)
        bpy.ops.object.mode_set(mode='EDIT')
    else:
        before = snapshot(obj)
    op = _op(bpy, path)
    if not op.poll():
        _leave(bpy, obj)
        assert_same(before, obj)
        pytest.skip(f"{path} is not offered for this input (poll is False): nothing can change")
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
    if op_case in HOUSEKEEPING and error is None:
        assert result == {'FINISHED'}, f"{path} on {mesh_case}: {result}"
        assert _non_finite(obj) <= non_finite_before, f"{path} on {mesh_case} wrote non-finite coordinates"
        return
    if culprit is None or (op_case in ACCEPTS_LOOSE and mesh_case == "loose_edges"):
        # Legitimately accepted input: finishes (or refuses by name) and writes nothing non-finite.
        assert error is None or error.startswith("Error:"), error
        _finite_everywhere(obj)
        return
    if error is None and op_case in LIVE and result == {'FINISHED'}:
        assert re.search(culprit, reports, re.IGNORECASE), f"{path} on {mesh_case}: no report names the culprit: {reports!r}"
        assert _non_finite(obj) <= non_finite_before, f"{path} on {mesh_case} wrote non-finite coordinates"
        return
    if error is None:
        assert op_case in INSPECTORS or result == {'CANCELLED'}, f"{path} accepted the {mesh_case} mesh ({result})"
    else:
        assert error.startswith("Error:"), f"{path} on {mesh_case}: not an ERROR report: {error!r}"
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
    _set_coordinate(obj, 5, 0, bad)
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
