# SPDX-License-Identifier: GPL-3.0-or-later
"""TQ Weights: parent meshes to an armature with automatic weights computed by
``tqlbo.skin_weights`` (heat diffusion on the TQ operator, docs/skeleton.md, *Weights*).

No UI and no registration: ``operators/weights.py`` (Ctrl+P → With TQ Weights) and the
skeleton's ``parenting='TQ'`` call :func:`parent_with_tq_weights`.

What it does, as Ctrl+P → With Automatic Weights does:

* one vertex group per **deform** bone, named after it; a group of that name the mesh already
  has keeps its place and gets its weights replaced (Blender's convention; the report says so);
  the mesh's other groups are untouched;
* the parenting itself is Blender's own ``parent_set(type='ARMATURE')``: the Armature modifier
  where Ctrl+P puts it (at the end of the stack; one already on this armature is reused), the
  parent and its inverse exactly as Ctrl+P sets them;
* the Armature modifier gets *Preserve Volume* (Blender's dual-quaternion skinning): with our
  weights it kept the volume of a 75° bend better than linear blend skinning on 4 of the 5
  models of scripts/bench_weights.py and lowered the stretch on 3 (docs/skeleton.md, *Weights*).

Every weight is computed (for every mesh) before anything changes, so a failure leaves the
scene as it was. The mesh's own coordinates (object space, the armature's rest bones mapped
into it) are what is weighted, as Blender's bone heat does.
"""

import bpy
import numpy as np

from . import checks, mesh_io, native


def deform_bones(arm_obj):
    """The armature's bones that deform (``use_deform``), in the armature's order."""
    return [b for b in arm_obj.data.bones if b.use_deform]


def bone_segments(arm_obj, mesh_obj, bones):
    """``(heads, tails)``, (B, 3) float64: the bones at rest in ``mesh_obj``'s object space."""
    m = mesh_obj.matrix_world.inverted() @ arm_obj.matrix_world
    heads = np.array([tuple(m @ b.head_local) for b in bones], dtype=np.float64).reshape(-1, 3)
    tails = np.array([tuple(m @ b.tail_local) for b in bones], dtype=np.float64).reshape(-1, 3)
    return heads, tails


def compute(tqlbo, mesh_obj, arm_obj, bones, max_influences=4, progress=None):
    """(N, B) float32 weights of ``mesh_obj`` for ``bones``; raises ``ValueError`` (a message for
    the report) or tqlbo's errors."""
    mesh = mesh_io.mesh_for_reading(mesh_obj)
    if len(mesh.vertices) == 0:
        raise ValueError(f"Mesh '{mesh.name}' is empty")
    positions, corner_verts, face_offsets = mesh_io.read_mesh(mesh)
    if (message := checks.coordinates_problem(mesh.name, positions)) is not None:
        raise ValueError(message)
    heads, tails = bone_segments(arm_obj, mesh_obj, bones)
    return tqlbo.skin_weights(positions, corner_verts, face_offsets, heads, tails, max_influences=max_influences,
                              progress=progress)


def write_groups(mesh_obj, names, weights):
    """One vertex group per name with the weights' column (0 = not in the group); existing
    groups of those names keep their place and are emptied and refilled. Returns the names that
    were replaced.

    New groups are written in bulk: a float point attribute per bone (``foreach_set``), turned
    into a vertex group by Blender's own ``geometry.attribute_convert(mode='VERTEX_GROUP')``,
    which keeps only the non-zero weights, exactly. While it runs the object is hidden from the
    viewport (``hide_viewport``; it and the selection restored after): ``bpy.ops`` evaluates the view layer around every
    call, and a mesh in the depsgraph then shares its deform weights with its evaluated copy, so
    each conversion copied all the groups written so far. Measured on the 59k-vertex camel with
    53 bones (228k weights, load ~7): one ``VertexGroup.add`` per weight 2.5 s, the conversion
    while visible 1.7 s, hidden 0.35 s (bench_weights.py's write column has the figures at
    rest). A bmesh deform layer is not used: its round trip changes the mesh's attributes (it
    drops an all-zero ``material_index``). Groups that already exist are refilled one
    ``VertexGroup.add`` per weight (all weights of exactly 1 in one call), as before."""
    n = weights.shape[0]
    replaced = [name for name in names if name in mesh_obj.vertex_groups]
    fresh = [(b, name) for b, name in enumerate(names) if name not in mesh_obj.vertex_groups]
    everyone = list(range(n))
    for b, name in enumerate(names):
        vg = mesh_obj.vertex_groups.get(name)
        if vg is None:
            continue
        vg.remove(everyone)
        column = weights[:, b]
        idx = np.flatnonzero(column > 0.0)
        ones = idx[column[idx] == 1.0]
        if len(ones):
            vg.add(ones.tolist(), 1.0, 'REPLACE')
        add = vg.add
        rest = idx[column[idx] != 1.0]
        for i, w in zip(rest.tolist(), column[rest].tolist()):
            add((i,), w, 'REPLACE')
    if fresh:
        _convert_columns(mesh_obj, [(np.ascontiguousarray(weights[:, b], dtype=np.float32), name) for b, name in fresh])
    return replaced


def _convert_columns(mesh_obj, columns):
    """New vertex groups ``name`` from ``(column, name)`` pairs through float point attributes
    and Blender's ``attribute_convert`` (see :func:`write_groups`), in order, at the end."""
    me = mesh_obj.data
    temp = "tq_weights_column"
    while temp in me.attributes:
        temp += "_"
    hidden, selected = mesh_obj.hide_viewport, mesh_obj.select_get()
    active = me.attributes.active.name if me.attributes.active is not None else None
    mesh_obj.hide_viewport = True
    try:
        with bpy.context.temp_override(object=mesh_obj, active_object=mesh_obj):
            for column, name in columns:
                attr = me.attributes.new(temp, 'FLOAT', 'POINT')
                attr.data.foreach_set("value", column)
                me.attributes.active = attr
                bpy.ops.geometry.attribute_convert(mode='VERTEX_GROUP')
                mesh_obj.vertex_groups[-1].name = name
    finally:
        mesh_obj.hide_viewport = hidden
        mesh_obj.select_set(selected)  # hiding deselects
        if temp in me.attributes:  # a failed conversion leaves no attribute behind
            me.attributes.remove(me.attributes[temp])
        if active is not None and active in me.attributes:
            me.attributes.active = me.attributes[active]


def parent(context, meshes, arm_obj, preserve_volume=True):
    """Blender's ``parent_set(type='ARMATURE')`` of ``meshes`` to ``arm_obj`` (no new groups),
    then *Preserve Volume* on their Armature modifiers of ``arm_obj``."""
    objs = list(meshes) + [arm_obj]
    with context.temp_override(active_object=arm_obj, object=arm_obj, selected_objects=objs,
                               selected_editable_objects=objs):
        bpy.ops.object.parent_set(type='ARMATURE', keep_transform=False)
    for obj in meshes:
        for mod in obj.modifiers:
            if mod.type == 'ARMATURE' and mod.object == arm_obj:
                mod.use_deform_preserve_volume = preserve_volume


def parent_with_tq_weights(context, tqlbo, meshes, arm_obj, max_influences=4):
    """Weights for every mesh first, then groups and parenting; returns the report text.
    Raises ``ValueError`` (no deform bones, an empty mesh, a bad coordinate) or tqlbo's errors
    before anything changed."""
    bones = deform_bones(arm_obj)
    if not bones:
        raise ValueError(f"Armature '{arm_obj.name}' has no deform bones")
    meshes = list(meshes)
    if not meshes:
        raise ValueError("No mesh selected to parent to the armature")
    wm = context.window_manager if context.window is not None else None
    if wm is not None:
        wm.progress_begin(0, len(meshes))
    try:
        computed = []
        for k, obj in enumerate(meshes):
            def progress(info, k=k):
                if wm is not None:
                    wm.progress_update(k + info["fraction"])
            try:
                computed.append(compute(tqlbo, obj, arm_obj, bones, max_influences, progress))
            except native.errors(tqlbo) as ex:
                text = str(ex)
                raise ValueError(text if text.startswith("Mesh '") else f"Mesh '{obj.name}': {text}") from ex
    finally:
        if wm is not None:
            wm.progress_end()
    for obj in meshes:
        if obj.mode != 'OBJECT':
            with context.temp_override(active_object=obj, object=obj):
                bpy.ops.object.mode_set(mode='OBJECT')
    names = [b.name for b in bones]
    replaced = set()
    for obj, w in zip(meshes, computed, strict=True):
        replaced.update(write_groups(obj, names, w))
    parent(context, meshes, arm_obj)
    n_vertices = sum(w.shape[0] for w in computed)
    text = (f"Parented {', '.join(repr(o.name) for o in meshes)} to '{arm_obj.name}' with TQ weights: "
            f"{len(bones)} deform bones, {n_vertices} vertices, at most {max_influences} bones per vertex")
    if replaced:
        text += f"; replaced the weights of {len(replaced)} existing group{'s' if len(replaced) != 1 else ''} named after bones"
    return text
