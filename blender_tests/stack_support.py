# SPDX-License-Identifier: GPL-3.0-or-later
"""The TQ stack's reference: a chain of Blender modifiers and TQ steps done by hand — Blender's
modifiers evaluated on scratch objects, each TQ step a direct ``tqlbo.smooth`` of the positions so
far — independent of the add-on's own evaluation."""

import numpy as np
from smooth_support import positions32, topology


def hand_chain(bpy, tqlbo, mesh, chain):
    """``chain`` done by hand on a copy of ``mesh``: ``('SUBSURF', levels)`` / ``('MIRROR', None)``
    evaluated by Blender on a scratch object, ``('TQ', lambda_factor)`` a direct ``tqlbo.smooth``
    (λ border 0, one iteration, volume preserved) of the positions so far, stored as float32 as a
    mesh holds them. Returns the positions (float32)."""
    mesh = mesh.copy()
    if mesh.shape_keys is not None:
        raise ValueError("hand_chain: a mesh without shape keys")
    for what, value in chain:
        if what == 'TQ':
            p = positions32(mesh).astype(np.float64)
            cv, fo = topology(mesh)
            out = tqlbo.smooth(p, cv, fo, lambda_factor=value, lambda_border=0.0, iterations=1,
                               use_volume_preserve=True).astype(np.float32)
            mesh.attributes["position"].data.foreach_set("vector", out.ravel())
            mesh.update()
            continue
        ob = bpy.data.objects.new("hand", mesh)
        bpy.context.collection.objects.link(ob)
        md = ob.modifiers.new(what, what)
        if what == 'SUBSURF':
            md.levels = value
        else:
            md.use_mirror_merge = False
        dg = bpy.context.evaluated_depsgraph_get()
        new = bpy.data.meshes.new_from_object(ob.evaluated_get(dg), depsgraph=dg)
        bpy.data.objects.remove(ob)
        bpy.data.meshes.remove(mesh)
        mesh = new
    out = positions32(mesh).copy()
    bpy.data.meshes.remove(mesh)
    return out


def build_chain(bpy, obj, chain):
    """The same chain as modifiers of ``obj`` (active): Blender's modifiers and TQ steps, in order."""
    bpy.context.view_layer.objects.active = obj
    for what, value in chain:
        if what == 'TQ':
            assert bpy.ops.object.tq_stack_add(kind='SMOOTH' if value > 0 else 'ENHANCE') == {'FINISHED'}
            mod = obj.tq_smooth_stack.modifiers[-1]
            mod.lambda_factor, mod.lambda_border, mod.iterations, mod.use_volume_preserve = value, 0.0, 1, True
        else:
            md = obj.modifiers.new(what, what)
            if what == 'SUBSURF':
                md.levels = value
            else:
                md.use_mirror_merge = False


def chain_of(obj):
    """The chain ``obj``'s modifier stack is now (for :func:`hand_chain`)."""
    steps = {}
    for mod in obj.tq_smooth_stack.modifiers:
        for md in obj.modifiers:
            if md.type == 'NODES' and md.name == mod.name:
                steps[md.name] = mod.lambda_factor
    chain = []
    for md in obj.modifiers:
        if md.name in steps:
            chain.append(('TQ', steps[md.name]))
        elif md.type == 'SUBSURF':
            chain.append(('SUBSURF', md.levels))
        elif md.type == 'MIRROR':
            chain.append(('MIRROR', None))
        else:
            raise ValueError(f"chain_of: {md.type}")
    return chain


def evaluated(bpy, obj):
    dg = bpy.context.evaluated_depsgraph_get()
    return positions32(obj.evaluated_get(dg).data).copy()


def diag(p):
    return float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))


def assert_shows_its_chain(bpy, tqlbo, obj, what, tol=1e-5):
    """The evaluated ``obj`` equals its own stack done by hand within ``tol`` of the diagonal."""
    got = evaluated(bpy, obj)
    want = hand_chain(bpy, tqlbo, obj.data, chain_of(obj))
    assert got.shape == want.shape, what
    err = np.abs(got - want).max() / diag(want)
    assert err < tol, f"{what}: {err:.2e} of the diagonal"
    return got


def tq_data_counts(bpy):
    """(helper objects, helper meshes, step node groups in use, probe objects) left in the file."""
    helpers = [o for o in bpy.data.objects if o.get("tq_role") == 'HELPER' or o.name.startswith("TQ Helper")]
    meshes = [m for m in bpy.data.meshes if m.name.startswith("TQ Helper")]
    probes = [o for o in bpy.data.objects if o.name.startswith("TQ Probe")]
    return len(helpers), len(meshes), probes
