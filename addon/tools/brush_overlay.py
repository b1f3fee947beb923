# SPDX-License-Identifier: GPL-3.0-or-later
"""The Drag Dot preview drawn as a GPU overlay: the mesh is written once, on release.

Why (measured by ``scripts/bench_brush.py``, docs/brush.md "60 fps drag"): writing the positions
from Python in Sculpt Mode makes Blender free and rebuild its sculpt structure (PBVH) and
re-evaluate the mesh on the next redraw — ~0.12 µs per *mesh* vertex, 23 ms at 187k and
150 ms at 937k vertices, whatever the dab's size. During a drag nothing is written: the
triangles touching the moved vertices are drawn by the add-on with the new positions, so a
drag frame costs the core solve plus work proportional to the dab.

* :class:`RegionOverlay` (no GPU needed): built once per stroke from the mesh's loop triangles
  and a vertex → triangle map; :meth:`RegionOverlay.update` takes the dab's vertices and their
  new float32 positions — exactly the values the release writes (the commit re-runs the same
  dab) — and keeps, for the region's triangles, their vertices, new and old positions and
  normals (recomputed for the moved vertices, the mesh's own for the unmoved rim).
* :func:`draw` (a ``POST_VIEW`` handler's body): one batch per update, drawn with depth test
  against the scene. The old surface is still drawn by Blender under the overlay; to hide it
  the overlay's shader takes each vertex's depth as the nearer of its new and its old position
  (minus a small bias), so the overlay wins the depth test against the old surface wherever the
  new surface went inward (smoothing, enhanced concave parts) and other objects in front still
  hide it. Shading: a neutral clay matcap-like term of the view-space normal (Blender's own
  sculpt shading, a studio light or matcap chosen by the user, is not available to add-ons).
  Where the old region's outline reaches beyond the new one's (a smoothed silhouette), the old
  surface shows there until release.
"""

import numpy as np

#: Overlay colour (neutral clay, as Blender's default sculpt matcap).
CLAY = (0.80, 0.78, 0.76, 1.0)
#: Depth pulled toward the viewer (normalised device coordinates) so the overlay wins over the
#: old surface where they coincide (the dab's rim).
DEPTH_BIAS = 2e-5

_VERT = """
void main()
{
  vec4 p = viewProjectionMatrix * vec4(pos, 1.0);
  vec4 q = viewProjectionMatrix * vec4(oldPos, 1.0);
  float z = min(p.z / p.w, q.z / q.w) - depthBias;
  gl_Position = vec4(p.xy, z * p.w, p.w);
  viewNormal = normalMatrix * nor;
}
"""

_FRAG = """
void main()
{
  vec3 n = normalize(viewNormal);
  float facing = abs(n.z);
  float shade = 0.30 + 0.70 * facing + 0.12 * pow(facing, 30.0);
  fragColor = vec4(vec3(%.3f, %.3f, %.3f) * shade, 1.0);
}
"""

# The clay colour is a constant of the shader: push constants are limited to 128 bytes.
_FRAG = _FRAG % CLAY[:3]

_SHADER = {}


def shader():
    """The overlay's shader (compiled once; raises where the GPU module is unavailable)."""
    if "shader" not in _SHADER:
        import gpu

        info = gpu.types.GPUShaderCreateInfo()
        info.push_constant('MAT4', "viewProjectionMatrix")
        info.push_constant('MAT3', "normalMatrix")
        info.push_constant('FLOAT', "depthBias")
        info.vertex_in(0, 'VEC3', "pos")
        info.vertex_in(1, 'VEC3', "oldPos")
        info.vertex_in(2, 'VEC3', "nor")
        iface = gpu.types.GPUStageInterfaceInfo("tq_enhance_overlay_iface")
        iface.smooth('VEC3', "viewNormal")
        info.vertex_out(iface)
        info.fragment_out(0, 'VEC4', "fragColor")
        info.vertex_source(_VERT)
        info.fragment_source(_FRAG)
        _SHADER["shader"] = gpu.shader.create_from_info(info)
    return _SHADER["shader"]


def read_loop_triangles(mesh):
    """(T, 3) int32 vertex indices of the mesh's triangulation (Blender's own loop triangles)."""
    tris = mesh.loop_triangles
    if len(tris) == 0 and len(mesh.polygons) and hasattr(mesh, "calc_loop_triangles"):
        mesh.calc_loop_triangles()
        tris = mesh.loop_triangles
    out = np.empty(len(tris) * 3, dtype=np.int32)
    tris.foreach_get("vertices", out)
    return out.reshape(-1, 3)


def read_vertex_normals(mesh):
    out = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertex_normals.foreach_get("vector", out)
    return out.reshape(-1, 3)


class RegionOverlay:
    """The moved region of the current preview, ready to draw (see the module doc)."""

    def __init__(self, mesh, base32):
        self.base32 = base32
        self.tris = read_loop_triangles(mesh)
        self.base_normals = read_vertex_normals(mesh)
        n = len(base32)
        flat = self.tris.reshape(-1)
        self.vt_ptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(flat, minlength=n), out=self.vt_ptr[1:])
        self.vt_tri = (np.argsort(flat, kind="stable") // 3).astype(np.int32)
        # Stamps for update(): triangle and vertex deduplication, global -> local vertex index.
        self._tstamp = np.zeros(len(self.tris), dtype=np.int32)
        self._vstamp = np.zeros(n, dtype=np.int32)
        self._vlocal = np.zeros(n, dtype=np.int32)
        self.clear()

    def clear(self):
        """Nothing to draw."""
        self.vertices = np.zeros(0, dtype=np.int32)
        self.positions = np.zeros((0, 3), dtype=np.float32)
        self.old = np.zeros((0, 3), dtype=np.float32)
        self.normals = np.zeros((0, 3), dtype=np.float32)
        self.indices = np.zeros((0, 3), dtype=np.int32)
        self.version = getattr(self, "version", 0) + 1
        self._batch = None

    def update(self, idx, new32):
        """The region of a dab that moved vertices ``idx`` (increasing) to ``new32`` (float32).

        O(region): the triangles and vertices are deduplicated with stamp arrays kept between
        updates (the last occurrence of each wins), no sort and no pass over the mesh."""
        if len(idx) == 0:
            self.clear()
            return
        starts, counts = self.vt_ptr[idx], self.vt_ptr[idx + 1] - self.vt_ptr[idx]
        total = int(counts.sum())
        offs = np.repeat(starts - np.concatenate(([0], np.cumsum(counts)[:-1])), counts)
        tri_all = self.vt_tri[offs + np.arange(total)]
        order = np.arange(total, dtype=np.int32)
        self._tstamp[tri_all] = order
        tri_ids = tri_all[self._tstamp[tri_all] == order]
        flat = self.tris[tri_ids].reshape(-1)
        order = np.arange(len(flat), dtype=np.int32)
        self._vstamp[flat] = order
        verts = flat[self._vstamp[flat] == order]
        self._vlocal[verts] = np.arange(len(verts), dtype=np.int32)
        local = self._vlocal[flat]
        old = self.base32[verts]
        pos = old.copy()
        moved_local = self._vlocal[idx]
        pos[moved_local] = new32
        # Normals: every triangle of a moved vertex is in the region, so its normal is complete;
        # the unmoved rim keeps the mesh's own.
        tri = pos[local].reshape(-1, 3, 3)
        e1, e2 = (tri[:, 1] - tri[:, 0]).T, (tri[:, 2] - tri[:, 0]).T
        fn = (e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0])
        a = np.stack([np.bincount(local, weights=np.repeat(c, 3), minlength=len(verts))[moved_local] for c in fn], 1)
        nrm = self.base_normals[verts].copy()
        length = np.sqrt(np.einsum("ij,ij->i", a, a))
        ok = length > 0
        nrm[moved_local[ok]] = a[ok] / length[ok, None]
        self.vertices = verts
        self.positions = pos
        self.old = old
        self.normals = nrm
        self.indices = local.reshape(-1, 3)
        self.version += 1
        self._batch = None

    def batch(self):
        """The GPU batch of the current region (built once per update)."""
        if self._batch is None and len(self.indices):
            from gpu_extras.batch import batch_for_shader

            self._batch = batch_for_shader(
                shader(), 'TRIS', {"pos": self.positions, "oldPos": self.old, "nor": self.normals},
                indices=self.indices,
            )
        return self._batch


def draw(overlay, matrix_world, view_matrix, perspective_matrix):
    """Draw ``overlay`` (object space, ``matrix_world``) in the current view (a POST_VIEW handler)."""
    import gpu

    batch = overlay.batch()
    if batch is None:
        return
    sh = shader()
    normal_matrix = view_matrix.to_3x3() @ matrix_world.to_3x3().inverted_safe().transposed()
    gpu.state.depth_test_set('LESS_EQUAL')
    gpu.state.depth_mask_set(True)
    sh.bind()
    sh.uniform_float("viewProjectionMatrix", perspective_matrix @ matrix_world)
    sh.uniform_float("normalMatrix", normal_matrix)
    sh.uniform_float("depthBias", DEPTH_BIAS)
    batch.draw(sh)
    gpu.state.depth_mask_set(False)
    gpu.state.depth_test_set('NONE')
