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
* Protection (what the sculptor masked or hid): every vertex moves by ``factor`` of the core's
  displacement, ``factor = (1 − .sculpt_mask)`` clipped to [0, 1], 0 for hidden vertices
  (``.hide_vert``) and for the vertices of hidden faces (``.hide_poly``), and — with *Face Sets*
  auto-masking — 0 for vertices with no face in the face set under the cursor
  (``.sculpt_face_set``; a vertex on the border of two sets belongs to both, as in Blender). A
  vertex with factor 0 is written back with its exact old float32 value, a vertex with factor 1
  gets the core's value unchanged, so unmasked dabs are bit-identical to before. Vertices with
  factor 0 are also passed to the core as ``fixed=``: they are not unknowns of the dab but a
  fixed boundary like the rim, so their neighbours move as if they were fixed (docs/brush.md).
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
    """Why the brush cannot work on this object in Sculpt Mode, or ``None``.

    Refused, as Blender's own brushes would edit something else than the base positions:
    Dynamic Topology (the mesh lives in a BMesh while it is on), a Multiresolution modifier shown
    in the viewport at a sculpt level > 0 (Blender sculpts the displacement grids), and editing a
    shape key other than the basis (Blender sculpts that key). With the basis key active the dab
    edits the basis as Blender does (``ShapeKeyWriter``).
    """
    if obj is None or obj.type != 'MESH':
        kind = "nothing" if obj is None else f"a {obj.type.lower()}"
        return f"The Enhance brush works on mesh objects; the active object is {kind}"
    if (msg := checks.mesh_problem(obj.data)) is not None:
        return msg
    if getattr(obj, "use_dynamic_topology_sculpting", False):
        return "The Enhance brush does not work with Dynamic Topology: turn it off (Sculpt Mode header, Dyntopo)"
    for m in obj.modifiers:
        if m.type == 'MULTIRES' and m.show_viewport and m.sculpt_levels > 0:
            return (f"Object '{obj.name}' has a Multiresolution modifier '{m.name}' at sculpt level {m.sculpt_levels}: "
                    "the Enhance brush edits the base mesh only (set the sculpt level to 0 or disable the modifier)")
    keys = obj.data.shape_keys
    if keys is not None and len(keys.key_blocks) > 1 and obj.active_shape_key_index > 0:
        name = obj.active_shape_key.name if obj.active_shape_key is not None else str(obj.active_shape_key_index)
        return (f"Mesh '{obj.data.name}' is editing shape key '{name}': the Enhance brush edits the basis only "
                "(make the basis key active)")
    return None


class ShapeKeyWriter:
    """With shape keys and the basis active, a dab edits the basis as Blender's brushes do
    (``sculpt_vertcos_to_key``): the basis key gets the new positions and every key relative to
    the basis gets the same displacement, so its offset is kept. ``None``-like when there are
    no shape keys (``active`` False)."""

    def __init__(self, obj, base32):
        keys = obj.data.shape_keys
        self.active = keys is not None and len(keys.key_blocks) > 0
        if not self.active:
            return
        self.ref = keys.reference_key
        self.base32 = base32
        self.dependents = []
        for kb in keys.key_blocks:
            if kb != self.ref and kb.relative_key == self.ref:
                co = np.empty(len(base32) * 3, dtype=np.float32)
                kb.data.foreach_get("co", co)
                self.dependents.append((kb, co.reshape(-1, 3)))

    def write(self, positions32):
        if not self.active:
            return
        self.ref.data.foreach_set("co", np.ascontiguousarray(positions32, dtype=np.float32).reshape(-1))
        if self.dependents:
            delta = positions32.astype(np.float64) - self.base32
            for kb, co in self.dependents:
                kb.data.foreach_set("co", (co + delta).astype(np.float32).reshape(-1))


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


def _attribute(mesh, name, domain, data_type, dtype, count):
    """A generic attribute as a numpy array, or ``None`` when the mesh lacks it (or has it with
    another domain/type)."""
    attr = mesh.attributes.get(name)
    if attr is None or attr.domain != domain or attr.data_type != data_type or len(attr.data) != count:
        return None
    buf = np.empty(count, dtype=dtype)
    attr.data.foreach_get("value", buf)
    return buf


def protection_factor(mesh):
    """(N,) float64 fraction of its displacement each vertex may move by, or ``None`` when
    nothing is protected: ``1 − .sculpt_mask`` (clipped to [0, 1]), 0 for hidden vertices and
    vertices of hidden faces."""
    from ..core import mesh_io

    n = len(mesh.vertices)
    factor = None
    mask = _attribute(mesh, ".sculpt_mask", 'POINT', 'FLOAT', np.float32, n)
    if mask is not None and np.any(mask != 0.0):
        factor = 1.0 - np.clip(mask.astype(np.float64), 0.0, 1.0)
    hide_vert = _attribute(mesh, ".hide_vert", 'POINT', 'BOOLEAN', bool, n)
    hide_poly = _attribute(mesh, ".hide_poly", 'FACE', 'BOOLEAN', bool, len(mesh.polygons))
    hidden = np.zeros(n, dtype=bool)
    if hide_vert is not None:
        hidden |= hide_vert
    if hide_poly is not None and hide_poly.any():
        cv, fo = mesh_io.read_corner_verts(mesh), mesh_io.read_face_offsets(mesh)
        hidden[cv[np.repeat(hide_poly, np.diff(fo))]] = True
    if hidden.any():
        factor = np.ones(n, dtype=np.float64) if factor is None else factor
        factor[hidden] = 0.0
    return factor


class FaceSets:
    """The mesh's face sets (``.sculpt_face_set``) for *Face Sets* auto-masking."""

    def __init__(self, mesh):
        from ..core import mesh_io

        self.n = len(mesh.vertices)
        self.face_sets = _attribute(mesh, ".sculpt_face_set", 'FACE', 'INT', np.int32, len(mesh.polygons))
        self.corner_verts = mesh_io.read_corner_verts(mesh)
        self.face_offsets = mesh_io.read_face_offsets(mesh)
        self.corner_faces = np.repeat(np.arange(len(mesh.polygons), dtype=np.int32), np.diff(self.face_offsets))
        self._members = {}

    def of_face(self, face):
        """The face set of face ``face`` (1 for every face of a mesh without face sets)."""
        if self.face_sets is None or not 0 <= face < len(self.face_sets):
            return 1
        return int(self.face_sets[face])

    def nearest_face(self, positions, center):
        """The face nearest to ``center`` among the faces of the vertex nearest to it (by centroid)."""
        v = int(np.argmin(np.einsum("ij,ij->i", positions - center, positions - center)))
        faces = np.unique(self.corner_faces[self.corner_verts == v])
        if len(faces) == 0:
            return -1
        starts, ends = self.face_offsets[faces], self.face_offsets[faces + 1]
        cent = np.array([positions[self.corner_verts[a:b]].mean(0) for a, b in zip(starts, ends)])
        return int(faces[np.argmin(np.linalg.norm(cent - center, axis=1))])

    def members(self, face_set):
        """(N,) float64: 1 for vertices with a face in ``face_set``, else 0."""
        if face_set not in self._members:
            if self.face_sets is None:
                m = np.ones(self.n, dtype=np.float64) if face_set == 1 else np.zeros(self.n, dtype=np.float64)
            else:
                m = np.zeros(self.n, dtype=np.float64)
                m[self.corner_verts[self.face_sets[self.corner_faces] == face_set]] = 1.0
            self._members[face_set] = m
        return self._members[face_set]


def apply_factor(base32, base64, idx, newp, factor):
    """The dab's new float32 positions of ``idx`` with each displacement scaled by
    ``factor[idx]``: factor 0 gives the exact old value, factor 1 the core's value rounded once."""
    out = newp.astype(np.float32)
    if factor is None:
        return out, len(idx)
    f = factor[idx]
    partial = (f > 0.0) & (f < 1.0)
    if partial.any():
        b = base64[idx[partial]]
        out[partial] = (b + f[partial, None] * (newp[partial] - b)).astype(np.float32)
    fixed = f <= 0.0
    out[fixed] = base32[idx[fixed]]
    return out, int(np.count_nonzero(~fixed))


def as_operator_values(location_world, radius_world, strength):
    """The sphere and strength rounded as ``sculpt.tq_enhance_dab``'s float properties store
    them (float32), so a preview computes exactly the dab the operator's commit will."""
    return (tuple(float(x) for x in np.asarray(location_world, dtype=np.float32)), float(np.float32(radius_world)),
            float(np.float32(strength)))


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

    def __init__(self, obj, tqlbo, interactive=False, overlay=False):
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
        self.factor = protection_factor(self.mesh)
        # Factor-0 vertices are the core's fixed set (not unknowns); per face set when auto-masking.
        self.fixed = None if self.factor is None else self.factor <= 0.0
        self._fixed_of_face_set = {}
        self._acc32 = self._acc64 = self._acc_changed = None  # a Space stroke's positions (accumulate)
        self.keys = ShapeKeyWriter(obj, self.base32)
        self._face_sets = None
        # A drag dabs many times on the same base positions: a stroke grid makes finding the
        # vertices in the sphere O(sphere) instead of a scan (built once, linear in #V).
        self.interactive = interactive
        if interactive:
            self.brush.begin_stroke(self.base64)
        t3 = time.perf_counter()
        # Overlay mode (the Drag Dot tool): previews write nothing; ``self.overlay`` holds the
        # moved region with the values the release writes, drawn by the tool (brush_overlay).
        self.overlay = None
        if overlay:
            from .brush_overlay import RegionOverlay

            self.overlay = RegionOverlay(self.mesh, self.base32)
        self.timings = {"read": t1 - t0, "topology": t2 - t1, "stroke": t3 - t2,
                        "overlay_setup": time.perf_counter() - t3}

    def _protection(self, automask_face_set):
        """``(factor, fixed)`` of a dab: the protection factor (None: nothing protected) and the
        core's fixed set (factor 0), with Face Sets auto-masking when a face set is given."""
        factor, fixed = self.factor, self.fixed
        if automask_face_set is not None:
            members = self.face_sets().members(automask_face_set)
            factor = members if factor is None else factor * members
            fixed = self._fixed_of_face_set.get(automask_face_set)
            if fixed is None:
                fixed = self._fixed_of_face_set.setdefault(automask_face_set, factor <= 0.0)
        return factor, fixed

    def accumulate(self, center_local, radius_local, strength, falloff='SMOOTH', use_symmetry=True,
                   automask_face_set=None):
        """Space stroke: one dab on the stroke's *current* positions, kept — dabs add up. Each dab
        is exactly what ``sculpt.tq_enhance_dab`` would do on the mesh as the previous dabs left
        it (positions rounded to float32 between dabs, as the mesh stores them; masks scale each
        dab's displacement from the current positions). Shown like a preview (the overlay of
        every vertex changed so far, or the mesh written); :meth:`accumulated` is the result.
        Returns the number of vertices this dab moved."""
        t0 = time.perf_counter()
        if self._acc32 is None:
            self._acc32, self._acc64 = self.base32.copy(), self.base64.copy()
            self._acc_changed = np.zeros(len(self.base32), dtype=bool)
        centres = mirrored_centres(center_local, self.axes if use_symmetry else ())
        factor, fixed = self._protection(automask_face_set)
        idx, newp = self.brush.dab(self._acc64, centres, radius_local, strength=strength, falloff=falloff.lower(),
                                   fixed=fixed)
        newp, moved = apply_factor(self._acc32, self._acc64, idx, newp, factor)
        t1 = time.perf_counter()
        if moved == 0:
            self.timings.update(core=t1 - t0, write=0.0, update=0.0)
            return 0
        self._acc32[idx] = newp
        self._acc64[idx] = newp
        self._acc_changed[idx] = True
        changed = np.flatnonzero(self._acc_changed).astype(np.int32)
        if self.overlay is not None:
            self.overlay.update(changed, self._acc32[changed])
        else:
            self.work[changed] = self._acc32[changed]
            self.prev = changed
            self.keys.write(self.work)
            write_positions32(self.mesh, self.work)
        self.timings.update(core=t1 - t0, write=time.perf_counter() - t1, update=0.0)
        return moved

    def accumulated(self):
        """The Space stroke's positions (float32, a copy), or ``None`` when no dab moved anything."""
        if self._acc32 is None or not self._acc_changed.any():
            return None
        return self._acc32.copy()

    def write(self, positions32):
        """Write ``positions32`` to the mesh (and the basis shape key with its dependents)."""
        self.keys.write(positions32)
        write_positions32(self.mesh, positions32)

    def face_sets(self):
        if self._face_sets is None:
            self._face_sets = FaceSets(self.mesh)
        return self._face_sets

    def face_set_at(self, center_local, face=None):
        """The face set of ``face`` (a ray-cast hit), else of the face nearest to ``center_local``."""
        fs = self.face_sets()
        if face is None:
            face = fs.nearest_face(self.base64, np.asarray(center_local, dtype=np.float64))
        return fs.of_face(face)

    def preview(self, center_local, radius_local, strength, falloff='SMOOTH', use_symmetry=True,
                automask_face_set=None):
        """Restore the previous preview, apply a dab at ``center_local``; returns the number of
        vertices that moved (vertices protected by mask, hiding or ``automask_face_set`` — a
        face set id, or ``None`` for no face set auto-masking — do not count)."""
        t0 = time.perf_counter()
        centres = mirrored_centres(center_local, self.axes if use_symmetry else ())
        factor, fixed = self._protection(automask_face_set)
        if self.interactive:
            idx, newp = self.brush.stroke_dab(centres, radius_local, strength=strength, falloff=falloff.lower(),
                                              fixed=fixed)
        else:
            idx, newp = self.brush.dab(self.base64, centres, radius_local, strength=strength, falloff=falloff.lower(),
                                       fixed=fixed)
        newp, moved = apply_factor(self.base32, self.base64, idx, newp, factor)
        t1 = time.perf_counter()
        if self.overlay is not None:
            if moved:
                self.overlay.update(idx, newp)
            else:
                self.overlay.clear()
            self.timings.update(core=t1 - t0, write=time.perf_counter() - t1, update=0.0)
            return moved
        if len(self.prev) == 0 and moved == 0:
            self.timings.update(core=t1 - t0, write=0.0, update=0.0)
            return 0
        self.work[self.prev] = self.base32[self.prev]
        self.work[idx] = newp
        self.prev = idx
        flat = self.work.reshape(-1)
        self.keys.write(self.work)
        attr = self.mesh.attributes.get("position")
        if attr is not None and attr.data_type == 'FLOAT_VECTOR':
            attr.data.foreach_set("vector", flat)
        else:
            self.mesh.vertices.foreach_set("co", flat)
        t3 = time.perf_counter()
        self.mesh.update()
        t4 = time.perf_counter()
        self.timings.update(core=t1 - t0, write=t3 - t1, update=t4 - t3)
        return moved

    def close(self):
        """End the stroke (frees the stroke's copy of the positions and its grid)."""
        if self.interactive and self.brush.in_stroke:
            self.brush.end_stroke()

    def restore(self):
        """Put the base positions back (after a preview); no-op when nothing was previewed."""
        if self.overlay is not None:
            self.overlay.clear()
        if len(self.prev):
            self.work[self.prev] = self.base32[self.prev]
            self.prev = np.zeros(0, dtype=np.int32)
            self.keys.write(self.base32)
            write_positions32(self.mesh, self.base32)


# What the last stroke commit left: (mesh pointer, fingerprint of its sculpt state).
_LAST_COMMIT = {"key": None}


def sculpt_state_fingerprint(mesh):
    """CRC-32 over what Blender's sculpt steps change: positions, mask, face sets, hiding."""
    crc = zlib.crc32(read_positions32(mesh).data)
    for name in (".sculpt_mask", ".sculpt_face_set", ".hide_vert", ".hide_poly"):
        attr = mesh.attributes.get(name)
        if attr is not None:
            dtype = {'FLOAT': np.float32, 'INT': np.int32, 'BOOLEAN': bool}.get(attr.data_type)
            if dtype is not None:
                buf = np.empty(len(attr.data), dtype=dtype)
                attr.data.foreach_get("value", buf)
                crc = zlib.crc32(buf.data, crc)
    return (mesh.as_pointer(), crc)


def push_undo_base(obj):
    """Before a stroke's commit: push a Global undo step holding the pre-stroke state, unless the
    mesh is exactly as the previous stroke's commit left it (then that step already holds it).

    Why: the stroke's own step is a Global (memfile) step. Right after one of Blender's Sculpt
    steps (a brush stroke, a filter), undoing a Global step restores nothing — the memfile it goes
    back to predates the Sculpt step — and the next undo then jumps over both (measured headless
    with Mesh Filter, ``test_brush_undo.py``). With this base step every undo lands on the right
    positions; the cost is one extra, invisible undo step after a Blender brush.
    """
    import bpy

    if _LAST_COMMIT["key"] == sculpt_state_fingerprint(obj.data):
        return False
    bpy.ops.ed.undo_push(message="Enhance: before stroke")
    return True


def note_commit(obj):
    """After a stroke's commit: remember the state it left (see :func:`push_undo_base`)."""
    _LAST_COMMIT["key"] = sculpt_state_fingerprint(obj.data)


def apply_dab(obj, location_world, radius_world, strength, falloff='SMOOTH', use_symmetry=True, tqlbo=None,
              use_automask_face_sets=False, face_set=0):
    """One dab on ``obj`` (world-space sphere). With ``use_automask_face_sets`` only vertices of
    ``face_set`` move (0: the face set of the face nearest to the centre). Returns
    ``(moved_vertices, timings)``."""
    from ..core import native

    tqlbo = tqlbo or native.load()
    session = DabSession(obj, tqlbo, interactive=False)
    center, radius = local_sphere(obj, location_world, radius_world)
    automask = None
    if use_automask_face_sets:
        automask = face_set if face_set != 0 else session.face_set_at(center)
    moved = session.preview(center, radius, strength, falloff, use_symmetry, automask)
    return moved, session.timings
