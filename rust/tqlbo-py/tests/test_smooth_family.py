# SPDX-License-Identifier: GPL-3.0-or-later
"""``Smoother.smooth(..., family=True)``: the λ-family solve through the binding. Its numerics
(the real models, the fallback, eviction) are tested in rust/tqlbo/tests/family.rs; here the
keyword, its agreement with ``family=False`` with every option that reaches the core (weights,
inversion, border λ, axes), the report, and results that do not depend on the call order."""
import numpy as np
import pytest
import tqlbo
from shapes import load_obj

LAMBDAS = [-5.0, -37.3, -120.0, -240.0, 0.8, 12.0]


@pytest.fixture(scope="module")
def hybrid(models_dir):
    (V, cv, fo), _ = load_obj(models_dir / "mixed_faring_hybrid_open.obj")
    return V, cv, fo


@pytest.fixture(scope="module")
def camel(models_dir):
    (V, cv, fo), _ = load_obj(models_dir / "camel.obj")
    return V, cv, fo


def diag(V):
    return float(np.linalg.norm(V.max(0) - V.min(0)))


#: Options that reach the core: border λ, a masked axis, no volume preservation, inverted weights.
OPTIONS = [
    dict(lambda_border=0.6),
    dict(lambda_border=-0.3, use_y=False, use_volume_preserve=False),
    dict(lambda_border=0.0, invert_weights=True),
]


def band_weights(V):
    """Smooth weights in [0, 1] with a pinned band (weight 0)."""
    return np.clip(0.5 + 0.5 * np.sin(7 * V[:, 0]), 0, 1) * (V[:, 1] > -0.2)


@pytest.mark.parametrize("opts", OPTIONS)
def test_family_matches_the_ordinary_solve(hybrid, opts):
    V, cv, fo = hybrid
    w = band_weights(V)
    fam, exact = tqlbo.Smoother(V, cv, fo), tqlbo.Smoother(V, cv, fo)
    solvers = []
    for lam in LAMBDAS:
        a, rep = fam.smooth(V, weights=w, lambda_factor=lam, family=True, return_report=True, **opts)
        b, rep_b = exact.smooth(V, weights=w, lambda_factor=lam, solver="cholesky", return_report=True, **opts)
        assert np.abs(a - b).max() <= 1e-7 * diag(V), lam
        assert rep["free_vertices"] == rep_b["free_vertices"] and rep["boundary_vertices"] == rep_b["boundary_vertices"]
        solvers.append(rep["solver"])
        if not opts.get("use_y", True):
            np.testing.assert_array_equal(a[:, 1], V[:, 1])
    assert solvers.count("family") >= len(LAMBDAS) - 1, solvers
    assert fam.family_snapshots > 0


def test_results_do_not_depend_on_the_call_order(camel):
    V, cv, fo = camel
    a, b = tqlbo.Smoother(V, cv, fo), tqlbo.Smoother(V, cv, fo)
    kw = dict(lambda_border=0.0, family=True)
    forward = {lam: a.smooth(V, lambda_factor=lam, **kw) for lam in LAMBDAS}
    backward = {lam: b.smooth(V, lambda_factor=lam, **kw) for lam in reversed(LAMBDAS)}
    for lam in LAMBDAS:
        np.testing.assert_array_equal(forward[lam], backward[lam])
    a.clear_family()
    assert a.family_snapshots == 0
    np.testing.assert_array_equal(a.smooth(V, lambda_factor=-120.0, **kw), forward[-120.0])
    # Other positions make another family; back to these, the same result again.
    a.smooth(V * 1.01, lambda_factor=-120.0, **kw)
    np.testing.assert_array_equal(a.smooth(V, lambda_factor=-120.0, **kw), forward[-120.0])


def test_more_iterations_take_the_ordinary_path(camel):
    V, cv, fo = camel
    s = tqlbo.Smoother(V, cv, fo)
    a, rep = s.smooth(V, lambda_factor=-3.0, iterations=2, family=True, solver="cholesky", return_report=True)
    b = s.smooth(V, lambda_factor=-3.0, iterations=2, solver="cholesky")
    np.testing.assert_array_equal(a, b)
    assert rep["solver"] == "cholesky" and s.family_snapshots == 0


def test_the_keyword_is_a_flag(camel):
    V, cv, fo = camel
    assert tqlbo._native._OPTIONS["Smoother.smooth"]["family"] is False
    with pytest.raises(TypeError, match="family"):
        tqlbo.Smoother(V, cv, fo).smooth(V, family="yes")


def test_prepared_snapshots_give_the_same_results(camel):
    V, cv, fo = camel
    kw = dict(lambda_border=0.0)
    plain = tqlbo.Smoother(V, cv, fo)
    want = [plain.smooth(V, lambda_factor=lam, family=True, **kw) for lam in (-5.5, -150.0)]
    s = tqlbo.Smoother(V, cv, fo)
    seen = []
    kept = s.prepare_family(V, [-5.0, 0.0, -160.0], progress=lambda info: seen.append(info["iteration"]), **kw)
    assert kept == s.family_snapshots and kept >= 9 and seen == [0, 1, 2]
    for lam, w in zip((-5.5, -150.0), want):
        np.testing.assert_array_equal(s.smooth(V, lambda_factor=lam, family=True, **kw), w)
    assert s.family_snapshots == kept  # the windows were already there
    with pytest.raises(tqlbo.Cancelled):
        s.prepare_family(V, [-1.0, -2.0], progress=lambda info: False, **kw)
    with pytest.raises(tqlbo.ParameterError, match=r"lambdas\[1\]"):
        s.prepare_family(V, [-1.0, float("nan")])


# --- krylov=True: the kept Krylov basis of a λ slider (rust/tqlbo/tests/krylov.rs has the numerics)


@pytest.mark.parametrize("opts", OPTIONS)
def test_krylov_matches_the_ordinary_solve(hybrid, opts):
    V, cv, fo = hybrid
    w = band_weights(V)
    kr, exact = tqlbo.Smoother(V, cv, fo), tqlbo.Smoother(V, cv, fo)
    for lam in LAMBDAS:
        x, rep = kr.smooth(V, weights=w, lambda_factor=lam, krylov=True, return_report=True, **opts)
        y = exact.smooth(V, weights=w, lambda_factor=lam, solver="cholesky", **opts)
        assert rep["solver"] == "krylov" and rep["cg_iterations"] == kr.krylov_steps > 0
        assert np.abs(x - y).max() <= 5e-8 * diag(V), lam
    kr.clear_family()
    assert kr.krylov_steps == 0


def test_krylov_results_do_not_depend_on_the_order(camel):
    V, cv, fo = camel
    a, b = tqlbo.Smoother(V, cv, fo), tqlbo.Smoother(V, cv, fo)
    first = {lam: a.smooth(V, lambda_factor=lam, krylov=True).tobytes() for lam in LAMBDAS}
    for lam in reversed(LAMBDAS):
        assert b.smooth(V, lambda_factor=lam, krylov=True).tobytes() == first[lam], lam
    # The one-shot function builds and drops a basis: the same bits.
    assert tqlbo.smooth(V, cv, fo, lambda_factor=LAMBDAS[1], krylov=True).tobytes() == first[LAMBDAS[1]]


def test_krylov_and_family_together_is_a_clear_error(camel):
    V, cv, fo = camel
    with pytest.raises(tqlbo.ParameterError, match="choose one"):
        tqlbo.Smoother(V, cv, fo).smooth(V, lambda_factor=-3.0, krylov=True, family=True)
