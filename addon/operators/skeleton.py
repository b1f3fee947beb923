# SPDX-License-Identifier: GPL-3.0-or-later
"""Skeleton: extract a curve skeleton by Laplacian contraction and build an edge mesh and an
Armature from it (thesis ch. 6; Au et al. 2008).

Operators
* ``object.tq_skeleton`` — skeleton of the active mesh: (a) an edge-mesh object of the
  skeleton graph, (b) an Armature whose bone chains follow the skeleton's branches (a cycle is
  cut at one edge, and the report says so), optionally (c) the mesh parented to it with
  weights from the skeleton's vertex → node map or Blender's automatic weights. Invoked from
  the UI it runs modally — one contraction iteration per timer tick, with a progress bar and
  status text, Esc cancels and leaves the scene untouched. ``execute()`` (headless, the redo
  panel) runs the same pipeline in one call.
* ``object.tq_skeleton_preview`` — a copy of the mesh contracted by N iterations, like the
  contraction viewer of the thesis's sjSkeletonizer (Fig. 6-5 b).

The rig is built by the pure functions below (``branches``, ``bone_chains``, ``node_bone_weights``)
so that they can be tested without Blender's UI.
"""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty
from bpy.types import Operator

from ..core import checks, native
from ..core.schema import laplacian_property

PARENTING = (
    ('NONE', "None", "Do not parent the mesh"),
    ('SKELETON', "Skeleton Regions",
     "Parent with weights from the skeleton's vertex → node map (each vertex follows the bones of its node)"),
    ('AUTO', "Automatic Weights", "Parent with Blender's automatic (bone heat) weights"),
)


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
    import numpy as np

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
    import heapq

    import numpy as np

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


def _skeleton_options(op):
    return dict(laplacian=op.laplacian, max_iterations=op.max_iterations, volume_ratio=op.volume_ratio,
                sl=op.sl, wd=op.wd, shape_weight=op.shape_weight, sampling_weight=op.sampling_weight,
                prune=op.prune)


def _link_like(context, obj, source):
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
    _link_like(context, obj, source)
    return obj


def build_armature(context, source, sk, bone_length):
    """An Armature object with bone chains along the skeleton's branches; returns (obj, bones, cuts)."""
    import numpy as np

    bones, cuts = bone_chains(sk.nodes, sk.edges, bone_length)
    arm = bpy.data.armatures.new(f"{source.name}.rig")
    obj = bpy.data.objects.new(arm.name, arm)
    _link_like(context, obj, source)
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
    import numpy as np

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
    import numpy as np

    return float(np.linalg.norm(positions.max(axis=0) - positions.min(axis=0))) if len(positions) else 0.0


class _SkeletonProps:
    laplacian: laplacian_property("Operator used for the contraction, recomputed every iteration")
    max_iterations: IntProperty(name="Max Iterations", default=30, min=1, max=200,
                                description="Stop contracting after this many iterations")
    volume_ratio: FloatProperty(name="Volume Ratio", default=1e-5, min=0.0, max=0.5, precision=6, step=1,
                                description="Stop when the volume has shrunk to this fraction of the original")
    sl: FloatProperty(name="Contraction Growth", default=2.0, min=1.0, max=10.0,
                      description="Factor S_L by which the contraction weight grows every iteration")
    wd: FloatProperty(name="Normal Constraint", default=0.0, min=0.0, max=100.0,
                      description="Weight of the thesis's plane constraint (eq. 6-3): vertices prefer to move along "
                                  "their normals. 0 = off (measured not to help once nodes are centred)")
    shape_weight: FloatProperty(name="Shape Cost", default=0.1, min=0.0, max=10.0,
                                description="Surgery: weight of the shape cost (distance to the incident edge lines)")
    sampling_weight: FloatProperty(name="Sampling Cost", default=1.0, min=0.0, max=10.0,
                                   description="Surgery: weight of the sampling cost (keeps nodes evenly spaced)")
    prune: BoolProperty(name="Prune Twigs", default=True,
                        description="Merge branches shorter than the local radius into their junction")


class OBJECT_OT_tq_skeleton(_SkeletonProps, Operator):
    """Extract the curve skeleton of the active mesh by Laplacian contraction and build an edge mesh and an armature from it"""

    bl_idname = "object.tq_skeleton"
    bl_label = "TQ Laplacian: Skeleton"
    bl_options = {'REGISTER', 'UNDO'}

    create_mesh: BoolProperty(name="Skeleton Mesh", default=True, description="Create an edge-mesh object of the skeleton")
    create_armature: BoolProperty(name="Armature", default=True,
                                  description="Create an armature whose bones follow the skeleton's branches")
    bone_length: FloatProperty(name="Bone Length", default=0.08, min=0.0, max=1.0, subtype='FACTOR',
                               description="Target bone length as a fraction of the object's size (0: one bone per skeleton edge)")
    parenting: EnumProperty(name="Parent Mesh", items=PARENTING, default='NONE',
                            description="Parent the mesh to the new armature")

    _timer = None
    _job = None

    @classmethod
    def poll(cls, context):
        return checks.poll_active_mesh(cls, context)

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        col = layout.column(heading="Contraction")
        for p in ("laplacian", "max_iterations", "volume_ratio", "sl", "wd"):
            col.prop(self, p)
        col = layout.column(heading="Surgery")
        for p in ("shape_weight", "sampling_weight", "prune"):
            col.prop(self, p)
        col = layout.column(heading="Output")
        col.prop(self, "create_mesh")
        col.prop(self, "create_armature")
        sub = col.column()
        sub.active = self.create_armature
        sub.prop(self, "bone_length")
        sub.prop(self, "parenting")

    # -- shared steps --

    def _prepare(self, context):
        """(obj, arrays, tqlbo) or a report message."""
        from ..core import mesh_io

        obj = context.active_object
        mesh = mesh_io.mesh_for_reading(obj)
        if (message := checks.mesh_problem(mesh)) is not None:
            return message
        try:
            tqlbo = native.load()
        except native.NativeUnavailable as ex:
            return str(ex)
        if self.parenting != 'NONE' and not self.create_armature:
            return "Parent Mesh needs Armature to be enabled"
        return obj, mesh_io.read_mesh(mesh), tqlbo

    def _build(self, context, obj, positions, sk):
        made = []
        if self.create_mesh:
            made.append(build_skeleton_mesh(context, obj, sk).name)
        cuts = []
        n_bones = 0
        if self.create_armature and len(sk.edges):
            if obj.mode != 'OBJECT':
                bpy.ops.object.mode_set(mode='OBJECT')
            length = self.bone_length * bbox_diagonal(positions)
            arm_obj, bones, cuts = build_armature(context, obj, sk, length)
            n_bones = len(bones)
            made.append(arm_obj.name)
            if self.parenting == 'SKELETON':
                parent_with_skeleton_weights(obj, arm_obj, sk, bones)
            elif self.parenting == 'AUTO':
                parent_with_automatic_weights(context, obj, arm_obj)
            context.view_layer.objects.active = obj
        return self._summary(obj, sk, made, n_bones, cuts)

    def _summary(self, obj, sk, made, n_bones, cuts):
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

    def _fail(self, obj, tqlbo, ex):
        name = obj.data.name if obj is not None else "?"
        self.report({'ERROR'}, f"Mesh '{name}': {ex}")
        return {'CANCELLED'}

    # -- one call (headless, redo panel) --

    def execute(self, context):
        prep = self._prepare(context)
        if isinstance(prep, str):
            self.report({'ERROR'}, prep)
            return {'CANCELLED'}
        obj, (positions, corner_verts, face_offsets), tqlbo = prep
        wm = context.window_manager
        wm.progress_begin(0, 100)

        def progress(info):
            wm.progress_update(int(100 * info["fraction"]))
            return True

        try:
            sk = tqlbo.skeleton(positions, corner_verts, face_offsets, progress=progress, **_skeleton_options(self))
        except native.errors(tqlbo) as ex:
            return self._fail(obj, tqlbo, ex)
        finally:
            wm.progress_end()
        self.report({'INFO'}, self._build(context, obj, positions, sk))
        return {'FINISHED'}

    # -- modal (interactive): one iteration per timer tick, Esc cancels --

    def invoke(self, context, event):
        if context.window is None:  # background (`blender -b`, scripts): no event loop to step in
            return self.execute(context)
        prep = self._prepare(context)
        if isinstance(prep, str):
            self.report({'ERROR'}, prep)
            return {'CANCELLED'}
        obj, arrays, tqlbo = prep
        try:
            self._job = tqlbo.SkeletonContraction(*arrays, **_skeleton_options(self))
        except native.errors(tqlbo) as ex:
            return self._fail(obj, tqlbo, ex)
        self._obj_name, self._positions, self._tqlbo = obj.name, arrays[0], tqlbo
        wm = context.window_manager
        wm.progress_begin(0, 100)
        self._timer = wm.event_timer_add(0.01, window=context.window)
        wm.modal_handler_add(self)
        self._status(context, "starting")
        return {'RUNNING_MODAL'}

    def _status(self, context, text):
        if context.workspace is not None:
            context.workspace.status_text_set(f"TQ Skeleton: {text} — Esc to cancel" if text else None)

    def _end(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        self._status(context, None)

    def modal(self, context, event):
        if event.type == 'ESC':
            self._end(context)
            self._job = None
            self.report({'WARNING'}, "Skeleton extraction cancelled; nothing was changed")
            return {'CANCELLED'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        tqlbo = self._tqlbo
        obj = bpy.data.objects.get(self._obj_name)
        try:
            if not self._job.done:
                self._job.step()
                info = self._job.progress()
                context.window_manager.progress_update(int(100 * info["fraction"]))
                self._status(context, f"contraction iteration {info['iteration']}, volume ratio {info['ratio']:.1e}")
                return {'RUNNING_MODAL'}
            self._status(context, "surgery and refinement")
            sk = self._job.finish()
        except native.errors(tqlbo) as ex:
            self._end(context)
            return self._fail(obj, tqlbo, ex)
        self._end(context)
        if obj is None:
            self.report({'ERROR'}, "The mesh object was removed during the extraction")
            return {'CANCELLED'}
        self.report({'INFO'}, self._build(context, obj, self._positions, sk))
        return {'FINISHED'}

    def cancel(self, context):
        self._end(context)


class OBJECT_OT_tq_skeleton_preview(Operator):
    """Create a copy of the active mesh contracted by the skeleton's Laplacian contraction (a preview of its first iterations)"""

    bl_idname = "object.tq_skeleton_preview"
    bl_label = "TQ Laplacian: Contraction Preview"
    bl_options = {'REGISTER', 'UNDO'}

    iterations: IntProperty(name="Iterations", default=3, min=0, max=200, description="Contraction iterations to preview")
    laplacian: laplacian_property("Operator used for the contraction, recomputed every iteration")
    sl: FloatProperty(name="Contraction Growth", default=2.0, min=1.0, max=10.0)
    wd: FloatProperty(name="Normal Constraint", default=0.0, min=0.0, max=100.0)

    @classmethod
    def poll(cls, context):
        return checks.poll_active_mesh(cls, context)

    def execute(self, context):
        from ..core import mesh_io

        obj = context.active_object
        mesh = mesh_io.mesh_for_reading(obj)
        if (message := checks.mesh_problem(mesh)) is not None:
            self.report({'ERROR'}, message)
            return {'CANCELLED'}
        if (tqlbo := native.load_or_report(self)) is None:
            return {'CANCELLED'}
        positions, corner_verts, face_offsets = mesh_io.read_mesh(mesh)
        try:
            job = tqlbo.SkeletonContraction(positions, corner_verts, face_offsets, laplacian=self.laplacian,
                                            sl=self.sl, wd=self.wd, max_iterations=self.iterations)
            while not job.done:
                job.step()
            contracted = job.positions()
            info = job.progress()
        except native.errors(tqlbo) as ex:
            self.report({'ERROR'}, f"Mesh '{mesh.name}': {ex}")
            return {'CANCELLED'}
        if obj.mode != 'OBJECT':
            bpy.ops.object.mode_set(mode='OBJECT')
        copy = mesh.copy()
        copy.name = f"{mesh.name}.contracted"
        mesh_io.write_positions(copy, contracted)
        new = bpy.data.objects.new(f"{obj.name}.contracted", copy)
        _link_like(context, new, obj)
        self.report({'INFO'}, f"'{new.name}': contracted by {info['iteration']} iterations to volume ratio {info['ratio']:.1e}")
        return {'FINISHED'}


classes = (
    OBJECT_OT_tq_skeleton,
    OBJECT_OT_tq_skeleton_preview,
)

register, unregister = bpy.utils.register_classes_factory(classes)
