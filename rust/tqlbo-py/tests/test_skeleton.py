# SPDX-License-Identifier: GPL-3.0-or-later
"""tqlbo.skeleton and tqlbo.SkeletonContraction: the binding's contract (shapes, dtypes, errors,
progress and cancellation, stepping), on generated shapes and the real models. The acceptance
tests on marching-cubes shapes (T1–T8) are in the Rust suite, rust/tqlbo/tests/skeleton.rs; the
comparison with skeletor and pygel3d is scripts/bench_skeleton.py.
"""
import itertools

import numpy as np
import pytest
import tqlbo
from shapes import flat, load_obj


def torus(nu=96, nv=32, R=1.0, r=0.3, quads=False):
    u = np.arange(nu) / nu * 2 * np.pi
    v = np.arange(nv) / nv * 2 * np.pi
    U, V = np.meshgrid(u, v, indexing="ij")
    P = np.stack([(R + r * np.cos(V)) * np.cos(U), (R + r * np.cos(V)) * np.sin(U), r * np.sin(V)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = i * nv + j, ((i + 1) % nu) * nv + j
    c, d = ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv
    if quads:
        polys = np.stack([a, b, c, d], -1).reshape(-1, 4).tolist()
    else:
        polys = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)]).tolist()
    return flat(P, polys)


def topology(s):
    deg = s.degrees
    return {"leaves": int((deg == 1).sum()), "junctions": int((deg >= 3).sum()), "cycles": s.cycles}


def core_deviation(nodes, R=1.0):
    rho = np.hypot(nodes[:, 0], nodes[:, 1])
    return np.hypot(rho - R, nodes[:, 2])


@pytest.mark.parametrize("quads", [False, True])
def test_torus_gives_one_cycle_on_the_core_circle(quads):
    P, cv, fo = torus(quads=quads)
    s = tqlbo.skeleton(P, cv, fo)
    assert s.nodes.shape[1] == 3 and s.nodes.dtype == np.float64
    assert s.edges.shape[1] == 2 and s.edges.dtype == np.int32
    assert s.vertex_node.shape == (len(P),) and s.vertex_node.dtype == np.int32
    assert s.contracted.shape == P.shape
    assert topology(s) == {"leaves": 0, "junctions": 0, "cycles": 1}
    dev = core_deviation(s.nodes) / 0.3
    assert np.median(dev) <= 0.03 and dev.max() <= 0.10
    c = s.components[0]
    assert c["stop"] == "volume_ratio" and c["ratio"] <= 1e-5 and c["holes_filled"] == 0
    # Every node stands for a region: vertex_node covers all nodes.
    assert set(np.unique(s.vertex_node)) == set(range(len(s.nodes)))


def test_float32_positions_and_scale_do_not_change_the_topology():
    P, cv, fo = torus(64, 24)
    a = tqlbo.skeleton(P, cv, fo)
    b = tqlbo.skeleton((P * 1000.0).astype(np.float32), cv.astype(np.int64), fo)
    assert topology(a) == topology(b)
    assert len(a.nodes) == len(b.nodes)
    assert np.abs(b.nodes / 1000.0 - a.nodes).max() < 1e-3


def test_contracted_preview_after_n_iterations_shrinks_monotonically():
    P, cv, fo = torus(64, 24)
    def thickness(X):
        # The tube's radius: spread around its own (contracted) core circle.
        rho = np.hypot(X[:, 0], X[:, 1])
        return np.hypot(rho - rho.mean(), X[:, 2]).mean()

    job = tqlbo.SkeletonContraction(P, cv, fo)
    spread = [thickness(job.positions())]
    while not job.done:
        job.step()
        spread.append(thickness(job.positions()))
        assert 0.0 <= job.progress()["fraction"] <= 1.0
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(spread)), spread
    assert spread[-1] < 0.05 * spread[0]
    s = job.finish()
    assert topology(s)["cycles"] == 1
    with pytest.raises(RuntimeError, match="already finished"):
        job.step()
    # Same result as the one-call API.
    t = tqlbo.skeleton(P, cv, fo)
    np.testing.assert_array_equal(s.edges, t.edges)
    np.testing.assert_allclose(s.nodes, t.nodes)


def test_max_iterations_is_reported():
    P, cv, fo = torus(64, 24)
    s = tqlbo.skeleton(P, cv, fo, max_iterations=1)
    assert s.components[0]["stop"] == "max_iterations" and s.components[0]["iterations"] == 1


def test_two_components_and_a_loose_vertex():
    P1, cv1, fo1 = torus(48, 16)
    P2, cv2, fo2 = torus(48, 16)
    P = np.vstack([P1, [[0.0, 0.0, 50.0]], P2 + [5.0, 0.0, 0.0]])
    cv = np.concatenate([cv1, cv2 + len(P1) + 1]).astype(np.int32)
    fo = np.concatenate([fo1, fo2[1:] + fo1[-1]]).astype(np.int32)
    s = tqlbo.skeleton(P, cv, fo)
    assert len(s.components) == 2 and s.cycles == 2
    assert s.vertex_node[len(P1)] == -1
    np.testing.assert_array_equal(s.contracted[len(P1)], P[len(P1)])
    assert set(s.node_component[s.vertex_node[: len(P1)]]) == {0}
    assert set(s.node_component[s.vertex_node[len(P1) + 1 :]]) == {1}


def test_open_hand_is_handled_and_gives_five_fingers_and_the_wrist(models_dir):
    (P, cv, fo), _ = load_obj(models_dir / "hand_lowres_open.obj")
    s = tqlbo.skeleton(P, cv, fo)
    assert s.components[0]["holes_filled"] == 1
    t = topology(s)
    assert t["cycles"] == 0 and t["leaves"] >= 6


def test_plane_constraint_option_runs():
    P, cv, fo = torus(48, 16)
    s = tqlbo.skeleton(P, cv, fo, wd=1.0)
    assert topology(s) == {"leaves": 0, "junctions": 0, "cycles": 1}


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"sl": 0.5}, "sl"),
        ({"wl0": -1.0}, "wl0"),
        ({"wd": float("nan")}, "wd"),
        ({"volume_ratio": 1.5}, "volume_ratio"),
        ({"max_iterations": -1}, "max_iterations"),
        ({"laplacian": "bogus"}, "bogus"),
        ({"shape_weight": 0.0, "sampling_weight": 0.0}, "cannot both be 0"),
    ],
)
def test_bad_parameters_raise_parameter_error(kw, match):
    P, cv, fo = torus(16, 8)
    with pytest.raises(tqlbo.ParameterError, match=match):
        tqlbo.skeleton(P, cv, fo, **kw)


def test_bad_mesh_raises_mesh_error():
    P, cv, fo = torus(16, 8)
    P[5, 0] = np.nan
    with pytest.raises(tqlbo.MeshError, match="vertex 5"):
        tqlbo.skeleton(P, cv, fo)
    with pytest.raises(tqlbo.MeshError):
        tqlbo.skeleton(P[:10], cv, fo)
