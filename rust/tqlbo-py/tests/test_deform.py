# SPDX-License-Identifier: GPL-3.0-or-later
"""tqlbo.DeformBinding: the binding against an independent scipy least-squares solve of thesis
eq. 5-2, the array forms it accepts, and its error messages."""
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import tqlbo
from shapes import cube_sphere, flat


def LaplacianBinding(*args, **kw):
    """This file tests the Laplacian energy (thesis eq. 5-2); ARAP, the default, is test_arap.py."""
    return tqlbo.DeformBinding(*args, energy="laplacian", **kw)


def load_obj(path):
    v, polys = [], []
    for line in open(path):
        t = line.split()
        if not t:
            continue
        if t[0] == "v":
            v.append([float(x) for x in t[1:4]])
        elif t[0] == "f":
            polys.append([int(x.split("/")[0]) - 1 for x in t[1:]])
    return flat(np.array(v), polys)


@pytest.fixture(scope="module")
def cactus(models_dir):
    return load_obj(models_dir / "cactus.obj")


@pytest.fixture(scope="module")
def spot(models_dir):
    return load_obj(models_dir / "spot_quadrangulated.obj")


def caps(p, axis=1, frac=0.1):
    lo, hi = p[:, axis].min(), p[:, axis].max()
    t = (p[:, axis] - lo) / (hi - lo)
    return ((t < frac) | (t > 1 - frac)).astype(np.float64)


def stiffness(p, cv, fo, kind="tqlbo"):
    rows, cols, vals, _ = tqlbo.laplacian(p, cv, fo, kind=kind)
    return sp.csr_matrix((vals, (rows, cols)), shape=(len(p), len(p)))


def lift_top(p, w):
    """Targets: the upper cap lifted and pushed sideways, the lower cap kept."""
    top = p[:, 1] > np.median(p[:, 1])
    t = p.copy()
    t[top] += [0.2, 0.1, 0.0]
    return t[w > 0]


def test_soft_unrotated_solution_is_the_least_squares_solution_of_eq_5_2(spot):
    """rotation="none", soft anchors of weight 1 (Blender's system): compare with scipy's
    sparse least squares of [L; W] X = [δ; W C] built from tqlbo.laplacian."""
    p, cv, fo = spot
    w = caps(p)
    b = LaplacianBinding(p, cv, fo, w, anchors="soft", rotation="none")
    targets = lift_top(p, w)
    ours = b.solve(targets, iterations=0)

    L = stiffness(p, cv, fo)
    anchors = np.flatnonzero(w > 0)
    W = sp.csr_matrix((np.ones(len(anchors)), (np.arange(len(anchors)), anchors)), shape=(len(anchors), len(p)))
    A = sp.vstack([L, W]).tocsr()
    rhs = np.vstack([L @ p, targets])
    ref = np.column_stack([spla.lsqr(A, rhs[:, k], atol=1e-15, btol=1e-15, iter_lim=200000)[0] for k in range(3)])
    diag = np.linalg.norm(np.ptp(p, axis=0))
    assert np.abs(ours - ref).max() < 1e-6 * diag
    # And the normal equations solved by scipy's direct solver agree tighter still.
    K = (A.T @ A).tocsc()
    ref2 = spla.spsolve(K, A.T @ rhs)
    assert np.abs(ours - ref2).max() < 1e-8 * diag


def test_hard_anchors_are_eliminated_like_a_constrained_least_squares(spot):
    p, cv, fo = spot
    w = caps(p)
    b = LaplacianBinding(p, cv, fo, w, rotation="none")
    targets = lift_top(p, w)
    ours = b.solve(targets, iterations=0)
    anchors = np.flatnonzero(w > 0)
    free = np.flatnonzero(w == 0)
    np.testing.assert_array_equal(ours[anchors], targets)
    L = stiffness(p, cv, fo)
    Lf, La = L[:, free], L[:, anchors]
    rhs = L @ p - La @ targets
    ref = spla.spsolve((Lf.T @ Lf).tocsc(), Lf.T @ rhs)
    assert np.abs(ours[free] - ref).max() < 1e-8 * np.linalg.norm(np.ptp(p, axis=0))


def test_full_position_arrays_float32_and_guess(cactus):
    p, cv, fo = cactus
    w = caps(p)
    b = LaplacianBinding(p.astype(np.float32), cv, fo, w)
    assert b.n_vertices == len(p) and b.n_faces == len(fo) - 1 and b.n_corners == len(cv)
    assert b.anchors.dtype == np.int32 and len(b.anchors) == int((w > 0).sum())
    rest = b.rest_positions  # the float32 input, widened
    np.testing.assert_array_equal(rest, p.astype(np.float32).astype(np.float64))
    full = rest.copy()
    full[w > 0] += [0.0, 0.0, 0.3]
    x_full = b.solve(full)
    x_anch = b.solve(full[b.anchors])
    np.testing.assert_array_equal(x_full, x_anch)
    assert x_full.shape == p.shape and x_full.dtype == np.float64
    # A translation of every anchor translates every vertex.
    np.testing.assert_allclose(x_full, rest + [0.0, 0.0, 0.3], atol=1e-9)
    # A warm start from the answer is a fixed point.
    again = b.solve(full, iterations=0, guess=x_full)
    np.testing.assert_allclose(again, x_full, atol=1e-9)


def test_rotations_are_rotations(cactus):
    p, cv, fo = cactus
    w = caps(p)
    b = LaplacianBinding(p, cv, fo, w)
    c = np.cos(0.7), np.sin(0.7)
    R = np.array([[c[0], -c[1], 0], [c[1], c[0], 0], [0, 0, 1]])
    x = b.solve((p - p.mean(0)) @ R.T + p.mean(0), iterations=1)
    np.testing.assert_allclose(x, (p - p.mean(0)) @ R.T + p.mean(0), atol=1e-9)
    rot = b.rotations(x)
    assert rot.shape == (len(p), 3, 3)
    np.testing.assert_allclose(rot, np.broadcast_to(R, rot.shape), atol=1e-9)
    assert b.info["method"] == "cholesky" and b.info["anchor_groups"] == 4  # the base, and the trunk top and two arm tips
    assert b.differential_coordinates.shape == p.shape


def test_errors_name_the_problem(cactus):
    p, cv, fo = cactus
    n = len(p)
    with pytest.raises(ValueError, match="no anchors"):
        LaplacianBinding(p, cv, fo, np.zeros(n))
    with pytest.raises(ValueError, match="every vertex"):
        LaplacianBinding(p, cv, fo, np.ones(n))
    with pytest.raises(ValueError, match="anchor_weights has 3 entries"):
        LaplacianBinding(p, cv, fo, np.ones(3))
    for kw, text in [({"rotation": "spin"}, "unknown rotation"), ({"anchors": "glue"}, "unknown anchors"),
                     ({"laplacian": "x"}, "unknown Laplacian kind"), ({"solver": "lu"}, "unknown solver"),
                     ({"weighting": "w"}, "unknown row weighting"), ({"anchors": "soft", "strength": 0.0}, "strength")]:
        with pytest.raises(ValueError, match=text):
            LaplacianBinding(p, cv, fo, caps(p), **kw)
    bad = cv.copy()
    bad[5] = n + 7
    with pytest.raises(tqlbo.MeshError, match=f"uses vertex {n + 7}"):
        LaplacianBinding(p, bad, fo, caps(p))
    # A second component without anchors.
    p2 = np.vstack([p, p + [3.0, 0, 0]])
    cv2 = np.concatenate([cv, cv + n]).astype(np.int32)
    fo2 = np.concatenate([fo, fo[1:] + fo[-1]]).astype(np.int32)
    w2 = np.concatenate([caps(p), np.zeros(n)])
    with pytest.raises(ValueError, match=f"connected part of {n} vertices .*vertex {n}.* has no anchor"):
        LaplacianBinding(p2, cv2, fo2, w2)
    b = LaplacianBinding(p, cv, fo, caps(p))
    with pytest.raises(ValueError, match="anchor positions given"):
        b.solve(np.zeros((5, 3)))
    t = p[b.anchors].copy()
    t[0, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        b.solve(t)
    with pytest.raises(ValueError, match="iterations"):
        b.solve(p, iterations=-1)


def test_topology_check(cactus):
    p, cv, fo = cactus
    b = LaplacianBinding(p, cv, fo, caps(p))
    b.check_topology(len(p), cv, fo)
    swapped = cv.copy()
    swapped[[0, 1]] = swapped[[1, 0]]
    with pytest.raises(tqlbo.MeshError, match=r"same counts \(620 vertices, 1236 faces, 3708 corners\).*connectivity hash"):
        b.check_topology(len(p), swapped, fo)
    with pytest.raises(tqlbo.MeshError, match="vertices 620 → 621"):
        b.check_topology(len(p) + 1, cv, fo)
    assert isinstance(b.connectivity_hash, int) and b.connectivity_hash > 0


def test_qr_and_cholesky_agree_on_a_mixed_mesh():
    p, cv, fo = cube_sphere(8, "mixed", seed=3)
    w = (np.abs(p[:, 2]) > 0.8).astype(float)
    t = p[w > 0] * [1.0, 1.0, 1.3]
    a = LaplacianBinding(p, cv, fo, w, solver="cholesky").solve(t, iterations=3)
    b = LaplacianBinding(p, cv, fo, w, solver="qr")
    assert b.info["method"] == "qr"
    np.testing.assert_allclose(b.solve(t, iterations=3), a, atol=1e-9)
    assert "cholesky" in repr(LaplacianBinding(p, cv, fo, w))
