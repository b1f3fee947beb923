# SPDX-License-Identifier: GPL-3.0-or-later
"""The TQ modifier stack: Smooth / Enhance steps at any position of Blender's modifier stack.

Python cannot register a modifier type, so a TQ step is made of what Blender already evaluates,
saves and renders (issue 16; docs/smooth.md "The TQ modifier stack" has the user's view):

* **The step** is a Geometry Nodes modifier (node group :data:`STEP_GROUP`, shared by every
  step) at the step's position in ``Object.modifiers``. It reads the positions the add-on
  computed from a hidden **helper** object (a vertex-only mesh, not linked to any scene;
  *Object Info* in original space) and writes them with *Sample Index* (by vertex index) +
  *Set Position* — so UVs, vertex groups and every other attribute of the incoming geometry
  stay. When the helper's point count differs from the incoming geometry's (helper deleted,
  never computed, topology changed), the selection is False: the step passes its input through.
* **Its parameters** keep Blender's modifier names (``lambda_factor``, ``lambda_border``,
  ``iterations``, ``use_volume_preserve``, ...) on ``Object.tq_smooth_stack.modifiers[i]``
  (``properties.py``) and are animatable: keyframes and drivers are evaluated by the depsgraph
  on the *evaluated* object, where :func:`evaluate` reads them (the render depsgraph never
  writes animated values back to the original object).
* **The input** of the steps is the mesh the modifiers above them produce. Re-evaluating the
  depsgraph from a ``frame_change_post`` handler crashes Blender (measured: ``Depsgraph.update()``
  there segfaults, bpy 5.0.1), and toggling modifiers would need that second evaluation, so the
  input comes from a hidden **probe** object evaluated in the same pass: it shares the object's
  mesh (shape keys, vertex groups) and carries copies of the modifiers above the first step,
  kept in sync by :func:`sync_probe` outside frame changes and renders, sharing the object's
  Action (keyframed modifier settings follow) and carrying copies of the object's drivers on
  those modifiers (``AnimDataDrivers.from_existing``; the copies keep their variables' targets,
  so a variable reading the object's own property or transform still reads the object; a copy
  is replaced when its source's expression, variables, keyframes or F-Modifiers change, removed
  with it; drivers with *Use Self* are not copied — ``self`` would be the probe's copy of the
  modifier, its ``id_data`` the probe — and the status says so), plus one small node modifier per step
  (:data:`PROBE_GROUP`) that stores the step's vertex group as a point attribute — so weights
  painted on the coarse cage arrive interpolated by a Subdivision Surface above, read with one
  ``foreach_get`` (no per-vertex Python loop). The step's node group reads the probe through a
  second *Object Info*, which makes the depsgraph evaluate the probe before the object.
* **When it runs**: as a client of ``core/frame_eval.py`` (the render-safe frame evaluation
  shared with Laplacian Deform): ``frame`` (every frame change, each frame of a render) computes
  from that frame's input only and writes the helpers; Blender then evaluates the object a
  second time before drawing or rendering. ``update`` (``depsgraph_update_post``, outside
  renders) syncs the probe and re-computes after edits, parameter changes included (Blender
  re-evaluates the object once more when the handler wrote a helper).
* **Cost**: a kept ``tqlbo.Smoother`` per step (``core/cache.py``: pattern and solver analysis,
  valid while the topology signature matches) and the results by a digest of the step's input,
  weights and parameters (:data:`results`): a frame whose inputs were seen before costs the
  reads, the full topology comparison, the hash and the helper write only (~4 ms of CPU at 89k
  vertices; docs/smooth.md *Cost*), and the result stays a pure function of the inputs
  (determinism). A one-iteration step whose λ is animated is solved through the Smoother's
  **λ-family** (``family=True``: a reduced basis of exact solves on a fixed λ ladder, so a new λ
  costs milliseconds once its window is known), and the frames of a keyed λ are **precomputed
  in a background thread** after the first evaluation (see the section below: same arguments,
  found only by each frame's own digest, so a result is the same whether precomputed or not).

Edit Mode: the node modifiers are hidden there (``show_in_editmode`` off: the helper holds the
last Object-Mode result, which would mask the edits) and nothing is computed until the object
leaves Edit Mode. Other modes (Sculpt, Weight Paint) evaluate on every update, so painting the
step's vertex group shows its effect live.

Limits (documented in docs/smooth.md): several TQ steps must be adjacent (a Blender modifier
*between* two TQ steps would need a second evaluation inside the frame: the lower steps pass
through and say so); drivers with *Use Self* on the modifiers above the first step are not
followed (the others are, as copies on the probe), and a driver added or edited there is picked
up by the next depsgraph update, as any edit of the modifiers above; a helper is per object (a
duplicated object gets its own helpers and probe on the next update).
"""

import hashlib
import time

import bpy
import numpy as np

from . import cache, checks, frame_eval, mesh_io, native, smoothing

CLIENT = "tq_stack"
STEP_GROUP = "TQ Step"
PROBE_GROUP = "TQ Probe"
GROUP_VERSION = 1
WEIGHT_ATTRIBUTE = "tq_weight_{}"
LEGACY_NOTE = ("Converted from the shape-key TQ stack of an earlier version: the 'TQ Result' key was removed "
               "and the steps now sit at the top of the modifier stack (same result)")

_memo = {}  # (object session_uid, step position) -> (digest, result float32): what the helper holds
#: Results by input digest, so scrubbing back over frames already computed costs the reads, the
#: hash and the helper write (a result is a pure function of the digested inputs). Bounded:
#: 256 results and 8M vertices in all (~100 MB of float32), least recently used dropped first.
results = cache.register_cache(cache.Kept(max_entries=256, max_size=8_000_000))
_reasons = {}  # (object session_uid, step position) -> reason (kept also during renders)
_probe_notes = {}  # object session_uid -> what the probe cannot follow (sync_probe; shown in the status)
_busy = [False]  # inside our own writes: property callbacks do not re-enter
_stats = {"evaluations": 0, "computed": 0, "last_seconds": 0.0}

# Modifier properties never copied to the probe.
_SKIP_PROPS = {"rna_type", "name", "type", "show_expanded", "is_active", "is_override_data_editable",
               "persistent_uid", "use_pin_to_last", "show_on_cage", "show_in_editmode", "execution_time"}


# --- node groups --------------------------------------------------------------------------------


def _socket(group, name):
    for item in group.interface.items_tree:
        if getattr(item, "in_out", None) == 'INPUT' and item.name == name:
            return item.identifier
    raise KeyError(name)


def _group(name, role, sockets):
    """The file's node group of ``role`` at this version, or a new one with the interface
    ``sockets`` ((name, 'INPUT'/'OUTPUT', socket type), in order); (group, is_new)."""
    for g in bpy.data.node_groups:
        if g.get("tq_role") == role and g.get("tq_version") == GROUP_VERSION:
            return g, False
    group = bpy.data.node_groups.new(name, 'GeometryNodeTree')
    group["tq_role"] = role
    group["tq_version"] = GROUP_VERSION
    for socket, in_out, kind in sockets:
        group.interface.new_socket(socket, in_out=in_out, socket_type=kind)
    return group, True


def step_group():
    """The node group of every TQ step (created once per file)."""
    g, new = _group(STEP_GROUP, 'STEP', [("Geometry", 'INPUT', 'NodeSocketGeometry'),
                                         ("Helper", 'INPUT', 'NodeSocketObject'),
                                         ("Probe", 'INPUT', 'NodeSocketObject'),
                                         ("Geometry", 'OUTPUT', 'NodeSocketGeometry')])
    if not new:
        return g
    nodes, links = g.nodes, g.links
    gin, gout = nodes.new('NodeGroupInput'), nodes.new('NodeGroupOutput')
    helper = nodes.new('GeometryNodeObjectInfo')
    helper.transform_space = 'ORIGINAL'
    links.new(gin.outputs["Helper"], helper.inputs["Object"])
    probe = nodes.new('GeometryNodeObjectInfo')  # the dependency that evaluates the probe first
    probe.transform_space = 'ORIGINAL'
    links.new(gin.outputs["Probe"], probe.inputs["Object"])
    n_in, n_helper = nodes.new('GeometryNodeAttributeDomainSize'), nodes.new('GeometryNodeAttributeDomainSize')
    n_probe = nodes.new('GeometryNodeAttributeDomainSize')
    links.new(gin.outputs[0], n_in.inputs[0])
    links.new(helper.outputs["Geometry"], n_helper.inputs[0])
    links.new(probe.outputs["Geometry"], n_probe.inputs[0])
    same = nodes.new('FunctionNodeCompare')
    same.data_type, same.operation = 'INT', 'EQUAL'
    links.new(n_in.outputs["Point Count"], same.inputs[2])
    links.new(n_helper.outputs["Point Count"], same.inputs[3])
    probed = nodes.new('FunctionNodeCompare')
    probed.data_type, probed.operation = 'INT', 'EQUAL'
    links.new(n_in.outputs["Point Count"], probed.inputs[2])
    links.new(n_probe.outputs["Point Count"], probed.inputs[3])
    both = nodes.new('FunctionNodeBooleanMath')
    both.operation = 'AND'
    links.new(same.outputs[0], both.inputs[0])
    links.new(probed.outputs[0], both.inputs[1])
    sample = nodes.new('GeometryNodeSampleIndex')
    sample.data_type, sample.domain = 'FLOAT_VECTOR', 'POINT'
    links.new(helper.outputs["Geometry"], sample.inputs["Geometry"])
    links.new(nodes.new('GeometryNodeInputPosition').outputs[0], sample.inputs["Value"])
    links.new(nodes.new('GeometryNodeInputIndex').outputs[0], sample.inputs["Index"])
    setpos = nodes.new('GeometryNodeSetPosition')
    links.new(gin.outputs[0], setpos.inputs["Geometry"])
    links.new(sample.outputs[0], setpos.inputs["Position"])
    links.new(both.outputs[0], setpos.inputs["Selection"])
    links.new(setpos.outputs[0], gout.inputs[0])
    return g


def probe_group():
    """The node group storing a vertex group as a point attribute on the probe."""
    g, new = _group(PROBE_GROUP, 'PROBE', [("Geometry", 'INPUT', 'NodeSocketGeometry'),
                                           ("Vertex Group", 'INPUT', 'NodeSocketString'),
                                           ("Attribute", 'INPUT', 'NodeSocketString'),
                                           ("Geometry", 'OUTPUT', 'NodeSocketGeometry')])
    if not new:
        return g
    nodes, links = g.nodes, g.links
    gin, gout = nodes.new('NodeGroupInput'), nodes.new('NodeGroupOutput')
    named = nodes.new('GeometryNodeInputNamedAttribute')
    named.data_type = 'FLOAT'
    links.new(gin.outputs["Vertex Group"], named.inputs["Name"])
    store = nodes.new('GeometryNodeStoreNamedAttribute')
    store.data_type, store.domain = 'FLOAT', 'POINT'
    links.new(gin.outputs[0], store.inputs["Geometry"])
    links.new(gin.outputs["Attribute"], store.inputs["Name"])
    links.new(named.outputs["Attribute"], store.inputs["Value"])
    links.new(store.outputs[0], gout.inputs[0])
    return g


def is_step_modifier(md):
    return md.type == 'NODES' and md.node_group is not None and md.node_group.get("tq_role") == 'STEP'


def _input(md, name):
    try:
        return md[_socket(md.node_group, name)]
    except (KeyError, TypeError):
        return None


def _set_input(md, name, value):
    ident = _socket(md.node_group, name)
    if md.get(ident) != value:
        md[ident] = value


# --- the stack's pieces -----------------------------------------------------------------------


def stack_of(obj):
    return obj.tq_smooth_stack


def has_stack(obj):
    return obj is not None and obj.type == 'MESH' and len(obj.tq_smooth_stack.modifiers) > 0


def is_legacy(obj):
    """A stack saved by the shape-key version (its result key name is set)."""
    return has_stack(obj) and bool(obj.tq_smooth_stack.result_key)


def step_modifier(obj, mod):
    """The Geometry Nodes modifier of TQ step ``mod`` (found by its helper; when the helper was
    deleted, the step modifier of the same name without a helper), or None."""
    for md in obj.modifiers:
        if is_step_modifier(md) and _input(md, "Helper") == mod.helper and (mod.helper is not None
                                                                             or md.name == mod.name):
            return md
    return None


def repair(obj):
    """Recreate deleted helpers (they are computed again on the next evaluation)."""
    for mod in obj.tq_smooth_stack.modifiers:
        if mod.helper is None:
            md = step_modifier(obj, mod)
            if md is not None:
                mod.helper = new_helper(obj, mod.name)
                _set_input(md, "Helper", mod.helper)


def steps(obj):
    """``[(modifier index in obj.modifiers, index in the TQ list, TQ modifier, GN modifier)]`` in
    stack order; TQ modifiers without a node modifier are left out."""
    out = []
    for i, mod in enumerate(obj.tq_smooth_stack.modifiers):
        md = step_modifier(obj, mod)
        if md is not None:
            out.append((obj.modifiers.find(md.name), i, mod, md))
    out.sort(key=lambda row: row[0])
    return out


def carrier_problem(obj):
    """Why ``obj`` cannot carry a stack, or None."""
    if obj.library is not None or obj.data.library is not None:
        return f"'{obj.name}' is linked from a library and cannot be edited"
    return None


def base_problem(obj):
    return checks.coordinates_problem(obj.data.name, mesh_io.read_positions32(obj.data))


def _hide(helper):
    helper.hide_render = True
    helper.hide_select = True


def new_helper(obj, name):
    mesh = bpy.data.meshes.new(f"TQ Helper {obj.name} {name}")
    helper = bpy.data.objects.new(mesh.name, mesh)
    _hide(helper)
    helper.tq_smooth_stack.owner = obj
    return helper


def ensure_probe(obj):
    st = obj.tq_smooth_stack
    probe = st.probe
    if probe is None or probe.type != 'MESH':
        probe = bpy.data.objects.new(f"TQ Probe {obj.name}", obj.data)
        _hide(probe)
        st.probe = probe
    if probe.data != obj.data:
        probe.data = obj.data
    if probe.tq_smooth_stack.owner != obj:
        probe.tq_smooth_stack.owner = obj
    return probe


def add_step(obj, kind, name, defaults):
    """Append a TQ step at the end of ``obj``'s modifier stack (as Blender's Add Modifier)."""
    st = obj.tq_smooth_stack
    _busy[0] = True
    try:
        mod = st.modifiers.add()
        mod.name = name
        mod.kind = kind
        for key, value in defaults.items():
            setattr(mod, key, value)
        mod.helper = new_helper(obj, name)
        md = obj.modifiers.new(name, 'NODES')
        md.node_group = step_group()
        md.show_in_editmode = False  # the helper holds the last Object-Mode result, not the edits
        _set_input(md, "Helper", mod.helper)
        _set_input(md, "Probe", ensure_probe(obj))
    finally:
        _busy[0] = False
    st.active_index = len(st.modifiers) - 1
    return mod


def _remove_object(ob):
    if ob is None:
        return
    mesh = ob.data if ob.type == 'MESH' else None
    bpy.data.objects.remove(ob)
    if mesh is not None and mesh.users == 0:
        bpy.data.meshes.remove(mesh)


def remove_step(obj, index):
    st = obj.tq_smooth_stack
    mod = st.modifiers[index]
    name = mod.name
    md = step_modifier(obj, mod)
    if md is not None:
        obj.modifiers.remove(md)
    helper = mod.helper
    st.modifiers.remove(index)
    if helper is not None and helper.tq_smooth_stack.owner == obj:
        _remove_object(helper)
    st.active_index = max(0, min(st.active_index, len(st.modifiers) - 1))
    _memo.clear()
    if not st.modifiers and st.probe is not None:
        probe, st.probe = st.probe, None
        if probe.tq_smooth_stack.owner == obj:  # not a duplicate's borrowed one
            bpy.data.objects.remove(probe)
    return name


def prune(obj):
    """Forget the steps whose node modifier the user removed (or applied) in Blender's own
    modifier panel: the entry, and its helper when this object owns it."""
    st = obj.tq_smooth_stack
    for i in reversed(range(len(st.modifiers))):
        mod = st.modifiers[i]
        if mod.helper is not None and step_modifier(obj, mod) is None:
            remove_step(obj, i)


def rename_step(mod):
    """Keep the node modifier's name equal to the TQ step's (called on rename)."""
    obj = mod.id_data
    md = step_modifier(obj, mod)
    if md is not None and md.name != mod.name:
        md.name = mod.name


def show_step(mod):
    md = step_modifier(mod.id_data, mod)
    if md is not None:
        for flag in ("show_viewport", "show_render"):
            if getattr(md, flag) != mod.show_viewport:
                setattr(md, flag, mod.show_viewport)


def _move_modifier(obj, i, to):
    if "move" in obj.modifiers.bl_rna.functions:
        obj.modifiers.move(i, to)
        return
    with bpy.context.temp_override(object=obj, active_object=obj):  # Blender < 4.1
        bpy.ops.object.modifier_move_to_index(modifier=obj.modifiers[i].name, index=to)


def move_step(obj, index, direction):
    """Move TQ step ``index`` one place up or down in Blender's modifier stack."""
    st = obj.tq_smooth_stack
    mod = st.modifiers[index]
    md = step_modifier(obj, mod)
    if md is None:
        return False
    i = obj.modifiers.find(md.name)
    to = i - 1 if direction == 'UP' else i + 1
    if not 0 <= to < len(obj.modifiers):
        return False
    _move_modifier(obj, i, to)
    sort_steps(obj)
    return True


def sort_steps(obj):
    """Order the TQ list like the node modifiers in Blender's stack (the user may drag them)."""
    st = obj.tq_smooth_stack
    names = [st.modifiers[row[1]].name for row in steps(obj)]
    active = st.modifiers[st.active_index].name if 0 <= st.active_index < len(st.modifiers) else None
    moved = False
    for target, name in enumerate(names):
        current = [m.name for m in st.modifiers].index(name)
        if current != target:
            st.modifiers.move(current, target)
            moved = True
    if moved and active is not None:
        st.active_index = [m.name for m in st.modifiers].index(active)


# --- the probe ------------------------------------------------------------------------------------


def _copy_settings(src, dst, driven=frozenset()):
    """Copy the settings of modifier ``src`` to ``dst`` but those in ``driven`` (property
    identifiers or node-input keys that a mirrored driver sets: copying the value the driver
    wrote back would only mark the probe changed). True when something changed."""
    changed = False
    for prop in src.bl_rna.properties:
        ident = prop.identifier
        if ident in _SKIP_PROPS or ident in driven or prop.is_readonly or prop.type == 'COLLECTION':
            continue
        try:
            value = getattr(src, ident)
            if prop.type in {'FLOAT', 'INT', 'BOOLEAN'} and getattr(prop, "array_length", 0):
                value = tuple(value)
                if tuple(getattr(dst, ident)) != value:
                    setattr(dst, ident, value)
                    changed = True
            elif getattr(dst, ident) != value:
                setattr(dst, ident, value)
                changed = True
        except (AttributeError, TypeError, ValueError, RuntimeError):
            continue
    if src.type == 'NODES':
        for key in src.keys():
            if key in driven:
                continue
            try:
                if dst.get(key) != src[key]:
                    dst[key] = src[key]
                    changed = True
            except (TypeError, ValueError):
                continue
    return changed


def sync_probe(obj):
    """Make the probe carry copies of the modifiers above the first step, then one weight
    modifier per step. Never called during frame changes or renders. Returns True when the
    probe changed (it is then evaluated again)."""
    rows = steps(obj)
    if not rows:
        return False
    probe = ensure_probe(obj)
    changed = False
    for _, _, _, md in rows:
        if _input(md, "Probe") != probe:
            _set_input(md, "Probe", probe)
            changed = True
    first = rows[0][0]
    above = [md for md in list(obj.modifiers)[:first]]
    wanted = [(md.name, md.type) for md in above]
    wanted += [(f"TQ Weights {k}", 'NODES') for k in range(len(rows))]
    if [(m.name, m.type) for m in probe.modifiers] != wanted:
        probe.modifiers.clear()
        for name, kind in wanted:
            probe.modifiers.new(name, kind)
        changed = True
    drivers = _drivers_above(obj, above)
    note = _self_note(drivers)
    if note:
        _probe_notes[obj.session_uid] = note
    else:
        _probe_notes.pop(obj.session_uid, None)
    drivers = [fc for fc in drivers if not fc.driver.use_self]  # self.id_data would be the probe
    for src, dst in zip(above, probe.modifiers):
        changed |= _copy_settings(src, dst, _driven(src, drivers))
    group = probe_group()
    for k, (_, _, mod, _) in enumerate(rows):
        dst = probe.modifiers[len(above) + k]
        if dst.node_group != group:
            dst.node_group = group
            changed = True
        name = mod.vertex_group if mod.vertex_group in obj.vertex_groups else ""
        for socket, value in (("Vertex Group", name), ("Attribute", WEIGHT_ATTRIBUTE.format(k))):
            if dst.get(_socket(group, socket)) != value:
                dst[_socket(group, socket)] = value
                changed = True
    ad = obj.animation_data
    action = ad.action if ad is not None else None
    if action is not None or drivers or probe.animation_data is not None:
        pad = probe.animation_data or probe.animation_data_create()
        if pad.action != action:
            pad.action = action
            changed = True
        slot = getattr(ad, "action_slot", None) if ad is not None else None
        if hasattr(pad, "action_slot") and action is not None and pad.action_slot != slot:
            try:
                pad.action_slot = slot
                changed = True
            except (TypeError, ValueError, RuntimeError):
                pass
        changed |= _sync_drivers(pad, drivers)
    if changed:
        probe.update_tag()
    return changed


# Driver F-Curve properties that do not change what the driver evaluates to (selection, display).
_DRIVER_SKIP = {"rna_type", "select", "select_control_point", "select_left_handle", "select_right_handle", "hide",
                "lock", "color", "color_mode", "group", "is_valid", "is_empty", "is_fallback_used",
                "is_simple_expression", "is_name_valid", "active", "show_expanded"}


def _rna_state(struct):
    """The writable, non-collection properties of ``struct`` as a tuple (ID pointers compare by
    identity): what a copy must reproduce."""
    out = []
    for prop in struct.bl_rna.properties:
        ident = prop.identifier
        if (ident in _DRIVER_SKIP or prop.type == 'COLLECTION'
                or (prop.is_readonly and prop.type != 'POINTER' and ident != "type")):
            continue
        value = getattr(struct, ident, None)
        if prop.type == 'POINTER':
            if value is not None and not isinstance(value, bpy.types.ID):
                continue  # a nested struct (the driver): compared by the caller
        elif not isinstance(value, (str, int, float, bool)):
            # arrays, also dynamic ones (a Generator's coefficients); enum flags as sorted tuples
            value = tuple(sorted(value)) if isinstance(value, set) else tuple(value)
        out.append((ident, value))
    return tuple(out)


def _driver_state(fc):
    """Everything that decides a driver F-Curve's value: its path, the driver (type, expression,
    Use Self, each variable and target), its keyframes and its F-Modifiers."""
    d = fc.driver
    variables = tuple((_rna_state(v), tuple(_rna_state(t) for t in v.targets)) for v in d.variables)
    keys = tuple(_rna_state(k) for k in fc.keyframe_points)
    modifiers = tuple(_rna_state(m) for m in fc.modifiers)
    return _rna_state(fc), _rna_state(d), variables, keys, modifiers


def _drivers_above(obj, above):
    """The object's drivers on the settings of the modifiers ``above`` (copied to the probe under
    the same names, so the same data paths), those with *Use Self* included (the caller leaves
    them out: ``self`` would be the probe's modifier there, ``self.id_data`` the probe)."""
    ad = obj.animation_data
    if ad is None or not above:
        return []
    prefixes = tuple(md.path_from_id() + tail for md in above for tail in (".", "["))
    return [fc for fc in ad.drivers if fc.data_path.startswith(prefixes) and fc.driver is not None]


def _driven(md, drivers):
    """The settings of modifier ``md`` that ``drivers`` set: property identifiers
    (``modifiers["Sub"].levels``) and node-input keys (``modifiers["GN"]["Socket_2"]``)."""
    prefix = md.path_from_id()
    out = set()
    for fc in drivers:
        tail = fc.data_path[len(prefix):] if fc.data_path.startswith(prefix) else ""
        if tail.startswith("."):
            out.add(tail[1:].split(".", 1)[0].split("[", 1)[0])
        elif tail.startswith('["'):
            out.add(tail[2:].split('"]', 1)[0])
    return out


def _self_note(drivers):
    """The status note for drivers above the steps that use *Use Self* (not mirrored), or ""."""
    paths = [fc.data_path for fc in drivers if fc.driver.use_self]
    if not paths:
        return ""
    return (f"{len(paths)} driver{'s' if len(paths) != 1 else ''} with 'Use Self' above the TQ steps "
            f"({paths[0]}{', ...' if len(paths) > 1 else ''}) not followed: the steps' input keeps "
            "the undriven value")


def _sync_drivers(pad, drivers):
    """Make the probe's drivers copies of ``drivers`` (``AnimDataDrivers.from_existing``: the
    variables keep their targets, so one reading the object itself still reads the object, not the
    probe). A copy whose source changed is replaced; copies without a source are removed. The
    object's own drivers are only read. Returns True when the probe's drivers changed."""
    want = {(fc.data_path, fc.array_index): fc for fc in drivers}
    changed = False
    for fc in list(pad.drivers):
        src = want.get((fc.data_path, fc.array_index))
        if src is not None and _driver_state(fc) == _driver_state(src):
            del want[(fc.data_path, fc.array_index)]
            continue
        pad.drivers.remove(fc)
        changed = True
    for src in want.values():
        pad.drivers.from_existing(src_driver=src)
        changed = True
    return changed


def own_pieces(obj):
    """A duplicated object (Shift+D or Alt+D) still points at the original's helpers and probe:
    give it its own copies (the copies keep the last result). Returns True when it changed."""
    st = obj.tq_smooth_stack
    changed = False
    if st.probe is not None and st.probe.tq_smooth_stack.owner != obj:
        st.probe = None
        changed = True
    for mod in st.modifiers:
        helper = mod.helper
        if helper is None or helper.tq_smooth_stack.owner == obj:
            continue
        md = step_modifier(obj, mod)
        copy = helper.copy()
        copy.data = helper.data.copy()
        copy.name = copy.data.name = f"TQ Helper {obj.name} {mod.name}"
        copy.tq_smooth_stack.owner = obj
        mod.helper = copy
        if md is not None:
            _set_input(md, "Helper", copy)
        changed = True
    if changed:
        _memo.clear()
        sync_probe(obj)
    return changed


# --- evaluation -----------------------------------------------------------------------------------


def _curves(ad):
    """The F-curves of ``ad``'s action: Blender 4.2's ``Action.fcurves``, or the channelbag of the
    assigned slot of 4.4+ (``Action.fcurves`` is gone in 5.0)."""
    action = ad.action
    if action is None:
        return ()
    curves = getattr(action, "fcurves", None)
    if curves is None:
        try:
            from bpy_extras import anim_utils

            bag = anim_utils.action_get_channelbag_for_slot(action, ad.action_slot)
            curves = () if bag is None else bag.fcurves
        except (ImportError, AttributeError, TypeError):
            curves = ()
    return curves


def animated_paths(id_data):
    """The RNA paths of ``id_data`` with an F-curve in its action or a driver."""
    ad = id_data.animation_data
    if ad is None:
        return set()
    paths = {d.data_path for d in ad.drivers}
    paths.update(fc.data_path for fc in _curves(ad))
    return paths


def _keyed_values(obj, path, frames):
    """``path``'s value at each of ``frames`` from its F-curve, rounded as the float property
    stores it, or None when something else may set it there (a driver, NLA, a muted curve)."""
    ad = obj.animation_data
    if ad is None or ad.action is None or len(ad.nla_tracks) or any(d.data_path == path for d in ad.drivers):
        return None
    for fc in _curves(ad):
        if fc.data_path == path and fc.array_index == 0 and not fc.mute:
            return [float(np.float32(fc.evaluate(f))) for f in frames]
    return None


# --- background precompute of an animated λ -------------------------------------------------------
#
# When the first step's λ is keyed and everything else about its input is unchanged from frame to
# frame, the frames a scrub or a playback will visit are known: λ at each frame of the scene's
# range, from the F-curve. A background thread computes them through the same kept Smoother with
# the same arguments a frame uses (``family=True``), so each result is exactly what that frame
# would compute (the determinism rule holds: a precomputed result is found only by the digest of
# the frame's own inputs, and a frame whose inputs differ — a modifier above is animated too,
# the F-curve is edited — simply misses and computes). The thread releases the GIL inside the
# core; the main thread moves its results into :data:`results` (``_drain``) at the start of the
# next evaluation. Never started during renders; stopped when the inputs change, on file load,
# undo and unregister.

#: Switches for benchmarks and diagnosis: the λ-family for a keyed λ, and its background precompute.
use_family = True
prefetch_enabled = True
_prefetch = {"thread": None, "stop": None, "base": None}
_prefetched = []  # (results key, digest, float32 result) made by the thread, for the main thread


def _drain():
    while _prefetched:
        key, digest, out32 = _prefetched.pop(0)
        if results.get(key, digest) is None:
            results.put(key, digest, out32, len(out32))


def stop_prefetch(wait=False):
    """Ask the running precompute to stop (after its current solve); ``wait`` joins it."""
    thread, stop = _prefetch["thread"], _prefetch["stop"]
    if stop is not None:
        stop.set()
    if wait and thread is not None:
        thread.join(timeout=30.0)
    _prefetch.update(thread=None, stop=None, base=None)


def wait_prefetch(timeout=600.0):
    """Wait for the running precompute (benchmarks, tests) and keep its results. True when done."""
    thread = _prefetch["thread"]
    if thread is not None:
        thread.join(timeout=timeout)
    _drain()
    return thread is None or not thread.is_alive()


def _prefetch_job(job, stop):
    kw = smoothing.solver_kwargs(job["params"])
    seen = set(job["known"])
    for lam in job["lambdas"]:
        if stop.is_set():
            return
        # The digest a frame at this λ computes in ``evaluate``; hashlib releases the GIL on the
        # large buffers, so the main thread does not pay for the frames' digests either.
        digest = _step_digest(job["topo"], job["x32"], job["weights"], dict(job["params"], lambda_factor=lam), True)
        if digest in seen:
            continue
        seen.add(digest)
        kw["lambda_factor"] = lam
        try:
            out = job["smoother"].smooth(job["x"], weights=job["weights"], family=True, **kw)
        except Exception:  # the frame computes it again and reports the error itself
            return
        _prefetched.append(((job["uid"], 0, digest), digest, np.asarray(out, dtype=np.float32)))


def _start_prefetch(obj, i, depsgraph, smoother, topo, x32, weights, params):
    """Precompute the first step's keyed λ over the scene's frame range, nearest frames first."""
    import threading

    scene = depsgraph.scene
    current = scene.frame_current
    frames = sorted(range(scene.frame_start, scene.frame_end + 1), key=lambda f: (abs(f - current), f))
    values = _keyed_values(obj, f"tq_smooth_stack.modifiers[{i}].lambda_factor", frames)
    if values is None:
        return
    base = _step_digest(topo, x32, weights, dict(params, lambda_factor=None), True)  # all but λ
    if base == _prefetch["base"] and _prefetch["thread"] is not None and _prefetch["thread"].is_alive():
        return
    stop_prefetch()
    uid = obj.session_uid
    lambdas = list(dict.fromkeys(values))  # unique, nearest frames first
    known = [key[2] for key, _ in results.items() if key[0] == uid and key[1] == 0]
    job = dict(uid=uid, smoother=smoother, x=x32.astype(np.float64), weights=None if weights is None else weights.copy(),
               x32=x32.copy(), topo=topo, params=dict(params), lambdas=lambdas, known=known)
    stop = threading.Event()
    thread = threading.Thread(target=_prefetch_job, args=(job, stop), name="TQ stack precompute", daemon=True)
    _prefetch.update(thread=thread, stop=stop, base=base)
    thread.start()


def _step_digest(topo, x, weights, params, family):
    """What a step's result is kept under: its input's topology and positions, the weights, the
    parameters and whether the λ-family solved it (``evaluate`` and the precompute alike)."""
    return _digest(topo, x, b"" if weights is None else weights, repr(sorted(params.items())).encode(),
                   b"family" if family else b"")


def _digest(*parts):
    h = hashlib.blake2b(digest_size=16)
    for p in parts:
        h.update(p if isinstance(p, bytes) else memoryview(np.ascontiguousarray(p)))
    return h.digest()


_last_topology = {}  # object session_uid -> (corner_verts, face_offsets, signature)


def _topology(uid, n, cv, fo):
    """Signature of the input's topology: counts and a hash of the corner and face arrays. The
    arrays of the last call are kept, so an unchanged topology costs a comparison, not a hash."""
    last = _last_topology.get(uid)
    if last is not None and np.array_equal(last[0], cv) and np.array_equal(last[1], fo) and last[3] == n:
        return last[2]
    signature = f"{n}v {len(fo) - 1}f".encode() + _digest(cv, fo)
    _last_topology[uid] = (cv, fo, signature, n)
    return signature


def reason(obj, position):
    """Why step ``position`` (in stack order) passed its input through, or ""."""
    return _reasons.get((obj.session_uid, position), "")


def _write_helper(helper, positions32):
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


def _weights(probe_mesh, k, mod, obj):
    if not mod.vertex_group:
        return None
    if mod.vertex_group not in obj.vertex_groups:
        raise smoothing.SmoothError(f"Vertex group '{mod.vertex_group}' not found on object '{obj.name}'")
    attr = probe_mesh.attributes.get(WEIGHT_ATTRIBUTE.format(k))
    if attr is None or attr.domain != 'POINT':
        raise smoothing.SmoothError("the probe has no evaluated weights yet: press Update")
    w = np.empty(len(probe_mesh.vertices), dtype=np.float32)
    attr.data.foreach_get("value", w)
    w = w.astype(np.float64)
    if mod.invert_vertex_group:
        w = 1.0 - w
    f = float(getattr(mod, "vertex_group_influence", 1.0))
    return w if f == 1.0 else (1.0 - f) + f * w


def evaluate(obj, depsgraph, write_status=True):
    """Compute every step of ``obj`` for the state of ``depsgraph`` (a frame of the viewport or
    of a render) and write the helpers that changed. Reads only this evaluation's data."""
    t0 = time.perf_counter()
    _stats["evaluations"] += 1
    st = obj.tq_smooth_stack
    rows = steps(obj)
    uid = obj.session_uid
    reasons = {}
    render = depsgraph.mode == 'RENDER'
    notes = []
    tqlbo = None
    try:
        tqlbo = native.load()
    except native.NativeUnavailable as ex:
        notes.append(str(ex))
    probe = st.probe
    mesh = None
    if probe is None:
        notes.append("The probe object is missing: press Update")
    elif tqlbo is not None:
        try:
            mesh = probe.evaluated_get(depsgraph).data
        except (ReferenceError, RuntimeError) as ex:
            notes.append(f"The modifiers above could not be evaluated: {ex}")
    ev = obj.evaluated_get(depsgraph).tq_smooth_stack
    x32 = topo = cv = fo = None
    if mesh is not None:
        x32 = mesh_io.read_positions32(mesh)
        problem = checks.coordinates_problem(obj.name, x32) or checks.mesh_problem(mesh)
        if problem is not None:
            notes.append(problem)
            x32 = None
        else:
            cv, fo = mesh_io.read_corner_verts(mesh), mesh_io.read_face_offsets(mesh)
            topo = _topology(uid, len(x32), cv, fo)
    x = None if x32 is None else x32.astype(np.float64)
    first = rows[0][0] if rows else 0
    errs = (smoothing.SmoothError, *native.errors(tqlbo)) if tqlbo is not None else (smoothing.SmoothError,)
    animated = animated_paths(obj)
    _drain()
    prefetch = None
    computed = 0
    for k, (position, i, mod, md) in enumerate(rows):
        key = (uid, k)
        enabled = md.show_render if render else md.show_viewport
        helper = mod.helper
        if not enabled:
            continue
        if helper is None:
            reasons[key] = "The helper mesh was deleted: press Update to recreate it (passed through)"
        elif position != first + k:
            reasons[key] = ("A Blender modifier sits between this step and the TQ step above: move the TQ steps "
                            "next to each other (passed through)")
        elif x is None:
            reasons[key] = notes[0] if notes else "No input"
        if key in reasons:
            _memo.pop(key, None)
            if helper is not None and len(helper.data.vertices):
                _write_helper(helper, None)
            continue
        emod = ev.modifiers[i] if i < len(ev.modifiers) else mod
        try:
            weights = _weights(mesh, k, emod, obj)
            params = smoothing.params_of(emod)
            family = (use_family and params["iterations"] == 1
                      and f"tq_smooth_stack.modifiers[{i}].lambda_factor" in animated)
            digest = _step_digest(topo, x32 if k == 0 else x, weights, params, family)
            memo = _memo.get(key)
            if memo is not None and memo[0] == digest and len(helper.data.vertices) == len(memo[1]):
                out32 = memo[1]
            else:
                out32 = results.get((uid, k, digest), digest)
                if out32 is None:
                    smoother = cache.smoother_for(tqlbo, ("stack", uid, k, params["laplacian"]), topo, x, cv, fo,
                                                  params["laplacian"])
                    out = smoother.smooth(x, weights=weights, family=family, **smoothing.solver_kwargs(params))
                    out32 = results.put((uid, k, digest), digest, np.asarray(out, dtype=np.float32), len(out))
                    computed += 1
                    if family and k == 0:
                        prefetch = (i, smoother, weights, params)
                _memo[key] = (digest, out32)
                _write_helper(helper, out32)
            x = out32.astype(np.float64)
        except errs as ex:
            reasons[key] = f"{ex} (passed through)"
            _memo.pop(key, None)
            if len(helper.data.vertices):
                _write_helper(helper, None)
    for k in range(len(rows)):
        if (uid, k) in reasons:
            _reasons[(uid, k)] = reasons[(uid, k)]
        else:
            _reasons.pop((uid, k), None)
    _stats["computed"] += computed
    _stats["last_seconds"] = time.perf_counter() - t0
    if prefetch is not None and prefetch_enabled and not render and not frame_eval.rendering():
        i, smoother, weights, params = prefetch
        _start_prefetch(obj, i, depsgraph, smoother, topo, x32, weights, params)
    if write_status and not frame_eval.rendering():
        _busy[0] = True
        try:
            for k, (_, _i, mod, _) in enumerate(rows):
                _set(mod, "error", reasons.get((uid, k), ""))
            n = 0 if x32 is None else len(x32)
            head = f"{len(rows)} step{'s' if len(rows) != 1 else ''} on {n} vertices"
            if reasons:
                head += f"; {len(reasons)} passed through"
            if notes:
                head += "; " + notes[0]
            probe_note = _probe_notes.get(uid, "")
            if probe_note:
                head += "; " + probe_note
            if st.status.startswith(LEGACY_NOTE):
                head = LEGACY_NOTE + ". " + head
            _set(st, "status", head)
            _set(st, "status_level", 'ERROR' if notes else ('WARNING' if reasons or probe_note else 'INFO'))
        finally:
            _busy[0] = False
    return computed


def _set(owner, name, value):
    """Assign only when different (every RNA assignment tags the data as changed)."""
    if getattr(owner, name) != value:
        setattr(owner, name, value)


def evaluate_now(obj):
    """Sync the probe, evaluate the depsgraph and compute ``obj``'s steps (operators, Update,
    headless parameter edits). Outside frame changes and renders only."""
    if not has_stack(obj) or frame_eval.rendering():
        return 0
    own_pieces(obj)
    sync_probe(obj)
    sort_steps(obj)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    return evaluate(obj, depsgraph)


def request_update(obj):
    """A parameter changed: Blender tags the object after this callback and the depsgraph update
    (``on_update``) evaluates the stack with the new value, read from the evaluated object — as
    for Blender's own modifiers, headless scripts see it at the next ``evaluated_depsgraph_get()``
    or ``frame_set``. (Evaluating inside the property callback would read the evaluated copy
    before Blender has synced the new value to it.)"""
    if obj is not None and obj.type == 'MESH' and not _busy[0]:
        obj.update_tag()


# --- apply ----------------------------------------------------------------------------------------


def apply_modifier(obj, index):
    """Bake step ``index`` into the mesh when it is first in Blender's stack (its helper holds
    the result of the plain mesh). Returns ``(level, message)``; raises SmoothError."""
    st = obj.tq_smooth_stack
    mod = st.modifiers[index]
    md = step_modifier(obj, mod)
    if md is None:
        raise smoothing.SmoothError(f"TQ step '{mod.name}' has no Geometry Nodes modifier")
    if obj.modifiers.find(md.name) != 0:
        raise smoothing.SmoothError(f"TQ step '{mod.name}' is not first in the modifier stack: move it to the top "
                                    "to apply it")
    if obj.data.shape_keys is not None:
        raise smoothing.SmoothError("Modifier cannot be applied to a mesh with shape keys")
    evaluate_now(obj)
    if reason(obj, 0):
        raise smoothing.SmoothError(f"TQ step '{mod.name}' fails: {reason(obj, 0)}")
    result = mesh_io.read_positions32(mod.helper.data)
    if len(result) != len(obj.data.vertices):
        raise smoothing.SmoothError(f"TQ step '{mod.name}' has no result for this mesh")
    mesh_io.write_positions32(obj.data, result)
    name = remove_step(obj, index)
    evaluate_now(obj)
    return {'INFO'}, f"Applied modifier '{name}' to the mesh of '{obj.name}'"


def apply_all(obj):
    """Apply every step, top first; refused (nothing changed) unless the steps are the first
    modifiers of the stack and none passes its input through."""
    st = obj.tq_smooth_stack
    rows = steps(obj)
    if len(rows) != len(st.modifiers) or any(row[0] != k for k, row in enumerate(rows)):
        raise smoothing.SmoothError("The TQ steps are not the first modifiers of the stack: move them to the top "
                                    "to apply them")
    if obj.data.shape_keys is not None:
        raise smoothing.SmoothError("Modifier cannot be applied to a mesh with shape keys")
    evaluate_now(obj)
    for k, (_, _, mod, _) in enumerate(rows):
        if reason(obj, k):
            raise smoothing.SmoothError(f"TQ step '{mod.name}' fails: {reason(obj, k)}")
    n = 0
    while st.modifiers:
        apply_modifier(obj, steps(obj)[0][1])
        n += 1
    return {'INFO'}, f"Applied {n} modifier{'s' if n != 1 else ''} to the mesh of '{obj.name}'"


# --- migration ------------------------------------------------------------------------------------


def convert_legacy(obj):
    """A stack saved with the shape-key carrier: remove its result key (and the Basis it
    created), put its steps at the top of the modifier stack (where the key acted), evaluate."""
    st = obj.tq_smooth_stack
    key = obj.data.shape_keys
    if key is not None and st.result_key in key.key_blocks:
        obj.shape_key_remove(key.key_blocks[st.result_key])
    key = obj.data.shape_keys
    if st.created_basis and key is not None and len(key.key_blocks) == 1:
        base = smoothing.read_key(key.reference_key)
        obj.shape_key_remove(key.reference_key)
        mesh_io.write_positions(obj.data, base)
    st.result_key = ""
    st.created_basis = False
    _busy[0] = True
    try:
        for i, mod in enumerate(st.modifiers):
            if step_modifier(obj, mod) is not None:
                continue
            mod.helper = new_helper(obj, mod.name)
            md = obj.modifiers.new(mod.name, 'NODES')
            md.node_group = step_group()
            md.show_in_editmode = False
            _set_input(md, "Helper", mod.helper)
            md.show_viewport = md.show_render = mod.show_viewport
            _move_modifier(obj, len(obj.modifiers) - 1, i)
        _set_input_all(obj)
        st.status = LEGACY_NOTE
    finally:
        _busy[0] = False
    evaluate_now(obj)


def _set_input_all(obj):
    probe = ensure_probe(obj)
    for _, _, _, md in steps(obj):
        _set_input(md, "Probe", probe)


# --- frame_eval client ----------------------------------------------------------------------------


def _stack_objects():
    objs = [ob for ob in bpy.data.objects if ob.type == 'MESH' and len(ob.tq_smooth_stack.modifiers)]
    objs.sort(key=lambda ob: ob.name_full)
    return objs


def _safe(obj, fn, *args):
    try:
        return fn(*args)
    except Exception as ex:  # a handler never raises: the panel shows it
        _reasons[(obj.session_uid, 0)] = f"Internal error: {type(ex).__name__}: {ex}"
        import traceback

        traceback.print_exc()
        return None


def on_frame(scene, depsgraph, ctx):
    for ob in _stack_objects():
        if ob.mode == 'EDIT' or is_legacy(ob):
            continue
        if not ctx.may_write:
            for k in range(len(ob.tq_smooth_stack.modifiers)):
                _reasons[(ob.session_uid, k)] = f"Not evaluated during the render: {ctx.reason}"
            continue
        _safe(ob, evaluate, ob, depsgraph, not ctx.rendering)


def on_update(scene, depsgraph, ctx):
    if _busy[0]:
        return
    touched = set()
    for update in depsgraph.updates:
        ob = update.id
        if isinstance(ob, bpy.types.Object):
            ob = ob.original
            touched.add(ob.session_uid)
            owner = ob.tq_smooth_stack.owner
            if owner is not None:
                touched.add(owner.session_uid)
        elif isinstance(ob, (bpy.types.Mesh, bpy.types.Action, bpy.types.Key)):
            touched.add(None)
    for ob in _stack_objects():
        if ob.mode == 'EDIT' or (ob.session_uid not in touched and None not in touched):
            continue
        if ob.library is not None:
            continue
        if is_legacy(ob):
            _safe(ob, convert_legacy, ob)
            continue
        _safe(ob, prune, ob)
        if not ob.tq_smooth_stack.modifiers:
            continue
        changed = _safe(ob, own_pieces, ob)
        changed = _safe(ob, sync_probe, ob) or changed
        _safe(ob, sort_steps, ob)
        if not changed:
            _safe(ob, evaluate, ob, depsgraph)


def on_reset(kind):
    if kind != 'RENDER_END':
        stop_prefetch()
        _prefetched.clear()
    _memo.clear()
    _last_topology.clear()
    if kind != 'RENDER_END':
        results.clear()
    if kind == 'LOAD':
        _reasons.clear()
        for ob in _stack_objects():
            if is_legacy(ob):
                _safe(ob, convert_legacy, ob)
            else:
                _safe(ob, evaluate_now, ob)
    elif kind == 'UNDO':
        for ob in _stack_objects():
            if not is_legacy(ob):
                _safe(ob, evaluate_now, ob)


def register_handlers():
    frame_eval.add_client(CLIENT, update=on_update, frame=on_frame, reset=on_reset)


def unregister_handlers():
    frame_eval.remove_client(CLIENT)
    stop_prefetch(wait=True)
    _prefetched.clear()
    _last_topology.clear()
    _memo.clear()
    _reasons.clear()
    _probe_notes.clear()
