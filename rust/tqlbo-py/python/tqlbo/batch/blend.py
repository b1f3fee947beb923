# SPDX-License-Identifier: GPL-3.0-or-later
"""The batch tools on .blend files, through Blender's Python API (the ``bpy`` module, or the
Blender application: ``blender -b --python-expr``, see docs/batch.md).

For each input: open it (``wm.open_mainfile``), take the mesh objects whose names match the
``objects`` fnmatch pattern, process each mesh datablock once (linked duplicates share it), and
save a copy to the output (``wm.save_as_mainfile(copy=True)`` to a temporary .blend, then
renamed): the input file is never written.

* smooth / enhance: the vertex positions (and the shape-key Basis when the mesh has keys, so
  the result survives edit mode) are replaced by ``tqlbo.smooth``'s;
* family: one shape key per λ (``TQ λ=…``, relative to the Basis, value 0), as the add-on's
  Family of Shapes does;
* check: a JSON report per file (the file itself is not saved).

``vertex_group`` (``--vertex_group NAME``, ``!NAME`` to invert): each object's weights from that
group (0 outside it: pinned), as the add-on's Vertex Group field; an object without the group is
an error row naming it.

What is processed (issue 21) — by default **each object as Blender evaluates and renders it**:
its modifiers applied, TQ stacks included, each object's evaluated mesh made its own mesh
(``bpy.data.meshes.new_from_object``) with the modifiers removed, then processed — so the output
shows the batch's result, not a stack recomputed on top of it. The TQ stacks are evaluated by the
TQ Laplacian add-on itself (:func:`tq_stack`: the installed extension is enabled in this Blender
and evaluates its stacks when the file is opened; no second implementation). Without the
extension installed, a stack shows the result saved in the file (the row's message says so).
Objects in no scene are linked to it for the evaluation only. Why the default: a .blend is
what it renders; processing the base mesh under a stack would be hidden by the stack.

``base_mesh`` (``--base-mesh``): process each mesh datablock's own data once (linked duplicates
share it) and keep the modifiers; the stacks are then re-evaluated on the new mesh before saving.

The hidden helper objects of TQ stacks (and the probes of earlier versions) are never inputs,
whatever ``objects`` matches.

Positions go through Blender's float32 storage, so results equal ``tqlbo.smooth`` of the
float32 positions to float32 rounding.
"""

from __future__ import annotations

import fnmatch
from pathlib import Path

import numpy as np


def _read(mesh):
    n, c, f = len(mesh.vertices), len(mesh.loops), len(mesh.polygons)
    pos = np.empty(n * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", pos)
    cv = np.empty(c, dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", cv)
    fo = np.empty(f + 1, dtype=np.int32)
    mesh.polygons.foreach_get("loop_start", fo[:-1])
    fo[-1] = c
    return pos.reshape(-1, 3).astype(np.float64), cv, fo


def _write(mesh, positions):
    flat = np.ascontiguousarray(positions, dtype=np.float32).ravel()
    mesh.vertices.foreach_set("co", flat)
    if mesh.shape_keys is not None:
        mesh.shape_keys.reference_key.data.foreach_set("co", flat)
    mesh.update()


def group_weights(obj, mesh, spec):
    """(N,) weights of vertex group ``spec`` of ``obj`` (``!NAME``: 1 − weight), 0 outside it;
    None when ``spec`` is empty."""
    if not spec:
        return None
    invert = spec.startswith("!")
    name = spec[1:] if invert else spec
    group = obj.vertex_groups.get(name)
    if group is None:
        from .io import MeshFileError

        raise MeshFileError(f"object {obj.name!r} has no vertex group {name!r}")
    w = np.zeros(len(mesh.vertices))
    gi = group.index
    for v in mesh.vertices:
        for g in v.groups:
            if g.group == gi:
                w[v.index] = g.weight
    return 1.0 - w if invert else w


def is_tq_helper(obj):
    """A hidden object of a TQ stack: a step's helper (marked ``tq_role``; earlier versions: it
    points at its owner) or an earlier version's probe. Read through RNA when the add-on is
    registered, through the ID properties otherwise."""
    if obj.get("tq_role") in ("HELPER", "PROBE"):
        return True
    st = getattr(obj, "tq_smooth_stack", None)
    if st is None:
        st = obj.get("tq_smooth_stack")
        return bool(st) and st.get("owner") is not None
    return st.owner is not None


def matching_objects(bpy, pattern):
    """The mesh objects whose names match (helpers of TQ stacks never), in name order."""
    return sorted((obj for obj in bpy.data.objects
                   if obj.type == "MESH" and fnmatch.fnmatchcase(obj.name, pattern) and not is_tq_helper(obj)),
                  key=lambda o: o.name)


def matching_meshes(bpy, pattern):
    """``[(mesh, [object names])]`` of the mesh objects whose names match, each mesh once."""
    seen = {}
    for obj in matching_objects(bpy, pattern):
        seen.setdefault(obj.data.name, (obj.data, []))[1].append(obj.name)
    return list(seen.values())


def tq_stack(bpy):
    """The TQ Laplacian add-on's stack package (``<add-on>.core.stack``), the installed extension
    enabled in this Blender first; None when it is not installed here."""
    import importlib

    import addon_utils

    for mod in addon_utils.modules():
        name = mod.__name__
        if name == "tq_laplacian" or name.endswith(".tq_laplacian"):
            if not addon_utils.check(name)[1]:
                addon_utils.enable(name, default_set=False)
            try:
                return importlib.import_module(f"{name}.core.stack")
            except ImportError:
                return None
    return None


def _stacked(obj, stack):
    return stack is not None and stack.has_stack(obj)


def evaluated_meshes(bpy, objects, stack):
    """Make each of ``objects`` hold its evaluated mesh (modifiers and TQ stacks applied, the
    modifiers removed, the stacks' helpers too); ``[(mesh, [object name])]``."""
    scene = bpy.context.scene
    view = bpy.context.view_layer
    linked = [obj for obj in objects if view.objects.get(obj.name) is None]
    for obj in linked:
        scene.collection.objects.link(obj)
    for obj in objects:
        if _stacked(obj, stack):
            stack.evaluate_now(obj)
    dg = bpy.context.evaluated_depsgraph_get()
    made = [(obj, bpy.data.meshes.new_from_object(obj.evaluated_get(dg), preserve_all_data_layers=True, depsgraph=dg))
            for obj in objects]
    for obj, mesh in made:
        old = obj.data
        obj.modifiers.clear()
        obj.data = mesh
        if _stacked(obj, stack):
            stack.prune(obj)  # the steps' node modifiers are gone: entries and helpers go too
        if old.users == 0:
            name = old.name
            bpy.data.meshes.remove(old)
            mesh.name = name
    for obj in linked:
        scene.collection.objects.unlink(obj)
    if stack is not None:
        stack.remove_orphans()
    return [(mesh, [obj.name]) for obj, mesh in made]


def import_bpy():
    """``import bpy`` in a fresh worker process spawned from a bpy session.

    The spawned process inherits the parent's ``sys.path``, which then holds Blender's own
    ``scripts/modules`` — with a pure-Python ``bpy`` package that needs the ``_bpy`` built into
    Blender — before the folder of the ``bpy`` extension module. Put the folder that holds the
    compiled module first, then import."""
    import sys

    if "bpy" in sys.modules:
        return sys.modules["bpy"]
    for entry in list(sys.path):
        d = Path(entry or ".") / "bpy"
        if d.is_dir() and (any(d.glob("__init__*.so")) or any(d.glob("__init__*.pyd"))):
            sys.path.remove(entry)
            sys.path.insert(0, entry)
            break
    import bpy

    return bpy


def run_blend(job):
    import tqlbo

    bpy = import_bpy()

    from .io import MeshFileError, atomic_path, validate, write_json
    from .tools import check_mesh, family_lambdas, family_member_names, native_errors

    src = Path(job["input"])  # jobs.run_job checked it is readable before hashing it
    base_mesh = bool(job.get("base_mesh"))
    stack = tq_stack(bpy)
    try:
        bpy.ops.wm.open_mainfile(filepath=str(src), load_ui=False)
    except RuntimeError as ex:
        raise MeshFileError(f"{src}: Blender cannot open it: {str(ex).strip()}") from None
    objects = matching_objects(bpy, job.get("objects") or "*")
    if not objects:
        raise MeshFileError(f"{src}: no mesh object matches {job.get('objects')!r}")
    note = ""
    if stack is None and any(o.get("tq_smooth_stack") for o in objects):
        note = "; TQ stacks with the results saved in the file (the TQ Laplacian extension is not installed here)"
    targets = matching_meshes(bpy, job.get("objects") or "*") if base_mesh else evaluated_meshes(bpy, objects, stack)
    tool, params = job["tool"], dict(job["params"])
    nv = nf = 0
    checks = {}
    for mesh, names in targets:
        p, cv, fo = _read(mesh)
        from .io import Mesh

        where = f"{src}: object {names[0]!r} (mesh {mesh.name!r})"
        validate(Mesh(p, cv, fo), where)
        nv, nf = nv + len(p), nf + len(fo) - 1
        try:
            weights = group_weights(bpy.data.objects[names[0]], mesh, job.get("vertex_group"))
        except MeshFileError as ex:
            raise MeshFileError(f"{src}: {ex}") from None
        wkw = {} if weights is None else {"weights": weights}
        try:
            if tool in ("smooth", "enhance"):
                _write(mesh, tqlbo.smooth(p, cv, fo, **params, **wkw))
            elif tool == "family":
                kw = dict(params)
                start, end, steps = kw.pop("lambda_start"), kw.pop("lambda_end"), int(kw.pop("steps"))
                sm = tqlbo.Smoother(p, cv, fo, laplacian=kw.pop("laplacian"))
                obj = bpy.data.objects[names[0]]
                if mesh.shape_keys is None:
                    obj.shape_key_add(name="Basis", from_mix=False)
                lambdas = family_lambdas(start, end, steps)
                for lam, name in zip(lambdas, family_member_names(lambdas, prefix="TQ λ="), strict=True):
                    key = mesh.shape_keys.key_blocks.get(name) or obj.shape_key_add(name=name, from_mix=False)
                    key.relative_key = mesh.shape_keys.reference_key
                    key.value = 0.0
                    out = sm.smooth(p, lambda_factor=lam, **kw, **wkw)
                    key.data.foreach_set("co", np.ascontiguousarray(out, dtype=np.float32).ravel())
            elif tool == "check":
                checks[mesh.name] = {"objects": names, **check_mesh(tqlbo, Mesh(p, cv, fo))}
        except native_errors(tqlbo) as ex:
            raise type(ex)(f"{where}: {ex}") from None
    out = Path(job["output"])
    if tool == "check":
        write_json(out, {"input": str(src), "meshes": checks})
        ok = all(c["ok"] for c in checks.values())
        return {"outputs": [str(out)], "vertices": nv, "faces": nf, "status": "ok" if ok else "failed",
                "message": f"{len(checks)} meshes checked" + ("" if ok else "; FAILED")}
    if base_mesh:
        for obj in objects:
            if _stacked(obj, stack) and bpy.context.view_layer.objects.get(obj.name) is not None:
                stack.evaluate_now(obj)  # the stack on the new base mesh, saved with it
    with atomic_path(out) as tmp:
        bpy.ops.wm.save_as_mainfile(filepath=str(tmp), copy=True, compress=False)
    objs = sum(len(n) for _, n in targets)
    what = "base meshes" if base_mesh else "evaluated meshes"
    return {"outputs": [str(out)], "vertices": nv, "faces": nf,
            "message": f"{len(targets)} {what} ({objs} objects){note}"}
