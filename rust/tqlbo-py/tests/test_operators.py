# SPDX-License-Identifier: GPL-3.0-or-later
"""tqlbo.laplacian against libigl, spectral convergence on the cube-sphere, and the API contract.

libigl (``pip install libigl``) is a test-only dependency. Invariants that need no peer
(symmetry, row sums, definiteness, linear precision, degenerate input) are in the Rust suite,
rust/tqlbo/tests/laplace.rs.
"""
import threading
import time

import igl
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as sla
import tqlbo
from shapes import cube_sphere, flat, load_obj


def csr(values, rows, cols, n):
    return sp.csr_matrix((values, (rows, cols)), shape=(n, n))


def operator(positions, cv, fo, **kw):
    rows, cols, values, mass = tqlbo.laplacian(positions, cv, fo, **kw)
    return csr(values, rows, cols, len(positions)), mass


def rel(a, b):
    return abs(a - b).max() / abs(b).max()


TRIANGLE_MODELS = ["camel.obj", "cactus.obj", "hand_lowres_open.obj"]


@pytest.mark.parametrize("name", TRIANGLE_MODELS)
@pytest.mark.parametrize("kind", ["tqlbo", "cotan", "polygon"])
def test_triangle_meshes_match_libigl_cotmatrix(models_dir, name, kind):
    (V, cv, fo), _ = load_obj(models_dir / name)
    F = cv.reshape(-1, 3).astype(np.int64)
    L_igl = igl.cotmatrix(V, F)
    L, ring = operator(V, cv, fo, kind=kind, mass="ring")
    assert rel(L, L_igl) <= 1e-12
    bary = igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_BARYCENTRIC).diagonal()
    assert np.abs(ring - bary).max() <= 1e-12 * bary.max()
    if kind != "polygon":  # the polygon Laplacian's Voronoi mass is that of its refinement
        _, vor = operator(V, cv, fo, kind=kind, mass="voronoi")
        vor_igl = igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_VORONOI).diagonal()
        assert np.abs(vor - vor_igl).max() <= 1e-12 * vor_igl.max()


def jittered_polygon_sphere(seed=3):
    """Cube-sphere with quads and pentagons (a quad merged with half its neighbour), jittered."""
    (V, cv, fo) = cube_sphere(6, "quads")
    rng = np.random.default_rng(seed)
    V = V + rng.normal(scale=0.01, size=V.shape)
    polys = [list(cv[fo[f]:fo[f + 1]]) for f in range(len(fo) - 1)]
    return flat(V, polys), polys


@pytest.mark.parametrize("name", ["spot_control_mesh.obj", "mixed_faring_hybrid_open.obj", "generated"])
def test_polygon_kind_matches_libigl_polygon_cotmatrix(models_dir, name):
    if name == "generated":
        (V, cv, fo), _ = jittered_polygon_sphere()
    else:
        (V, cv, fo), _ = load_obj(models_dir / name)
    L_igl, M_igl, _P = igl.cotmatrix(V, cv.astype(np.int64), fo.astype(np.int64))
    L, mass = operator(V, cv, fo, kind="polygon", mass="voronoi")
    assert rel(L, L_igl) <= 1e-10
    assert np.abs(mass - M_igl.diagonal()).max() <= 1e-6 * mass.max()


def test_polygon_kind_uses_minimum_norm_weights_on_planar_polygons(models_dir):
    """libigl's weights for exactly planar quads are not the minimal-norm ones the paper asks
    for: the penguin control mesh's planar trapezoids differ by ~3e-3 relative. Document it so
    a change in either shows up."""
    (V, cv, fo), _ = load_obj(models_dir / "penguin_control_mesh.obj")
    L_igl, _, _ = igl.cotmatrix(V, cv.astype(np.int64), fo.astype(np.int64))
    L, _ = operator(V, cv, fo, kind="polygon")
    assert 1e-4 < rel(L, L_igl) < 1e-2


EXACT = np.array([2.0] * 3 + [6.0] * 5 + [12.0] * 7)  # l(l+1), l = 1..3


def sphere_spectrum_error(n, split, kind, mass="ring"):
    V, cv, fo = cube_sphere(n, split, seed=1)
    L, m = operator(V, cv, fo, kind=kind, mass=mass)
    ev = sla.eigsh(-L.tocsc(), k=16, M=sp.diags(m), sigma=-0.5, which="LM", return_eigenvectors=False)
    ev = np.sort(ev)
    assert abs(ev[0]) < 1e-8  # the constant
    return np.max(np.abs(ev[1:] - EXACT) / EXACT)


@pytest.mark.parametrize("split", ["quads", "triangles", "mixed"])
@pytest.mark.parametrize("kind,bound", [("tqlbo", 2e-3), ("cotan", 2e-3), ("polygon", 3.5e-3)])
def test_spectrum_converges_on_the_cube_sphere(split, kind, bound):
    errors = [sphere_spectrum_error(n, split, kind) for n in (8, 16, 32)]
    assert errors[-1] <= bound, errors
    assert errors[0] / errors[1] >= 3.5 and errors[1] / errors[2] >= 3.5, errors


def test_uniform_laplacian_does_not_converge():
    """The spectral test can fail: the umbrella operator's spectrum stays ~13% off."""
    errors = [sphere_spectrum_error(n, "quads", "uniform") for n in (8, 16)]
    assert min(errors) > 0.05


# ---------------------------------------------------------------- API contract


@pytest.fixture
def quad_mesh():
    V, cv, fo = cube_sphere(4, "mixed", seed=2)
    return V, cv, fo


def test_coo_layout_and_sign_convention(quad_mesh):
    V, cv, fo = quad_mesh
    rows, cols, values, mass = tqlbo.laplacian(V, cv, fo)
    assert rows.dtype == np.int32 and cols.dtype == np.int32 and values.dtype == np.float64
    assert mass.shape == (len(V),) and mass.dtype == np.float64
    assert np.all(np.diff(rows) >= 0), "rows sorted"
    L = csr(values, rows, cols, len(V))
    assert L.nnz == len(values), "no duplicate entries"
    assert np.all(L.diagonal() < 0), "libigl convention: negative diagonal"
    assert abs(L - L.T).max() == 0.0
    assert abs(mass.sum() - 4 * np.pi) < 0.5  # the n = 4 inscribed polyhedron


def test_normalized_divides_rows_by_weight_sums(quad_mesh):
    V, cv, fo = quad_mesh
    L, m = operator(V, cv, fo)
    N, m2 = operator(V, cv, fo, normalized=True)
    np.testing.assert_array_equal(m, m2)
    np.testing.assert_allclose(N.diagonal(), -1.0, rtol=0, atol=1e-15)
    assert abs(N.sum(axis=1)).max() < 1e-14
    D = -L.diagonal()
    assert abs(sp.diags(1 / D) @ L - N).max() < 1e-14


def test_float32_and_int64_inputs_are_accepted(quad_mesh):
    V, cv, fo = quad_mesh
    L64, _m64 = operator(V, cv, fo)
    L32, _m32 = operator(V.astype(np.float32), cv.astype(np.int64), fo.astype(np.int64))
    assert rel(L32, L64) < 1e-5
    Lt, _ = operator(V.tolist(), cv.tolist(), fo.tolist())  # plain lists too
    assert rel(Lt, L64) == 0.0
    # Non-contiguous positions are made contiguous (one copy) by the binding.
    Vn = np.asfortranarray(V)
    Ln, _ = operator(Vn, cv, fo)
    assert rel(Ln, L64) == 0.0


@pytest.mark.parametrize(
    "mutate,needle",
    [
        (lambda V, cv, fo: (V, np.r_[cv[:-1], 10_000], fo), "vertex 10000"),
        (lambda V, cv, fo: (V, cv, np.r_[fo[:-1], fo[-1] - 1]), "corners"),
        (lambda V, cv, fo: (V, np.r_[cv[:3], cv[3:]], np.r_[0, 2, fo[1:]]), "face 0 has 2 corners"),
        (lambda V, cv, fo: (V, np.r_[cv[0], cv[0], cv[2:]], fo), "more than once"),
        (lambda V, cv, fo: (np.where(np.arange(len(V))[:, None] == 7, np.nan, V), cv, fo), "vertex 7"),
        (lambda V, cv, fo: (V[:, :2], cv, fo), "shape (N, 3)"),
    ],
)
def test_bad_meshes_raise_mesh_error_naming_the_culprit(quad_mesh, mutate, needle):
    V, cv, fo = mutate(*quad_mesh)
    with pytest.raises(tqlbo.MeshError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        tqlbo.laplacian(V, cv, fo)
    assert issubclass(tqlbo.MeshError, ValueError)


def test_bad_parameters_raise_value_error(quad_mesh):
    with pytest.raises(ValueError, match="unknown Laplacian kind"):
        tqlbo.laplacian(*quad_mesh, kind="cot")
    with pytest.raises(ValueError, match="unknown mass"):
        tqlbo.laplacian(*quad_mesh, mass="area")


def test_empty_and_faceless_meshes():
    rows, _cols, values, mass = tqlbo.laplacian(np.zeros((0, 3)), np.zeros(0, np.int32), np.zeros(1, np.int32))
    assert len(rows) == len(values) == len(mass) == 0
    rows, _cols, values, mass = tqlbo.laplacian(np.ones((3, 3)), [], [0])
    assert list(values) == [0.0, 0.0, 0.0] and list(mass) == [0.0, 0.0, 0.0]


def test_a_rust_panic_becomes_a_python_exception():
    with pytest.raises(tqlbo.InternalError, match="deliberate test panic"):
        tqlbo._native._panic_for_test()
    assert issubclass(tqlbo.InternalError, RuntimeError)
    # The interpreter is fine afterwards.
    assert tqlbo.laplacian(np.eye(3), [0, 1, 2], [0, 3])[2].shape == (9,)


def ticks_during(call):
    """How many times a counting thread got to run while ``call()`` ran (thousands when the
    call released the GIL, a handful when it held it)."""
    ticks = 0
    stop = False

    def count():
        nonlocal ticks
        while not stop:
            ticks += 1

    t = threading.Thread(target=count)
    t.start()
    time.sleep(0.01)
    before = ticks
    try:
        call()
    finally:
        during = ticks - before
        stop = True
        t.join()
    return during


def test_the_gil_is_released_during_assembly():
    V, cv, fo = cube_sphere(120, "quads")  # ~86k vertices: tens of milliseconds
    during = ticks_during(lambda: tqlbo.laplacian(V, cv, fo, kind="polygon", mass="voronoi"))
    assert during > 1000, f"the counting thread barely ran ({during}): GIL held?"


def test_version():
    assert isinstance(tqlbo.__version__, str) and tqlbo.__version__.count(".") == 2
