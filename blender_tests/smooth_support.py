# SPDX-License-Identifier: GPL-3.0-or-later
"""Shapes and helpers for the smoothing tests (test_smooth*.py, test_stack.py, test_family.py).

Nothing here imports bpy at module level (conftest must redirect Blender's user folder first).
Test meshes are sized so that no edge is shorter than, and no corner triangle smaller than,
1e-5 — Blender's Laplacian Smooth locks vertices below that absolute threshold.
"""

import blender_env
import numpy as np
from support import new_mesh_object

# Parameters both Blender's LAPLACIANSMOOTH and our operators take, by the same names.
BLENDER_PARAMS = ("lambda_factor", "lambda_border", "iterations", "use_volume_preserve", "use_normalized",
                  "use_x", "use_y", "use_z", "vertex_group", "invert_vertex_group")


# Mesh arrays: the helpers every Blender-side script shares (blender_env).
positions = blender_env.read_positions
set_positions = blender_env.write_positions
topology = blender_env.read_topology


def positions32(mesh):
    return blender_env.read_positions(mesh, np.float32)


def diag(p):
    return float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))


def blender_smooth(bpy, obj, **params):
    """Positions of ``obj`` evaluated with Blender's own Laplacian Smooth modifier (removed after)."""
    mod = obj.modifiers.new("Blender Laplacian Smooth", 'LAPLACIANSMOOTH')
    for name, value in params.items():
        setattr(mod, name, value)
    try:
        dg = bpy.context.evaluated_depsgraph_get()
        return positions(obj.evaluated_get(dg).data)
    finally:
        obj.modifiers.remove(mod)


def add_noise(mesh, sigma, seed=0):
    p = positions(mesh)
    p += np.random.default_rng(seed).normal(0.0, sigma, p.shape)
    set_positions(mesh, p)


def noisy_icosphere(bpy, subdivisions=4, noise=0.01, name="ico"):
    """Pure triangles: Blender's icosphere (radius 1), Gaussian noise of ``noise``."""
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=subdivisions, radius=1.0)
    obj = bpy.context.active_object
    obj.name = name
    add_noise(obj.data, noise, seed=1)
    return obj


def grid_cube(n):
    """Vertices and quads of the surface of [-1, 1]³ cut into n × n quads per side."""
    verts = {}
    quads = []

    def vid(p):
        key = tuple(round(c) for c in p)
        if key not in verts:
            verts[key] = len(verts)
        return verts[key]

    # integer lattice coordinates in [0, n]; each face of the cube by axis and side
    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3
        for side in (0, n):
            for i in range(n):
                for j in range(n):
                    corners = []
                    for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
                        p = [0, 0, 0]
                        p[axis], p[u], p[v] = side, i + di, j + dj
                        corners.append(vid(p))
                    quads.append(corners if side == n else corners[::-1])
    co = np.zeros((len(verts), 3))
    for key, i in verts.items():
        co[i] = np.array(key, dtype=float) * (2.0 / n) - 1.0
    return co, quads


def noisy_quad_cube(n=8, noise=0.01, name="quadcube"):
    """Pure quads: a cube with n × n quads per side, Gaussian noise of ``noise``."""
    co, quads = grid_cube(n)
    co += np.random.default_rng(2).normal(0.0, noise, co.shape)
    return new_mesh_object(name, co.tolist(), [], quads)


def cube_sphere(n, name="cubesphere"):
    """The unit sphere as a cube of n × n quads per side projected radially (quads only)."""
    co, quads = grid_cube(n)
    co /= np.linalg.norm(co, axis=1, keepdims=True)
    return new_mesh_object(name, co.tolist(), [], quads)


def split_quads(quads, every=3):
    """Mixed faces: every ``every``-th quad split into two triangles (alternating diagonals)."""
    out = []
    for k, q in enumerate(quads):
        if k % every == 0:
            a, b, c, d = q
            out += [(a, b, c), (a, c, d)] if (k // every) % 2 == 0 else [(b, c, d), (b, d, a)]
        else:
            out.append(tuple(q))
    return out


def grid(n, size=2.0):
    """(n+1)² vertices of a planar grid of n × n cells (z = 0), index i + (n+1) j."""
    xs = np.linspace(-size / 2, size / 2, n + 1)
    return np.array([(x, y, 0.0) for y in xs for x in xs])


def grid_quads(n):
    m = n + 1
    return [(i + m * j, i + 1 + m * j, i + 1 + m * (j + 1), i + m * (j + 1)) for j in range(n) for i in range(n)]


def grid_triangles(n, towards_centre=True):
    """Two triangles per cell. ``towards_centre``: each cell's diagonal lies on a line through the
    grid centre's quadrant corner, so corner cells are cut through the grid corner and no
    interior edge joins two boundary vertices; otherwise every diagonal goes the same way and
    two corner cells get such a chord."""
    m = n + 1
    tris = []
    for j in range(n):
        for i in range(n):
            a, b, c, d = i + m * j, i + 1 + m * j, i + 1 + m * (j + 1), i + m * (j + 1)
            main = (i < n / 2) == (j < n / 2) if towards_centre else True
            if main:  # diagonal a-c
                tris += [(a, b, c), (a, c, d)]
            else:  # diagonal b-d
                tris += [(a, b, d), (b, c, d)]
    return tris


def chords(faces, n_vertices):
    """Interior edges (used by two faces) whose two ends are both boundary vertices."""
    count = {}
    for f in faces:
        for k in range(len(f)):
            e = tuple(sorted((f[k], f[(k + 1) % len(f)])))
            count[e] = count.get(e, 0) + 1
    boundary = np.zeros(n_vertices, dtype=bool)
    for (a, b), c in count.items():
        if c != 2:
            boundary[a] = boundary[b] = True
    return [e for e, c in count.items() if c == 2 and boundary[e[0]] and boundary[e[1]]]


def bumpy(p, amplitude=0.05, seed=3):
    """Planar grid positions with a smooth bump field plus noise in z (so smoothing moves them)."""
    rng = np.random.default_rng(seed)
    q = p.copy()
    q[:, 2] = amplitude * (np.sin(3 * p[:, 0]) * np.cos(2 * p[:, 1]) + rng.normal(0, 0.5, len(p)))
    q[:, :2] += rng.normal(0, 0.01, (len(p), 2))
    return q


def set_group(obj, name, weights):
    """A vertex group with the given per-vertex weights (weight 0 vertices are left out)."""
    vg = obj.vertex_groups.new(name=name)
    for i, w in enumerate(weights):
        if w > 0:
            vg.add([i], float(w), 'REPLACE')
    return vg


def cone_volume(p, corner_verts, face_offsets, centre=None):
    """Signed volume of the cones from ``centre`` (default: vertex mean) over every fan-split face."""
    c = p.mean(axis=0) if centre is None else np.asarray(centre)
    q = p - c
    vol = 0.0
    sizes = np.diff(face_offsets)
    for s in np.unique(sizes):
        starts = face_offsets[:-1][sizes == s]
        idx = corner_verts[starts[:, None] + np.arange(s)]
        a = q[idx[:, 0]]
        for k in range(1, s - 1):
            vol += np.einsum("ij,ij->i", a, np.cross(q[idx[:, k]], q[idx[:, k + 1]])).sum() / 6.0
    return float(vol)


def volume_gradient_bound(p, corner_verts, face_offsets, centre=None):
    """Σ_ik |∂V/∂x_ik|·|x_ik| (first-order sensitivity of the cone volume to relative
    perturbations of the coordinates): rounding every coordinate to float32 (relative error ≤
    2⁻²⁴) changes the volume by at most 2⁻²⁴ times this, to first order."""
    c = p.mean(axis=0) if centre is None else np.asarray(centre)
    q = p - c
    grad = np.zeros_like(q)
    sizes = np.diff(face_offsets)
    for s in np.unique(sizes):
        starts = face_offsets[:-1][sizes == s]
        idx = corner_verts[starts[:, None] + np.arange(s)]
        for k in range(1, s - 1):
            i0, i1, i2 = idx[:, 0], idx[:, k], idx[:, k + 1]
            np.add.at(grad, i0, np.cross(q[i1], q[i2]) / 6.0)
            np.add.at(grad, i1, np.cross(q[i2], q[i0]) / 6.0)
            np.add.at(grad, i2, np.cross(q[i0], q[i1]) / 6.0)
    return float(np.sum(np.abs(grad) * np.abs(p)))


def next_corner(face_offsets):
    """(C,) index of the next corner of the same face, for every corner."""
    sizes = np.diff(face_offsets)
    nxt = np.arange(face_offsets[-1]) + 1
    nxt[face_offsets[1:] - 1] = face_offsets[:-1]
    assert len(nxt) == sizes.sum()
    return nxt


def mean_edge_length(p, corner_verts, face_offsets):
    """Mean length of the face sides (interior edges counted twice)."""
    nxt = next_corner(face_offsets)
    return float(np.linalg.norm(p[corner_verts] - p[corner_verts[nxt]], axis=1).mean())


def assert_same_computation(a, b, ulps=2):
    """Two separate runs of the same smoothing, as float32, agree to a couple of float32 ulps.

    tqlbo is not bit-reproducible from run to run on meshes with more than ~4096 faces: its
    parallel reductions (the volume, CG dot products) sum in a scheduling-dependent order, so the
    float64 results differ in the last bits and, rarely, a float32 rounding flips. Smaller meshes
    (one chunk) are compared bit-exactly elsewhere."""
    a = np.asarray(a, dtype=np.float32)
    b = np.asarray(b, dtype=np.float32)
    assert a.shape == b.shape
    tol = ulps * np.spacing(np.maximum(np.abs(a), np.abs(b)))
    bad = np.abs(a.astype(np.float64) - b.astype(np.float64)) > tol
    assert not bad.any(), f"{int(bad.sum())} coordinates differ by more than {ulps} float32 ulps"
