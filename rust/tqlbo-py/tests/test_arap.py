# SPDX-License-Identifier: GPL-3.0-or-later
"""tqlbo.DeformBinding(energy="arap") against libigl's arap_solve (spokes and rims) and against a
double-precision numpy transcription of libigl's algorithm (built on libigl's own cotmatrix
entries), on the shared triangle models; cold-solve determinism; the initial=/guess= API.

libigl's ``arap_solve`` fits rotations with ``fit_rotations(S, single_precision=true)``, i.e.
McAdams et al.'s single-precision 3×3 SVD: its result differs from the exact iteration by up to
~1.5e-5 of the diagonal on these models. Ours equals the double-precision transcription to
rounding (≤ 1e-9 asserted, ~1e-13 measured) and therefore libigl to its SVD's accuracy; the test
asserts both, and that ours and the transcription sit at the same distance from libigl.
"""
import igl
import numpy as np
import pytest
import scipy.sparse.linalg as spla
import tqlbo
from test_deform import load_obj

MODELS = ["camel.obj", "cactus.obj", "hand_lowres_open.obj"]
EDGES = [(1, 2), (2, 0), (0, 1)]  # libigl's cotmatrix_entries order: edge opposite corner k


def rotation(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def bend(p, frac=0.1, deg=40.0):
    """Anchors at both ends of the longest axis; the far end turned and pushed sideways."""
    ax = int(np.argmax(np.ptp(p, 0)))
    t = (p[:, ax] - p[:, ax].min()) / np.ptp(p[:, ax])
    w = ((t < frac) | (t > 1 - frac)).astype(float)
    b = np.flatnonzero(w > 0)
    far = t[b] > 0.5
    diag = np.linalg.norm(np.ptp(p, 0))
    r = rotation(np.eye(3)[(ax + 2) % 3], np.radians(deg))
    piv = p[b[far]].mean(0)
    bc = p[b].copy()
    bc[far] = (bc[far] - piv) @ r.T + piv + 0.05 * diag * np.eye(3)[(ax + 1) % 3]
    return w, b, bc, diag


def igl_arap(p, f, b, bc, k):
    d = igl.ARAPData()
    d.max_iter = k
    d.energy = igl.ARAP_ENERGY_TYPE_SPOKES_AND_RIMS
    igl.arap_precomputation(p, f, 3, b, d)
    return igl.arap_solve(bc, d, p.copy())


def transcription(p, f, b, bc, k):
    """libigl's arap_solve with a double-precision rotation fit."""
    n = len(p)
    c = igl.cotmatrix_entries(p, f)
    lap = -igl.cotmatrix(p, f)
    free = np.setdiff1d(np.arange(n), b)
    solve = spla.factorized(lap[free][:, free].tocsc())
    lfb = lap[free][:, b]
    u = p.copy()
    for _ in range(k):
        u[b] = bc
        s = np.zeros((n, 3, 3))
        for e, (i, j) in enumerate(EDGES):
            t = c[:, e, None, None] * np.einsum("fi,fj->fij", u[f[:, i]] - u[f[:, j]], p[f[:, i]] - p[f[:, j]])
            for corner in range(3):
                np.add.at(s, f[:, corner], t)
        us, _, vt = np.linalg.svd(s)
        us[:, :, 2] *= np.sign(np.linalg.det(us @ vt))[:, None]
        r = us @ vt
        m = (r[f[:, 0]] + r[f[:, 1]] + r[f[:, 2]]) / 3
        rhs = np.zeros((n, 3))
        for e, (i, j) in enumerate(EDGES):
            v = c[:, e, None] * np.einsum("fij,fj->fi", m, p[f[:, i]] - p[f[:, j]])
            np.add.at(rhs, f[:, i], v)
            np.add.at(rhs, f[:, j], -v)
        r_free = rhs[free] - lfb @ bc
        u = u.copy()
        u[free] = np.column_stack([solve(r_free[:, q]) for q in range(3)])
    return u


@pytest.fixture(scope="module", params=MODELS)
def model(request, models_dir):
    p, cv, fo = load_obj(models_dir / request.param)
    return request.param, p, cv, fo


@pytest.mark.parametrize("k", [1, 4, 20])
def test_plain_arap_equals_libigl(model, k):
    name, p, cv, fo = model
    f = cv.reshape(-1, 3).astype(np.int64)
    w, b, bc, diag = bend(p)
    ours = tqlbo.DeformBinding(p, cv, fo, w, energy="arap", accelerate=False, guidance=False)
    assert np.array_equal(ours.anchors, b)
    x = ours.solve(bc, iterations=k)
    peer = igl_arap(p, f, b, bc, k)
    exact = transcription(p, f, b, bc, k)
    e_ref = np.abs(x - exact).max() / diag
    e_igl = np.abs(x - peer).max() / diag
    e_ref_igl = np.abs(exact - peer).max() / diag
    print(f"{name} k={k}: ours-transcription {e_ref:.1e}, ours-libigl {e_igl:.1e}, transcription-libigl {e_ref_igl:.1e}")
    assert np.abs(x - p).max() / diag > 0.04  # it did deform
    assert e_ref <= 1e-9
    assert e_igl <= 5e-5  # libigl's single-precision SVD
    assert abs(e_igl - e_ref_igl) <= 1e-9


def test_cold_solves_are_bit_identical_and_initial_warm_starts(models_dir):
    p, cv, fo = load_obj(models_dir / "cactus.obj")
    w, _, bc, _ = bend(p, deg=70.0)
    _, _, bc2, _ = bend(p, deg=-30.0)
    for energy in ("arap", "laplacian"):
        d = tqlbo.DeformBinding(p, cv, fo, w, energy=energy)
        assert d.info["energy"] == energy
        first = d.solve(bc, iterations=6)
        other = d.solve(bc2, iterations=3)
        d.solve(bc, iterations=1, initial=other)
        assert np.array_equal(d.solve(bc, iterations=6), first)
        assert np.array_equal(d.solve(bc, iterations=6, initial=None), first)
        warm = d.solve(bc, iterations=6, initial=other)
        assert not np.array_equal(warm, first)
        assert np.array_equal(d.solve(bc, iterations=6, guess=other), warm)
        with pytest.raises(ValueError, match="not both"):
            d.solve(bc, iterations=1, initial=other, guess=other)


def test_energy_errors(models_dir):
    p, cv, fo = load_obj(models_dir / "cactus.obj")
    w, *_ = bend(p)
    with pytest.raises(ValueError, match='expected "arap" or "laplacian"'):
        tqlbo.DeformBinding(p, cv, fo, w, energy="rigid")
    # ARAP has its own (TQLBO) weights: the Laplacian option does not apply to it.
    b = tqlbo.DeformBinding(p, cv, fo, w, laplacian="uniform")
    assert b.info["energy"] == "arap" and b.info["laplacian"] == "tqlbo"
