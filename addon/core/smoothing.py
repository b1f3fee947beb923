# SPDX-License-Identifier: GPL-3.0-or-later
"""Laplacian Smooth / Enhance on Blender objects: gather the inputs, run ``tqlbo``, write back.

No UI and no registration: the operators (``operators/smooth.py``, ``operators/family.py``)
and the modifier stack (``core/stack/``) call this module.

Where the coordinates come from and go to (:class:`Target`)
    * Object Mode, no shape keys: the mesh's positions.
    * Object Mode with shape keys: the *active* shape key's coordinates — the ones Edit Mode
      would edit. When that key is the reference key (the Basis), the mesh positions are
      written too, and the change is added to every key relative to the Basis, as Blender
      does when the Basis is edited in Edit Mode (so "Smile" stays a smile on the smoother
      face). The stack's own result key is refused: it is recomputed on every change.
    * Edit Mode: the edit-mesh, synced with ``update_from_editmode`` for reading. Only the
      selected vertices that are not hidden move (the others get weight 0, which pins them
      bit-exactly). Writing
      to ``Mesh`` data in Edit Mode would be overwritten when the user leaves it, so the moved
      vertices are written into the edit-mesh with ``bmesh`` (``update_edit_mesh``): the
      selection, the undo step and the rest of the edit session stay as they were.

Long runs are split into steps (:class:`SmoothTask`: one iteration per step, each solved by
one kept :class:`tqlbo.Smoother` (``core/cache.py``), the volume reference of the first step
passed to the next so the result equals one multi-iteration call; :class:`FamilyTask`: one
family member per step).
Nothing is written before the last step has succeeded (``finish``), so a cancelled or failed
run leaves the mesh exactly as it was. A modal operator calls ``step`` from a timer; ``execute``
and headless scripts call ``run``.

Errors meant for the report area are :class:`SmoothError`; those ``tqlbo`` raises are listed
by ``core/native.py``'s :func:`errors`.
"""

import time
from dataclasses import dataclass

import numpy as np

from . import cache, mesh_io
from .schema import PARAMETERS, SOLVER_PARAMETERS
from .task import InputError, Task


class SmoothError(InputError):
    """A problem with the input, worded for the report area."""


def params_of(owner, **overrides):
    """``{name: value}`` of the smoothing parameters an operator or a stack modifier has,
    updated with ``overrides``."""
    params = {name: getattr(owner, name) for name in PARAMETERS if hasattr(owner, name)}
    params.update(overrides)
    return params


def solver_kwargs(params):
    """The keyword arguments of ``tqlbo.Smoother.smooth`` for ``params``."""
    kw = {name: params[name] for name in SOLVER_PARAMETERS}
    kw["lambda_factor"] = float(kw["lambda_factor"])
    kw["lambda_border"] = float(kw["lambda_border"])
    kw["iterations"] = int(kw["iterations"])
    return kw


# --- shape keys -------------------------------------------------------------------------------


def key_points(key_block):
    """The coordinates of a shape key as a collection for ``foreach_get/set``. ``points``
    (Blender 4.1+) is a plain copy: 1.5 ms per million vertices here, ``data`` 90 ms."""
    points = getattr(key_block, "points", None)
    return points if points is not None else key_block.data


def read_key(key_block):
    """(N, 3) float64 coordinates of a shape key."""
    return read_key_f32(key_block).astype(np.float64)


def read_key_f32(key_block):
    """(N, 3) float32 coordinates of a shape key, as Blender stores them."""
    n = len(key_block.data)
    buf = np.empty(n * 3, dtype=np.float32)
    key_points(key_block).foreach_get("co", buf)
    return buf.reshape(n, 3)


def write_key(key_block, positions):
    """Set a shape key's coordinates from (N, 3); refuses non-finite values before writing."""
    flat = mesh_io.checked_float32(positions, len(key_block.data), f"shape key '{key_block.name}'")
    key_points(key_block).foreach_set("co", flat)


def stack_result_key_name(obj):
    """Name of the key holding this object's modifier-stack result, or None (no stack)."""
    stack = getattr(obj, "tq_smooth_stack", None)
    if stack is None or not stack.result_key:
        return None
    return stack.result_key


def write_base(obj, positions, exclude=()):
    """Write new *base* coordinates: the mesh positions and, with shape keys, the reference
    key — adding the change to every other key relative to it (except those named in
    ``exclude``), as Blender does when the Basis is edited in Edit Mode."""
    mesh = obj.data
    key = mesh.shape_keys
    if key is None:
        mesh_io.write_positions(mesh, positions)
        return
    ref = key.reference_key
    old = read_key_f32(ref)
    new = np.ascontiguousarray(positions, dtype=np.float32)
    write_key(ref, new)  # checks shape and finiteness before anything is written
    delta = new - old
    if key.use_relative:
        for kb in key.key_blocks:
            if kb == ref or kb.name in exclude or kb.relative_key != ref:
                continue
            write_key(kb, read_key_f32(kb) + delta)
    mesh_io.write_positions(mesh, new)


# --- what is smoothed -------------------------------------------------------------------------


@dataclass
class Target:
    """The coordinates one run works on, with the topology and per-vertex weights."""

    obj: object
    mode: str  # 'OBJECT' or 'EDIT'
    key_block: object  # the active shape key, or None (mesh positions)
    positions: np.ndarray  # (N, 3) float64, as read
    corner_verts: np.ndarray
    face_offsets: np.ndarray
    weights: np.ndarray = None  # (N,) in [0, 1], or None (all 1)
    selection: np.ndarray = None  # Edit Mode: (N,) bool of the selected vertices
    vertex_group: str = ""

    @property
    def n(self):
        return len(self.positions)

    @property
    def where(self):
        """Words for the report: what was smoothed."""
        if self.key_block is not None:
            return f"'{self.obj.name}' (shape key '{self.key_block.name}')"
        return f"'{self.obj.name}'"


def group_weights(obj, name, invert):
    """(N,) weights of vertex group ``name`` (inverted: 1 − w), or raise :class:`SmoothError`."""
    if name not in obj.vertex_groups:
        raise SmoothError(f"Vertex group '{name}' not found on object '{obj.name}'")
    w = mesh_io.vertex_group_weights(obj, name)
    return 1.0 - w if invert else w


def read_target(obj, vertex_group="", invert_vertex_group=False, mode=None, base=False):
    """Read what a run on ``obj`` works on. ``mode`` defaults to the object's mode
    ('EDIT': selected vertices only). ``base=True`` reads the base shape (the reference key)
    instead of the active key. Raises :class:`SmoothError` for unusable input."""
    from . import checks

    mode = mode or ('EDIT' if obj.mode == 'EDIT' else 'OBJECT')
    mesh = mesh_io.mesh_for_reading(obj)
    if (message := checks.mesh_problem(mesh)) is not None:
        raise SmoothError(message)
    key_block = None
    if mesh.shape_keys is not None:
        key_block = mesh.shape_keys.reference_key if base else obj.active_shape_key
        result = stack_result_key_name(obj)
        if not base and key_block is not None and key_block.name == result and obj.tq_smooth_stack.modifiers:
            raise SmoothError(
                f"The active shape key '{key_block.name}' holds the TQ modifier stack's result, which is "
                "recomputed on every change: select the Basis (or another key) to smooth it"
            )
    positions = read_key(key_block) if key_block is not None else mesh_io.read_positions(mesh)
    corner_verts, face_offsets = mesh_io.read_corner_verts(mesh), mesh_io.read_face_offsets(mesh)
    weights = group_weights(obj, vertex_group, invert_vertex_group) if vertex_group else None
    selection = None
    if mode == 'EDIT':
        # Hidden means untouched, whatever its selection flag says (Blender's own tools skip
        # hidden elements; a script may hide vertices without deselecting them).
        selection = mesh_io.selected_vertices(mesh) & ~mesh_io.hidden_vertices(mesh)
        if not selection.any():
            raise SmoothError(f"No vertices selected on '{obj.name}' (hidden ones do not count): in Edit Mode "
                              "only the visible selection is smoothed")
        weights = selection.astype(np.float64) if weights is None else weights * selection
    return Target(obj, mode, key_block, positions, corner_verts, face_offsets, weights, selection, vertex_group)


def write_target(target, positions):
    """Write the result of a run back where it was read from (see the module docs)."""
    obj = target.obj
    if target.mode == 'EDIT':
        import bmesh

        moved = np.nonzero(np.any(positions != target.positions, axis=1))[0]
        if not np.isfinite(positions[moved]).all():
            raise ValueError(f"refusing to write non-finite coordinates to '{obj.name}'")
        bm = bmesh.from_edit_mesh(obj.data)
        if len(bm.verts) != target.n:
            raise SmoothError(f"'{obj.name}' changed while it was being smoothed ({target.n} → {len(bm.verts)} vertices)")
        bm.verts.ensure_lookup_table()
        verts = bm.verts
        for i, co in zip(moved.tolist(), positions[moved].tolist()):
            verts[i].co = co
        bmesh.update_edit_mesh(obj.data, loop_triangles=True, destructive=False)
        return
    kb = target.key_block
    key = obj.data.shape_keys
    if kb is None:
        mesh_io.write_positions(obj.data, positions)
    elif key is not None and kb == key.reference_key:
        result = stack_result_key_name(obj)
        write_base(obj, positions, exclude=(result,) if result else ())
    else:
        write_key(kb, positions)
        obj.data.update()


# --- diagnosis --------------------------------------------------------------------------------


def face_areas(positions, corner_verts, face_offsets):
    """(F,) area of the fan triangulation of every face."""
    sizes = np.diff(face_offsets)
    first = positions[corner_verts[face_offsets[:-1]]]
    area = np.zeros(len(sizes))
    for k in range(1, int(sizes.max(initial=2)) - 1):
        has = sizes > k + 1
        idx = face_offsets[:-1][has]
        a = positions[corner_verts[idx + k]] - first[has]
        b = positions[corner_verts[idx + k + 1]] - first[has]
        area[has] += 0.5 * np.linalg.norm(np.cross(a, b), axis=1)
    return area


@dataclass
class MeshFacts:
    """Counts worth reporting: non-manifold edges, loose vertices, zero-area faces."""

    non_manifold_edges: int = 0
    boundary_vertices: np.ndarray = None  # (N,) bool: on an edge not used by exactly two faces
    loose_vertices: int = 0
    has_face: np.ndarray = None
    zero_area_faces: int = None  # computed on demand (costs a pass over the faces)


def mesh_facts(target, with_areas=False, with_boundary=False):
    mesh = target.obj.data
    counts = mesh_io.edge_face_counts(mesh)
    has_face = np.bincount(target.corner_verts, minlength=target.n) > 0
    facts = MeshFacts(int(np.count_nonzero(counts > 2)), None, int(np.count_nonzero(~has_face)), has_face)
    if with_boundary:
        boundary = np.zeros(target.n, dtype=bool)
        boundary[mesh_io.edge_vertices(mesh)[counts != 2].reshape(-1)] = True
        facts.boundary_vertices = boundary & has_face
    if with_areas:
        facts.zero_area_faces = int(np.count_nonzero(face_areas(target.positions, target.corner_verts,
                                                                 target.face_offsets) == 0.0))
    return facts


def nothing_to_smooth(target, params):
    """Why a run moved no vertex: a message for the report area."""
    lam, lam_b = float(params["lambda_factor"]), float(params["lambda_border"])
    head = f"Nothing to smooth on {target.where}: "
    if lam == 0.0 and lam_b == 0.0:
        return head + "Lambda and Border are both 0"
    if not (params["use_x"] or params["use_y"] or params["use_z"]):
        return head + "X, Y and Z are all disabled"
    facts = mesh_facts(target, with_areas=True, with_boundary=True)
    w = np.ones(target.n) if target.weights is None else target.weights
    candidates = (w > 0) & facts.has_face
    if not candidates.any():
        if target.vertex_group:
            return head + f"every vertex has weight 0 in vertex group '{target.vertex_group}'" + (
                " (inverted)" if params["invert_vertex_group"] else "") + (
                " among the selected ones" if target.selection is not None else "")
        return head + "no vertex can move"
    interior = candidates & ~facts.boundary_vertices
    if not interior.any() and lam_b == 0.0:
        what = f"{facts.non_manifold_edges} non-manifold edges" if facts.non_manifold_edges else "open edges"
        return head + (f"all {int(candidates.sum())} vertices that could move are on boundary or non-manifold "
                       f"edges (this mesh has {what}) and Border is 0; raise Border to smooth them as curves")
    if lam == 0.0 and not (candidates & facts.boundary_vertices).any():
        return head + "Lambda is 0 and no vertex that could move is on a boundary"
    n_faces = len(target.face_offsets) - 1
    if facts.zero_area_faces:
        return head + (f"{facts.zero_area_faces} of {n_faces} faces have zero area, and the vertices that could "
                       "move only touch those")
    return head + "the vertices that could move have no usable neighbours"


def warnings_for(target, report):
    """Short notes for a successful run: non-manifold edges, loose vertices left in place. The
    counts come from ``report`` (``tqlbo`` counts them once per topology) when it has them, else
    from Blender's edges (3 ms at 90k vertices, 60 ms at 1.4M: issue 23)."""
    if report is not None and "non_manifold_edges" in report and "loose_vertices" in report:
        non_manifold, loose = int(report["non_manifold_edges"]), int(report["loose_vertices"])
    else:
        facts = mesh_facts(target)
        non_manifold, loose = facts.non_manifold_edges, facts.loose_vertices
    notes = []
    if non_manifold:
        notes.append(f"{non_manifold} non-manifold edges treated as boundary")
    if loose:
        notes.append(f"{loose} loose vertices left in place")
    return notes


# --- kept topology ---------------------------------------------------------------------------


def kept_smoother(tqlbo, target, laplacian):
    """A Smoother for ``target``'s topology: the kept one (``core/cache.py``) when the topology
    is unchanged, so a redo-panel tweak or a second run skips the topology setup."""
    return cache.smoother(tqlbo, target.obj.data, target.positions, target.corner_verts, target.face_offsets,
                          laplacian)


def forget_kept():
    """Drop every kept Smoother (benchmarks time first runs with it)."""
    cache.smoothers.clear()


# --- one smoothing run, step by step ----------------------------------------------------------


class SmoothTask(Task):
    """Smooth (or enhance) one :class:`Target`: ``total`` steps of one iteration each (or one
    step doing them all when the operator is not updated between iterations), then ``finish``
    writes the result. ``positions`` always holds the float64 result so far (``core/task.py``
    has the contract)."""

    def __init__(self, tqlbo, target, params, verb="Smoothed"):
        self.tqlbo = tqlbo
        self.target = target
        self.params = dict(params)
        self.verb = verb
        self.kw = solver_kwargs(self.params)
        iterations = self.kw["iterations"]
        self.stepwise = bool(self.kw["update_curvature"]) and iterations > 1
        self.total = iterations if self.stepwise else 1
        if self.stepwise:
            self.kw["iterations"] = 1
        self.done = 0
        self.positions = target.positions
        self.report = None
        self.seconds = 0.0
        self._ref = None
        t0 = time.perf_counter()
        self.smoother = kept_smoother(tqlbo, target, self.params["laplacian"])
        self.seconds += time.perf_counter() - t0

    @property
    def status(self):
        unit = "iteration" if self.stepwise else "step"
        return f"{self.verb[:-2]}ing '{self.target.obj.name}': {unit} {min(self.done + 1, self.total)} of {self.total}"

    def step(self):
        """One iteration (raises tqlbo's errors). Returns True when all are done."""
        t0 = time.perf_counter()
        x, rep = self.smoother.smooth(self.positions, weights=self.target.weights, volume_reference=self._ref,
                                      return_report=True, **self.kw)
        self.seconds += time.perf_counter() - t0
        if self._ref is None:
            self._ref = (rep["centroid"], rep["volume_before"])
            self.report = dict(rep)
        else:
            self.report["iterations"] += rep["iterations"]
            self.report["cg_iterations"] += rep["cg_iterations"]
            self.report["volume_after"] = rep["volume_after"]
            self.report["free_vertices"] = max(self.report["free_vertices"], rep["free_vertices"])
            if rep["solver"] != "none":
                self.report["solver"] = rep["solver"]
        self.positions = x
        self.done += 1
        return self.finished

    def run(self):
        super().run()
        return self.positions

    def finish(self, context=None):
        """Write the result (all steps must be done). Returns ``(level, message)`` for the
        report area; raises :class:`SmoothError` when nothing could move (mesh untouched)."""
        assert self.finished
        if not self.report or self.report["free_vertices"] == 0:
            raise SmoothError(nothing_to_smooth(self.target, self.params))
        t0 = time.perf_counter()
        write_target(self.target, self.positions)
        self.seconds += time.perf_counter() - t0
        rep = self.report
        lam = self.kw["lambda_factor"]
        its = self.total if self.stepwise else self.kw["iterations"]
        message = (f"{self.verb} {self.target.where}: {rep['free_vertices']} of {self.target.n} vertices free, "
                   f"λ = {lam:g}, {its} iteration{'s' if its != 1 else ''}, {rep['solver']}, "
                   f"{self.seconds:.2f} s")
        notes = warnings_for(self.target, rep)
        if notes:
            return {'WARNING'}, message + " (" + "; ".join(notes) + ")"
        return {'INFO'}, message

    def cancel(self):
        self.smoother = None


# --- families of shapes -----------------------------------------------------------------------


def family_lambdas(start, end, steps):
    """``steps + 1`` values from ``start`` to ``end`` (both included)."""
    return [float(x) for x in np.linspace(float(start), float(end), int(steps) + 1)]


def family_key_names(lambdas, prefix="TQ λ="):
    """``"TQ λ=-5.0"`` … with the fewest decimals (at least one) that keep the names distinct: the
    batch's own naming of a family's members (``tqlbo.batch.tools.family_member_names``), so a
    shape key and a batch output of the same λ have the same name. Needs the native library,
    as computing a family does."""
    from .native import load

    load()  # puts the installed tqlbo on the path, or raises NativeUnavailable
    from tqlbo.batch.tools import family_member_names

    return family_member_names(lambdas, None, prefix)


def subdivided_copy(context, obj, levels):
    """A temporary object holding ``obj``'s mesh after Blender's own Catmull-Clark subdivision
    (a SUBSURF modifier applied with ``levels``), vertex groups interpolated by Blender. The
    original object is not touched. Remove the result with :func:`remove_temporary`."""
    import bpy

    mesh = obj.data.copy()
    tmp = bpy.data.objects.new(f".tq_subdivide_{obj.name}", mesh)
    context.scene.collection.objects.link(tmp)
    try:
        mod = tmp.modifiers.new("TQ Subdivision", 'SUBSURF')
        mod.subdivision_type = 'CATMULL_CLARK'
        mod.levels = levels
        mod.render_levels = levels
        with context.temp_override(object=tmp, active_object=tmp, selected_objects=[tmp],
                                   selected_editable_objects=[tmp]):
            result = bpy.ops.object.modifier_apply(modifier=mod.name)
        if result != {'FINISHED'}:
            raise SmoothError(f"Blender's subdivision of '{obj.name}' failed ({result})")
    except BaseException:
        remove_temporary(tmp)
        raise
    return tmp


def remove_temporary(tmp, keep_mesh=False):
    import bpy

    if tmp is None:
        return
    mesh = tmp.data
    bpy.data.objects.remove(tmp)
    if not keep_mesh and mesh is not None and mesh.users == 0:
        bpy.data.meshes.remove(mesh)


class FamilyTask(Task):
    """A family of shapes (thesis §3.6): optionally subdivide (Blender's Catmull-Clark), then
    one shape key per λ, each computed from the base shape with one shared
    :class:`tqlbo.Smoother`. One member per step; ``finish`` replaces the mesh by its
    subdivided copy (when subdividing) and writes the keys."""

    def __init__(self, tqlbo, context, obj, params, lambdas, levels=0):
        self.tqlbo = tqlbo
        self.obj = obj
        self.params = dict(params)
        self.lambdas = list(lambdas)
        self.names = family_key_names(self.lambdas)
        self.levels = int(levels)
        self.total = len(self.lambdas)
        self.done = 0
        self.members = []
        self.seconds = 0.0
        self.tmp = None
        t0 = time.perf_counter()
        if self.levels > 0 and obj.data.shape_keys is not None:
            raise SmoothError(f"Cannot subdivide '{obj.name}': it has shape keys, and Blender cannot apply a "
                              "modifier to a mesh with shape keys (turn Subdivide off, or remove the keys)")
        self.n_before = len(obj.data.vertices)
        source = obj
        if self.levels > 0:
            from . import checks

            if (message := checks.mesh_problem(obj.data)) is not None:
                raise SmoothError(message)
            self.tmp = subdivided_copy(context, obj, self.levels)
            source = self.tmp
        try:
            target = read_target(source, params["vertex_group"], params["invert_vertex_group"], mode='OBJECT',
                                 base=True)
            target.obj = source
            self.target = target
            self.kw = solver_kwargs(self.params)
            self.smoother = kept_smoother(tqlbo, target, self.params["laplacian"])
        except BaseException:
            self.cancel()
            raise
        self.seconds += time.perf_counter() - t0

    @property
    def status(self):
        k = min(self.done, self.total - 1)
        return f"Family of '{self.obj.name}': {self.names[k]} ({self.done + 1} of {self.total})"

    def step(self):
        t0 = time.perf_counter()
        kw = dict(self.kw, lambda_factor=self.lambdas[self.done])
        x = self.smoother.smooth(self.target.positions, weights=self.target.weights, **kw)
        self.members.append(x.astype(np.float32))
        self.seconds += time.perf_counter() - t0
        self.done += 1
        return self.finished

    def finish(self, context=None):
        assert self.finished
        obj = self.obj
        t0 = time.perf_counter()
        for name, x in zip(self.names, self.members):
            if not np.isfinite(x).all():
                raise SmoothError(f"The family member {name} has non-finite coordinates; nothing was changed")
        if self.tmp is not None:
            old = obj.data
            new = self.tmp.data
            remove_temporary(self.tmp, keep_mesh=True)
            self.tmp = None
            old_name = old.name
            old.name = old_name + ".tq_before_subdivision"
            new.name = old_name
            obj.data = new
            if old.users == 0:
                import bpy

                bpy.data.meshes.remove(old)
        mesh = obj.data
        if mesh.shape_keys is None:
            obj.shape_key_add(name="Basis", from_mix=False)
        key = mesh.shape_keys
        for name, x in zip(self.names, self.members):
            kb = key.key_blocks.get(name)
            if kb is None:
                kb = obj.shape_key_add(name=name, from_mix=False)
            kb.relative_key = key.reference_key
            kb.value = 0.0
            write_key(kb, x)
        mesh.update()
        self.seconds += time.perf_counter() - t0
        sub = (f", subdivided ×{self.levels}: {self.n_before} → {len(mesh.vertices)} vertices"
               if self.levels else "")
        message = (f"Created {self.total} shape keys '{self.names[0]}' … '{self.names[-1]}' on '{obj.name}'"
                   f"{sub}, in {self.seconds:.2f} s")
        return {'INFO'}, message

    def cancel(self):
        self.smoother = None
        self.members = []
        if self.tmp is not None:
            cache.drop_mesh(self.tmp.data)  # the subdivided copy is thrown away
            remove_temporary(self.tmp)
            self.tmp = None
