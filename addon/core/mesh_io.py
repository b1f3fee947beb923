# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender mesh <-> flat numpy arrays, in the layout ``tqlbo`` takes.

Data flows one way: Blender mesh -> numpy -> tqlbo (Rust) -> numpy -> Blender mesh. Nothing here
keeps references to Blender data; every reader returns fresh, contiguous arrays.

* ``positions``    (N, 3) float64, C-contiguous
* ``corner_verts`` (C,)   int32, the vertex of every face corner, face after face
* ``face_offsets`` (F+1,) int32, where each face starts in ``corner_verts`` (0 first, C last)

These read ``Mesh`` data, which in Edit Mode lags behind the edit-mesh: call
``obj.update_from_editmode()`` before reading there (see :func:`mesh_for_reading`). Positions
written in Edit Mode are overwritten when the user leaves it; tools that write switch to
Object Mode first.

Speed, measured with bpy 5.0.1 on a 1000x1000 grid (1,002,001 vertices, 1M quads, 4M corners),
best of 5 on this 2-core machine:

* positions: ``attributes["position"].data.foreach_get("vector")`` into float32, then one
  ``astype(float64)``: 3.6 ms. Into a float64 buffer directly: 70 ms (Blender converts value by
  value). ``vertices.foreach_get("co")``: 26 ms into float32, 92 ms into float64.
* corner vertices: ``attributes[".corner_vert"]`` "value": 1.6 ms; ``loops`` "vertex_index":
  197 ms. Face starts: ``polygons`` "loop_start": 28 ms (no attribute holds them, and RNA has no
  raw path for them: item by item), so :func:`read_face_offsets` copies Blender's offsets array
  itself, found through the items' addresses and checked first (:func:`_face_offsets_direct`):
  0.05 ms for the 89k faces of the TQ stack benchmark's input, against 3.4 ms (best of 30;
  7.4 ms median, load average ~7) for ``foreach_get``.
* selection: ``attributes[".select_vert"]`` "value": < 0.1 ms; ``vertices`` "select": 104 ms.

The fast attribute paths need a buffer of exactly the attribute's own type (float32 vectors,
int32, bool); the slow paths are kept as fall-backs for meshes lacking the attribute.
"""

import ctypes

import numpy as np


def mesh_for_reading(obj):
    """The object's mesh, synced from the edit-mesh when the object is in Edit Mode."""
    if obj.mode == 'EDIT':
        obj.update_from_editmode()
    return obj.data


def _fill(buf, mesh, attribute, data_type, attribute_prop, items, item_prop):
    """``foreach_get`` into ``buf`` from the generic attribute when the mesh has it with that
    type (a plain copy), else from the per-element property (converted value by value)."""
    attr = mesh.attributes.get(attribute)
    if attr is not None and attr.data_type == data_type:
        attr.data.foreach_get(attribute_prop, buf)
    else:
        items.foreach_get(item_prop, buf)
    return buf


def read_positions32(mesh):
    """(N, 3) float32 vertex coordinates: the attribute's own type, a plain copy."""
    n = len(mesh.vertices)
    buf = _fill(np.empty(n * 3, dtype=np.float32), mesh, "position", 'FLOAT_VECTOR', "vector", mesh.vertices, "co")
    return buf.reshape(n, 3)


def read_positions(mesh):
    """(N, 3) float64 C-contiguous vertex coordinates (object space)."""
    return read_positions32(mesh).astype(np.float64)


def read_corner_verts(mesh):
    """(C,) int32: the vertex of every face corner, face after face."""
    buf = np.empty(len(mesh.loops), dtype=np.int32)
    return _fill(buf, mesh, ".corner_vert", 'INT', "value", mesh.loops, "vertex_index")


def read_face_offsets(mesh):
    """(F+1,) int32: where each face starts in ``corner_verts``, then the corner count."""
    faces = len(mesh.polygons)
    buf = np.empty(faces + 1, dtype=np.int32)
    if not _face_offsets_direct(mesh, faces, buf[:faces]):
        mesh.polygons.foreach_get("loop_start", buf[:faces])
    buf[faces] = len(mesh.loops)
    return buf


def _face_offsets_direct(mesh, faces, out):
    """Copy the ``faces`` face starts into ``out`` straight from the mesh's offsets array; False
    (``out`` then undefined) when the layout is not the one expected.

    A ``MeshPolygon`` is a pointer into the mesh's ``int`` face-offsets array (Blender >= 3.6,
    ``rna_mesh.cc``: ``polygons[i].as_pointer()`` is ``&face_offsets[i]``, and its ``loop_start``
    reads that ``int``). Checked on every call before the copy is used: items exactly 4 bytes
    apart from the first to the last (so the ``faces`` ints copied are the ones RNA itself reads:
    the copy stays inside the array), and the copy agrees with ``loop_start`` of the first,
    middle and last faces and increases strictly up to below the corner count. Any other layout
    (an older Blender's ``MPoly`` structs) takes ``foreach_get``."""
    if faces < 2:
        return False
    polys = mesh.polygons
    first, middle, last = polys[0], polys[faces // 2], polys[faces - 1]
    base = first.as_pointer()
    if not base or last.as_pointer() - base != 4 * (faces - 1):
        return False
    out[:] = np.frombuffer((ctypes.c_int32 * faces).from_address(base), dtype=np.int32)
    return bool(out[0] == first.loop_start == 0 and out[faces // 2] == middle.loop_start
                and out[-1] == last.loop_start and out[-1] < len(mesh.loops) and (np.diff(out) > 0).all())


def read_mesh(mesh):
    """``(positions, corner_verts, face_offsets)``, ready for ``tqlbo`` functions."""
    return read_positions(mesh), read_corner_verts(mesh), read_face_offsets(mesh)


def edge_face_counts(mesh):
    """(E,) number of faces using each edge."""
    corner_edge = _fill(np.empty(len(mesh.loops), dtype=np.int32), mesh, ".corner_edge", 'INT', "value", mesh.loops,
                        "edge_index")
    return np.bincount(corner_edge, minlength=len(mesh.edges))


def edge_vertices(mesh):
    """(E, 2) int32 vertices of every edge (the ``.edge_verts`` attribute: 3 ms per 3M edges;
    ``edges`` "vertices": 340 ms)."""
    buf = np.empty(len(mesh.edges) * 2, dtype=np.int32)
    return _fill(buf, mesh, ".edge_verts", 'INT32_2D', "value", mesh.edges, "vertices").reshape(-1, 2)


def face_sizes(face_offsets):
    """(F,) number of corners of every face."""
    return np.diff(face_offsets)


def count_faces_by_size(face_offsets):
    """``(triangles, quads, ngons)`` counts (faces with more than four corners are n-gons)."""
    sizes = face_sizes(face_offsets)
    return int(np.count_nonzero(sizes == 3)), int(np.count_nonzero(sizes == 4)), int(np.count_nonzero(sizes > 4))


def write_positions(mesh, positions):
    """Set all vertex coordinates from an (N, 3) array and tag the mesh for update.

    Raises ``ValueError`` — before touching the mesh — when the shape does not match or a
    coordinate is not finite, so a failed computation can never leave a half-written mesh.
    """
    write_positions32(mesh, checked_float32(positions, len(mesh.vertices), f"mesh '{mesh.name}'"))


def checked_float32(positions, n, where):
    """``positions`` as flat, contiguous float32 after checking that they are (n, 3) and
    finite; raises ``ValueError`` naming ``where`` (e.g. "mesh 'Cube'") otherwise."""
    positions = np.asarray(positions)
    if positions.shape != (n, 3):
        raise ValueError(f"positions have shape {positions.shape}, {where} needs ({n}, 3)")
    flat = np.ascontiguousarray(positions, dtype=np.float32).reshape(-1)
    if not np.isfinite(flat).all():
        bad = int(np.nonzero(~np.isfinite(flat))[0][0] // 3)
        raise ValueError(f"refusing to write non-finite coordinates (first at vertex {bad}) to {where}")
    return flat


def write_positions32(mesh, positions32):
    """Write all coordinates from float32 data already known to be finite (a plain copy), and
    tag the mesh for update. :func:`write_positions` is the checked entry point."""
    flat = np.ascontiguousarray(positions32, dtype=np.float32).reshape(-1)
    attr = mesh.attributes.get("position")
    if attr is not None and attr.data_type == 'FLOAT_VECTOR':
        attr.data.foreach_set("vector", flat)
    else:
        mesh.vertices.foreach_set("co", flat)
    mesh.update()


def vertex_group_weights(obj, group):
    """(N,) float64 weights of a vertex group (name or index); 0 where a vertex is not in it.

    Vertex groups are not generic attributes, so there is no ``foreach_get`` path: this walks
    the vertices' group memberships in Python (about 0.7 s per million vertices). Raises
    ``KeyError`` when the object has no such group.
    """
    vg = obj.vertex_groups[group]
    mesh = obj.data
    weights = np.zeros(len(mesh.vertices), dtype=np.float64)
    index = vg.index
    for v in mesh.vertices:
        for g in v.groups:
            if g.group == index:
                weights[v.index] = g.weight
                break
    return weights


def selected_vertices(mesh):
    """(N,) bool: which vertices are selected (as of the last sync from Edit Mode)."""
    buf = np.empty(len(mesh.vertices), dtype=bool)
    return _fill(buf, mesh, ".select_vert", 'BOOLEAN', "value", mesh.vertices, "select")


def hidden_vertices(mesh):
    """(N,) bool: which vertices are hidden (as of the last sync from Edit Mode). A script can
    hide vertices without deselecting them, so "selected" alone does not mean "editable"."""
    buf = np.empty(len(mesh.vertices), dtype=bool)
    return _fill(buf, mesh, ".hide_vert", 'BOOLEAN', "value", mesh.vertices, "hide")
