# SPDX-License-Identifier: GPL-3.0-or-later
"""tqlbo.smooth / tqlbo.Smoother: the Python contract. The numerics (closed form, volume,
pinning, boundaries, solvers) are tested in rust/tqlbo/tests/smooth.rs and against Blender's
own modifier in blender_tests/test_smooth.py."""
import numpy as np
import pytest
import tqlbo
from shapes import cube_sphere, load_obj


@pytest.fixture(scope="module")
def spot(models_dir):
    (V, cv, fo), _ = load_obj(models_dir / "spot_quadrangulated.obj")
    return V, cv, fo


def test_returns_new_positions_and_leaves_inputs_alone(spot):
    V, cv, fo = spot
    before = V.copy()
    out = tqlbo.smooth(V, cv, fo, lambda_factor=1.0)
    assert out.shape == V.shape and out.dtype == np.float64
    assert not np.shares_memory(out, V)
    np.testing.assert_array_equal(V, before)
    assert np.abs(out - V).max() > 1e-4


def test_report(spot):
    V, cv, fo = spot
    _out, rep = tqlbo.smooth(V, cv, fo, lambda_factor=-20, iterations=2, return_report=True)
    assert rep["iterations"] == 2 and rep["solver"] in ("cholesky", "cg")
    assert rep["free_vertices"] == len(V)
    assert abs(rep["volume_after"] - rep["volume_before"]) <= 1e-9 * abs(rep["volume_before"])


def test_report_counts_non_manifold_edges_and_loose_vertices(spot):
    V, cv, fo = spot
    _out, rep = tqlbo.smooth(V, cv, fo, lambda_factor=1.0, return_report=True)
    assert (rep["non_manifold_edges"], rep["loose_vertices"]) == (0, 0)
    # Three quads on the edge 0–1 (a fin: one non-manifold edge), vertex 8 in no face.
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, -1, 0.2], [1, -1, 0.2], [0, 0, 1], [1, 0, 1],
                  [5, 5, 5]], dtype=np.float64)
    cv = np.array([0, 1, 3, 2, 1, 0, 4, 5, 0, 1, 7, 6], dtype=np.int32)
    fo = np.array([0, 4, 8, 12], dtype=np.int32)
    _out, rep = tqlbo.Smoother(V, cv, fo).smooth(V, lambda_factor=1.0, lambda_border=0.5, return_report=True)
    assert (rep["non_manifold_edges"], rep["loose_vertices"]) == (1, 1)


def test_float32_positions(spot):
    V, cv, fo = spot
    a = tqlbo.smooth(V, cv, fo, lambda_factor=1.0)
    b = tqlbo.smooth(V.astype(np.float32), cv, fo, lambda_factor=1.0)
    assert np.abs(a - b).max() < 1e-5


def test_weights_and_invert(spot):
    V, cv, fo = spot
    w = (V[:, 0] > 0).astype(float)
    a = tqlbo.smooth(V, cv, fo, lambda_factor=2.0, weights=w)
    b = tqlbo.smooth(V, cv, fo, lambda_factor=2.0, weights=1 - w, invert_weights=True)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a[w == 0], V[w == 0])
    assert np.abs(a[w == 1] - V[w == 1]).max() > 1e-4
    with pytest.raises(ValueError, match="weights"):
        tqlbo.smooth(V, cv, fo, weights=np.ones(3))


def test_smoother_reuse_matches_one_shot(spot):
    V, cv, fo = spot
    s = tqlbo.Smoother(V, cv, fo)
    assert s.n_vertices == len(V)
    for lam in (0.5, -10.0, -40.0):
        np.testing.assert_array_equal(s.smooth(V, lambda_factor=lam), tqlbo.smooth(V, cv, fo, lambda_factor=lam))


@pytest.mark.parametrize(
    "kwargs,exc,needle",
    [
        (dict(lambda_factor=1e6), tqlbo.ParameterError, "lambda_factor"),
        (dict(lambda_factor=float("nan")), ValueError, "finite"),
        (dict(solver="lu"), tqlbo.ParameterError, "solver"),
        (dict(laplacian="cot"), ValueError, "Laplacian kind"),
        (dict(mass="area"), ValueError, "mass"),
    ],
)
def test_bad_parameters(spot, kwargs, exc, needle):
    V, cv, fo = spot
    with pytest.raises(exc, match=needle):
        tqlbo.smooth(V, cv, fo, **kwargs)


def test_bad_meshes():
    with pytest.raises(tqlbo.MeshError, match="no faces"):
        tqlbo.smooth(np.zeros((3, 3)), [], [0])
    V, cv, fo = cube_sphere(3)
    V[4] = np.nan
    with pytest.raises(tqlbo.MeshError, match="vertex 4"):
        tqlbo.smooth(V, cv, fo)


def test_one_iteration_at_a_time_equals_a_multi_iteration_call(spot):
    """What a cancellable modal operator does: iterate call by call, feeding back the volume
    reference of the first call."""
    V, cv, fo = spot
    whole = tqlbo.smooth(V, cv, fo, lambda_factor=-15, iterations=3)
    s = tqlbo.Smoother(V, cv, fo)
    x, rep = s.smooth(V, lambda_factor=-15, iterations=1, return_report=True)
    ref = (rep["centroid"], rep["volume_before"])
    for _ in range(2):
        x = s.smooth(x, lambda_factor=-15, iterations=1, volume_reference=ref)
    assert np.abs(x - whole).max() <= 1e-12 * np.abs(V).max()
