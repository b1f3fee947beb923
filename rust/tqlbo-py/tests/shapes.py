# SPDX-License-Identifier: GPL-3.0-or-later
"""Generated meshes for the binding tests, in tqlbo's flat layout."""
import numpy as np


def cube_sphere(n, split="quads", seed=0):
    """n×n quads per cube face projected to the unit sphere.

    split: "quads", "triangles", or "mixed" (each quad split with probability ½, seeded).
    Returns (positions, corner_verts, face_offsets).
    """
    ids = {}
    pos = []

    def vid(p):
        if p not in ids:
            v = np.array(p, float) / n * 2 - 1
            pos.append(v / np.linalg.norm(v))
            ids[p] = len(pos) - 1
        return ids[p]

    rng = np.random.default_rng(seed)
    polys = []
    for axis in range(3):
        u_ax, v_ax = (axis + 1) % 3, (axis + 2) % 3
        for side in (0, n):
            for i in range(n):
                for j in range(n):
                    def mk(a, b):
                        p = [0, 0, 0]
                        p[axis], p[u_ax], p[v_ax] = side, a, b
                        return tuple(p)
                    q = [vid(mk(i, j)), vid(mk(i + 1, j)), vid(mk(i + 1, j + 1)), vid(mk(i, j + 1))]
                    if side == 0:
                        q.reverse()
                    tri = split == "triangles" or (split == "mixed" and rng.random() < 0.5)
                    if tri:
                        polys += [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
                    else:
                        polys.append(q)
    return flat(np.array(pos), polys)


def flat(positions, polys):
    cv = np.fromiter((v for p in polys for v in p), dtype=np.int32)
    fo = np.zeros(len(polys) + 1, dtype=np.int32)
    fo[1:] = np.cumsum([len(p) for p in polys])
    return np.ascontiguousarray(positions, dtype=np.float64), cv, fo


def load_obj(path):
    """Minimal OBJ reader keeping polygons."""
    pos, polys = [], []
    for line in open(path):
        t = line.split()
        if not t:
            continue
        if t[0] == "v":
            pos.append([float(x) for x in t[1:4]])
        elif t[0] == "f":
            idx = [int(s.split("/")[0]) for s in t[1:]]
            polys.append([i - 1 if i > 0 else len(pos) + i for i in idx])
    return flat(np.array(pos), polys), polys
