# SPDX-License-Identifier: GPL-3.0-or-later
"""object.tq_check_mesh on the shared models, and on bad input (which must leave the mesh alone)."""

import re
import sys

import numpy as np
import pytest
from support import MANIFEST, MODEL_FILES, assert_unchanged, import_obj, new_mesh_object, snapshot

SUMMARY = re.compile(
    r"^Info: '(?P<name>[^']+)': (?P<faces>\d+) faces \((?P<tris>\d+) triangles, (?P<quads>\d+) quads, "
    r"(?P<ngons>\d+) n-gons\) \| assembled (?P<times>.+) \| all finite, symmetric, rows sum to 0, mass = area$"
)


@pytest.mark.parametrize("model", MODEL_FILES)
def test_obj_import_keeps_the_manifest_counts(bpy, model):
    """Blender's OBJ importer keeps every vertex and does not triangulate n-gons."""
    mesh = import_obj(model).data
    expected = MANIFEST[model]
    sizes = np.array([p.loop_total for p in mesh.polygons])
    got = {
        "vertices": len(mesh.vertices),
        "faces": len(mesh.polygons),
        "triangles": int(np.sum(sizes == 3)),
        "quads": int(np.sum(sizes == 4)),
        "ngons": int(np.sum(sizes > 4)),
    }
    assert got == {key: expected[key] for key in got}


@pytest.mark.parametrize("model", MODEL_FILES)
def test_check_mesh_reports_info_on_every_model(bpy, run_op, model):
    obj = import_obj(model)
    before = snapshot(obj.data)
    result, reports = run_op(bpy.ops.object.tq_check_mesh)
    assert result == {'FINISHED'}
    assert len(reports) == 1, reports
    match = SUMMARY.match(reports[0])
    assert match, f"unexpected report: {reports[0]}"
    expected = MANIFEST[model]
    assert match["name"] == obj.name
    counts = {key: int(match[key]) for key in ("faces", "tris", "quads", "ngons")}
    assert counts == {
        "faces": expected["faces"],
        "tris": expected["triangles"],
        "quads": expected["quads"],
        "ngons": expected["ngons"],
    }
    kinds = re.findall(r"(\w+) [\d.]+ ms", match["times"])
    assert kinds == ["tqlbo", "cotan", "uniform", "polygon"]
    assert_unchanged(before, obj.data)


def test_check_mesh_in_edit_mode_sees_unsaved_edits(bpy, run_op):
    """In Edit Mode the operator syncs the edit-mesh first (a face deleted there is counted)."""
    import bmesh

    obj = new_mesh_object("grid", [(x, y, 0.0) for y in range(3) for x in range(3)], [],
                          [(0, 1, 4, 3), (1, 2, 5, 4), (3, 4, 7, 6), (4, 5, 8, 7)])
    bpy.ops.object.mode_set(mode='EDIT')
    bm = bmesh.from_edit_mesh(obj.data)
    bm.faces.ensure_lookup_table()
    bmesh.ops.delete(bm, geom=[bm.faces[0]], context='FACES_ONLY')
    bmesh.update_edit_mesh(obj.data)
    result, reports = run_op(bpy.ops.object.tq_check_mesh)
    assert result == {'FINISHED'}
    assert reports and reports[0].startswith("Info: 'grid': 3 faces (0 triangles, 3 quads, 0 n-gons)"), reports
    assert obj.mode == 'EDIT'
    bpy.ops.object.mode_set(mode='OBJECT')


# --- bad input: an error report, CANCELLED, and the mesh bit-for-bit as it was ---------------


def _expect_error(bpy, obj, pattern):
    before = snapshot(obj.data)
    with pytest.raises(RuntimeError, match=pattern):
        bpy.ops.object.tq_check_mesh()
    assert_unchanged(before, obj.data)


def test_empty_mesh(bpy):
    obj = new_mesh_object("empty")
    _expect_error(bpy, obj, r"^Error: Mesh 'empty' is empty")


def test_only_loose_edges(bpy):
    obj = new_mesh_object("wire", [(0, 0, 0), (1, 0, 0), (1, 1, 0)], [(0, 1), (1, 2)])
    _expect_error(bpy, obj, r"^Error: Mesh 'wire' has no faces \(only 2 loose edges\)")


def test_only_loose_vertices(bpy):
    obj = new_mesh_object("cloud", [(0, 0, 0), (1, 0, 0)])
    _expect_error(bpy, obj, r"^Error: Mesh 'cloud' has no faces \(only 2 loose vertices\)")


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_non_finite_coordinate(bpy, value):
    obj = import_obj("spot_control_mesh.obj")
    mesh = obj.data
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    co[3 * 17 + 1] = value  # vertex 17, y
    mesh.vertices.foreach_set("co", co)
    mesh.update()
    _expect_error(bpy, obj, r"^Error: Mesh '.*': vertex 17 has a non-finite coordinate")


def test_no_active_object(bpy):
    obj = new_mesh_object("cube", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)])
    bpy.context.view_layer.objects.active = None
    before = snapshot(obj.data)
    assert not bpy.ops.object.tq_check_mesh.poll()
    with pytest.raises(RuntimeError, match="No active object"):
        bpy.ops.object.tq_check_mesh()
    assert_unchanged(before, obj.data)


def test_active_object_not_a_mesh(bpy):
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    bpy.context.collection.objects.link(cam)
    bpy.context.view_layer.objects.active = cam
    with pytest.raises(RuntimeError, match="'cam' is a camera, not a mesh"):
        bpy.ops.object.tq_check_mesh()


def test_missing_native_library_is_reported(bpy, addon_module, monkeypatch):
    """If tqlbo cannot be imported the operator's poll says why (test_native_load.py: each cause)."""
    native = addon_module("core.native")
    for name in ("_module", "_error", "_diagnosis"):  # a fresh attempt, forgotten afterwards
        monkeypatch.setattr(native, name, None)
    monkeypatch.setitem(sys.modules, "tqlbo", None)  # makes `import tqlbo` fail
    obj = import_obj("spot_control_mesh.obj")
    assert not native.available()
    assert "not installed in Blender's extension site-packages" in native.status()
    _expect_error(bpy, obj, r"TQ Laplacian: the native library 'tqlbo' is not installed")
