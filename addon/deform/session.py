# SPDX-License-Identifier: GPL-3.0-or-later
"""Laplacian Deform worker: bind / unbind / bake, the live update paths and their checks.

Design (see ``docs/deform.md``)
-------------------------------
*Bind* reads the mesh and the anchor vertex group, builds a ``tqlbo.DeformBinding`` (which
factors the system once) and only then records the rest data: mesh attributes (rest positions,
anchor weights, handle of each anchor, handle base positions) and ``Object.tq_deform`` (options,
vertex/face/corner counts and the connectivity hash). Any failure before that point leaves the
object exactly as it was.

The native binding is kept in memory in a :class:`Session` per object. After loading a file or
an undo step the cache is empty or stale; the first update rebuilds the binding from the saved
rest data ("factor rebuilt on first use"), after checking that the connectivity still matches.

*Posing* — the solver owns the non-anchor vertices; anchors are moved by the artist:

* **Edit Mode**: move anchor vertices with any tool. The ``depsgraph_update_post`` handler reads
  the anchors from the edit-mesh, re-solves and writes the other vertices back into the
  edit-mesh (in an interactive *Fast* drag warm-started from the previous pose; an idle timer
  replaces that preview by the exact pose when the dragging stops: "settle").
* **Handles**: Bind can create one empty per connected group of anchors, parented to the object.
  Moving, rotating or scaling an empty — by hand, by keyframes, or by parenting it to a bone —
  moves its anchors rigidly; the handler (and ``frame_change_post`` for animation) re-solves
  and writes the whole mesh.

Determinism (docs/deform.md, "The determinism rule"): apart from that preview every solve is
cold — all iterations from the rest shape — so a frame's pose depends only on its targets and
the bind, whatever was evaluated before (frames out of order, renders, reloads, undo).

Ownership: an object poses its mesh only when its handles point back to it and no other bound
object claims the same mesh (:func:`ownership_problem`): duplicates are copies or independent,
never a second driver. Sessions are keyed by ``session_uid`` (renames change nothing).

Loop safety: an update only solves when its input (anchor targets) differs from the last one
it solved for, so the depsgraph update caused by its own write is a no-op. Anchors read from
the mesh are never written (the next read would otherwise feed the solution back).

Staleness: before every Object Mode solve the vertex, face and corner counts *and* the
connectivity hash are compared with the bind record (reading the corners costs ~1 ms per
100k faces). In Edit Mode the counts are compared on every update and the full hash (walking
the edit-mesh faces, ~45 ms per 100k faces) whenever a new drag starts — topology tools cannot
run in the middle of a transform. A mismatch stops the session with a message naming what
changed; nothing is written.
"""

import os
import struct
import time
import uuid

import numpy as np

from ..core import checks, frame_eval, mesh_io, native

# Internal attributes: a leading dot hides them from the UI's attribute lists (Blender's
# convention for internal data such as ``.select_vert``); files made before read the old names.
ATTR_REST = ".tq_deform_rest"
ATTR_WEIGHT = ".tq_deform_weight"
ATTR_HANDLE = ".tq_deform_handle"
ATTR_BASE = ".tq_deform_base"
ATTRIBUTES = (ATTR_REST, ATTR_WEIGHT, ATTR_HANDLE, ATTR_BASE)
LEGACY_ATTRIBUTES = {name: name[1:] for name in ATTRIBUTES}

#: Seconds without a new update after which a live session re-solves with full iterations.
SETTLE_DELAY = 0.3
#: A drag is a run of updates less than this apart; the Edit Mode hash check runs between drags.
DRAG_GAP = 0.5
#: At most this many handles are created (one per connected anchor group).
MAX_HANDLES = 32
#: Legacy custom property marking handle empties by the deformed object's *name* (read only;
#: now ``Object.tq_deform.handle_owner``, a pointer that survives renames).
HANDLE_MARK = "tq_deform_handle_of"
#: Legacy custom property holding the bind id (now ``Object.tq_deform.bind_id``).
BIND_ID_KEY = "tq_deform_bind_id"
#: Name of the Mesh Cache modifier that plays a baked range (object.tq_deform_bake_range).
CACHE_MODIFIER = "TQ Deform Cache"


class DeformError(Exception):
    """A message for the report area; nothing was changed."""


class Session:
    """The in-memory side of a bound object."""

    def __init__(self, binding, bind_id, weights, handle_of, base):
        self.energy = binding.info["energy"].upper()  # the object's ``tq_deform.energy`` it was built for
        self.cold = True  # the last solution is the deterministic (cold, full-iteration) one
        self.note = ""  # in-memory message for the panel (e.g. a render skipped a write)
        self.binding = binding
        self.bind_id = bind_id
        self.anchors = np.asarray(binding.anchors, dtype=np.int64)
        mask = np.ones(binding.n_vertices, dtype=bool)
        mask[self.anchors] = False
        self.free = np.flatnonzero(mask)
        self.free_list = self.free.tolist()
        self.anchor_list = self.anchors.tolist()
        self.weights = weights
        self.handle_of = handle_of[self.anchors]  # per anchor
        self.base = base[self.anchors]  # per anchor (A, 3)
        self.key = None  # input of the last solve (bytes)
        self.last = None  # last solution (N, 3)
        self.last_update = 0.0
        self.settle_pending = False
        self.edit_verified = 0.0  # time of the last full topology check in Edit Mode
        self.mode = None
        self.timings = {}
        self.edit_cache = None  # (bmesh, anchor BMVerts, free BMVerts) of the current Edit Mode session


_sessions = {}


# --- attributes and records -------------------------------------------------------------------


def _key(obj):
    """Cache key of an object's session: ``session_uid`` is unique in a Blender session and
    survives renames (a name would not; a duplicate gets its own)."""
    return obj.session_uid


def _get_attr(mesh, name):
    attr = mesh.attributes.get(name)
    if attr is None:
        attr = mesh.attributes.get(LEGACY_ATTRIBUTES.get(name, name))
    return attr


def migrate_attributes(mesh):
    """Rename attributes of files made before the leading-dot names (not during renders)."""
    for name, old in LEGACY_ATTRIBUTES.items():
        attr = mesh.attributes.get(old)
        if attr is not None and mesh.attributes.get(name) is None:
            attr.name = name


def _read_attr(mesh, name, kind):
    attr = _get_attr(mesh, name)
    if attr is None:
        raise DeformError(f"Mesh '{mesh.name}' lost the attribute '{name}' of its Laplacian Deform binding: bind again")
    n = len(mesh.vertices)
    if kind == 'FLOAT_VECTOR':
        buf = np.empty(n * 3, dtype=np.float32)
        attr.data.foreach_get("vector", buf)
        return buf.reshape(n, 3).astype(np.float64)
    buf = np.empty(n, dtype=np.float32 if kind == 'FLOAT' else np.int32)
    attr.data.foreach_get("value", buf)
    return buf.astype(np.float64) if kind == 'FLOAT' else buf


def _write_attr(mesh, name, kind, values):
    attr = mesh.attributes.get(name)
    if attr is not None and (attr.data_type != kind or attr.domain != 'POINT'):
        mesh.attributes.remove(attr)
        attr = None
    if attr is None:
        attr = mesh.attributes.new(name, kind, 'POINT')
    legacy = mesh.attributes.get(LEGACY_ATTRIBUTES.get(name, name))
    if legacy is not None and legacy.name != name:
        mesh.attributes.remove(legacy)
        attr = mesh.attributes[name]
    if kind == 'FLOAT_VECTOR':
        attr.data.foreach_set("vector", np.ascontiguousarray(values, dtype=np.float32).reshape(-1))
    elif kind == 'FLOAT':
        attr.data.foreach_set("value", np.ascontiguousarray(values, dtype=np.float32))
    else:
        attr.data.foreach_set("value", np.ascontiguousarray(values, dtype=np.int32))


def _remove_attrs(mesh):
    for name in ATTRIBUTES + tuple(LEGACY_ATTRIBUTES.values()):
        attr = mesh.attributes.get(name)
        if attr is not None:
            mesh.attributes.remove(attr)


def bind_id(obj):
    return obj.tq_deform.bind_id or obj.get(BIND_ID_KEY)


def handle_owner(empty):
    """The bound object a handle empty belongs to (pointer, or the legacy name mark), or None."""
    owner = empty.tq_deform.handle_owner
    if owner is not None:
        return owner
    name = empty.get(HANDLE_MARK)
    if isinstance(name, str):
        import bpy

        return bpy.data.objects.get(name)
    return None


def _claims(obj):
    """True when ``obj``'s handles are its own (a duplicated object's handles point elsewhere)."""
    for h in obj.tq_deform.handles:
        if h.target is not None and handle_owner(h.target) != obj:
            return False
    return True


def ownership_problem(obj):
    """Why ``obj`` must not pose its mesh although it is bound (a copy, or a shared mesh), or
    ``None``. The rule does not depend on any iteration order: a duplicate whose handles belong to
    another object is a copy; a mesh claimed by several bound objects is posed by none."""
    st = obj.tq_deform
    for h in st.handles:
        owner = None if h.target is None else handle_owner(h.target)
        if h.target is not None and owner != obj:
            of = f"'{owner.name}'" if owner is not None else "no object"
            return (f"Object '{obj.name}' is a copy of a Laplacian Deform binding (its handles belong to {of}): "
                    "not posed; Bind it again to pose this object on its own, or Unbind it")
    mesh = obj.data
    if mesh.users > 1:
        import bpy

        claimants = sorted(o.name for o in bpy.data.objects
                           if o.data == mesh and o.tq_deform.bound and _claims(o))
        if len(claimants) > 1:
            names = ", ".join(f"'{n}'" for n in claimants)
            return (f"Mesh '{mesh.name}' is bound in {len(claimants)} objects ({names}; a linked duplicate?): "
                    "none is posed; make the duplicate single-user (Object > Relations > Make Single User) "
                    "and bind it, or Unbind it")
    return None


def _options(settings):
    return dict(laplacian=settings.laplacian, anchors=settings.anchors, rotation=settings.rotation,
                energy=settings.energy.lower())


def _set_status(obj, text, error=False):
    st = obj.tq_deform
    # Only write on change: every write tags the object and triggers another depsgraph update.
    if st.status != text:
        st.status = text
    if st.status_is_error != error:
        st.status_is_error = error


def _hex(h):
    return f"{h:016x}"


def topology_message(settings, n, f, c, hash_hex=None):
    """The bind record against current counts (and hash); ``None`` when they match."""
    changes = []
    if n != settings.n_vertices:
        changes.append(f"vertices {settings.n_vertices} → {n}")
    if f != settings.n_faces:
        changes.append(f"faces {settings.n_faces} → {f}")
    if c != settings.n_corners:
        changes.append(f"corners {settings.n_corners} → {c}")
    if not changes and hash_hex is not None and hash_hex != settings.connectivity_hash:
        changes.append(
            f"same counts ({n} vertices, {f} faces, {c} corners) but different faces "
            f"(connectivity hash {settings.connectivity_hash} → {hash_hex})")
    if not changes:
        return None
    return (f"Mesh '{settings.id_data.data.name}': the topology changed since bind ({', '.join(changes)}); "
            "unbind and bind again")


# --- bind / unbind / bake ------------------------------------------------------------------------


def bind_problem(obj):
    """Why ``obj`` cannot be bound (cheap checks), or ``None``."""
    if obj is None or obj.type != 'MESH':
        return "Select a mesh object"
    if obj.mode != 'OBJECT':
        return "Bind in Object Mode"
    mesh = obj.data
    if (m := checks.mesh_problem(mesh)) is not None:
        return m
    if mesh.users > 1:
        return f"Mesh '{mesh.name}' is used by {mesh.users} objects: make it single-user first (Object > Relations)"
    if mesh.shape_keys is not None:
        return (f"Mesh '{mesh.name}' has {len(mesh.shape_keys.key_blocks)} shape keys: Laplacian Deform poses the mesh "
                "itself; apply or remove them first (Bake Pose makes a shape key when you are done)")
    return None


def bind(obj, vertex_group, *, iterations=2, rotation='best_fit', anchors='hard', laplacian='tqlbo',
         energy='ARAP', handles=False):
    """Bind ``obj`` with the anchors of ``vertex_group``; returns an info line. Raises
    :class:`DeformError` (with nothing changed) when that is not possible."""
    if (m := bind_problem(obj)) is not None:
        raise DeformError(m)
    if not vertex_group or vertex_group not in obj.vertex_groups:
        names = ", ".join(f"'{g.name}'" for g in obj.vertex_groups) or "none"
        raise DeformError(f"Object '{obj.name}' has no vertex group '{vertex_group}' (vertex groups: {names})")
    try:
        tqlbo = native.load()
    except native.NativeUnavailable as ex:
        raise DeformError(str(ex)) from ex
    mesh = obj.data
    weights = mesh_io.vertex_group_weights(obj, vertex_group)
    n_anchor = int(np.count_nonzero(weights > 0))
    if n_anchor == 0:
        raise DeformError(f"Vertex group '{vertex_group}' has no vertex with a weight above 0: assign the anchors to it")
    positions, corner_verts, face_offsets = mesh_io.read_mesh(mesh)
    t0 = time.perf_counter()
    try:
        binding = tqlbo.DeformBinding(positions, corner_verts, face_offsets, weights,
                                      laplacian=laplacian, anchors=anchors, rotation=rotation, energy=energy.lower())
    except native.errors(tqlbo) as ex:
        raise DeformError(f"Mesh '{mesh.name}': {ex}") from ex
    seconds = time.perf_counter() - t0

    # Everything that can fail has; now record (the previous binding, if any, is replaced).
    if obj.tq_deform.bound:
        unbind(obj, restore=False, delete_handles=True)
    groups = anchor_groups(mesh, weights > 0) if handles else []
    if len(groups) > MAX_HANDLES:
        handle_note = f"; {len(groups)} anchor groups are too many for handles (max {MAX_HANDLES}), none created"
        groups = []
    else:
        handle_note = f", {len(groups)} handles" if handles else ""
    handle_of = np.full(len(positions), -1, dtype=np.int32)
    for k, members in enumerate(groups):
        handle_of[members] = k
    _write_attr(mesh, ATTR_REST, 'FLOAT_VECTOR', positions)
    _write_attr(mesh, ATTR_WEIGHT, 'FLOAT', weights)
    _write_attr(mesh, ATTR_HANDLE, 'INT', handle_of)
    _write_attr(mesh, ATTR_BASE, 'FLOAT_VECTOR', positions)
    st = obj.tq_deform
    st.vertex_group = vertex_group
    st.iterations = iterations
    st.rotation = rotation
    st.anchors = anchors
    st.laplacian = laplacian
    st.energy = energy
    st.n_vertices = len(positions)
    st.n_faces = len(face_offsets) - 1
    st.n_corners = len(corner_verts)
    st.connectivity_hash = _hex(binding.connectivity_hash)
    st.n_anchors = n_anchor
    st.handles.clear()
    for k, members in enumerate(groups):
        _make_handle(obj, k, positions[members])
    new_id = uuid.uuid4().hex
    st.bind_id = new_id
    if BIND_ID_KEY in obj:
        del obj[BIND_ID_KEY]
    st.bake_path = ""
    st.bound = True
    session = Session(binding, new_id, weights, handle_of, positions)
    session.mode = obj.mode
    session.last = positions
    transforms = _handle_transforms(obj, None)
    if transforms is not None:
        session.key = _pose_key(st, transforms)  # the rest pose: nothing to solve until a handle moves
    _sessions[_key(obj)] = session
    # Renders write the pose from frame_change_post: Blender's rule for that is a locked
    # interface (see core/frame_eval.py); turn it on for the scenes showing the object.
    locked = [sc.name for sc in obj.users_scene if frame_eval.ensure_render_lock(sc)]
    lock_note = f"; Render > Lock Interface turned on in {', '.join(locked)}" if locked else ""
    info = binding.info
    _set_status(obj, f"Bound: {n_anchor} anchors, {info['unknowns']} unknowns ({info['method']})")
    return (f"Bound '{obj.name}': {len(positions)} vertices, {n_anchor} anchors from '{vertex_group}'{handle_note}, "
            f"factored in {seconds:.2f} s ({info['method']}, {info['factor_nnz']} factor entries){lock_note}")


def _make_handle(obj, k, points):
    import bpy
    from mathutils import Matrix, Vector

    centre = points.mean(axis=0)
    radius = float(np.linalg.norm(points - centre, axis=1).max()) if len(points) > 1 else 0.1
    empty = bpy.data.objects.new(f"{obj.name}.handle.{k:02d}", None)
    empty.empty_display_type = 'SPHERE'
    empty.empty_display_size = max(radius * 1.2, 1e-3)
    empty.tq_deform.handle_owner = obj
    for coll in obj.users_collection:
        coll.objects.link(empty)
    empty.parent = obj
    empty.matrix_parent_inverse = Matrix.Identity(4)
    empty.matrix_basis = Matrix.Translation(Vector(centre.tolist()))
    h = obj.tq_deform.handles.add()
    h.target = empty
    h.rest_matrix = _flat(empty.matrix_basis)


def _flat(m):
    return [m[i][j] for i in range(4) for j in range(4)]


def _matrix(flat):
    return np.array(flat, dtype=np.float64).reshape(4, 4)


def anchor_groups(mesh, is_anchor):
    """Connected groups of anchors (along mesh edges), largest first: list of index arrays."""
    n = len(mesh.vertices)
    edges = mesh_io.edge_vertices(mesh)
    edges = edges[is_anchor[edges[:, 0]] & is_anchor[edges[:, 1]]]
    parent = np.arange(n)

    def find(a):
        root = a
        while parent[root] != root:
            root = parent[root]
        while parent[a] != root:
            parent[a], a = root, parent[a]
        return root

    for a, b in edges.tolist():
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    members = np.flatnonzero(is_anchor)
    roots = np.array([find(v) for v in members.tolist()], dtype=np.int64)
    groups = [members[roots == r] for r in np.unique(roots)]
    groups.sort(key=len, reverse=True)
    return groups


def unbind(obj, restore=True, delete_handles=True):
    """Remove the binding; with ``restore`` put the mesh back in its rest shape."""
    import bpy

    mesh = obj.data
    st = obj.tq_deform
    # A copy (duplicate) only drops its own record: the mesh data and the handles belong to the
    # object it was copied from, which stays bound.
    copy = st.bound and (not _claims(obj) or any(
        o != obj and o.data == mesh and o.tq_deform.bound and _claims(o) for o in bpy.data.objects))
    if not copy:
        if restore and st.bound and obj.mode == 'OBJECT' and _get_attr(mesh, ATTR_REST) is not None:
            rest = _read_attr(mesh, ATTR_REST, 'FLOAT_VECTOR')
            if len(rest) == len(mesh.vertices):
                mesh_io.write_positions(mesh, rest)
        if delete_handles:
            for h in st.handles:
                empty = h.target
                if empty is not None and handle_owner(empty) == obj:
                    bpy.data.objects.remove(empty, do_unlink=True)
        _remove_attrs(mesh)
    st.handles.clear()
    if BIND_ID_KEY in obj:
        del obj[BIND_ID_KEY]
    st.bind_id = ""
    st.bound = False
    st.connectivity_hash = ""
    _sessions.pop(_key(obj), None)
    _set_status(obj, "")


def bake(obj, name="Pose"):
    """Store the current pose as a shape key over a rest-shape Basis, restore the rest shape and
    unbind. Returns an info line."""
    st = obj.tq_deform
    if not st.bound:
        raise DeformError(f"Object '{obj.name}' is not bound")
    if obj.mode != 'OBJECT':
        raise DeformError("Bake in Object Mode")
    mesh = obj.data
    if mesh.shape_keys is not None:
        raise DeformError(f"Mesh '{mesh.name}' already has shape keys")
    # The topology first (an emptied mesh or one whose faces were deleted is named, not a traceback).
    if (m := topology_message(st, len(mesh.vertices), len(mesh.polygons), len(mesh.loops))) is not None:
        raise DeformError(m)
    positions = mesh_io.read_positions(mesh)
    rest = _read_attr(mesh, ATTR_REST, 'FLOAT_VECTOR')
    if len(rest) != len(positions):
        raise DeformError(topology_message(st, len(positions), len(mesh.polygons), len(mesh.loops)))
    if (problem := checks.coordinates_problem(mesh.name, positions)) is not None:
        raise DeformError(problem)  # checked before anything is written: a key must not hold NaN
    moved = float(np.abs(positions - rest).max())
    mesh_io.write_positions(mesh, rest)
    basis = obj.shape_key_add(name="Basis", from_mix=False)
    basis.data.foreach_set("co", np.ascontiguousarray(rest, dtype=np.float32).reshape(-1))
    key = obj.shape_key_add(name=name, from_mix=False)
    key.data.foreach_set("co", np.ascontiguousarray(positions, dtype=np.float32).reshape(-1))
    key.value = 1.0
    mesh.update()
    unbind(obj, restore=False, delete_handles=True)
    return f"Baked the pose of '{obj.name}' into shape key '{key.name}' (largest displacement {moved:.4g}); unbound"


# --- sessions ---------------------------------------------------------------------------------


def session(obj):
    """The live session of a bound object, rebuilt from the saved rest data when missing or stale."""
    st = obj.tq_deform
    if not st.bound:
        raise DeformError(f"Object '{obj.name}' is not bound")
    s = _sessions.get(_key(obj))
    bid = bind_id(obj)
    if s is not None and s.bind_id == bid and s.binding.n_vertices == len(obj.data.vertices):
        if s.energy == st.energy:
            return s
        if obj.mode == 'EDIT':
            raise DeformError(f"Object '{obj.name}': the energy changed to {st.energy.title()}; leave Edit Mode to "
                              "rebuild the binding with it")
    if obj.mode == 'EDIT':
        raise DeformError("Leave Edit Mode once to rebuild the Laplacian Deform binding of this file")
    tqlbo = native.load()
    mesh = obj.data
    positions, corner_verts, face_offsets = mesh_io.read_mesh(mesh)
    if (m := topology_message(st, len(positions), len(face_offsets) - 1, len(corner_verts))) is not None:
        raise DeformError(m)
    if not frame_eval.rendering():
        migrate_attributes(mesh)
        _migrate_handles(obj)
    rest = _read_attr(mesh, ATTR_REST, 'FLOAT_VECTOR')
    weights = _read_attr(mesh, ATTR_WEIGHT, 'FLOAT')
    handle_of = _read_attr(mesh, ATTR_HANDLE, 'INT')
    base = _read_attr(mesh, ATTR_BASE, 'FLOAT_VECTOR')
    try:
        binding = tqlbo.DeformBinding(rest, corner_verts, face_offsets, weights, **_options(st))
    except native.errors(tqlbo) as ex:
        raise DeformError(f"Mesh '{mesh.name}': rebuilding the binding failed: {ex}") from ex
    if (m := topology_message(st, len(positions), len(face_offsets) - 1, len(corner_verts),
                              _hex(binding.connectivity_hash))) is not None:
        raise DeformError(m)
    s = Session(binding, bid, weights, handle_of, base)
    s.mode = obj.mode
    s.last = positions  # the mesh as saved is the last pose
    s.cold = False  # ... but not known to be this file's exact pose: the next update solves it
    _sessions[_key(obj)] = s
    return s


def _migrate_handles(obj):
    """Files made before the pointer: the name mark becomes ``handle_owner``; the bind id moves
    from a custom property into the settings."""
    st = obj.tq_deform
    if not st.bind_id and isinstance(obj.get(BIND_ID_KEY), str):
        st.bind_id = obj[BIND_ID_KEY]
        del obj[BIND_ID_KEY]
    for h in st.handles:
        t = h.target
        if t is not None and t.tq_deform.handle_owner is None and t.get(HANDLE_MARK) == obj.name:
            t.tq_deform.handle_owner = obj
            del t[HANDLE_MARK]


def forget_all():
    """Drop every cached binding (after loading a file)."""
    _sessions.clear()


def invalidate_poses():
    """Keep the factors but forget the last inputs (after undo/redo the mesh may differ)."""
    for s in _sessions.values():
        s.key = None
        s.last = None
        s.cold = False


def pending_settle():
    return [name for name, s in _sessions.items() if s.settle_pending]


# --- posing -----------------------------------------------------------------------------------


def _check_object_topology(obj, s):
    mesh = obj.data
    st = obj.tq_deform
    n, f, c = len(mesh.vertices), len(mesh.polygons), len(mesh.loops)
    if (m := topology_message(st, n, f, c)) is not None:
        raise DeformError(m)
    cv, fo = mesh_io.read_corner_verts(mesh), mesh_io.read_face_offsets(mesh)
    tqlbo = native.load()
    try:
        s.binding.check_topology(n, cv, fo)
    except tqlbo.MeshError as ex:
        raise DeformError(f"Mesh '{mesh.name}': {ex}") from ex


def _check_edit_topology(obj, s, bm):
    """Full check against the edit-mesh: corner count and connectivity hash (walks the faces)."""
    st = obj.tq_deform
    n, f = len(bm.verts), len(bm.faces)
    sizes = [len(face.verts) for face in bm.faces]
    cv = np.fromiter((v.index for face in bm.faces for v in face.verts), dtype=np.int32, count=sum(sizes))
    fo = np.zeros(f + 1, dtype=np.int32)
    np.cumsum(sizes, out=fo[1:])
    if (m := topology_message(st, n, f, len(cv))) is not None:
        raise DeformError(m)
    tqlbo = native.load()
    try:
        s.binding.check_topology(n, cv, fo)
    except tqlbo.MeshError as ex:
        raise DeformError(f"Mesh '{obj.data.name}': {ex}") from ex


def _handle_transforms(obj, depsgraph):
    """(H, 4, 4) object-space motion of each handle since its rest matrix (None if no handles)."""
    st = obj.tq_deform
    if len(st.handles) == 0:
        return None
    owner = obj.evaluated_get(depsgraph) if depsgraph is not None else obj
    inv = np.linalg.inv(np.array(owner.matrix_world, dtype=np.float64))
    out = np.empty((len(st.handles), 4, 4))
    for k, h in enumerate(st.handles):
        if h.target is None:
            s = _sessions.get(_key(obj))
            n = int(np.count_nonzero(s.handle_of == k)) if s is not None else 0
            raise DeformError(
                f"Handle {k} of '{obj.name}' was deleted: its {n} anchors have no target any more, so the pose "
                "is left as it was (nothing written); undo the deletion, or Unbind and Bind again")
        target = h.target.evaluated_get(depsgraph) if depsgraph is not None else h.target
        now = inv @ np.array(target.matrix_world, dtype=np.float64)
        if not np.isfinite(now).all():
            raise DeformError(
                f"Handle '{h.target.name}' of '{obj.name}' has a non-finite transform (NaN or infinity, from a "
                "driver or keyframe?): the pose is left as it was (nothing written)")
        out[k] = now @ np.linalg.inv(_matrix(h.rest_matrix))
    # Matrices are stored in float32: a handle that did not move comes back as the identity
    # only to ~1e-7. Snap that noise, so an untouched handle leaves its anchors bit-exact.
    for k in range(len(out)):
        m = out[k]
        if np.abs(m[:3, :3] - np.eye(3)).max() < 1e-6 and np.abs(m[:3, 3]).max() < 1e-6 * _extent(obj):
            out[k] = np.eye(4)
    return out


def _extent(obj):
    """The object's size in its own (unscaled) space; a negative scale mirrors, it does not shrink."""
    return max(max(obj.dimensions) / max(*(abs(c) for c in obj.scale), 1e-30), 1e-30)


def _pose_key(st, transforms):
    return transforms.tobytes() + st.iterations.to_bytes(2, "little") + st.energy.encode()


def _handle_targets(s, transforms):
    t = s.base.copy()
    for k in range(len(transforms)):
        rows = s.handle_of == k
        if rows.any():
            m = transforms[k]
            t[rows] = s.base[rows] @ m[:3, :3].T + m[:3, 3]
    return t


def rebase_handles(obj, depsgraph=None):
    """Make the current anchor positions the base the handles move from (after Edit Mode)."""
    s = session(obj)
    st = obj.tq_deform
    mesh = obj.data
    positions = mesh_io.read_positions(mesh)
    base = np.zeros_like(positions)
    base[s.anchors] = positions[s.anchors]
    _write_attr(mesh, ATTR_BASE, 'FLOAT_VECTOR', base)
    s.base = positions[s.anchors]
    owner = obj.evaluated_get(depsgraph) if depsgraph is not None else obj
    inv = np.linalg.inv(np.array(owner.matrix_world, dtype=np.float64))
    for h in st.handles:
        if h.target is not None:
            target = h.target.evaluated_get(depsgraph) if depsgraph is not None else h.target
            h.rest_matrix = (inv @ np.array(target.matrix_world, dtype=np.float64)).reshape(-1).tolist()
    s.key = None
    s.last = positions


def update(obj, depsgraph=None, *, live=False, force=False):
    """Re-solve the pose of a bound object from its anchors (Edit Mode) or handles (Object Mode)
    and write it. By default the deterministic pose: all iterations from the rest shape, so the
    result depends only on the current anchor targets. ``live`` (only for an interactive drag,
    see ``core/frame_eval``): in *Fast* mode one solve warm-started from the previous pose, and
    the settle timer replaces it by the deterministic pose. Returns the milliseconds spent
    solving, or ``None`` when nothing had to be done. Raises :class:`DeformError`; nothing is
    written then."""
    return _update(obj, depsgraph, 'live' if live else 'full', force)


def posing_problem(obj):
    """Why a bound object cannot be posed now (checked before every solve), or ``None``."""
    if (m := ownership_problem(obj)) is not None:
        return m
    mesh = obj.data
    if mesh.shape_keys is not None:
        return (f"Mesh '{mesh.name}' got {len(mesh.shape_keys.key_blocks)} shape keys after Bind: they hide the pose "
                "Laplacian Deform writes, so nothing is posed; remove them (Bake Pose makes a shape key when you "
                "are done)")
    return None


def _update(obj, depsgraph, how, force):
    st = obj.tq_deform
    if (m := posing_problem(obj)) is not None:
        raise DeformError(m)
    s = session(obj)
    now = time.monotonic()
    if obj.mode == 'EDIT':
        return _update_edit(obj, s, now, how, force)
    if obj.mode != 'OBJECT':
        return None
    if s.mode == 'EDIT':
        # Back from Edit Mode: what the artist did there becomes the handles' new base.
        s.mode = 'OBJECT'
        if len(st.handles):
            rebase_handles(obj, depsgraph)
    transforms = _handle_transforms(obj, depsgraph)
    mesh = obj.data
    fresh = s.cold or how == 'live'  # a preview must be replaced by the exact pose on frames and renders
    if transforms is not None:
        key = _pose_key(st, transforms)
        if key == s.key and fresh and not force:
            return None
        targets = _handle_targets(s, transforms)
        current = None
    else:
        # No handles: the anchors as they are in the mesh (moved by a script, say).
        current = mesh_io.read_positions(mesh)
        targets = current[s.anchors]
        if not np.isfinite(targets).all():
            bad = int(s.anchors[np.flatnonzero(~np.isfinite(targets).all(axis=1))[0]])
            raise DeformError(f"Mesh '{mesh.name}': anchor vertex {bad} has a non-finite position (NaN or infinity): "
                              "the pose is left as it was (nothing written)")
        key = _pose_key(st, targets)
        if key == s.key and fresh and not force:
            return None
    _check_object_topology(obj, s)
    iterations, guess = _plan(st, s, how)
    t0 = time.perf_counter()
    x = _solve(s, targets, iterations, guess)
    t1 = time.perf_counter()
    if current is not None:
        current[s.free] = x[s.free]  # anchors read from the mesh are not written back
        x_write = current
    else:
        x_write = x
    mesh_io.write_positions(mesh, x_write)
    t2 = time.perf_counter()
    _finish(obj, s, key, x, now, how, t1 - t0, t2 - t1, iterations, guess)
    return (t1 - t0) * 1e3


def _plan(st, s, how):
    """Iterations and warm start. ``live`` in *Fast* mode: one solve from the previous pose (the
    interactive drag preview); everything else — *Full* mode, frames, renders, bakes, Update Pose,
    the settle after a drag — the full count from the rest shape (deterministic: the result
    depends only on the targets and the bind)."""
    if how == 'live' and st.live_solve == 'FAST' and s.last is not None:
        return 0, s.last
    return st.iterations, None


def _solve(s, targets, iterations, guess):
    """Cold (``guess=None``: all iterations from the rest shape, the deterministic pose) or warm
    (the drag preview; the core's warm-start keyword is ``guess=`` today)."""
    tqlbo = native.load()
    try:
        if guess is None:
            return s.binding.solve(targets, iterations=iterations)
        return s.binding.solve(targets, iterations=iterations, guess=guess)
    except native.errors(tqlbo) as ex:
        raise DeformError(f"Laplacian Deform: {ex}") from ex


def _finish(obj, s, key, x, now, how, solve_s, write_s, iterations, guess):
    s.key = key
    s.last = x
    s.cold = guess is None
    s.note = ""
    s.last_update = now
    s.settle_pending = not s.cold
    s.timings = {"solve_ms": solve_s * 1e3, "write_ms": write_s * 1e3, "iterations": iterations, "how": how}
    _set_status(obj, f"Posed: solve {solve_s * 1e3:.0f} ms, write {write_s * 1e3:.0f} ms"
                     f"{' (live)' if s.settle_pending else ''}")


def _update_edit(obj, s, now, how, force):
    import bmesh

    st = obj.tq_deform
    if s.mode != 'EDIT':
        s.mode = 'EDIT'
        s.edit_verified = 0.0  # a new Edit Mode session: check the topology before the first solve
        s.edit_cache = None
    mesh = obj.data
    bm = bmesh.from_edit_mesh(mesh)
    n, f = len(bm.verts), len(bm.faces)
    if n != st.n_vertices or f != st.n_faces:
        raise DeformError(topology_message(st, n, f, st.n_corners))
    anchor_verts, free_verts = _edit_verts(s, bm)
    targets = np.fromiter((c for v in anchor_verts for c in v.co), dtype=np.float64, count=3 * len(anchor_verts))
    targets = targets.reshape(-1, 3)
    if not np.isfinite(targets).all():
        bad = s.anchor_list[int(np.flatnonzero(~np.isfinite(targets).all(axis=1))[0])]
        raise DeformError(f"Mesh '{mesh.name}': anchor vertex {bad} has a non-finite position (NaN or infinity): "
                          "the pose is left as it was (nothing written)")
    key = _pose_key(st, targets)
    if key == s.key and (s.cold or how == 'live') and not force:
        return None
    if s.edit_verified == 0.0 or now - s.last_update > DRAG_GAP:
        _check_edit_topology(obj, s, bm)
        s.edit_verified = now
    iterations, guess = _plan(st, s, how)
    t0 = time.perf_counter()
    x = _solve(s, targets, iterations, guess)
    t1 = time.perf_counter()
    # A flat list and triples: nested ``tolist()`` would make ~N small lists and wake the
    # garbage collector (measured 3x slower at 90k vertices).
    flat = iter(x[s.free].ravel().tolist())
    for v, a, b, c in zip(free_verts, flat, flat, flat):
        v.co = (a, b, c)
    bmesh.update_edit_mesh(mesh, loop_triangles=True, destructive=False)
    t2 = time.perf_counter()
    _finish(obj, s, key, x, now, how, t1 - t0, t2 - t1, iterations, guess)
    return (t1 - t0) * 1e3


def _edit_verts(s, bm):
    """The edit-mesh's anchor and free ``BMVert`` lists, cached for the edit session (looking
    vertices up by index every update costs more than the write itself)."""
    cache = s.edit_cache
    if cache is not None and cache[0] is bm and bm.is_valid:
        try:
            _ = cache[1][0].co  # raises ReferenceError if the edit-mesh was rebuilt (undo in Edit Mode)
            return cache[1], cache[2]
        except (ReferenceError, IndexError):
            pass
    bm.verts.ensure_lookup_table()
    verts = bm.verts
    anchors = [verts[i] for i in s.anchor_list]
    free = [verts[i] for i in s.free_list]
    s.edit_cache = (bm, anchors, free)
    return anchors, free


def settle(obj):
    """Replace a drag preview by the deterministic pose (called by the idle timer, and by
    anything that needs the exact pose now): the same cold solve a frame change does."""
    s = _sessions.get(_key(obj))
    if s is None or not s.settle_pending:
        return None
    s.settle_pending = False
    return _update(obj, None, 'settle', True)


def cached(obj):
    """The cached session of ``obj`` (no rebuild), or ``None``."""
    return _sessions.get(_key(obj))


def last_solution(obj):
    """(float64 (N, 3) positions of the last solve, True if it was the deterministic one), or
    ``None``: what the mesh holds in float32."""
    s = _sessions.get(_key(obj))
    return None if s is None or s.last is None else (s.last.copy(), s.cold)


def note(obj):
    s = _sessions.get(_key(obj))
    return "" if s is None else s.note


def set_note(obj, text):
    """An in-memory message for the panel (no data write: used while a render runs)."""
    s = _sessions.get(_key(obj))
    if s is not None:
        s.note = text


def mode_of(obj):
    """The mode the session last saw the object in (None without a session)."""
    s = _sessions.get(_key(obj))
    return None if s is None else s.mode


def set_error(obj, message):
    _set_status(obj, message, error=True)


def timings(obj):
    s = _sessions.get(_key(obj))
    return {} if s is None else dict(s.timings)


# --- bake a frame range for farms ------------------------------------------------------------


def write_pc2(path, frames, start):
    """Write (F, N, 3) float32 positions as a PC2 point cache (little-endian header
    ``POINTCACHE2\\0``, version 1, points, start frame, sample rate 1, samples; then the samples).
    Written to a temporary file and moved into place, so a failed write leaves no half file."""
    frames = np.ascontiguousarray(frames, dtype='<f4')
    header = struct.pack("<12siiffi", b"POINTCACHE2\0", 1, frames.shape[1], float(start), 1.0, frames.shape[0])
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "wb") as f:
        f.write(header)
        f.write(frames.tobytes())
    os.replace(tmp, path)


def bake_range(obj, scene, start, end, filepath):
    """Bake the exact pose of every frame in ``start..end`` to a PC2 file played by a *Mesh Cache*
    modifier (first in the stack, no interpolation: each frame shows its own float32 positions),
    then turn *Live* off: a farm renders the file without the add-on. Returns an info line.
    Raises :class:`DeformError` with nothing changed (no file, no modifier) when a frame fails."""
    import bpy

    st = obj.tq_deform
    if not st.bound:
        raise DeformError(f"Object '{obj.name}' is not bound")
    if obj.mode != 'OBJECT':
        raise DeformError("Bake in Object Mode")
    if end < start:
        raise DeformError(f"The frame range is empty ({start} to {end})")
    if not filepath:
        raise DeformError("Give a file path for the point cache (.pc2)")
    if filepath.startswith("//") and not bpy.data.filepath:
        raise DeformError(f"The path '{filepath}' is relative to the .blend file: save the file first, "
                          "or give an absolute path")
    path = bpy.path.abspath(filepath)
    folder = os.path.dirname(path) or "."
    if not os.path.isdir(folder):
        raise DeformError(f"The folder '{folder}' does not exist")
    if (m := posing_problem(obj)) is not None:
        raise DeformError(m)
    frame0, sub0 = scene.frame_current, scene.frame_subframe
    mesh = obj.data
    frames = np.empty((end - start + 1, len(mesh.vertices), 3), dtype=np.float32)
    try:
        for i, frame in enumerate(range(start, end + 1)):
            depsgraph = frame_eval.evaluate_frame(scene, frame)
            update(obj, depsgraph)  # solves unless the frame handler already did (also with Live off)
            if obj.tq_deform.status_is_error:
                raise DeformError(f"Frame {frame}: {obj.tq_deform.status}")
            frames[i] = mesh_io.read_positions(mesh).astype(np.float32)
    finally:
        scene.frame_set(frame0, subframe=sub0)
    try:
        write_pc2(path, frames, start)
    except OSError as ex:
        raise DeformError(f"Could not write the point cache '{path}': {ex}") from ex
    mod = obj.modifiers.get(CACHE_MODIFIER)
    if mod is None or mod.type != 'MESH_CACHE':
        mod = obj.modifiers.new(CACHE_MODIFIER, 'MESH_CACHE')
    mod.cache_format = 'PC2'
    mod.filepath = filepath
    mod.time_mode = 'FRAME'
    mod.play_mode = 'SCENE'
    mod.frame_start = float(start)
    mod.frame_scale = 1.0
    mod.interpolation = 'NONE'
    mod.deform_mode = 'OVERWRITE'
    mod.forward_axis, mod.up_axis = 'POS_Y', 'POS_Z'
    index = list(obj.modifiers).index(mod)
    if index != 0:
        obj.modifiers.move(index, 0)
    st.bake_path = filepath
    st.bake_start, st.bake_end = start, end
    st.live = False
    size = os.path.getsize(path)
    _set_status(obj, f"Baked frames {start}–{end} to '{filepath}' (Live off)")
    return (f"Baked frames {start}–{end} of '{obj.name}' to '{path}' ({size / 1e6:.1f} MB, PC2), played by the Mesh "
            f"Cache modifier '{mod.name}'; Live posing is off (turn it on and remove the modifier to pose again)")
