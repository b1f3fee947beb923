# SPDX-License-Identifier: GPL-3.0-or-later
"""Skeleton extraction on Blender objects: the rig built from a ``tqlbo.Skeleton`` and the
stepwise task the operator runs (thesis ch. 6; Au et al. 2008; docs/skeleton.md).

No UI and no registration: ``operators/skeleton.py`` calls this module.

* The rig, without bpy: :func:`branches` (maximal paths between junctions and ends; a pure cycle
  is cut at one edge), :func:`bone_chains` (bones along the branches, a hierarchy grown from the
  most central end node), :func:`node_bone_weights` — pure functions, tested without Blender.
* Blender objects: :func:`build_skeleton_mesh` (an edge mesh of the graph),
  :func:`build_armature` (bone chains), parenting with TQ weights (``core/weights.py``), the
  skeleton's vertex → node map or Blender's automatic weights.
* :class:`SkeletonTask` (the contract of ``core/task.py``): one contraction iteration per step
  (``tqlbo.SkeletonContraction``), then one step for surgery and refinement; ``finish`` creates
  the objects. Stepping to the end gives what one ``tqlbo.skeleton`` call gives (the core runs
  the same ``Contraction``), and nothing exists in the scene before ``finish``: a cancelled or
  failed run leaves the mesh and the scene as they were.
"""

import contextlib
import heapq

import bpy
import numpy as np

from . import checks, mesh_io, native
from .task import InputError, Task
from .weights import parent_with_tq_weights

# --- the rig, without bpy ----------------------------------------------------------------------


def branches(n_nodes, edges):
    """Split a skeleton graph into branches: maximal paths whose inner nodes have degree 2.

    Returns ``(paths, cut)``: ``paths`` is a list of node lists (a pure cycle becomes one path
    from a node back to the node before it: its closing edge is cut); ``cut`` lists the cut
    edges ``(a, b)``.
    """
    adj = [[] for _ in range(n_nodes)]
    for a, b in edges:
        adj[int(a)].append(int(b))
        adj[int(b)].append(int(a))
    used = set()
    paths = []
    key = lambda a, b: (min(a, b), max(a, b))  # noqa: E731
    ends = [n for n in range(n_nodes) if len(adj[n]) != 2]
    for s in ends:
        for nb in adj[s]:
            if key(s, nb) in used:
                continue
            path = [s, nb]
            used.add(key(s, nb))
            prev, cur = s, nb
            while len(adj[cur]) == 2:
                nxt = adj[cur][1] if adj[cur][0] == prev else adj[cur][0]
                if key(cur, nxt) in used:
                    break
                used.add(key(cur, nxt))
                path.append(nxt)
                prev, cur = cur, nxt
            paths.append(path)
    cut = []
    # What is left are pure cycles (every node of degree 2): cut each at one edge.
    for s in range(n_nodes):
        for nb in adj[s]:
            if key(s, nb) in used:
                continue
            path = [s]
            prev, cur = s, nb
            used.add(key(s, nb))
            while cur != s:
                path.append(cur)
                nxt = adj[cur][1] if adj[cur][0] == prev else adj[cur][0]
                used.add(key(cur, nxt))
                prev, cur = cur, nxt
            cut.append((path[-1], s))
            paths.append(path)
    return paths, cut


def _path_length(nodes, path):
    p = nodes[path]
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def bone_chains(nodes, edges, bone_length):
    """Lay bones along the branches of a skeleton.

    The branches form a graph between their end nodes; a spanning tree of it, grown from the
    most central end node (the one with the smallest farthest distance), gives the hierarchy.
    A branch outside the tree (it closes a cycle) still gets bones, but its chain is not
    connected at its far end: that is the cut, reported with the pure cycles.

    Returns ``(bones, cuts)``. Each bone is a dict: ``name``, ``head``/``tail`` (node ids),
    ``nodes`` (the skeleton nodes it covers, head to tail), ``parent`` (index or None),
    ``connect``. Each branch is split into ``round(length / bone_length)`` bones (at least 1)
    at the skeleton nodes nearest to equal arc lengths.
    """
    nodes = np.asarray(nodes, dtype=np.float64)
    paths, cuts = branches(len(nodes), edges)
    if not paths:
        return [], cuts
    lengths = [_path_length(nodes, p) for p in paths]
    # Branch graph: end node -> [(branch index, other end)].
    inc = {}
    for bi, p in enumerate(paths):
        inc.setdefault(p[0], []).append((bi, p[-1]))
        inc.setdefault(p[-1], []).append((bi, p[0]))

    def dijkstra(src):
        dist = {src: 0.0}
        heap = [(0.0, src)]
        while heap:
            d, u = heapq.heappop(heap)
            if d > dist.get(u, np.inf):
                continue
            for bi, v in inc.get(u, []):
                nd = d + lengths[bi]
                if nd < dist.get(v, np.inf):
                    dist[v] = nd
                    heapq.heappush(heap, (nd, v))
        return dist

    # One tree per connected component of the skeleton.
    remaining = set(inc)
    order = []  # (branch index, reversed?) in BFS order, plus whether it is a tree branch
    tree = set()
    while remaining:
        comp = set(dijkstra(next(iter(remaining))))
        ecc = {u: max(dijkstra(u).values()) for u in comp} if len(comp) < 400 else {u: 0.0 for u in comp}
        root = min(comp, key=lambda u: (ecc[u], -len(inc[u]), u))
        remaining -= comp
        seen = {root}
        queue = [root]
        done = set()
        while queue:
            u = queue.pop(0)
            for bi, v in sorted(inc[u], key=lambda t: t[0]):
                if bi in done:
                    continue
                done.add(bi)
                rev = paths[bi][0] != u
                if v not in seen:
                    seen.add(v)
                    queue.append(v)
                    tree.add(bi)
                else:
                    # Closes a cycle: its chain hangs from u and stops short of joining v.
                    p = paths[bi][::-1] if rev else paths[bi]
                    cuts.append((p[-2], p[-1]))
                order.append((bi, rev))

    bones = []
    end_bone = {}  # node id -> index of a bone whose tail is that node (tree branches only)
    x_extent = float(np.ptp(nodes[:, 0])) if len(nodes) else 0.0
    counters = {}
    for bi, rev in order:
        path = paths[bi][::-1] if rev else paths[bi]
        seg = np.linalg.norm(np.diff(nodes[path], axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        total = arc[-1]
        k = max(1, round(total / bone_length)) if bone_length > 0 else len(path) - 1
        k = min(k, len(path) - 1)
        splits = [0]
        for q in range(1, k):
            target = total * q / k
            idx = int(np.argmin(np.abs(arc - target)))
            if idx > splits[-1] and idx < len(path) - 1:
                splits.append(idx)
        splits.append(len(path) - 1)
        leaf = len(inc.get(path[-1], [])) == 1 and paths[bi][0] != paths[bi][-1]
        kind = "Limb" if leaf else ("Loop" if bi not in tree else "Spine")
        mid_x = float(nodes[path, 0].mean())
        side = ""
        if x_extent > 0 and abs(mid_x) > 0.1 * x_extent and kind == "Limb":
            side = ".L" if mid_x > 0 else ".R"
        counters[(kind, side)] = counters.get((kind, side), 0) + 1
        base = f"{kind}{counters[(kind, side)]:02d}"
        parent = end_bone.get(path[0])
        for q in range(len(splits) - 1):
            covered = path[splits[q]:splits[q + 1] + 1]
            bones.append({
                "name": f"{base}.{q + 1:03d}{side}",
                "head": covered[0],
                "tail": covered[-1],
                "nodes": covered,
                "parent": parent,
                "connect": parent is not None,
                "branch": bi,
            })
            parent = len(bones) - 1
        if bi in tree or path[-1] not in end_bone:
            end_bone.setdefault(path[-1], parent)
    return bones, cuts


def node_bone_weights(n_nodes, bones):
    """For each skeleton node, ``{bone index: weight}`` summing to 1: the bones covering it,
    equally (a joint node is shared by the bones meeting there)."""
    cover = [[] for _ in range(n_nodes)]
    for bi, b in enumerate(bones):
        for n in b["nodes"]:
            if bi not in cover[n]:
                cover[n].append(bi)
    return [{bi: 1.0 / len(c) for bi in c} for c in cover]


# --- Blender objects --------------------------------------------------------------------------


def link_like(context, obj, source):
    """Link ``obj`` into ``source``'s first collection (else the context's) with its transform."""
    for coll in source.users_collection or (context.collection,):
        coll.objects.link(obj)
        break
    obj.matrix_world = source.matrix_world.copy()


def build_skeleton_mesh(context, source, sk):
    """An edge-only mesh object of the skeleton graph (object space of ``source``)."""
    mesh = bpy.data.meshes.new(f"{source.name}.skeleton")
    mesh.from_pydata([tuple(p) for p in sk.nodes.tolist()], [tuple(e) for e in sk.edges.tolist()], [])
    mesh.update()
    obj = bpy.data.objects.new(mesh.name, mesh)
    link_like(context, obj, source)
    return obj


def build_armature(context, source, sk, bone_length):
    """An Armature object with bone chains along the skeleton's branches; returns (obj, bones, cuts)."""
    bones, cuts = bone_chains(sk.nodes, sk.edges, bone_length)
    arm = bpy.data.armatures.new(f"{source.name}.rig")
    obj = bpy.data.objects.new(arm.name, arm)
    link_like(context, obj, source)
    obj.show_in_front = True
    prev_active = context.view_layer.objects.active
    prev_mode = source.mode
    if prev_mode != 'OBJECT':
        bpy.ops.object.mode_set(mode='OBJECT')
    context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode='EDIT')
    try:
        ebs = []
        for b in bones:
            eb = arm.edit_bones.new(b["name"])
            eb.head = tuple(sk.nodes[b["head"]])
            eb.tail = tuple(sk.nodes[b["tail"]])
            if np.allclose(eb.head, eb.tail):
                eb.tail = tuple(np.asarray(sk.nodes[b["head"]]) + [0.0, 0.0, 1e-3 * max(bone_length, 1e-6)])
            ebs.append(eb)
        for eb, b in zip(ebs, bones):
            if b["parent"] is not None:
                eb.parent = ebs[b["parent"]]
                eb.use_connect = b["connect"] and np.allclose(ebs[b["parent"]].tail, eb.head)
        names = [eb.name for eb in ebs]  # Blender may have renamed duplicates
    finally:
        bpy.ops.object.mode_set(mode='OBJECT')
        context.view_layer.objects.active = prev_active
    for b, name in zip(bones, names):
        b["name"] = name
    return obj, bones, cuts


def parent_with_skeleton_weights(source, arm_obj, sk, bones):
    """Vertex groups named after the bones, weights from the vertex → node map; Armature modifier."""
    weights = node_bone_weights(len(sk.nodes), bones)
    for b in bones:
        if b["name"] in source.vertex_groups:
            source.vertex_groups.remove(source.vertex_groups[b["name"]])
    groups = [source.vertex_groups.new(name=b["name"]) for b in bones]
    vn = sk.vertex_node
    for node in range(len(sk.nodes)):
        verts = np.nonzero(vn == node)[0].tolist()
        if not verts:
            continue
        for bi, w in weights[node].items():
            groups[bi].add(verts, w, 'REPLACE')
    _parent(source, arm_obj)


def _parent(source, arm_obj):
    mod = source.modifiers.new(name="Armature", type='ARMATURE')
    mod.object = arm_obj
    world = source.matrix_world.copy()
    source.parent = arm_obj
    source.matrix_parent_inverse = arm_obj.matrix_world.inverted()
    source.matrix_world = world


def parent_with_automatic_weights(context, source, arm_obj):
    """Blender's own bone-heat weights (``parent_set(type='ARMATURE_AUTO')``)."""
    for o in context.view_layer.objects:
        o.select_set(False)
    source.select_set(True)
    arm_obj.select_set(True)
    with context.temp_override(active_object=arm_obj, object=arm_obj,
                               selected_objects=[source, arm_obj], selected_editable_objects=[source, arm_obj]):
        bpy.ops.object.parent_set(type='ARMATURE_AUTO')


def bbox_diagonal(positions):
    return float(np.linalg.norm(positions.max(axis=0) - positions.min(axis=0))) if len(positions) else 0.0



# --- the task ---------------------------------------------------------------------------------


def summary(obj, sk, made, n_bones, cuts):
    """The report line: components, graph, contraction, holes, bones, cuts, objects made."""
    deg = sk.degrees
    comps = sk.components
    stops = sorted({c["stop"] for c in comps})
    it = max((c["iterations"] for c in comps), default=0)
    ratio = max((c["ratio"] for c in comps), default=0.0)
    holes = sum(c["holes_filled"] for c in comps)
    parts = [
        f"'{obj.name}': {len(comps)} component{'s' if len(comps) != 1 else ''}, {len(sk.nodes)} nodes, "
        f"{len(sk.edges)} edges, {int((deg == 1).sum())} ends, {int((deg >= 3).sum())} junctions, {sk.cycles} cycles",
        f"contracted in {it} iterations to volume ratio {ratio:.1e} (stopped: {', '.join(s.replace('_', ' ') for s in stops)})",
    ]
    if holes:
        parts.append(f"{holes} boundary loop{'s' if holes != 1 else ''} closed virtually")
    if n_bones:
        parts.append(f"{n_bones} bones")
    if cuts:
        parts.append(f"{len(cuts)} cycle{'s' if len(cuts) != 1 else ''} cut at one edge for the armature")
    if made:
        parts.append("created " + ", ".join(f"'{m}'" for m in made))
    return " | ".join(parts)


class SkeletonTask(Task):
    """The skeleton of ``obj`` in steps: ``options`` go to ``tqlbo.SkeletonContraction``
    (``laplacian``, ``max_iterations``, ``volume_ratio``, ``sl``, ``wd``, ``shape_weight``,
    ``sampling_weight``, ``prune``); ``create_mesh``, ``create_armature``, ``bone_length`` (a
    fraction of the bounding-box diagonal) and ``parenting`` ('NONE', 'TQ', 'SKELETON', 'AUTO') say
    what ``finish`` builds. Raises :class:`InputError` for unusable input (nothing created)."""

    def __init__(self, tqlbo, obj, options, create_mesh=True, create_armature=True, bone_length=0.08,
                 parenting='TQ'):
        self.obj = obj
        self.name = obj.name  # for the status line
        mesh = mesh_io.mesh_for_reading(obj)
        self.mesh_name = mesh.name
        if (message := checks.mesh_problem(mesh)) is not None:
            raise InputError(message)
        if parenting not in ('NONE', 'TQ') and not create_armature:
            raise InputError("Parent Mesh needs Armature to be enabled")  # TQ, the default, just has nothing to do
        self.output = dict(create_mesh=create_mesh, create_armature=create_armature, bone_length=bone_length,
                           parenting=parenting)
        self.errors = native.errors(tqlbo)
        self.tqlbo = tqlbo
        self.positions, corner_verts, face_offsets = mesh_io.read_mesh(mesh)
        self.total = int(options["max_iterations"]) + 1  # the contraction's iterations, then surgery
        self.info = None
        self.skeleton = None
        with self._worded():
            self.job = tqlbo.SkeletonContraction(self.positions, corner_verts, face_offsets, **options)

    @contextlib.contextmanager
    def _worded(self):
        """tqlbo's errors as an :class:`InputError` naming the mesh."""
        try:
            yield
        except self.errors as ex:
            raise InputError(f"Mesh '{self.mesh_name}': {ex}") from ex

    @property
    def status(self):
        head = f"Skeleton of '{self.name}': "
        if self.job is not None and self.job.done:
            return head + "surgery and refinement"
        if self.info is None:
            return head + "starting"
        return head + f"contraction iteration {self.info['iteration']}, volume ratio {self.info['ratio']:.1e}"

    def step(self):
        """One contraction iteration, or (once the contraction has stopped) surgery and refinement."""
        with self._worded():
            if not self.job.done:
                self.job.step()
                self.info = self.job.progress()
                self.done = self.total - 1 if self.job.done else min(self.job.iteration, self.total - 1)
            else:
                self.skeleton = self.job.finish()
                self.job = None
                self.done = self.total
        return self.finished

    def finish(self, context=None):
        """Create the skeleton mesh, the armature and the parenting; returns the report."""
        assert self.finished
        context = context or bpy.context
        obj = self.obj
        try:
            _ = obj.name  # raises ReferenceError once the object is gone
        except ReferenceError:
            raise InputError("The mesh object was removed during the extraction") from None
        sk = self.skeleton
        made = []
        if self.output["create_mesh"]:
            made.append(build_skeleton_mesh(context, obj, sk).name)
        cuts = []
        n_bones = 0
        if self.output["create_armature"] and len(sk.edges):
            if obj.mode != 'OBJECT':
                bpy.ops.object.mode_set(mode='OBJECT')
            length = self.output["bone_length"] * bbox_diagonal(self.positions)
            arm_obj, bones, cuts = build_armature(context, obj, sk, length)
            n_bones = len(bones)
            made.append(arm_obj.name)
            if self.output["parenting"] == 'SKELETON':
                parent_with_skeleton_weights(obj, arm_obj, sk, bones)
            elif self.output["parenting"] == 'AUTO':
                parent_with_automatic_weights(context, obj, arm_obj)
            elif self.output["parenting"] == 'TQ':
                try:
                    parent_with_tq_weights(context, self.tqlbo, [obj], arm_obj)
                except ValueError as ex:  # the objects made so far stay: the report says why the parenting failed
                    return {'WARNING'}, summary(obj, sk, made, n_bones, cuts) + f" | not parented: {ex}"
            context.view_layer.objects.active = obj
        return {'INFO'}, summary(obj, sk, made, n_bones, cuts)

    def cancel(self):
        self.job = None
        self.skeleton = None
