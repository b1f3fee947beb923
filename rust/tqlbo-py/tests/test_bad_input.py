# SPDX-License-Identifier: GPL-3.0-or-later
"""Bad input through the Python API (issue 15 items 1–3): huge n-gons are refused by name, never
an abort (checked in a subprocess under a 3 GB address-space limit); deform scale factors out of
range raise ValueError by name and no pose is ever NaN; coordinates out of the supported range
raise MeshError, while ×1e±30 give the unscaled answer scaled. The numerics of the limits are in
rust/tqlbo/tests/bad_input.rs; the add-on half of the suite is blender_tests/test_bad_input.py."""
import re
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import tqlbo
from shapes import cube_sphere, flat

LIMIT = 2048  # tqlbo::operators::pattern::MAX_COMPLETE_CORNERS


def ngon(n, n_tris=2):
    """Two triangles, then one planar n-gon (face index n_tris)."""
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    pos = [np.column_stack([np.cos(t), np.sin(t), np.zeros(n)])]
    polys = []
    for k in range(n_tris):
        base = n + 3 * k
        pos.append(np.array([[2.0 + k, 0, 0], [2.0 + k, 1, 0], [3.0 + k, 0, 0]]))
        polys.append([base, base + 1, base + 2])
    polys.append(list(range(n)))
    return flat(np.vstack(pos), polys)


@pytest.mark.parametrize("n", [LIMIT + 1, 12000])
@pytest.mark.parametrize("call", ["laplacian", "laplacian_cotan", "smooth", "Smoother", "EnhanceBrush", "skeleton",
                                  "DeformBinding"])
def test_faces_above_the_corner_limit_raise_mesh_error_naming_the_face(call, n):
    V, cv, fo = ngon(n)
    w = np.zeros(len(V))
    w[:10] = 1.0
    calls = {
        "laplacian": lambda: tqlbo.laplacian(V, cv, fo),
        "laplacian_cotan": lambda: tqlbo.laplacian(V, cv, fo, kind="cotan"),
        "smooth": lambda: tqlbo.smooth(V, cv, fo, lambda_factor=1.0),
        "Smoother": lambda: tqlbo.Smoother(V, cv, fo),
        "EnhanceBrush": lambda: tqlbo.EnhanceBrush(V, cv, fo),
        "skeleton": lambda: tqlbo.skeleton(V, cv, fo),
        "DeformBinding": lambda: tqlbo.DeformBinding(V, cv, fo, w),
    }
    with pytest.raises(tqlbo.MeshError, match=rf"face 2 has {n} corners.*at most {LIMIT}"):
        calls[call]()


def test_a_face_at_the_corner_limit_works():
    V, cv, fo = ngon(LIMIT)
    _rows, _cols, values, mass = tqlbo.laplacian(V, cv, fo)
    assert np.isfinite(values).all() and np.isfinite(mass).all() and mass.sum() > 3.0
    out = tqlbo.smooth(V, cv, fo, lambda_factor=0.5)
    assert np.isfinite(out).all() and out.shape == V.shape


ABORT_SCRIPT = textwrap.dedent("""
    import resource, sys
    import numpy as np
    resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))
    import tqlbo
    n = 12000
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    V = np.column_stack([np.cos(t), np.sin(t), np.zeros(n)])
    cv = np.arange(n, dtype=np.int32)
    fo = np.array([0, n], dtype=np.int32)
    calls = [("laplacian", lambda: tqlbo.laplacian(V, cv, fo)),
             ("smooth", lambda: tqlbo.smooth(V, cv, fo, lambda_factor=1.0))]
""")

# Appended to each script run under a memory limit: every call's outcome, one line each.
REPORT = textwrap.dedent("""
    for name, call in calls:
        try:
            call()
            print(name, "accepted")
        except tqlbo.MeshError as e:
            print(name, "MeshError", e)
        except MemoryError as e:
            print(name, "MemoryError", e)
    print("alive")
""")


def outcomes(script):
    """Runs ``script + REPORT`` in a fresh interpreter; {call: outcome line}. The interpreter
    must survive (Rust's allocation failure is an abort: SIGABRT, exit code -6)."""
    r = subprocess.run([sys.executable, "-c", script + REPORT], check=False, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f"the interpreter died ({r.returncode}): {r.stdout[-2000:]} {r.stderr[-2000:]}"
    lines = r.stdout.splitlines()
    assert lines[-1] == "alive", lines
    return {line.split(" ", 1)[0]: line.split(" ", 1)[1] for line in lines[:-1]}


def test_a_12000_gon_under_a_3_gb_address_space_limit_raises_instead_of_aborting():
    # Today's failure mode was "memory allocation of 575952000 bytes failed" and SIGABRT.
    got = outcomes(ABORT_SCRIPT)
    for name in ("laplacian", "smooth"):
        assert got[name].startswith("MeshError face 0 has 12000 corners"), got[name]


OOM_SCRIPT = textwrap.dedent("""
    import re, resource
    import numpy as np
    import tqlbo

    n = 4_000_000  # loose vertices around one triangle: 96 MB of positions
    V = np.zeros((n, 3))
    V[:3] = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    V[3:, 0] = np.linspace(2.0, 3.0, n - 3)
    V32 = V.astype(np.float32)
    cv = np.array([0, 1, 2], dtype=np.int32)
    fo = np.array([0, 3], dtype=np.int32)
    w = np.zeros(n)
    w[0] = 1.0
    # The imports and the thread pool before the limit, on a grid big enough that every rayon
    # worker allocates: a thread's first allocation reserves a glibc arena (64 MB of address
    # space), which under the limit would fail a tiny allocation outside our control.
    k = 400
    gi = np.arange(k * k).reshape(k, k)
    G = np.stack([*np.meshgrid(np.arange(k), np.arange(k), indexing="ij"), np.zeros((k, k))], -1).reshape(-1, 3) * 1.0
    gcv = np.stack([gi[:-1, :-1], gi[1:, :-1], gi[1:, 1:], gi[:-1, 1:]], -1).reshape(-1).astype(np.int32)
    gfo = np.arange(0, gcv.size + 1, 4, dtype=np.int32)
    for _ in range(3):
        tqlbo.laplacian(G, gcv, gfo)
        tqlbo.smooth(G, gcv, gfo, lambda_factor=1.0, iterations=2)
    del G, gcv, gfo, gi
    # The address space now, plus 40 MB: the inputs fit, the buffers each call sizes by #V do not.
    vm = int(re.search(r"VmSize:\\s+(\\d+) kB", open("/proc/self/status").read()).group(1)) * 1024
    resource.setrlimit(resource.RLIMIT_AS, (vm + (40 << 20), resource.RLIM_INFINITY))
    calls = [
        ("laplacian", lambda: tqlbo.laplacian(V, cv, fo)),
        ("laplacian_float32", lambda: tqlbo.laplacian(V32, cv, fo)),
        ("smooth", lambda: tqlbo.smooth(V, cv, fo, lambda_factor=1.0)),
        ("Smoother", lambda: tqlbo.Smoother(V, cv, fo)),
        ("EnhanceBrush", lambda: tqlbo.EnhanceBrush(V, cv, fo)),
        ("DeformBinding", lambda: tqlbo.DeformBinding(V, cv, fo, w)),
        ("skeleton", lambda: tqlbo.skeleton(V, cv, fo)),
    ]
""")


def test_buffers_sized_by_the_input_fail_with_an_error_not_an_abort():
    # Rust aborts the process when an allocation fails ("memory allocation of N bytes failed");
    # every buffer sized by the input is reserved with try_reserve instead (tqlbo::util). Under
    # an address-space limit just above the inputs, each call must raise, naming the buffer.
    got = outcomes(OOM_SCRIPT)
    for name in ("laplacian", "laplacian_float32", "smooth", "Smoother", "EnhanceBrush", "DeformBinding", "skeleton"):
        assert re.fullmatch(r"MeshError not enough memory for .+ \(\d+\.\d MB\): the mesh is too large for this machine",
                            got[name]), f"{name}: {got[name]}"
    assert "positions widened to float64" in got["laplacian_float32"]


# -- deform scale factors (item 2) --------------------------------------------------------


@pytest.fixture(scope="module")
def sphere():
    V, cv, fo = cube_sphere(6, "mixed", seed=2)
    w = (np.abs(V[:, 2]) > 0.7).astype(float)
    return V, cv, fo, w


@pytest.mark.parametrize("kwargs, name", [
    (dict(anchors="soft", strength=1e160), "strength"),
    (dict(anchors="soft", strength=1e-300), "strength"),
    (dict(anchors="hard", laplacian_weight=1e300), "laplacian_weight"),
    (dict(anchors="soft", laplacian_weight=1e300), "laplacian_weight"),
    (dict(anchors="hard", laplacian_weight=1e-200), "laplacian_weight"),
])
def test_deform_scale_factors_out_of_range_raise_value_error_by_name(sphere, kwargs, name):
    V, cv, fo, w = sphere
    with pytest.raises(ValueError, match=name):
        tqlbo.DeformBinding(V, cv, fo, w, **kwargs)


def test_deform_anchor_weight_out_of_range_is_named(sphere):
    V, cv, fo, w = sphere
    w = w.copy()
    w[np.flatnonzero(w)[0]] = 1e200
    with pytest.raises(ValueError, match="anchor weight of vertex"):
        tqlbo.DeformBinding(V, cv, fo, w)


@pytest.mark.parametrize("strength", [1e-12, 1.0, 1e12])
@pytest.mark.parametrize("laplacian_weight", [1e-12, 1.0, 1e12])
def test_deform_at_the_range_limits_is_finite_or_a_solver_error(sphere, strength, laplacian_weight):
    V, cv, fo, w = sphere
    try:
        b = tqlbo.DeformBinding(V, cv, fo, w, anchors="soft", strength=strength, laplacian_weight=laplacian_weight)
        targets = V[b.anchors] + np.where(V[b.anchors, 2:3] > 0, 0.3, 0.0)
        out = b.solve(targets, iterations=2)
    except tqlbo.SolverError:
        return
    assert np.isfinite(out).all()


# -- coordinate range (item 3) -------------------------------------------------------------


def entry_points(V, cv, fo, s):
    """Each tool on V·s; outputs scaled back by 1/s."""
    w = (np.abs(V[:, 0]) > 2.0).astype(float)
    P = V * s
    out = {}
    _rows, _cols, values, mass = tqlbo.laplacian(P, cv, fo)
    out["laplacian"] = np.concatenate([values, mass / s**2])  # stiffness is scale-free, mass ∝ s²
    out["smooth"] = tqlbo.smooth(P, cv, fo, lambda_factor=2.0, iterations=2) / s
    b = tqlbo.DeformBinding(P, cv, fo, w)
    t = P[b.anchors] + np.where(P[b.anchors, :1] > 0, [[0.0, 0.7 * s, 0.0]], 0.0)
    out["deform"] = b.solve(t, iterations=3) / s
    br = tqlbo.EnhanceBrush(P, cv, fo)
    _idx, pos = br.dab(P, P[7], 1.2 * s, strength=-5.0, falloff="smooth", solver="cholesky")
    out["brush"] = pos / s
    sk = tqlbo.skeleton(P, cv, fo)
    out["skeleton"] = sk.nodes / s
    return out


@pytest.fixture(scope="module")
def ellipsoid():
    V, cv, fo = cube_sphere(6, "mixed", seed=11)
    V = V * [3.0, 1.0, 1.0] + [0.5, -0.25, 0.125]
    return V, cv, fo


@pytest.mark.parametrize("s", [1e80, 1e-80])
@pytest.mark.parametrize("tool", ["laplacian", "smooth", "deform", "brush", "skeleton"])
def test_coordinates_out_of_range_raise_mesh_error(ellipsoid, tool, s):
    V, cv, fo = ellipsoid
    P = V * s
    w = (np.abs(V[:, 0]) > 2.0).astype(float)
    calls = {
        "laplacian": lambda: tqlbo.laplacian(P, cv, fo),
        "smooth": lambda: tqlbo.smooth(P, cv, fo, lambda_factor=2.0),
        "deform": lambda: tqlbo.DeformBinding(P, cv, fo, w),
        "brush": lambda: tqlbo.EnhanceBrush(P, cv, fo).dab(P, P[7], 1.2 * s, strength=-5.0, falloff="smooth", solver="cholesky"),
        "skeleton": lambda: tqlbo.skeleton(P, cv, fo),
    }
    with pytest.raises(tqlbo.MeshError, match="supported range"):
        calls[tool]()


def test_coordinates_far_inside_the_range_scale_exactly(ellipsoid):
    V, cv, fo = ellipsoid
    ref = entry_points(V, cv, fo, 1.0)
    for s in (1e30, 1e-30):
        got = entry_points(V, cv, fo, s)
        for tool, want in ref.items():
            g = got[tool]
            assert np.isfinite(g).all(), tool
            scale = np.abs(want).max()
            np.testing.assert_allclose(g, want, rtol=0, atol=1e-9 * scale, err_msg=f"{tool} ×{s:g}")
