# SPDX-License-Identifier: GPL-3.0-or-later
"""``tqlbo.skin_weights``: the documented system solved independently (scipy on the operator
``tqlbo.laplacian`` returns), the invariants of the result, dtype and shape, islands and loose
vertices, scale, determinism, progress and the GIL."""
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import tqlbo
from shapes import cube_sphere, flat
from test_operators import ticks_during


def ellipsoid(n=12):
    V, cv, fo = cube_sphere(n, "mixed", seed=3)
    return V * [2.0, 0.5, 0.5], cv, fo


# Three bones along x through the ellipsoid, the last one poking out of it.
HEADS = np.array([[-1.8, 0.0, 0.0], [-0.5, 0.0, 0.0], [0.6, 0.0, 0.0]])
TAILS = np.array([[-0.5, 0.0, 0.0], [0.6, 0.0, 0.0], [2.6, 0.0, 0.0]])


def check_rows(W, k):
    assert W.dtype == np.float32 and W.ndim == 2
    assert np.isfinite(W).all() and (W >= 0).all()
    assert np.abs(W.astype(np.float64).sum(axis=1) - 1.0).max() <= 1e-6
    assert (np.count_nonzero(W, axis=1) <= k).all()


def segment_distances(P, heads, tails):
    """(N, B) distances from every point to every segment."""
    ab = tails - heads
    t = np.einsum("nbk,bk->nb", P[:, None, :] - heads[None], ab) / np.einsum("bk,bk->b", ab, ab)
    q = heads[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    return np.linalg.norm(P[:, None, :] - q, axis=2)


def test_the_weights_solve_the_documented_system():
    """Without the visibility test, pruning or top-k: (−C + M H) w_b = M H p_b with
    h = heat/d² for the nearest bone, clamped at 0 and renormalised — solved here by scipy's
    sparse LU."""
    V, cv, fo = ellipsoid()
    W = tqlbo.skin_weights(V, cv, fo, HEADS, TAILS, visibility=False, prune=0.0, max_influences=3, heat=2.5,
                           smooth_passes=0)
    rows, cols, vals, mass = tqlbo.laplacian(V, cv, fo, kind="tqlbo", mass="ring")
    n = len(V)
    C = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
    d = segment_distances(V, HEADS, TAILS)
    nearest = d.argmin(axis=1)
    d2 = np.maximum(d.min(axis=1) ** 2, 1e-4 * mass)
    mh = 2.5 * mass / d2
    A = (-C + sp.diags(mh)).tocsc()
    P = np.zeros((n, 3))
    P[np.arange(n), nearest] = 1.0
    raw = spla.splu(A).solve(mh[:, None] * P)
    assert np.abs(raw.sum(axis=1) - 1.0).max() < 1e-9, "a partition of unity before clamping"
    want = np.maximum(raw, 0.0)
    want /= want.sum(axis=1, keepdims=True)
    check_rows(W, 3)
    assert np.abs(W - want).max() < 2e-6
    # The smoothing passes: the same factorisation on the (cut) weights, (−C + M H) w' = M H w,
    # clamped and renormalised again.
    lu = spla.splu(A)
    for passes in (1, 2):
        Wp = tqlbo.skin_weights(V, cv, fo, HEADS, TAILS, visibility=False, prune=0.0, max_influences=3, heat=2.5,
                                smooth_passes=passes)
        ref = want
        for _ in range(passes):
            ref = np.maximum(lu.solve(mh[:, None] * ref), 0.0)
            ref /= ref.sum(axis=1, keepdims=True)
        check_rows(Wp, 3)
        assert np.abs(Wp - ref).max() < 4e-6, passes
        assert np.abs(Wp - want).max() > 1e-3, "the pass changes the weights"
    # Each end belongs to its bone.
    assert W[V[:, 0] < -1.6, 0].min() > 0.9 and W[V[:, 0] > 1.6, 2].min() > 0.9


def test_the_near_cut():
    """With a cut (two of three bones), the near cut changes where the leftovers go but keeps
    the invariants; without one (k = B) it changes nothing."""
    V, cv, fo = ellipsoid()
    plain = tqlbo.skin_weights(V, cv, fo, HEADS, TAILS, max_influences=2, near_cut=0.0, smooth_passes=0)
    near = tqlbo.skin_weights(V, cv, fo, HEADS, TAILS, max_influences=2, smooth_passes=0)
    check_rows(near, 2)
    assert np.abs(near - plain).max() > 1e-4
    np.testing.assert_array_equal(np.count_nonzero(near, axis=1) > 0, True)
    full = [tqlbo.skin_weights(V, cv, fo, HEADS, TAILS, max_influences=3, prune=0.0, near_cut=c) for c in (0.0, 0.1)]
    np.testing.assert_array_equal(full[0], full[1])


def test_the_segment_test():
    """A torso whose own bone is short and a flipper beside it (two closed tubes): the local
    visibility test lets the flipper's bone take the torso's upper side; with segment_test the
    segment to it leaves the torso and the torso keeps its bone. Deterministic, valid rows."""
    V1, cv1, fo1 = cube_sphere(10, "quads", seed=1)
    V1 = V1 * [1.0, 0.5, 0.5]
    V2 = V1 * [1.0, 0.2, 0.2] + [0.0, 0.7, 0.0]
    n = len(V1)
    V = np.vstack([V1, V2])
    cv = np.concatenate([cv1, cv1 + n]).astype(np.int32)
    fo = np.concatenate([fo1, fo1[1:] + fo1[-1]]).astype(np.int32)
    heads, tails = np.array([[-0.95, 0.0, 0.0], [-0.9, 0.7, 0.0]]), np.array([[-0.7, 0.0, 0.0], [0.9, 0.7, 0.0]])
    side = (np.arange(len(V)) < n) & (V[:, 0] > 0.0) & (V[:, 1] > 0.1) & (V[:, 1] < 0.3)
    local = tqlbo.skin_weights(V, cv, fo, heads, tails)
    seg = tqlbo.skin_weights(V, cv, fo, heads, tails, segment_test=True)
    check_rows(seg, 4)
    assert seg.tobytes() == tqlbo.skin_weights(V, cv, fo, heads, tails, segment_test=True).tobytes()
    assert side.sum() > 10
    assert local[side, 1].mean() > 0.5 and seg[side, 1].mean() < 0.05, (local[side, 1].mean(), seg[side, 1].mean())


def test_top_k_and_the_defaults():
    V, cv, fo = ellipsoid()
    W4 = tqlbo.skin_weights(V, cv, fo, HEADS, TAILS)
    check_rows(W4, 4)
    assert W4.shape == (len(V), 3)
    W1 = tqlbo.skin_weights(V, cv, fo, HEADS, TAILS, max_influences=1)
    check_rows(W1, 1)
    assert set(np.unique(W1)) == {0.0, 1.0}
    # Without the smoothing pass, the one bone kept is the largest weight of the full answer
    # (the pass moves the boundary between bones a little: 11 of 866 vertices here).
    W1, W4 = (tqlbo.skin_weights(V, cv, fo, HEADS, TAILS, max_influences=k, smooth_passes=0) for k in (1, 4))
    np.testing.assert_array_equal(W1.argmax(axis=1), W4.argmax(axis=1))


def test_islands_and_loose_vertices_are_weighted():
    V, cv, fo = ellipsoid(6)
    n = len(V)
    # A second, far island (a prop in front of the body) and two loose vertices.
    V2 = np.vstack([V, V * 0.1 + [0.0, 3.0, 0.0], [[-1.7, 0.0, 2.0], [2.0, 0.0, 2.0]]])
    cv2 = np.concatenate([cv, cv + n]).astype(np.int32)
    fo2 = np.concatenate([fo, fo[1:] + fo[-1]]).astype(np.int32)
    W = tqlbo.skin_weights(V2, cv2, fo2, HEADS, TAILS)
    check_rows(W, 4)
    assert W[-2, 0] == 1.0 and W[-1, 2] == 1.0, "a loose vertex takes its nearest bone"


@pytest.mark.parametrize("scale", [1e-3, 1e3])
def test_scale_does_not_change_the_weights(scale):
    V, cv, fo = ellipsoid(8)
    W = tqlbo.skin_weights(V, cv, fo, HEADS, TAILS)
    Ws = tqlbo.skin_weights(V * scale + 5 * scale, cv, fo, HEADS * scale + 5 * scale, TAILS * scale + 5 * scale)
    assert np.abs(W - Ws).max() < 1e-5


def test_deterministic_and_inputs_unchanged():
    V, cv, fo = ellipsoid(10)
    copies = [a.copy() for a in (V, cv, fo, HEADS, TAILS)]
    a = tqlbo.skin_weights(V, cv, fo, HEADS, TAILS)
    b = tqlbo.skin_weights(V, cv, fo, HEADS, TAILS)
    assert a.tobytes() == b.tobytes()
    for before, after in zip(copies, (V, cv, fo, HEADS, TAILS), strict=True):
        np.testing.assert_array_equal(before, after)


def test_progress_reports_the_solves():
    V, cv, fo = ellipsoid(6)
    heads = np.array([[-1.8 + 0.5 * b, 0.0, 0.0] for b in range(7)])
    infos = []
    tqlbo.skin_weights(V, cv, fo, heads, heads + [0.5, 0.0, 0.0], progress=infos.append)
    assert [i["stage"] for i in infos] == ["factor"] + ["solve"] * 6 + ["normalise"]
    assert [(i["done"], i["total"], i["bones"]) for i in infos[1:7]] == [(1, 6, 3), (2, 6, 6), (3, 6, 7), (4, 6, 3),
                                                                         (5, 6, 6), (6, 6, 7)], "two passes"
    assert all(i["tool"] == "skin_weights" for i in infos)
    with pytest.raises(tqlbo.Cancelled):
        tqlbo.skin_weights(V, cv, fo, heads, heads + [0.5, 0.0, 0.0], progress=lambda i: i["done"] < 2)


def test_the_gil_is_released():
    V, cv, fo = cube_sphere(80, "quads")  # ~38k vertices
    V = V * [2.0, 0.5, 0.5]
    heads = np.array([[-2.0 + 0.2 * b, 0.0, 0.0] for b in range(20)])
    during = ticks_during(lambda: tqlbo.skin_weights(V, cv, fo, heads, heads + [0.2, 0.0, 0.0]))
    assert during > 1000, f"the counting thread barely ran ({during}): GIL held?"


def test_a_flat_sheet_and_a_single_triangle():
    # A sheet has no inside: no bone is behind it, every vertex falls back to the nearest bone.
    V, cv, fo = flat(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), [[0, 1, 2]])
    W = tqlbo.skin_weights(V, cv, fo, [[0.0, 0.0, 0.5]], [[1.0, 0.0, 0.5]])
    assert W.shape == (3, 1) and (W == 1.0).all()
