# SPDX-License-Identifier: GPL-3.0-or-later
"""Objects with state shared between threads (issue 15 item 4): calls on one ``Smoother``,
``EnhanceBrush`` or ``SkeletonContraction`` from several threads run one at a time and give
the single-thread results (they raised ``RuntimeError('Already borrowed')``); re-entering an
object from its own progress callback raises a ``RuntimeError`` that says what to do."""
import threading

import numpy as np
import pytest
import tqlbo
from shapes import cube_sphere
from test_skeleton import torus

THREADS = 4


def in_threads(work, n=THREADS):
    """Run work(k) in n threads started together; the results, or the first exception."""
    barrier = threading.Barrier(n)
    results, errors = [None] * n, []

    def main(k):
        barrier.wait()
        try:
            results[k] = work(k)
        except BaseException as e:
            errors.append(e)

    threads = [threading.Thread(target=main, args=(k,)) for k in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise errors[0]
    return results


@pytest.fixture(scope="module")
def sphere():
    return cube_sphere(16, "mixed", seed=2)


def test_one_smoother_from_several_threads(sphere):
    P = sphere[0]
    s = tqlbo.Smoother(*sphere)
    lams = [0.5, -2.0, 1.5, -4.0]
    expect = [tqlbo.smooth(*sphere, lambda_factor=lam, iterations=2) for lam in lams]
    for _ in range(3):
        got = in_threads(lambda k: s.smooth(P, lambda_factor=lams[k], iterations=2))
        for g, e in zip(got, expect):
            np.testing.assert_array_equal(g, e)


def test_one_brush_from_several_threads(sphere):
    P = sphere[0]
    brush = tqlbo.EnhanceBrush(*sphere)
    centres = [P[i] for i in (0, 100, 500, 900)]
    expect = [tqlbo.EnhanceBrush(*sphere).dab(P, c, 0.6, strength=-8.0) for c in centres]

    def work(k):
        out = []
        for _ in range(20):
            out.append(brush.dab(P, centres[k], 0.6, strength=-8.0))
            assert brush.stats["free"] > 0 and not brush.in_stroke
        return out

    for results, (i, x) in zip(in_threads(work), expect):
        for ri, rx in results:
            np.testing.assert_array_equal(ri, i)
            np.testing.assert_array_equal(rx, x)


def test_one_stroke_from_several_threads(sphere):
    P = sphere[0]
    brush = tqlbo.EnhanceBrush(*sphere)
    brush.begin_stroke(P)
    expect = brush.stroke_dab(P[7], 0.5, strength=-5.0)
    for results in in_threads(lambda k: [brush.stroke_dab(P[7], 0.5, strength=-5.0) for _ in range(20)]):
        for i, x in results:
            np.testing.assert_array_equal(i, expect[0])
            np.testing.assert_array_equal(x, expect[1])


def test_one_contraction_stepped_and_read_from_several_threads():
    P, cv, fo = torus(64, 24)
    job = tqlbo.SkeletonContraction(P, cv, fo)

    def work(k):
        while not job.done:
            if k % 2:
                job.step()
            else:
                assert job.positions().shape == P.shape
                assert 0.0 <= job.progress()["fraction"] <= 1.0
        return job.iteration

    in_threads(work)
    s = job.finish()
    t = tqlbo.skeleton(P, cv, fo)
    np.testing.assert_array_equal(s.edges, t.edges)
    np.testing.assert_array_equal(s.nodes, t.nodes)


def test_reentering_a_smoother_from_its_own_callback_says_what_to_do(sphere):
    P = sphere[0]
    s = tqlbo.Smoother(*sphere)
    other = tqlbo.Smoother(*sphere)
    seen = []

    def cb(info):
        seen.append(s.n_vertices)  # reading attributes is fine
        if info["done"] == 1:
            seen.append(other.smooth(P, lambda_factor=0.1))  # another Smoother is fine
            s.smooth(P)  # the same one cannot wait for itself

    with pytest.raises(RuntimeError, match="own progress callback; use another Smoother") as e:
        s.smooth(P, iterations=3, progress=cb)
    assert "Already borrowed" not in str(e.value)
    assert len(seen) == 3
    # And it is intact.
    np.testing.assert_array_equal(s.smooth(P, lambda_factor=0.3), tqlbo.smooth(*sphere, lambda_factor=0.3))


def test_deform_binding_solves_concurrently(sphere):
    P, cv, fo = sphere
    w = (np.abs(P[:, 2]) > 0.7).astype(float)
    b = tqlbo.DeformBinding(P, cv, fo, w)
    targets = [P[w > 0] + [0.0, 0.0, 0.1 * k] for k in range(THREADS)]
    expect = [b.solve(t, iterations=2) for t in targets]
    for got, e in zip(in_threads(lambda k: b.solve(targets[k], iterations=2)), expect):
        np.testing.assert_array_equal(got, e)
