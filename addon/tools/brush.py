# SPDX-License-Identifier: GPL-3.0-or-later
"""The Enhance brush's dab, shared by ``sculpt.tq_enhance_dab`` (``brush_ops``) and the Drag Dot tool (``brush_tool``).

One dab (thesis §3.5): the vertices inside a sphere get one implicit step of the normalized
TQLBO (eq. 3-8, ``tqlbo.EnhanceBrush``); negative strength enhances (inflates along the reverse
curvature direction, keeping detail — unlike Blender's Inflate brush, which pushes along
normals), positive strength smooths. The neighbours outside the sphere stay fixed.

Design:

* :class:`DabSession` holds what a stroke needs: the base positions (float32 as Blender stores
  them, float64 for the core), a working copy, and the cached ``tqlbo.EnhanceBrush``. Each
  :meth:`DabSession.preview` restores the vertices the previous preview moved, applies the new
  dab and writes the whole position attribute once (``foreach_set`` + ``mesh.update()``, which
  works in Sculpt Mode). ``sculpt.tq_enhance_dab`` is a one-dab session; the modal Drag Dot
  stroke (``brush_tool``) previews with one session and commits by calling the operator, so
  headless tests exercise exactly what the tool commits.
* The brush (adjacency and operator pattern, linear in the mesh size to build) is cached per
  mesh, keyed by the mesh pointer and checked against a fingerprint of the topology (counts and
  a CRC of the corner vertices, ~1 ms per million corners) before every stroke or dab.
* Symmetry: the mesh's own sculpt mirror flags (``Mesh.use_mirror_x/y/z``, Blender ≥ 2.91,
  also 4.2 LTS and 5.0) mirror the centre in object space; all mirrored centres go into *one*
  solve, so overlapping mirrored spheres stay exactly symmetric.
* Units: the operator takes a world-space location and radius; the dab runs in object space
  (radius divided by the object's mean scale).
* Undo: the operator has ``'UNDO'``: Blender pushes one undo step when it finishes. In Sculpt
  Mode that is a global (memfile) step, which restores the positions bit-exactly (tested).
"""

import time
import zlib

import numpy as np

from ..core import cache, checks
from ..core.mesh_io import read_positions32, write_positions32

# mesh pointer -> (fingerprint, tqlbo.EnhanceBrush); one mesh at a time: a 1M-vertex brush holds
# ~100 MB. The policy of every native cache (core/cache.py), cleared on file load too.
_BRUSHES = cache.register_cache(cache.Kept(max_entries=1))


def sculpt_problem(obj):
    """Why the brush cannot work on this object in Sculpt Mode, or ``None``."""
    if (msg := checks.mesh_problem(obj.data)) is not None:
        return msg
    if obj.data.shape_keys is not None:
        return f"Mesh '{obj.data.name}' has shape keys: the Enhance brush edits the base positions only"
    if any(m.type == 'MULTIRES' for m in obj.modifiers):
        return f"Object '{obj.name}' has a Multiresolution modifier: the Enhance brush works on the base mesh only"
    if getattr(obj, "use_dynamic_topology_sculpting", False):
        return "The Enhance brush does not work with Dynamic Topology: turn it off"
    return None


def topology_fingerprint(mesh):
    """Counts and a CRC-32 of the corner vertices: changes whenever the topology does."""
    from ..core import mesh_io

    cv = mesh_io.read_corner_verts(mesh)
    return (len(mesh.vertices), len(mesh.polygons), len(mesh.loops), zlib.crc32(cv.data))


def brush_for(mesh, positions64, tqlbo):
    """The cached ``tqlbo.EnhanceBrush`` of this mesh's topology (built when missing or stale)."""
    from ..core import mesh_io

    key = mesh.as_pointer()
    fp = topology_fingerprint(mesh)
    brush = _BRUSHES.get(key, fp)
    if brush is None:
        brush = tqlbo.EnhanceBrush(positions64, mesh_io.read_corner_verts(mesh), mesh_io.read_face_offsets(mesh))
        _BRUSHES.put(key, fp, brush, len(positions64))
    return brush


def clear_cache():
    _BRUSHES.clear()


def mirror_axes(mesh):
    """The mesh's sculpt symmetry flags as a tuple of axis indices."""
    return tuple(i for i, a in enumerate("xyz") if getattr(mesh, f"use_mirror_{a}", False))


def mirrored_centres(center, axes):
    """``center`` and its mirror images across the object's planes for every subset of ``axes``."""
    out = [np.asarray(center, dtype=np.float64)]
    for ax in axes:
        for c in list(out):
            m = c.copy()
            m[ax] = -m[ax]
            out.append(m)
    return np.unique(np.stack(out), axis=0)


def local_sphere(obj, location_world, radius_world):
    """World-space sphere -> object-space centre and radius (radius / mean scale)."""
    import mathutils

    inv = obj.matrix_world.inverted_safe()
    center = inv @ mathutils.Vector(location_world)
    scale = obj.matrix_world.to_scale()
    mean = (abs(scale.x) + abs(scale.y) + abs(scale.z)) / 3.0
    return np.array(center, dtype=np.float64), radius_world / max(mean, 1e-30)


class DabSession:
    """One stroke on one mesh: base positions kept, previews applied on top of them."""

    def __init__(self, obj, tqlbo, interactive=False):
        t0 = time.perf_counter()
        self.obj = obj
        self.mesh = obj.data
        self.base32 = read_positions32(self.mesh)
        self.base64 = self.base32.astype(np.float64)
        t1 = time.perf_counter()
        self.brush = brush_for(self.mesh, self.base64, tqlbo)
        t2 = time.perf_counter()
        self.work = self.base32.copy()
        self.prev = np.zeros(0, dtype=np.int32)
        self.axes = mirror_axes(self.mesh)
        # A drag dabs many times on the same base positions: a stroke grid makes finding the
        # vertices in the sphere O(sphere) instead of a scan (built once, linear in #V).
        self.interactive = interactive
        if interactive:
            self.brush.begin_stroke(self.base64)
        self.timings = {"read": t1 - t0, "topology": t2 - t1, "stroke": time.perf_counter() - t2}

    def preview(self, center_local, radius_local, strength, falloff='SMOOTH', use_symmetry=True):
        """Restore the previous preview, apply a dab at ``center_local``; returns moved count."""
        t0 = time.perf_counter()
        centres = mirrored_centres(center_local, self.axes if use_symmetry else ())
        if self.interactive:
            idx, newp = self.brush.stroke_dab(centres, radius_local, strength=strength, falloff=falloff.lower())
        else:
            idx, newp = self.brush.dab(self.base64, centres, radius_local, strength=strength, falloff=falloff.lower())
        t1 = time.perf_counter()
        if len(self.prev) == 0 and len(idx) == 0:
            self.timings.update(core=t1 - t0, write=0.0, update=0.0)
            return 0
        self.work[self.prev] = self.base32[self.prev]
        self.work[idx] = newp
        self.prev = idx
        flat = self.work.reshape(-1)
        attr = self.mesh.attributes.get("position")
        if attr is not None and attr.data_type == 'FLOAT_VECTOR':
            attr.data.foreach_set("vector", flat)
        else:
            self.mesh.vertices.foreach_set("co", flat)
        t3 = time.perf_counter()
        self.mesh.update()
        t4 = time.perf_counter()
        self.timings.update(core=t1 - t0, write=t3 - t1, update=t4 - t3)
        return len(idx)

    def close(self):
        """End the stroke (frees the stroke's copy of the positions and its grid)."""
        if self.interactive and self.brush.in_stroke:
            self.brush.end_stroke()

    def restore(self):
        """Put the base positions back (after a preview); no-op when nothing was previewed."""
        if len(self.prev):
            self.work[self.prev] = self.base32[self.prev]
            self.prev = np.zeros(0, dtype=np.int32)
            write_positions32(self.mesh, self.base32)


def apply_dab(obj, location_world, radius_world, strength, falloff='SMOOTH', use_symmetry=True, tqlbo=None):
    """One dab on ``obj`` (world-space sphere). Returns ``(moved_vertices, timings)``."""
    from ..core import native

    tqlbo = tqlbo or native.load()
    session = DabSession(obj, tqlbo, interactive=False)
    center, radius = local_sphere(obj, location_world, radius_world)
    moved = session.preview(center, radius, strength, falloff, use_symmetry)
    return moved, session.timings
