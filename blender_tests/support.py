# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared helpers for the Blender tests: paths, the model manifest, importing, mesh snapshots.

Nothing here imports bpy at module level (conftest must redirect Blender's user folder first).
"""

import contextlib
import csv
import os

import blender_env
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODELS_DIR = os.path.normpath(os.path.join(ROOT, "..", "shared", "models"))


def load_manifest():
    """``../shared/models/MANIFEST.tsv`` rows by file name, the counts as ints."""
    path = os.path.join(MODELS_DIR, "MANIFEST.tsv")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path} is missing: the repository must sit next to shared/ (../shared/models)")
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh, delimiter="\t"))
    for row in rows:
        for key in ("vertices", "faces", "triangles", "quads", "ngons"):
            row[key] = int(row[key])
    return {row["file"]: row for row in rows}


MANIFEST = load_manifest()
MODEL_FILES = sorted(MANIFEST)


def import_obj(name):
    """Import ``../shared/models/<name>`` with Blender's OBJ importer; return the new, active object."""
    return blender_env.import_obj(os.path.join(MODELS_DIR, name))


def new_mesh_object(name, vertices=(), edges=(), faces=()):
    """A new object with a mesh made by ``from_pydata``, linked to the scene and active."""
    import bpy

    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(list(vertices), list(edges), list(faces))
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    return obj


@contextlib.contextmanager
def edited(obj):
    """``with edited(obj) as bm:`` — ``obj`` in Edit Mode, its bmesh (lookup tables ready); on
    leaving, the edit-mesh is written and the object is back in Object Mode."""
    import bmesh
    import bpy

    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode='EDIT')
    bm = bmesh.from_edit_mesh(obj.data)
    bm.verts.ensure_lookup_table()
    bm.faces.ensure_lookup_table()
    try:
        yield bm
        bmesh.update_edit_mesh(obj.data)
    finally:
        bpy.ops.object.mode_set(mode='OBJECT')


def snapshot(mesh):
    """The mesh's geometry and topology as raw bytes (bit-exact, NaN-safe comparison)."""

    def get(collection, prop, dtype, per_item):
        buf = np.empty(len(collection) * per_item, dtype=dtype)
        collection.foreach_get(prop, buf)
        return buf.tobytes()

    return {
        "positions": get(mesh.vertices, "co", np.float32, 3),
        "edges": get(mesh.edges, "vertices", np.int32, 2),
        "corner_verts": get(mesh.loops, "vertex_index", np.int32, 1),
        "loop_starts": get(mesh.polygons, "loop_start", np.int32, 1),
        "attributes": sorted(a.name for a in mesh.attributes),
    }


def assert_unchanged(before, mesh):
    after = snapshot(mesh)
    changed = [key for key in before if before[key] != after[key]]
    assert not changed, f"mesh '{mesh.name}' changed: {', '.join(changed)}"
