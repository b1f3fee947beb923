# SPDX-License-Identifier: GPL-3.0-or-later
"""The TQ modifier stack: non-destructive Smooth / Enhance, carried by a shape key.

Python cannot add a modifier type, so the stack is built from what Blender already saves and
evaluates:

* **Parameters** live on the object (``Object.tq_smooth_stack``, a PropertyGroup registered by
  ``properties.py``): an ordered list of Smooth / Enhance modifiers, each with the parameters of
  the operators, a viewport toggle and its last error.
* **The base shape** is the mesh's reference shape key (the *Basis*; created from the mesh when
  the first modifier is added). The stack never writes it: the original shape is never lost.
* **The result** is a shape key ``TQ Result`` relative to the Basis holding the stack's
  output, value 1. Its slider blends (0 … 1) and extrapolates (slider range −1 … 2 by default;
  widen it in the shape key's Range Min/Max). Blender saves it, draws it in the viewport and
  renders it like any shape key, and it survives the add-on being disabled (as a plain key).
* **Evaluation** (:func:`evaluate`) reads the Basis, runs the enabled modifiers in order (each
  takes the previous one's output; a modifier that fails passes its input through and shows
  its error, like Blender's modifiers), writes ``TQ Result`` and records a *signature*: a hash
  of the base coordinates, the topology (counts + a hash of the corner and face arrays) and
  every modifier's parameters.
* **Live updates**: parameter changes call :func:`request_update`, which debounces through
  ``bpy.app.timers`` (:data:`DEBOUNCE`) so dragging a slider evaluates once the value rests.
  Without a UI (``bpy.app.background``) there is no timer loop, so the evaluation is done at
  once (:data:`SYNC_IN_BACKGROUND`).
* **Re-evaluation**: a ``depsgraph_update_post`` handler compares, for every object with a
  stack whose geometry was updated while in Object Mode, the current signature with the stored
  one — after Edit Mode edits of the base (on leaving Edit Mode), after undo/redo, or after a
  script changed the Basis — and requests an update when it differs. ``load_post`` does the
  same for every object of a loaded file. All handlers are ``@persistent``.
* **Topology changes** (Edit Mode: extrude, delete, dissolve…): Blender carries both keys over
  to the new topology; the signature differs, the kept ``tqlbo.Smoother`` for the old topology
  is dropped (``core/cache.py``), the stack is re-evaluated on the new mesh and the status line says so.

Limits (by design of a shape-key carrier):

* The result is computed **before Blender's own modifiers** (shape keys are evaluated first):
  a Subdivision Surface or Armature modifier works on the smoothed shape.
* Only the Basis is smoothed. Other shape keys relative to the Basis add their offsets on top
  of the smoothed shape, unsmoothed.
* Vertex-group edits are picked up when leaving Weight Paint / Edit Mode (and by *Update*),
  not while painting (reading every weight costs ~0.7 s per million vertices).
* A mesh used by several objects cannot carry a stack (one result key per mesh): make it single
  user. Absolute (non-relative) shape keys are refused.
* Edit Mode shows the base shape (the stack is not evaluated while editing); turn on the shape
  key's *Edit Mode* display to see the (last) result on the cage.
"""

import hashlib
import time

import bpy
import numpy as np
from bpy.app.handlers import persistent

from . import cache, checks, mesh_io, native, smoothing

RESULT_KEY = "TQ Result"
RESULT_SLIDER = (-1.0, 2.0)
DEBOUNCE = 0.15  # seconds a parameter must rest before the stack is evaluated
SYNC_IN_BACKGROUND = True  # evaluate at once when there is no UI (no timers run headless)

_dirty = set()  # names of objects waiting for the timer
_last_request = [0.0]
_modes = {}  # session_uid -> mode seen at the last depsgraph update
_busy = [False]  # inside evaluate(): handlers ignore the updates it causes


def stack_of(obj):
    return obj.tq_smooth_stack


def has_stack(obj):
    return obj is not None and obj.type == 'MESH' and len(obj.tq_smooth_stack.modifiers) > 0


def carrier_problem(obj):
    """Why ``obj`` cannot carry a stack, or None."""
    mesh = obj.data
    if mesh.users > 1:
        return (f"Mesh '{mesh.name}' is used by {mesh.users} objects; the TQ stack stores its result in the "
                "mesh's shape keys, so make it single user first (Object > Relations > Make Single User)")
    key = mesh.shape_keys
    if key is not None and not key.use_relative:
        return f"Mesh '{mesh.name}' has absolute shape keys; the TQ stack needs relative ones"
    if mesh.library is not None or obj.library is not None:
        return f"'{obj.name}' is linked from a library and cannot be edited"
    return None


def base_problem(obj):
    """The base shape has a NaN, infinite or out-of-range coordinate (named), or None. Checked
    before anything is created or written: such a base cannot be smoothed nor stored in a key."""
    mesh = obj.data
    key = mesh.shape_keys
    base = smoothing.read_key_f32(key.reference_key) if key is not None else mesh_io.read_positions32(mesh)
    return checks.coordinates_problem(mesh.name, base)


def result_key(obj):
    key = obj.data.shape_keys
    stack = obj.tq_smooth_stack
    if key is None or not stack.result_key:
        return None
    return key.key_blocks.get(stack.result_key)


def ensure_carrier(obj):
    """The result key (created, with a Basis from the mesh if there were no keys)."""
    stack = obj.tq_smooth_stack
    if obj.data.shape_keys is None:
        obj.shape_key_add(name="Basis", from_mix=False)
        stack.created_basis = True
    key = obj.data.shape_keys
    kb = result_key(obj)
    if kb is None:
        kb = obj.shape_key_add(name=RESULT_KEY, from_mix=False)
        kb.slider_min, kb.slider_max = RESULT_SLIDER
        kb.value = 1.0
        stack.result_key = kb.name
    if kb.relative_key != key.reference_key:
        kb.relative_key = key.reference_key
    if hasattr(kb, "lock_shape"):  # Blender 4.1+: protects the key from being edited by hand
        kb.lock_shape = True
    return kb


def remove_carrier(obj):
    """Remove the result key, and the Basis too when the stack created it and it is alone."""
    stack = obj.tq_smooth_stack
    kb = result_key(obj)
    if kb is not None:
        obj.shape_key_remove(kb)
    key = obj.data.shape_keys
    if stack.created_basis and key is not None and len(key.key_blocks) == 1:
        base = smoothing.read_key(key.reference_key)
        obj.shape_key_remove(key.reference_key)
        mesh_io.write_positions(obj.data, base)
    stack.created_basis = False
    stack.result_key = ""
    stack.signature = ""
    stack.topology = ""
    stack.status = ""
    cache.drop_mesh(obj.data)


# --- signature --------------------------------------------------------------------------------


def _digest(*buffers):
    h = hashlib.blake2b(digest_size=16)
    for b in buffers:
        h.update(b if isinstance(b, bytes) else memoryview(np.ascontiguousarray(b)))
    return h.hexdigest()


topology_signature = cache.topology_signature


def describe_topology(signature):
    return signature.rsplit(" ", 1)[0] if signature else "?"


def parameters_signature(stack):
    rows = []
    for mod in stack.modifiers:
        rows.append(repr((mod.kind, mod.show_viewport, sorted(smoothing.params_of(mod).items()))))
    return "\n".join(rows)


class Inputs:
    """What an evaluation reads: the base shape and the topology, and their signature."""

    def __init__(self, obj):
        mesh = obj.data
        key = mesh.shape_keys
        if key is not None:
            self.base32 = smoothing.read_key_f32(key.reference_key)
        else:
            self.base32 = mesh_io.read_positions32(mesh)
        self.corner_verts = mesh_io.read_corner_verts(mesh)
        self.face_offsets = mesh_io.read_face_offsets(mesh)
        self.topology = topology_signature(mesh, self.corner_verts, self.face_offsets)
        self.signature = _digest(self.base32, self.topology.encode(),
                                 parameters_signature(obj.tq_smooth_stack).encode())


def is_stale(obj):
    """True when the stored result does not match the current base, topology or parameters."""
    if not has_stack(obj) or obj.mode != 'OBJECT':
        return False
    if result_key(obj) is None:
        return True
    return Inputs(obj).signature != obj.tq_smooth_stack.signature


# --- evaluation -------------------------------------------------------------------------------


def run_modifier(tqlbo, obj, mod, positions, inputs):
    """One modifier on ``positions`` (float64); raises SmoothError / tqlbo's errors."""
    params = smoothing.params_of(mod)
    weights = None
    if mod.vertex_group:
        weights = smoothing.group_weights(obj, mod.vertex_group, mod.invert_vertex_group)
    smoother = cache.smoother(tqlbo, obj.data, positions, inputs.corner_verts, inputs.face_offsets, mod.laplacian,
                              signature=inputs.topology)
    return smoother.smooth(positions, weights=weights, **smoothing.solver_kwargs(params))


def compute(obj, tqlbo, inputs, only=None):
    """The stack's output for ``inputs`` (float64), and the errors by modifier index. ``only``:
    run just that modifier index (enabled or not)."""
    x = inputs.base32.astype(np.float64)
    errors = {}
    errs = (smoothing.SmoothError, *native.errors(tqlbo))
    for i, mod in enumerate(obj.tq_smooth_stack.modifiers):
        if only is not None and i != only:
            continue
        if only is None and not mod.show_viewport:
            continue
        try:
            x = run_modifier(tqlbo, obj, mod, x, inputs)
        except errs as ex:
            errors[i] = str(ex)
    return x, errors


def _set(owner, name, value):
    """Assign only when different (every RNA assignment tags the data as changed)."""
    if getattr(owner, name) != value:
        setattr(owner, name, value)


def evaluate(obj):
    """Recompute the result key of ``obj``'s stack now. Returns True when it was written."""
    stack = obj.tq_smooth_stack
    if not stack.modifiers:
        return False
    if obj.mode != 'OBJECT':
        _set(stack, "status", "Waiting for Object Mode")
        _set(stack, "status_level", 'INFO')
        return False
    problem = carrier_problem(obj)
    if problem is None:
        try:
            tqlbo = native.load()
        except native.NativeUnavailable as ex:
            problem = str(ex)
    if problem is not None:
        _set(stack, "status", problem)
        _set(stack, "status_level", 'ERROR')
        return False
    _busy[0] = True
    try:
        t0 = time.perf_counter()
        inputs = Inputs(obj)
        notes = []
        if stack.topology and stack.topology != inputs.topology:
            cache.drop_mesh(obj.data)
            notes.append(f"topology changed ({describe_topology(stack.topology)} → "
                         f"{describe_topology(inputs.topology)}): re-evaluated on the new mesh")
        bad_base = checks.coordinates_problem(obj.data.name, inputs.base32)
        if bad_base is not None:
            # Nothing is written (no carrier is created, the old result stays): reported in the
            # panel, not raised, so the depsgraph handler does not print a traceback per update.
            _set(stack, "status", bad_base)
            _set(stack, "status_level", 'ERROR')
            return False
        mesh_problem = checks.mesh_problem(obj.data)
        if mesh_problem is not None:
            x, errors = inputs.base32.astype(np.float64), {}
            notes.append(mesh_problem)
            level = 'ERROR'
        else:
            x, errors = compute(obj, tqlbo, inputs)
            level = 'WARNING' if errors or notes else 'INFO'
        kb = ensure_carrier(obj)
        smoothing.write_key(kb, x)
        obj.data.update()
        for i, mod in enumerate(stack.modifiers):
            _set(mod, "error", errors.get(i, ""))
        enabled = sum(1 for m in stack.modifiers if m.show_viewport)
        head = f"{enabled} of {len(stack.modifiers)} modifiers, {len(x)} vertices, {time.perf_counter() - t0:.2f} s"
        if errors:
            notes.insert(0, f"{len(errors)} modifier{'s' if len(errors) > 1 else ''} failed (passed through)")
        _set(stack, "status", head + ("; " + "; ".join(notes) if notes else ""))
        _set(stack, "status_level", level)
        _set(stack, "topology", inputs.topology)
        _set(stack, "signature", inputs.signature)
        return True
    finally:
        _busy[0] = False


def request_update(obj):
    """Evaluate ``obj``'s stack soon (debounced), or now when running headless."""
    if obj is None or obj.type != 'MESH' or _busy[0]:
        return
    if bpy.app.background and SYNC_IN_BACKGROUND:
        evaluate(obj)
        return
    _dirty.add(obj.name)
    _last_request[0] = time.monotonic()
    if not bpy.app.timers.is_registered(flush):
        bpy.app.timers.register(flush, first_interval=DEBOUNCE)


def flush():
    """Timer callback: evaluate every object waiting, once the parameters have rested."""
    wait = DEBOUNCE - (time.monotonic() - _last_request[0])
    if wait > 1e-3:
        return wait
    names = sorted(_dirty)
    _dirty.clear()
    for name in names:
        obj = bpy.data.objects.get(name)
        if obj is not None and has_stack(obj):
            try:
                evaluate(obj)
            except Exception as ex:  # a bug must not stop the other objects' updates
                obj.tq_smooth_stack.status = f"Internal error while evaluating: {type(ex).__name__}: {ex}"
                obj.tq_smooth_stack.status_level = 'ERROR'
                import traceback

                traceback.print_exc()
    return None


def pending():
    """Names of the objects waiting for the timer (for tests and the panel)."""
    return set(_dirty)


# --- editing the stack ------------------------------------------------------------------------


def apply_modifier(obj, index):
    """Bake modifier ``index`` into the base shape, remove it and re-evaluate the rest.
    Returns ``(level, message)``; raises SmoothError / tqlbo's errors (nothing changed)."""
    tqlbo = native.load()
    stack = obj.tq_smooth_stack
    mod = stack.modifiers[index]
    if not mod.show_viewport:
        raise smoothing.SmoothError(f"Modifier '{mod.name}' is disabled, skipping apply")
    inputs = Inputs(obj)
    x = run_modifier(tqlbo, obj, mod, inputs.base32.astype(np.float64), inputs)
    before = any(m.show_viewport for m in list(stack.modifiers)[:index])
    name = mod.name
    result = stack.result_key
    smoothing.write_base(obj, x, exclude=(result,) if result else ())
    stack.modifiers.remove(index)
    stack.active_index = min(stack.active_index, len(stack.modifiers) - 1)
    if stack.modifiers:
        evaluate(obj)
    else:
        remove_carrier(obj)
    if before:
        return {'WARNING'}, f"Applied modifier '{name}' was not first, result may not be as expected"
    return {'INFO'}, f"Applied modifier '{name}' to the base shape of '{obj.name}'"


def apply_all(obj):
    """Bake the whole (enabled) stack into the base shape and remove it."""
    tqlbo = native.load()
    stack = obj.tq_smooth_stack
    inputs = Inputs(obj)
    x, errors = compute(obj, tqlbo, inputs)
    if errors:
        i, message = next(iter(errors.items()))
        raise smoothing.SmoothError(f"Modifier '{stack.modifiers[i].name}' fails: {message}")
    n = len(stack.modifiers)
    result = stack.result_key
    smoothing.write_base(obj, x, exclude=(result,) if result else ())
    stack.modifiers.clear()
    stack.active_index = 0
    remove_carrier(obj)
    return {'INFO'}, f"Applied {n} modifier{'s' if n != 1 else ''} to the base shape of '{obj.name}'"


def remove_modifier(obj, index):
    stack = obj.tq_smooth_stack
    name = stack.modifiers[index].name
    stack.modifiers.remove(index)
    stack.active_index = max(0, min(stack.active_index, len(stack.modifiers) - 1))
    if stack.modifiers:
        evaluate(obj)
    else:
        remove_carrier(obj)
    return name


# --- handlers ---------------------------------------------------------------------------------


def _stack_objects():
    return [ob for ob in bpy.data.objects if ob.type == 'MESH' and len(ob.tq_smooth_stack.modifiers)]


@persistent
def on_depsgraph_update(scene, depsgraph):
    if _busy[0]:
        return
    seen = set()
    for update in depsgraph.updates:
        ob = update.id
        if not isinstance(ob, bpy.types.Object) or ob.type != 'MESH':
            continue
        ob = ob.original
        if ob.session_uid in seen or not len(ob.tq_smooth_stack.modifiers):
            continue
        seen.add(ob.session_uid)
        previous = _modes.get(ob.session_uid)
        _modes[ob.session_uid] = ob.mode
        if ob.mode != 'OBJECT':
            continue
        back_from_paint = previous not in (None, 'OBJECT', 'EDIT') and any(
            m.vertex_group for m in ob.tq_smooth_stack.modifiers)
        if back_from_paint or (update.is_updated_geometry and is_stale(ob)):
            request_update(ob)


@persistent
def on_load_post(*_args):
    # The kept Smoothers are cleared by core/cache.py's own load_post handler, which runs first.
    _modes.clear()
    _dirty.clear()
    for ob in _stack_objects():
        if is_stale(ob):
            request_update(ob)


@persistent
def on_undo_redo(*_args):
    for ob in _stack_objects():
        if is_stale(ob):
            request_update(ob)


_HANDLERS = (
    ("depsgraph_update_post", on_depsgraph_update),
    ("load_post", on_load_post),
    ("undo_post", on_undo_redo),
    ("redo_post", on_undo_redo),
)


def register_handlers():
    for name, fn in _HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        if fn not in handlers:
            handlers.append(fn)


def unregister_handlers():
    for name, fn in _HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        while fn in handlers:
            handlers.remove(fn)
    if bpy.app.timers.is_registered(flush):
        bpy.app.timers.unregister(flush)
    _dirty.clear()
