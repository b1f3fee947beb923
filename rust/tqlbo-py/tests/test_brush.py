# SPDX-License-Identifier: GPL-3.0-or-later
"""tqlbo.EnhanceBrush: the dab equals thesis eq. 3-8 built from libigl's cotangent matrix
restricted to the sphere (scipy solve); arrays and errors at the binding boundary."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import tqlbo
from shapes import cube_sphere, load_obj

igl = pytest.importorskip("igl")


def reference(V, F, center, radius, lam, falloff=lambda t: 1 - t * t * (3 - 2 * t), keep=None):
    """Thesis eq. 3-8 on the free vertices with libigl's cotmatrix (peer implementation);
    ``keep``: vertices held as constraints (never free)."""
    C = igl.cotmatrix(V, F).tocsr()
    D = -C.diagonal()
    d = np.linalg.norm(V - center, axis=1)
    free = np.flatnonzero((d < radius) & (True if keep is None else ~keep))
    w = falloff(d[free] / radius)
    free, w = free[w > 0], w[w > 0]
    fixed = np.setdiff1d(np.arange(len(V)), free)
    L = sp.diags(1 / D) @ C  # normalized operator, diagonal -1
    A = sp.identity(len(free)) - abs(lam) * sp.diags(w) @ L[free][:, free]
    b = V[free] + abs(lam) * (sp.diags(w) @ L[free][:, fixed]) @ V[fixed]
    X = spla.spsolve(A.tocsc(), b)
    return free, V[free] + np.sign(lam) * (X - V[free])


@pytest.fixture(scope="module")
def camel(models_dir):
    (V, cv, fo), _ = load_obj(models_dir / "camel.obj")
    return V, cv, fo, cv.reshape(-1, 3)


@pytest.mark.parametrize("lam", [-40.0, -5.0, 5.0, 60.0])
def test_dab_matches_libigl_reference(camel, lam):
    V, cv, fo, F = camel
    brush = tqlbo.EnhanceBrush(V, cv, fo)
    r = 0.1 * np.linalg.norm(V.max(0) - V.min(0))
    c = V[2500]
    idx, newp = brush.dab(V, c, r, strength=lam, solver="cholesky")
    ridx, rnew = reference(V, F, c, r, lam)
    np.testing.assert_array_equal(idx, ridx)
    moved = np.abs(newp - V[idx]).max()
    assert moved > 1e-4 * r
    assert np.abs(newp - rnew).max() < 1e-9 * r
    # The default solver (PCG up to |λ| = 25) stops at a position error bound of 1e-7 r.
    _, auto = brush.dab(V, c, r, strength=lam)
    assert np.abs(auto - rnew).max() < 1e-6 * r
    assert idx.dtype == np.int32 and newp.dtype == np.float64 and newp.shape == (len(idx), 3)
    s = brush.stats
    assert s["free"] == len(idx) and s["faces"] > 0 and s["solver"] in ("cholesky", "pcg")
    assert min(s["t_find"], s["t_assemble"], s["t_solve"]) >= 0


def test_float32_input_apply_and_multiple_centres(camel):
    V, cv, fo, _ = camel
    brush = tqlbo.EnhanceBrush(V, cv, fo)
    r = 0.08 * np.linalg.norm(V.max(0) - V.min(0))
    V32 = V.astype(np.float32)
    idx, newp = brush.dab(V32, V32[10].tolist(), r, strength=-10.0, falloff="sphere")
    idx64, newp64 = brush.dab(V32.astype(np.float64), V32[10], r, strength=-10.0, falloff="sphere")
    np.testing.assert_array_equal(idx, idx64)
    np.testing.assert_array_equal(newp, newp64)
    out = brush.apply(V, V[10], r, strength=-10.0)
    changed = np.flatnonzero(np.any(out != V, axis=1))
    assert set(changed) <= set(brush.dab(V, V[10], r, strength=-10.0)[0])
    # Two centres = the union of the spheres, one system.
    both, _ = brush.dab(V, np.stack([V[10], V[5000]]), r, strength=-10.0)
    a, _ = brush.dab(V, V[10], r, strength=-10.0)
    b, _ = brush.dab(V, V[5000], r, strength=-10.0)
    np.testing.assert_array_equal(both, np.union1d(a, b))


def test_misses_and_zero_strength_return_empty(camel):
    V, cv, fo, _ = camel
    brush = tqlbo.EnhanceBrush(V, cv, fo)
    idx, newp = brush.dab(V, (1e5, 0, 0), 0.1, strength=-10.0)
    assert idx.shape == (0,) and newp.shape == (0, 3)
    assert brush.dab(V, V[0], 0.1, strength=0.0)[0].size == 0


def test_errors(camel):
    V, cv, fo, _ = camel
    brush = tqlbo.EnhanceBrush(V, cv, fo)
    with pytest.raises(tqlbo.MeshError, match="positions"):
        brush.dab(V[:-1], V[0], 0.1, strength=-1.0)
    for r, s in [(0.0, -1.0), (float("nan"), -1.0), (0.1, float("inf")), (0.1, 1e9)]:
        with pytest.raises(ValueError):
            brush.dab(V, V[0], r, strength=s)
    with pytest.raises(ValueError, match="center"):
        brush.dab(V, [0.0, 1.0], 0.1, strength=-1.0)
    with pytest.raises(ValueError, match="falloff"):
        brush.dab(V, V[0], 0.1, strength=-1.0, falloff="gaussian")
    with pytest.raises(ValueError, match="solver"):
        brush.dab(V, V[0], 0.1, strength=-1.0, solver="lu")
    with pytest.raises(ValueError, match="polygon"):
        tqlbo.EnhanceBrush(V, cv, fo, laplacian="polygon")
    with pytest.raises(tqlbo.MeshError):
        tqlbo.EnhanceBrush(V, cv[:-1], fo)
    bad = V.copy()
    bad[3] = np.nan
    with pytest.raises(tqlbo.MeshError, match="vertex 3"):
        tqlbo.EnhanceBrush(bad, cv, fo)


def test_mixed_mesh_topology_hash_and_solvers():
    V, cv, fo = cube_sphere(20, "mixed", seed=4)
    brush = tqlbo.EnhanceBrush(V, cv, fo)
    assert brush.n_vertices == len(V) and brush.laplacian == "tqlbo"
    other = tqlbo.EnhanceBrush(*cube_sphere(20, "mixed", seed=5))
    assert brush.connectivity_hash != other.connectivity_hash
    i1, p1 = brush.dab(V, (0, 0, 1), 0.7, strength=-20.0, solver="cholesky")
    i2, p2 = brush.dab(V, (0, 0, 1), 0.7, strength=-20.0, solver="pcg")
    np.testing.assert_array_equal(i1, i2)
    assert np.abs(p1 - p2).max() < 1e-7
    assert brush.stats["solver"] == "pcg" and brush.stats["iterations"] > 0
    # Enhancing the cap of a sphere pushes it outward, smoothing pulls it inward.
    r_enh = np.linalg.norm(p1, axis=1).mean()
    _, ps = brush.dab(V, (0, 0, 1), 0.7, strength=20.0)
    assert r_enh > 1.0 > np.linalg.norm(ps, axis=1).mean()


def test_stroke_dabs_equal_plain_dabs(camel):
    V, cv, fo, _ = camel
    V = V.astype(np.float32).astype(np.float64)
    brush = tqlbo.EnhanceBrush(V, cv, fo)
    with pytest.raises(ValueError, match="begin_stroke"):
        brush.stroke_dab(V[0], 0.1, strength=-5.0)
    brush.begin_stroke(V)
    assert brush.in_stroke
    r = 0.06 * np.linalg.norm(V.max(0) - V.min(0))
    for v in (0, 1234, 9000):
        a = brush.dab(V, V[v], r, strength=-15.0)
        b = brush.stroke_dab(V[v], r, strength=-15.0)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
    brush.end_stroke()
    assert not brush.in_stroke


def test_fixed_vertices_are_constraints_like_libigl_reference(camel):
    V, cv, fo, F = camel
    brush = tqlbo.EnhanceBrush(V, cv, fo)
    r = 0.1 * np.linalg.norm(V.max(0) - V.min(0))
    c = V[2500]
    d = np.linalg.norm(V - c, axis=1)
    fixed = (d < 0.6 * r) & (np.arange(len(V)) % 4 == 0)
    idx0, new0 = brush.dab(V, c, r, strength=-20.0, solver="cholesky")
    idx, newp = brush.dab(V, c, r, strength=-20.0, solver="cholesky", fixed=fixed)
    ridx, rnew = reference(V, F, c, r, -20.0, keep=fixed)
    np.testing.assert_array_equal(idx, ridx)
    assert not fixed[idx].any() and len(idx) == len(idx0) - fixed[idx0].sum() and fixed[idx0].sum() > 20
    assert np.abs(newp - rnew).max() < 1e-9 * r
    # Not the unconstrained dab: the fixed vertices hold their neighbours back.
    assert np.abs(newp - new0[np.isin(idx0, idx)]).max() > 1e-3 * r
    # apply() keeps the fixed vertices bit for bit; the stroke gives the same bits.
    out = brush.apply(V, c, r, strength=-20.0, fixed=fixed)
    assert out[fixed].tobytes() == V[fixed].tobytes()
    brush.begin_stroke(V)
    sidx, snew = brush.stroke_dab(c, r, strength=-20.0, fixed=fixed)
    brush.end_stroke()
    np.testing.assert_array_equal(sidx, brush.dab(V, c, r, strength=-20.0, fixed=fixed)[0])
    assert snew.tobytes() == brush.dab(V, c, r, strength=-20.0, fixed=fixed)[1].tobytes()
    # Fixing only vertices outside the sphere changes nothing; None is no fixed set; a list works.
    outside = d >= r
    assert brush.dab(V, c, r, strength=-20.0, fixed=outside)[1].tobytes() == brush.dab(V, c, r, strength=-20.0)[1].tobytes()
    assert brush.dab(V, c, r, strength=-20.0, fixed=None)[1].tobytes() == brush.dab(V, c, r, strength=-20.0)[1].tobytes()
    np.testing.assert_array_equal(brush.dab(V, c, r, fixed=list(fixed))[0], brush.dab(V, c, r, fixed=fixed)[0])
    # Bad fixed sets: a ParameterError naming the array, positions untouched.
    for bad in (fixed[:-1], fixed.astype(np.float32), fixed.reshape(-1, 1), "x"):
        with pytest.raises(tqlbo.ParameterError, match="fixed"):
            brush.dab(V, c, r, fixed=bad)
