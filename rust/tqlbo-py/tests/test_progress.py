# SPDX-License-Identifier: GPL-3.0-or-later
"""The one progress-callback contract (tqlbo.__doc__) for every tool that takes ``progress=``:
one dict argument with the common keys, ``False`` cancels and nothing else does, a raised
exception propagates unchanged after the core stopped, a non-callable is refused before any
work (issue 15 item 6) — and Ctrl-C interrupts a long call with or without a callback
(issue 15 item 9); ``DeformBinding.solve`` too (issue 11)."""
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import tqlbo
from shapes import cube_sphere
from test_skeleton import torus

COMMON = {"tool": str, "done": int, "total": int, "fraction": float}


@pytest.fixture(scope="module")
def sphere():
    return cube_sphere(8)


@pytest.fixture(scope="module")
def ring():
    return torus(48, 16)


def run_smooth(mesh, **kw):
    return tqlbo.smooth(*mesh, lambda_factor=0.5, iterations=kw.pop("iterations", 4), **kw)


def run_smoother(mesh, **kw):
    return tqlbo.Smoother(*mesh).smooth(mesh[0], lambda_factor=0.5, iterations=kw.pop("iterations", 4), **kw)


def run_skeleton(mesh, **kw):
    return tqlbo.skeleton(*mesh, max_iterations=kw.pop("iterations", 30), **kw)


def caps(P):
    """Deform anchors: both ends of the x axis (weights), and targets that bend the +x end."""
    w = ((P[:, 0] > 0.7) | (P[:, 0] < -0.7)).astype(np.float64)
    return w


def bent_targets(b):
    A = b.rest_positions[b.anchors]
    c, s = np.cos(0.6), np.sin(0.6)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.where(A[:, :1] > 0, A @ R.T, A)


def run_deform(mesh, **kw):
    b = tqlbo.DeformBinding(*mesh, caps(mesh[0]), energy=kw.pop("energy", "arap"))
    return b.solve(bent_targets(b), iterations=kw.pop("iterations", 4), **kw)


def run_weights(mesh, **kw):
    heads = np.array([[-0.9 + 0.2 * b, 0.0, 0.0] for b in range(9)])  # nine bones: three solves
    return tqlbo.skin_weights(*mesh, heads, heads + [0.2, 0.0, 0.0], **kw)


TOOLS = {"smooth": (run_smooth, "sphere", "smooth"), "Smoother.smooth": (run_smoother, "sphere", "smooth"),
         "skeleton": (run_skeleton, "ring", "skeleton"), "DeformBinding.solve": (run_deform, "sphere", "deform"),
         "skin_weights": (run_weights, "sphere", "skin_weights")}


@pytest.fixture(params=sorted(TOOLS))
def tool(request, sphere, ring):
    run, mesh, name = TOOLS[request.param]
    return (lambda **kw: run(sphere if mesh == "sphere" else ring, **kw)), name


def check_common(infos, name):
    assert infos, "the callback was never called"
    for info in infos:
        assert list(info)[:4] == list(COMMON), list(info)
        for key, ty in COMMON.items():
            assert type(info[key]) is ty, (key, info[key])
        assert info["tool"] == name
        assert 0 <= info["done"] <= info["total"] or info["total"] == 0
        assert 0.0 <= info["fraction"] <= 1.0
    fractions = [i["fraction"] for i in infos]
    assert fractions == sorted(fractions), fractions


def test_one_dict_argument_with_the_common_keys(tool):
    run, name = tool
    infos = []
    run(progress=lambda *args: infos.append(args[0] if len(args) == 1 else pytest.fail(f"{len(args)} arguments")))
    check_common(infos, name)


def test_smooth_reports_before_each_iteration(sphere):
    infos = []
    run_smooth(sphere, iterations=5, progress=infos.append)
    check_common(infos, "smooth")
    assert [(i["done"], i["total"], i["iteration"], i["iterations"]) for i in infos] == [(k, 5, k, 5) for k in range(5)]
    assert [i["fraction"] for i in infos] == [k / 5 for k in range(5)]


def test_skeleton_reports_its_stages_and_keeps_its_keys(ring):
    infos = []
    sk = run_skeleton(ring, progress=infos.append)
    check_common(infos, "skeleton")
    assert list(infos[0]) == ["tool", "done", "total", "fraction", "stage", "iteration", "max_iterations", "ratio"]
    assert [i["stage"] for i in infos if i["stage"] != "contraction"] == ["surgery", "refinement", "refinement"]
    assert infos[-1]["fraction"] == 1.0
    iterations = sk.components[0]["iterations"]
    assert [i["done"] for i in infos if i["stage"] == "contraction"] == list(range(1, iterations + 1))
    assert all(i["total"] == 30 == i["max_iterations"] and i["done"] == i["iteration"] for i in infos)


@pytest.mark.parametrize("energy, iterations, solves", [("arap", 5, 5), ("arap", 0, 1), ("laplacian", 3, 4)])
def test_deform_reports_before_each_solve(sphere, energy, iterations, solves):
    infos = []
    run_deform(sphere, energy=energy, iterations=iterations, progress=infos.append)
    check_common(infos, "deform")
    assert list(infos[0]) == ["tool", "done", "total", "fraction", "solve", "solves", "energy"]
    assert [(i["done"], i["total"], i["solve"], i["solves"], i["energy"]) for i in infos] == \
        [(k, solves, k, solves, energy) for k in range(solves)]


def test_a_deform_binding_stopped_by_its_callback_is_intact(sphere):
    """Cancelled (False), a raised exception and a KeyboardInterrupt from the callback all leave
    the binding as it was: the next solve is bit-identical to one made before."""
    b = tqlbo.DeformBinding(*sphere, caps(sphere[0]))
    t = bent_targets(b)
    before = b.solve(t, iterations=6)
    with pytest.raises(tqlbo.Cancelled):
        b.solve(t, iterations=6, progress=lambda info: info["done"] < 3)
    with pytest.raises(ZeroDivisionError):
        b.solve(t, iterations=6, progress=lambda info: 1 / (2 - info["done"]) and None)

    def interrupt(info):
        if info["done"] == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        b.solve(t, iterations=6, progress=interrupt)
    np.testing.assert_array_equal(b.solve(t, iterations=6), before)
    np.testing.assert_array_equal(b.solve(t, iterations=6, progress=lambda info: None), before)


def test_skeleton_contraction_progress_has_the_callback_shape(ring):
    job = tqlbo.SkeletonContraction(*ring)
    seen = []
    run_skeleton(ring, progress=seen.append)
    contraction = [i for i in seen if i["stage"] == "contraction"]
    k = 0
    while not job.done:
        job.step()
        info = job.progress()
        assert info == contraction[k], (info, contraction[k])
        k += 1
    assert k == len(contraction)


@pytest.mark.parametrize("answer", [None, True, 0, "", 1, [], "no"])
def test_only_false_cancels(tool, answer):
    run, _ = tool
    calls = []
    run(progress=lambda info: calls.append(info) or answer)
    assert len(calls) > 1


@pytest.mark.parametrize("false", [False, np.False_])
def test_false_cancels_with_cancelled(tool, false):
    run, _ = tool
    calls = []
    with pytest.raises(tqlbo.Cancelled) as e:
        run(progress=lambda info: calls.append(info) or (false if info["done"] >= 1 else None))
    assert isinstance(e.value, tqlbo.Error) and "progress callback returned False" in str(e.value)
    assert calls[-1]["done"] == 1


def test_a_raised_exception_propagates_unchanged(tool):
    run, _ = tool

    class Boom(Exception):
        pass

    raised = Boom("from the callback")

    def cb(info):
        if info["done"] >= 1:
            raise raised

    with pytest.raises(Boom) as e:
        run(progress=cb)
    assert e.value is raised

    def interrupt(info):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):  # a BaseException too
        run(progress=interrupt)


def test_a_smoother_stopped_by_its_callback_is_intact(sphere):
    """The core stopped cleanly: the same Smoother gives the fresh result afterwards."""
    P = sphere[0]
    s = tqlbo.Smoother(*sphere)
    with pytest.raises(ZeroDivisionError):
        s.smooth(P, lambda_factor=-3.0, iterations=3, progress=lambda info: 1 / (2 - info["done"]) and None)
    with pytest.raises(tqlbo.Cancelled):
        s.smooth(P, lambda_factor=-3.0, iterations=3, progress=lambda info: info["done"] < 1)
    np.testing.assert_array_equal(s.smooth(P, lambda_factor=-3.0, iterations=3),
                                  tqlbo.smooth(*sphere, lambda_factor=-3.0, iterations=3))


@pytest.mark.parametrize("bad", [5, "print", [print], object()])
def test_non_callable_progress_is_refused_before_any_work(sphere, ring, bad):
    """Issue 15 item 6: even with nothing to iterate."""
    P = sphere[0]
    calls = [
        lambda: tqlbo.smooth(*sphere, iterations=0, progress=bad),
        lambda: tqlbo.Smoother(*sphere).smooth(P, iterations=0, progress=bad),
        lambda: tqlbo.skeleton(*ring, max_iterations=0, progress=bad),
        lambda: tqlbo.DeformBinding(*sphere, caps(P)).solve(P, iterations=0, progress=bad),
        # Checked before the mesh: a bad mesh still gets the progress error first.
        lambda: tqlbo.smooth(P[:3], sphere[1], sphere[2], progress=bad),
    ]
    for call in calls:
        with pytest.raises(TypeError, match="progress must be callable or None"):
            call()


# --- Ctrl-C (issue 15 item 9) -----------------------------------------------------------------

# The child first gives SIGINT Python's own handler back: a test run started in the background by a
# non-interactive shell (`scripts/test ... &`, nohup) inherits SIGINT *ignored*, Python then installs
# no handler, and Ctrl-C could not be simulated at all (the call would run to its end).
CHILD = """
import signal, sys
signal.signal(signal.SIGINT, signal.default_int_handler)
sys.path.insert(0, {tests!r})
import numpy as np, tqlbo
from shapes import cube_sphere
from test_skeleton import torus
{setup}
print("ready", flush=True)
{call}
print("finished", flush=True)
"""

DEFORM_SETUP = ("P, cv, fo = cube_sphere(64); w = ((P[:, 0] > 0.7) | (P[:, 0] < -0.7)).astype(float); "
                "b = tqlbo.DeformBinding(P, cv, fo, w); A = P[b.anchors]; "
                "T = np.where(A[:, :1] > 0, A @ np.array([[0.8, -0.6, 0], [0.6, 0.8, 0], [0, 0, 1.0]]).T, A)")

LONG_CALLS = {
    # Each runs for many minutes when not interrupted (10 000 iterations, 1000 contractions).
    "smooth": ("P, cv, fo = cube_sphere(24)", "tqlbo.smooth(P, cv, fo, lambda_factor=1.0, iterations=10000)"),
    "Smoother.smooth": ("P, cv, fo = cube_sphere(24); s = tqlbo.Smoother(P, cv, fo)",
                        "s.smooth(P, lambda_factor=1.0, iterations=10000, progress=None)"),
    "skeleton": ("P, cv, fo = torus(128, 48)",
                 "tqlbo.skeleton(P, cv, fo, sl=1.0, wl0=1e-3, volume_ratio=0.0, max_iterations=1000)"),
    # 1000 local/global steps at 24k vertices (several seconds even on a quiet machine).
    "DeformBinding.solve": (DEFORM_SETUP, "b.solve(T, iterations=1000)"),
}


def interrupt(setup, call, after=0.5, limit=30.0, what="the call"):
    """Run `call` in a child Python, send SIGINT `after` seconds into it; (seconds to exit, stdout, stderr, rc).
    Fails the test when the child still runs `limit` seconds after the signal."""
    code = CHILD.format(tests=str(Path(__file__).parent), setup=setup, call=call)
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "ready", child.stderr.read()
        time.sleep(after)
        child.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        try:
            out, err = child.communicate(timeout=limit)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{what}: still running {limit:.0f} s after SIGINT")
        return time.monotonic() - t0, out, err, child.returncode
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()


@pytest.mark.parametrize("name", sorted(LONG_CALLS))
def test_ctrl_c_interrupts_a_long_call_without_a_callback(name):
    seconds, out, err, rc = interrupt(*LONG_CALLS[name], what=name)
    assert "finished" not in out
    assert rc != 0 and "KeyboardInterrupt" in err, err
    # Generous for a loaded machine: one iteration is well under a second.
    assert seconds < 10.0, f"{name} took {seconds:.1f} s to stop"


def test_an_interrupted_smoother_is_still_usable():
    setup = "P, cv, fo = cube_sphere(24); s = tqlbo.Smoother(P, cv, fo)"
    call = textwrap.dedent("""
        try:
            s.smooth(P, lambda_factor=1.0, iterations=10000)
        except KeyboardInterrupt:
            print("interrupted", flush=True)
        a = s.smooth(P, lambda_factor=1.0, iterations=2)
        b = tqlbo.smooth(P, cv, fo, lambda_factor=1.0, iterations=2)
        print("usable" if np.array_equal(a, b) else "different", flush=True)
        raise SystemExit(0)
    """)
    _, out, err, rc = interrupt(setup, call, what="Smoother.smooth")
    assert rc == 0 and out.split() == ["interrupted", "usable"], (out, err)


def test_an_interrupted_deform_binding_is_still_usable():
    call = textwrap.dedent("""
        a = b.solve(T, iterations=3)
        try:
            b.solve(T, iterations=1000)
        except KeyboardInterrupt:
            print("interrupted", flush=True)
        print("usable" if np.array_equal(b.solve(T, iterations=3), a) else "different", flush=True)
        raise SystemExit(0)
    """)
    _, out, err, rc = interrupt(DEFORM_SETUP, call, what="DeformBinding.solve")
    assert rc == 0 and out.split() == ["interrupted", "usable"], (out, err)
