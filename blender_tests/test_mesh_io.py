# SPDX-License-Identifier: GPL-3.0-or-later
"""core.mesh_io (of the installed add-on): Blender mesh <-> numpy, checked against the slow
per-element API, MANIFEST.tsv, and tqlbo's invariants."""

import numpy as np
import pytest
from support import MANIFEST, MODEL_FILES, assert_unchanged, import_obj, new_mesh_object, snapshot


@pytest.fixture
def mesh_io(addon_module):
    return addon_module("core.mesh_io")


@pytest.fixture
def diagnose(addon_module):
    return addon_module("core.diagnose")


@pytest.mark.parametrize("model", MODEL_FILES)
def test_read_mesh_matches_blender_and_manifest(bpy, mesh_io, model):
    mesh = import_obj(model).data
    positions, corner_verts, face_offsets = mesh_io.read_mesh(mesh)

    assert positions.dtype == np.float64 and positions.shape == (MANIFEST[model]["vertices"], 3)
    assert positions.flags.c_contiguous
    assert corner_verts.dtype == np.int32 and face_offsets.dtype == np.int32
    assert face_offsets[0] == 0 and face_offsets[-1] == len(corner_verts) == len(mesh.loops)

    # Against the per-element API (the fast attribute paths must agree with it exactly).
    assert np.array_equal(positions, np.array([v.co for v in mesh.vertices], dtype=np.float32).astype(np.float64))
    assert np.array_equal(corner_verts, [loop.vertex_index for loop in mesh.loops])
    assert np.array_equal(face_offsets[:-1], [p.loop_start for p in mesh.polygons])
    assert np.array_equal(np.diff(face_offsets), [p.loop_total for p in mesh.polygons])

    expected = MANIFEST[model]
    assert mesh_io.count_faces_by_size(face_offsets) == (expected["triangles"], expected["quads"], expected["ngons"])


@pytest.mark.parametrize("model", MODEL_FILES)
def test_laplacian_of_read_mesh(bpy, mesh_io, diagnose, tqlbo, model):
    """Rows of C sum to ~0 and the mass sums to the operator's area, for every kind."""
    positions, corner_verts, face_offsets = mesh_io.read_mesh(import_obj(model).data)
    n = len(positions)
    for kind in tqlbo.KINDS:
        rows, _cols, values, mass = tqlbo.laplacian(positions, corner_verts, face_offsets, kind=kind)
        sums = np.bincount(rows, weights=values, minlength=n)
        scale = np.bincount(rows, weights=np.abs(values), minlength=n)
        assert np.all(np.abs(sums) <= 1e-10 * np.maximum(scale, 1e-300)), f"{kind}: rows do not sum to 0"
        assert np.all(scale > 0), f"{kind}: a vertex of {model} has an empty row"
        area = diagnose.operator_area(positions, corner_verts, face_offsets, kind)
        assert mass.sum() == pytest.approx(area, rel=1e-9), kind


def test_write_positions_round_trip(bpy, mesh_io):
    mesh = import_obj("penguin_control_mesh.obj").data
    positions = mesh_io.read_positions(mesh)
    moved = positions * 2.0 + np.array([0.25, -1.0, 3.0])
    mesh_io.write_positions(mesh, moved)
    assert np.array_equal(mesh_io.read_positions(mesh), moved.astype(np.float32).astype(np.float64))
    assert np.array_equal(np.array([v.co for v in mesh.vertices]), moved.astype(np.float32))


@pytest.mark.parametrize("bad", ["shape", "nan"])
def test_write_positions_refuses_bad_input_and_leaves_mesh(bpy, mesh_io, bad):
    mesh = import_obj("penguin_control_mesh.obj").data
    positions = mesh_io.read_positions(mesh)
    before = snapshot(mesh)
    if bad == "shape":
        positions = positions[:-1]
        pattern = r"shape \(200, 3\).*needs \(201, 3\)"
    else:
        positions[42, 2] = np.nan
        pattern = "non-finite coordinates .*vertex 42"
    with pytest.raises(ValueError, match=pattern):
        mesh_io.write_positions(mesh, positions)
    assert_unchanged(before, mesh)


def test_vertex_group_weights(bpy, mesh_io):
    obj = import_obj("spot_control_mesh.obj")
    n = len(obj.data.vertices)
    obj.vertex_groups.new(name="other").add(list(range(n)), 0.75, 'REPLACE')
    group = obj.vertex_groups.new(name="anchors")
    expected = np.zeros(n)
    for i in range(0, n, 7):
        w = (i % 10) / 10.0 + 0.05
        group.add([i], w, 'REPLACE')
        expected[i] = w
    weights = mesh_io.vertex_group_weights(obj, "anchors")
    assert weights.dtype == np.float64 and weights.shape == (n,)
    assert np.allclose(weights, expected, rtol=0, atol=1e-7)  # Blender stores weights as float32
    assert np.array_equal(mesh_io.vertex_group_weights(obj, group.index), weights)
    with pytest.raises(KeyError):
        mesh_io.vertex_group_weights(obj, "missing")


def test_selected_vertices(bpy, mesh_io):
    mesh = import_obj("spot_control_mesh.obj").data
    n = len(mesh.vertices)
    want = np.zeros(n, dtype=bool)
    want[[0, 5, 17, n - 1]] = True
    mesh.vertices.foreach_set("select", want)
    mesh.update()
    assert np.array_equal(mesh_io.selected_vertices(mesh), want)
    mesh.vertices.foreach_set("select", np.zeros(n, dtype=bool))
    assert not mesh_io.selected_vertices(mesh).any()


def test_empty_mesh_reads_as_empty_arrays(bpy, mesh_io):
    positions, corner_verts, face_offsets = mesh_io.read_mesh(new_mesh_object("empty").data)
    assert positions.shape == (0, 3) and corner_verts.shape == (0,) and face_offsets.tolist() == [0]


def test_face_offsets_are_copied_from_blenders_array(bpy, mesh_io):
    """The direct copy of the face-offsets array (not ``foreach_get``, item by item) is taken on
    this Blender, for an original and an evaluated (subdivided) mesh alike, and equals
    ``loop_start``/``loop_total`` face by face; one face takes ``foreach_get``."""
    obj = new_mesh_object("strip", [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0), (2, 1, 0), (3, 0.5, 0)],
                          [], [(0, 1, 2, 3), (1, 4, 5, 2), (4, 6, 5)])
    obj.modifiers.new("Sub", 'SUBSURF').levels = 2
    dg = bpy.context.evaluated_depsgraph_get()
    for mesh in (obj.data, obj.evaluated_get(dg).data):
        faces = len(mesh.polygons)
        out = np.empty(faces, dtype=np.int32)
        assert mesh_io._face_offsets_direct(mesh, faces, out), "the direct copy is taken"
        fo = mesh_io.read_face_offsets(mesh)
        assert fo.tolist() == [p.loop_start for p in mesh.polygons] + [len(mesh.loops)]
        assert np.diff(fo).tolist() == [p.loop_total for p in mesh.polygons]
    one = new_mesh_object("one", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)]).data
    assert not mesh_io._face_offsets_direct(one, 1, np.empty(1, dtype=np.int32))
    assert mesh_io.read_face_offsets(one).tolist() == [0, 3]
