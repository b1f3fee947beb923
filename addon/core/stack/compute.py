# SPDX-License-Identifier: GPL-3.0-or-later
"""Computing the steps of one object for one state of the depsgraph (a viewport update, a frame of
the viewport or of a render). The data flows one way: Blender's evaluated input of a step
(``staging.py``) → arrays (``core/mesh_io.py``) → ``tqlbo`` (a kept ``Smoother``,
``core/cache.py``) → the step's helper, which its node modifier reads; then the next step.

Parameters are read from the *evaluated* object, where the depsgraph put this frame's keyframes
and drivers (the render depsgraph never writes them back to the original), before any stage is
evaluated. Results are kept by the digest of everything they depend on (``digests.py``), so a
frame seen before costs the stage evaluations, the reads, the topology comparison, the hash and
the helper write only, and a result is a pure function of its inputs (determinism).

Bad input under a step — no faces, no vertices, a NaN / infinite / huge coordinate in what the
modifiers above made — is an ERROR status naming the cause (the first bad vertex and how many);
the step and every step below it that reads it pass their input through, and nothing is written
to the user's data.
"""

import time

import bpy
import numpy as np

from .. import cache, checks, frame_eval, mesh_io, native, smoothing
from . import digests, inputs, nodes, pieces, prefetch, staging, state

LEGACY_NOTE = ("Converted from the shape-key TQ stack of an earlier version: the 'TQ Result' key was removed "
               "and the steps now sit at the top of the modifier stack (same result)")


class InputProblem(smoothing.SmoothError):
    """The step's input cannot be smoothed (bad input): an ERROR status."""


def reason(obj, position):
    """Why step ``position`` (in stack order) passed its input through, or ""."""
    return state.reasons.get((obj.session_uid, position), "")


def write_helper(helper, positions32):
    mesh = helper.data
    n = 0 if positions32 is None else len(positions32)
    if len(mesh.vertices) != n:
        mesh.clear_geometry()
        if n:
            mesh.vertices.add(n)
    if n:
        mesh_io.write_positions32(mesh, positions32)  # the attribute path: 4x faster than vertices "co"
    else:
        mesh.update()


def input_problem(mod, mesh, x32):
    """Why the input of step ``mod`` (the evaluated ``mesh``, its positions ``x32``) cannot be
    smoothed, naming the cause, or None."""
    where = f"The input of '{mod.name}'"
    problem = checks.mesh_problem(mesh)
    if problem is not None:
        return f"{where}: {problem}"
    problem = checks.coordinates_problem(mesh.name, x32)
    if problem is not None:
        bad = int((~(np.abs(x32) <= checks.MAX_COORDINATE).all(axis=1)).sum())
        return f"{where}: {problem} ({bad} of {len(x32)} vertices are bad)"
    return None


def _settings(emod):
    """The step's parameters and weight settings as this depsgraph evaluated them."""
    return (smoothing.params_of(emod), emod.vertex_group, bool(emod.invert_vertex_group),
            float(getattr(emod, "vertex_group_influence", 1.0)))


def _check_group(obj, vertex_group):
    if vertex_group and vertex_group not in obj.vertex_groups:
        raise smoothing.SmoothError(f"Vertex group '{vertex_group}' not found on object '{obj.name}'")


def _captured_weights(mesh, vertex_group):
    """The step's vertex group as the modifiers above interpolated it (Capture mode), or None."""
    if not vertex_group:
        return None
    attr = mesh.attributes.get(nodes.WEIGHT_ATTRIBUTE)
    if attr is None or attr.domain != 'POINT':
        raise smoothing.SmoothError("the step's input has no evaluated weights: press Update")
    w = np.empty(len(mesh.vertices), dtype=np.float32)
    attr.data.foreach_get("value", w)
    return w


def _weights(raw, invert, influence):
    if raw is None:
        return None
    w = raw.astype(np.float64)
    if invert:
        w = 1.0 - w
    return w if influence == 1.0 else (1.0 - influence) + influence * w


def result_on_mesh(obj, mod):
    """Step ``mod`` computed on ``obj``'s own mesh, its vertex group as the mesh holds it: what
    Blender's Apply of a modifier that is not first works on (it ignores the modifiers above).
    Raises InputProblem / SmoothError / tqlbo's errors and changes nothing when it cannot."""
    params, vertex_group, invert, influence = _settings(mod)
    mesh = obj.data
    x32 = mesh_io.read_positions32(mesh)
    problem = input_problem(mod, mesh, x32)
    if problem is not None:
        raise InputProblem(problem)
    _check_group(obj, vertex_group)
    raw = mesh_io.vertex_group_weights(obj, vertex_group) if vertex_group else None
    weights = _weights(raw, invert, influence)
    tqlbo = native.load()
    out = tqlbo.smooth(x32.astype(np.float64), mesh_io.read_corner_verts(mesh), mesh_io.read_face_offsets(mesh),
                       weights=weights, laplacian=params["laplacian"], **smoothing.solver_kwargs(params))
    return np.asarray(out, dtype=np.float32)


def _timed(name, t0):
    state.times[name] = state.times.get(name, 0.0) + time.perf_counter() - t0


def krylov_path(params, n, family):
    """Whether a step solves through its Smoother's kept Krylov basis (``tqlbo`` ``krylov=True``):
    one step of the normalized operator on an input of at least ``state.switches["krylov_min"]``
    vertices whose λ is not keyed (a keyed λ has the ladder family). Then a λ change on a big
    mesh costs one pass over the basis, not a CG solve. A function of the step's settings and
    input size only, so every evaluation of the same input (viewport, ahead, render) takes the
    same path and gives the same mesh."""
    return (not family and state.switches["krylov"] and params["iterations"] == 1 and params["use_normalized"]
            and n >= state.switches["krylov_min"])


class _Run:
    """One evaluation of one object's steps."""

    def __init__(self, obj, depsgraph, tqlbo, reuse):
        self.obj, self.depsgraph, self.tqlbo = obj, depsgraph, tqlbo
        self.uid = obj.session_uid
        # A render's depsgraph, or any during a render: no input kept or reused (inputs.py).
        self.render = depsgraph.mode == 'RENDER' or frame_eval.rendering()
        self.animated = prefetch.animated_paths(obj)
        self.computed = 0
        self.prefetch = None
        self.first_input = None  # (topology, x32) of the first computed step
        self.reuse = None if self.render or not state.switches["reuse_input"] else reuse  # see inputs.py
        self.fingerprints = {}
        self.wrote = False  # a helper was written in this evaluation

    def fingerprint_all(self, rows):
        """Every step's input fingerprint, taken before any stage switches a modifier."""
        if not self.render:
            mesh = inputs.mesh_fingerprint(self.obj)
            self.fingerprints = {k: inputs.fingerprint(self.obj, self.depsgraph, position, mesh)
                                 for k, (position, _i, _mod, _md) in enumerate(rows)}

    def _input(self, stages, k, position, mod, group):
        """The step's input: the kept capture when it stands for this evaluation's (inputs.py),
        Blender's stage evaluation otherwise."""
        key = None if self.render else (self.fingerprints.get(k), group)
        if (self.reuse and not self.wrote and key[0] is not None
                and (self.reuse != "frame" or inputs.frame_independent(self.obj, position))):
            kept = inputs.get(self.uid, k, key)
            if kept is not None:
                state.stats["reused"] += 1
                return kept.x32, kept.cv, kept.fo, kept.topo, kept.raw_weights, kept.head
        if self.reuse == "ahead":
            raise _Later()
        t0 = time.perf_counter()
        ev = stages.input_of(position, group)
        _timed("capture", t0)
        t0 = time.perf_counter()
        mesh = ev.data
        x32 = mesh_io.read_positions32(mesh)
        problem = input_problem(mod, mesh, x32)
        if problem is not None:
            state.inputs.pop((self.uid, k), None)
            raise InputProblem(problem)
        cv, fo = mesh_io.read_corner_verts(mesh), mesh_io.read_face_offsets(mesh)
        topo = digests.topology((self.uid, k), len(x32), cv, fo)
        raw = _captured_weights(mesh, group)
        _timed("read", t0)
        t0 = time.perf_counter()
        head = digests.input_digest(topo, x32)
        _timed("digest", t0)
        inputs.keep(self.uid, k, key, x32, cv, fo, topo, raw, head)
        return x32, cv, fo, topo, raw, head

    def step(self, stages, k, position, i, mod, settings):
        """Compute step ``k`` (at ``position`` in Blender's stack) and write its helper."""
        params, vertex_group, invert, influence = settings
        group = vertex_group if vertex_group in self.obj.vertex_groups else ""
        x32, cv, fo, topo, raw, head = self._input(stages, k, position, mod, group)
        _check_group(self.obj, vertex_group)
        t0 = time.perf_counter()
        weights = _weights(raw, invert, influence)
        family = (state.switches["family"] and params["iterations"] == 1
                  and f"tq_smooth_stack.modifiers[{i}].lambda_factor" in self.animated)
        krylov = krylov_path(params, len(x32), family)
        digest = digests.step_digest(topo, x32, weights, params, "family" if family else "krylov" if krylov else "",
                                     head)
        _timed("digest", t0)
        key = (self.uid, k)
        if k == 0:
            self.first_input = len(x32)
        memo = state.memo.get(key)
        helper = mod.helper
        if memo is not None and memo[0] == digest and len(helper.data.vertices) == len(memo[1]):
            return
        out32 = state.results.get((self.uid, k, digest), digest)
        if out32 is None:
            t0 = time.perf_counter()
            x = x32.astype(np.float64)
            smoother = cache.smoother_for(self.tqlbo, ("stack", self.uid, k, params["laplacian"]), topo, x, cv, fo,
                                          params["laplacian"])
            out = smoother.smooth(x, weights=weights, family=family, krylov=krylov, **smoothing.solver_kwargs(params))
            out32 = state.results.put((self.uid, k, digest), digest, np.asarray(out, dtype=np.float32), len(out))
            _timed("solve", t0)
            self.computed += 1
            if family and k == 0:
                self.prefetch = (i, smoother, topo, x32, weights, params)
        state.memo[key] = (digest, out32)
        self.write(stages, helper, out32)

    def write(self, stages, helper, out32):
        t0 = time.perf_counter()
        write_helper(helper, out32)
        self.wrote = True
        stages.touched = True  # the final evaluation shows it
        _timed("write", t0)


def evaluate(obj, depsgraph, write_status=True, reuse=None):
    """Compute every step of ``obj`` for the state of ``depsgraph`` (a frame of the viewport or
    of a render), top to bottom, and write the helpers that changed. Reads only this
    evaluation's data. ``reuse``: "update" (a depsgraph update that touched no ID but the object
    and its helpers) or "frame" (a frame change) lets a step use its kept input where
    ``inputs.py`` says it stands for a capture. Returns how many steps were solved (not found
    in the kept results)."""
    t0 = time.perf_counter()
    state.stats["evaluations"] += 1
    st = obj.tq_smooth_stack
    rows = pieces.steps(obj)
    uid = obj.session_uid
    reasons, notes, errors = {}, [], False
    tqlbo = None
    try:
        tqlbo = native.load()
    except native.NativeUnavailable as ex:
        notes.append(str(ex))
        errors = True
    ev = obj.evaluated_get(depsgraph)
    if not ev.is_evaluated:
        notes.append(f"'{obj.name}' is not in the view layer: nothing evaluates it")
    evst = ev.tq_smooth_stack
    # The evaluated copy is synced from the original only at the next evaluation: right after a
    # step was removed (an Apply inside an operator) its entries are the old ones. The original's
    # values are then this frame's too (the viewport writes animated values back to it).
    same = [m.name for m in evst.modifiers] == [m.name for m in st.modifiers]
    settings = [_settings(evst.modifiers[i] if same else mod) for _, i, mod, _ in rows]
    errs = (smoothing.SmoothError, *native.errors(tqlbo)) if tqlbo is not None else (smoothing.SmoothError,)
    prefetch.drain()
    run = _Run(obj, depsgraph, tqlbo, reuse)
    run.fingerprint_all(rows)
    stages = staging.Stages(obj, depsgraph)
    busy, state.busy[0] = state.busy[0], True  # the stages' updates call the handlers: no re-entry
    try:
        stages.sync()
        for k, (position, i, mod, md) in enumerate(rows):
            key = (uid, k)
            if not stages.enabled(md):
                continue  # hidden by the user: Blender skips it
            if mod.helper is None:
                reasons[key] = "The helper mesh was deleted: press Update to recreate it (passed through)"
            elif notes:
                reasons[key] = notes[0]
            else:
                try:
                    run.step(stages, k, position, i, mod, settings[k])
                except InputProblem as ex:
                    reasons[key] = f"{ex} (passed through)"
                    errors = True
                except errs as ex:
                    reasons[key] = f"{ex} (passed through)"
            if key in reasons:
                state.memo.pop(key, None)
                if mod.helper is not None and len(mod.helper.data.vertices):
                    run.write(stages, mod.helper, None)
    finally:
        t_final = time.perf_counter()
        stages.restore()
        _timed("final", t_final)
        state.busy[0] = busy
    for k in range(len(rows)):
        if (uid, k) in reasons:
            state.reasons[(uid, k)] = reasons[(uid, k)]
        else:
            state.reasons.pop((uid, k), None)
    state.stats["computed"] += run.computed
    state.stats["last_seconds"] = time.perf_counter() - t0
    if (run.prefetch is not None and state.switches["prefetch"] and not run.render
            and not frame_eval.rendering()):
        i, smoother, topo, x32, weights, params = run.prefetch
        prefetch.start(obj, i, depsgraph, smoother, topo, x32, weights, params)
    if write_status and not frame_eval.rendering():
        _write_status(obj, st, rows, reasons, notes, errors, run.first_input)
    return run.computed


def _write_status(obj, st, rows, reasons, notes, errors, n):
    busy, state.busy[0] = state.busy[0], True
    try:
        uid = obj.session_uid
        for k, (_, _i, mod, _) in enumerate(rows):
            _set(mod, "error", reasons.get((uid, k), ""))
        head = f"{len(rows)} step{'s' if len(rows) != 1 else ''}"
        if n is not None:
            head += f" on {n} vertices"
        if reasons:
            head += f"; {len(reasons)} passed through"
        if notes:
            head += "; " + notes[0]
        elif errors:
            head += "; " + next(r for r in reasons.values())
        if st.status.startswith(LEGACY_NOTE):
            head = LEGACY_NOTE + ". " + head
        _set(st, "status", head)
        _set(st, "status_level", 'ERROR' if errors or notes else ('WARNING' if reasons else 'INFO'))
    finally:
        state.busy[0] = busy


def _set(owner, name, value):
    """Assign only when different (every RNA assignment tags the data as changed)."""
    if getattr(owner, name) != value:
        setattr(owner, name, value)


def evaluate_now(obj):
    """Compute ``obj``'s steps now (operators, Update, headless parameter edits). Outside frame
    changes and renders only."""
    if not pieces.has_stack(obj) or frame_eval.rendering():
        return 0
    from . import migration

    migration.upgrade(obj)
    pieces.own_pieces(obj)
    pieces.sort_steps(obj)
    state.busy[0] = True
    try:
        depsgraph = bpy.context.evaluated_depsgraph_get()
        return evaluate(obj, depsgraph)
    finally:
        state.busy[0] = False


def request_update(obj):
    """A parameter changed: Blender tags the object after this callback and the depsgraph update
    (``handlers.on_update``) evaluates the stack with the new value, read from the evaluated
    object — as for Blender's own modifiers, headless scripts see it at the next
    ``evaluated_depsgraph_get()`` or ``frame_set``. (Evaluating inside the property callback would
    read the evaluated copy before Blender has synced the new value to it.) In an interactive
    session the steps whose kept input stands are computed ahead (:func:`compute_ahead`)."""
    if obj is not None and obj.type == 'MESH' and not state.busy[0]:
        obj.update_tag()
        ahead = state.switches["ahead"]
        if ahead or (ahead is None and frame_eval.interactive()):
            try:
                compute_ahead(obj)
            except Exception:  # a property callback never raises: the update's evaluation reports it
                import traceback

                traceback.print_exc()


class _Later(Exception):
    """compute_ahead: this step needs its input captured; the update's evaluation does it."""


def compute_ahead(obj):
    """Compute, inside the parameter's callback and before Blender re-evaluates the object, the
    steps (top to bottom) whose kept input stands for a capture (``inputs.py``; the depsgraph
    test is made afterwards), with the parameters just set, and write their helpers. Blender's
    own re-evaluation, which the change causes anyway, then shows the result: a λ change costs
    the solve and that one evaluation, not a second one after the helper is written. The
    update's evaluation (``handlers.on_update``) checks everything as usual — the evaluated
    parameters, the updated IDs, the fingerprints — and finds the result already in the helper
    (same digest), or computes the step again when anything else changed. Never during renders
    (the render thread owns the data). Returns how many steps were solved."""
    if (not pieces.has_stack(obj) or frame_eval.rendering() or obj.mode == 'EDIT' or obj.library is not None
            or pieces.is_legacy(obj) or bpy.context.view_layer is None):
        return 0
    try:
        tqlbo = native.load()
    except native.NativeUnavailable:
        return 0
    depsgraph = bpy.context.view_layer.depsgraph  # not evaluated here: Blender does it after the callback
    rows = pieces.steps(obj)
    settings = [_settings(mod) for _, _, mod, _ in rows]  # the original holds the value just set
    errs = (smoothing.SmoothError, _Later, *native.errors(tqlbo))
    run = _Run(obj, depsgraph, tqlbo, "ahead")
    run.fingerprint_all(rows)
    stages = staging.Stages(obj, depsgraph)  # never evaluated: a step that needs a capture stops here
    busy, state.busy[0] = state.busy[0], True
    try:
        for k, (position, i, mod, md) in enumerate(rows):
            if not stages.enabled(md):
                continue
            if mod.helper is None or (obj.session_uid, k) in state.reasons:
                break
            try:
                run.step(stages, k, position, i, mod, settings[k])
            except errs:
                break
    finally:
        state.busy[0] = busy
    state.stats["computed"] += run.computed
    return run.computed
