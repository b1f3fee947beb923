# SPDX-License-Identifier: GPL-3.0-or-later
"""When a step's kept input stands for a new capture (the stage evaluation skipped).

Reading a step's input costs one evaluation of the object's stack (``staging.py``): under a
Subdivision, one more Subdivision (docs/performance.md, *Where the time goes: the TQ stack*). A λ change — the slider
— and a frame whose input does not change with the frame need not pay it: the input is what the
last capture read. The kept input (positions, corners, faces, the captured vertex group) is used
only when nothing it is a function of can have changed since:

* the **fingerprint** (:func:`fingerprint`) of what the modifiers above the step read from the
  object itself — a digest of its mesh (every attribute and shape key, :func:`mesh_fingerprint`),
  every RNA value of each modifier above (its ID properties too; an ID by its ``session_uid``),
  the object's transform, shape-key switches, mode and vertex group names, the view layer and
  the scene's Simplify — equals the one taken with the capture. There is none (always captured)
  for an object with vertex groups (their weights have no array access, and an edit of them
  updates the mesh as a λ change does), a modifier of another kind than
  :data:`READS_ITS_SETTINGS` (physics, bind data, caches, Geometry Nodes other than the TQ steps),
  or one with a setting that is neither a value nor an ID (a curve profile, a falloff curve);
* the steps above hold the results they held at the capture (their digests are compared) and
  none of them was written in this evaluation;
* and, by the **event** that evaluates (:func:`self_only`, :func:`frame_independent`):

  - a depsgraph update (``handlers.on_update``): no ID other than the object, its mesh and shape
    keys (listed whenever Blender re-evaluates the object; the fingerprint checks them) and its
    helpers was updated — an Action, a node group, a texture or another object (anything a
    modifier above may read) sends the step through the capture;
  - a frame change: nothing the input comes from is animated — no F-curve, driver or NLA on the
    object but the TQ steps' own parameters, none on its mesh or shape keys, and no modifier
    above points at another ID (an object that may move, a texture that may be animated).

Never in a render's depsgraph (it has its own visibility switches and evaluates the animation
again), never for :func:`compute.evaluate_now` (Update, operators, undo, load). The same tests,
but the depsgraph's (made afterwards by the update's evaluation), let a parameter's callback
solve ahead in an interactive session (:func:`compute.compute_ahead`).

A reused input is bit for bit the array a capture would read — it is a function of what the
three tests cover — so the result is the capture path's (tested after different histories in
``blender_tests/test_stack_lambda.py``). What the fingerprint does not see would have to change
the evaluated mesh without tagging any ID but the object and without changing an RNA value of
the object or its modifiers; Blender tags the data it changes.
"""

import bpy
import numpy as np

from . import digests, nodes, prefetch, state

#: Modifier kinds whose result is a function of their RNA settings, the IDs they point at and
#: their input only (no bind data, caches, simulation state or time of their own).
READS_ITS_SETTINGS = frozenset({
    'SUBSURF', 'MULTIRES', 'MIRROR', 'ARRAY', 'SOLIDIFY', 'TRIANGULATE', 'WELD', 'DECIMATE', 'REMESH',
    'WIREFRAME', 'SMOOTH', 'LAPLACIANSMOOTH', 'EDGE_SPLIT', 'SCREW', 'SIMPLE_DEFORM', 'CAST', 'DISPLACE',
    'SHRINKWRAP', 'ARMATURE', 'LATTICE', 'CURVE', 'WARP', 'VERTEX_WEIGHT_EDIT', 'VERTEX_WEIGHT_MIX',
    'VERTEX_WEIGHT_PROXIMITY', 'MASK',
})
#: RNA values of a modifier that say nothing about its result (UI state, timings).
_IGNORED = frozenset({"rna_type", "show_expanded", "is_active", "is_override_data", "execution_time",
                      "persistent_uid", "use_pin_to_last", "show_on_cage", "show_in_editmode"})


class Opaque(Exception):
    """A setting the fingerprint cannot compare: always capture."""


def _plain(value):
    if isinstance(value, bpy.types.ID):
        return ("ID", value.session_uid)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (set, frozenset)):
        return tuple(sorted(value))
    to_list = getattr(value, "to_list", None)
    if to_list is not None:  # an ID-property array
        return tuple(to_list())
    to_dict = getattr(value, "to_dict", None)
    if to_dict is not None:  # an ID-property group
        return tuple(sorted((k, _plain(v)) for k, v in to_dict().items()))
    try:
        return tuple(_plain(v) for v in value)  # RNA arrays (vectors, matrices)
    except TypeError:
        raise Opaque(type(value).__name__) from None


def _modifier(md):
    """Every value of ``md`` that may change its result, or :class:`Opaque`."""
    out = [md.type, md.name]
    for prop in md.bl_rna.properties:
        ident = prop.identifier
        if ident in _IGNORED or prop.type == 'COLLECTION':
            continue
        value = getattr(md, ident)
        if prop.type == 'POINTER' and value is not None and not isinstance(value, bpy.types.ID):
            raise Opaque(f"{md.name}.{ident}")
        out.append((ident, _plain(value)))
    if md.type == 'NODES':  # its inputs are ID properties
        out.extend((key, _plain(md[key])) for key in sorted(md.keys()))
    return tuple(out)


#: Attribute data types: (numpy dtype, values per element, the ``foreach_get`` key).
_ATTRIBUTE_TYPES = {
    'FLOAT': (np.float32, 1, "value"), 'INT': (np.int32, 1, "value"), 'BOOLEAN': (np.bool_, 1, "value"),
    'FLOAT_VECTOR': (np.float32, 3, "vector"), 'FLOAT2': (np.float32, 2, "vector"),
    'FLOAT_COLOR': (np.float32, 4, "color"), 'BYTE_COLOR': (np.float32, 4, "color"),
    'INT32_2D': (np.int32, 2, "value"), 'QUATERNION': (np.float32, 4, "value"), 'FLOAT4X4': (np.float32, 16, "value"),
}


def mesh_fingerprint(obj):
    """A digest of the object's own mesh as the modifiers read it — every attribute (positions,
    corners, edges, creases, UVs, …) and every shape key — or None when it cannot be taken: an
    attribute of another type, or vertex groups (Blender has no array access to their weights,
    and a weight edit updates the mesh as a λ change does). The mesh is the cage, often far
    smaller than the evaluated input (27k vertices under 439k)."""
    mesh = obj.data
    if len(obj.vertex_groups):
        return None
    parts = [f"{len(mesh.vertices)} {len(mesh.edges)} {len(mesh.polygons)} {len(mesh.loops)}".encode()]
    for attr in sorted(mesh.attributes, key=lambda a: a.name):
        kind = _ATTRIBUTE_TYPES.get(attr.data_type)
        if kind is None:
            return None
        dtype, width, key = kind
        values = np.empty(len(attr.data) * width, dtype=dtype)
        try:
            attr.data.foreach_get(key, values)
        except (TypeError, RuntimeError):
            return None
        parts += [f"{attr.name} {attr.data_type} {attr.domain}".encode(), values]
    keys = mesh.shape_keys
    if keys is not None:
        parts.append(repr((keys.use_relative, keys.reference_key.name)).encode())
        for kb in keys.key_blocks:
            co = np.empty(3 * len(kb.data), dtype=np.float32)
            kb.data.foreach_get("co", co)
            parts += [repr((kb.name, kb.value, kb.mute, kb.slider_min, kb.slider_max, kb.vertex_group,
                            kb.relative_key.name, kb.interpolation)).encode(), co]
    return digests.digest(*parts)


def fingerprint(obj, depsgraph, position, mesh_digest):
    """What the input of the step modifier at ``position`` reads from ``obj`` besides other IDs'
    data (``mesh_digest``: :func:`mesh_fingerprint`), or None when something cannot be
    fingerprinted."""
    if mesh_digest is None:
        return None
    parts = [mesh_digest, obj.data.session_uid, tuple(tuple(r) for r in obj.matrix_world), obj.mode,
             obj.active_shape_key_index, obj.show_only_shape_key, obj.use_shape_key_edit_mode,
             tuple(vg.name for vg in obj.vertex_groups), depsgraph.scene.name, depsgraph.view_layer.name,
             depsgraph.scene.render.use_simplify, depsgraph.scene.render.simplify_subdivision]
    try:
        for md in obj.modifiers[:position + 1]:
            if md.type not in READS_ITS_SETTINGS and not nodes.is_step_modifier(md):
                return None
            parts.append(_modifier(md) if md != obj.modifiers[position] else (md.name, md.show_viewport))
    except Opaque:
        return None
    return tuple(parts)


def updated_ids(updates):
    """The ``session_uid`` of every ID of the depsgraph ``updates`` but scenes (read at once: an
    update's ID may be removed by what the handler does next, and is then no longer readable)."""
    out = set()
    for update in updates:
        ident = update.id.original if update.id.original is not None else update.id
        if not isinstance(ident, bpy.types.Scene):
            out.add(ident.session_uid)
    return out


def self_only(obj, updated):
    """Whether the IDs ``updated`` (:func:`updated_ids`) are only ``obj``, its mesh and shape keys
    (which Blender lists whenever it re-evaluates the object: :func:`mesh_fingerprint` checks
    them) and its helpers."""
    own = {obj.session_uid, obj.data.session_uid}
    if obj.data.shape_keys is not None:
        own.add(obj.data.shape_keys.session_uid)
    for mod in obj.tq_smooth_stack.modifiers:
        if mod.helper is not None:
            own.add(mod.helper.session_uid)
            own.add(mod.helper.data.session_uid)
    return updated <= own


def frame_independent(obj, position):
    """Whether nothing the input of the step modifier at ``position`` comes from is animated."""
    for owner in (obj.data, obj.data.shape_keys):
        if owner is not None and owner.animation_data is not None:
            ad = owner.animation_data
            if ad.action is not None or len(ad.drivers) or len(ad.nla_tracks):
                return False
    ad = obj.animation_data
    if ad is not None:
        if len(ad.nla_tracks):
            return False
        if any(not path.startswith("tq_smooth_stack.") for path in prefetch.animated_paths(obj)):
            return False
    for md in obj.modifiers[:position]:
        if nodes.is_step_modifier(md):
            continue
        for prop in md.bl_rna.properties:
            if prop.type == 'POINTER' and isinstance(getattr(md, prop.identifier), bpy.types.ID):
                return False
    return True


class Kept:
    """A captured input: what :func:`compute._Run.step` read, and what it was read under."""

    __slots__ = ("above", "cv", "fo", "head", "key", "raw_weights", "topo", "x32")

    def __init__(self, key, above, x32, cv, fo, topo, raw_weights, head):
        self.key, self.above = key, above
        self.x32, self.cv, self.fo, self.topo, self.raw_weights = x32, cv, fo, topo, raw_weights
        self.head = head  # digests.input_digest(topo, x32)


def above(uid, k):
    """The digests of the results the steps above step ``k`` hold (None: passed through)."""
    return tuple((state.memo.get((uid, j)) or (None,))[0] for j in range(k))


def get(uid, k, key):
    """The kept input of step ``k`` of object ``uid`` when it was captured under ``key`` (the
    fingerprint and the vertex group) with the steps above holding what they hold now."""
    kept = state.inputs.get((uid, k))
    if kept is None or key is None or kept.key != key or kept.above != above(uid, k):
        return None
    return kept


def keep(uid, k, key, x32, cv, fo, topo, raw_weights, head):
    if key is None:
        state.inputs.pop((uid, k), None)
    else:
        state.inputs[(uid, k)] = Kept(key, above(uid, k), x32, cv, fo, topo, raw_weights, head)
