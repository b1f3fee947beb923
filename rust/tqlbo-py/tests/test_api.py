# SPDX-License-Identifier: GPL-3.0-or-later
"""The shape of the Python API, for every entry point: keyword-only options, one rule for bad
parameter values (issue 15 item 5), the exception hierarchy, and the type stubs
(python/tqlbo/_native.pyi) against the compiled module (mypy's stubtest, and every keyword
and default against the native option table)."""
import ast
import inspect
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import tqlbo
from shapes import cube_sphere

STUB = Path(tqlbo._native.__file__).with_name("_native.pyi")


@pytest.fixture(scope="module")
def mesh():
    return cube_sphere(4)


@pytest.fixture(scope="module")
def weights(mesh):
    P = mesh[0]
    return (np.abs(P[:, 2]) > 0.8).astype(np.float64)


# Every public entry point as (name, call(mesh, weights, *args, **kwargs)); the positional
# arguments are the required inputs, so calling with one more positional must fail.
def _entry_points():
    def brush(P, cv, fo):
        return tqlbo.EnhanceBrush(P, cv, fo)

    def binding(P, cv, fo, w):
        return tqlbo.DeformBinding(P, cv, fo, w)

    bones = (np.array([[0.0, 0.0, -0.5], [0.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.5]]))

    return {
        "laplacian": lambda P, cv, fo, w, *a, **k: tqlbo.laplacian(P, cv, fo, *a, **k),
        "smooth": lambda P, cv, fo, w, *a, **k: tqlbo.smooth(P, cv, fo, *a, **k),
        "Smoother": lambda P, cv, fo, w, *a, **k: tqlbo.Smoother(P, cv, fo, *a, **k),
        "Smoother.smooth": lambda P, cv, fo, w, *a, **k: tqlbo.Smoother(P, cv, fo).smooth(P, *a, **k),
        "skeleton": lambda P, cv, fo, w, *a, **k: tqlbo.skeleton(P, cv, fo, *a, **k),
        "SkeletonContraction": lambda P, cv, fo, w, *a, **k: tqlbo.SkeletonContraction(P, cv, fo, *a, **k),
        "DeformBinding": tqlbo.DeformBinding,
        "DeformBinding.solve": lambda P, cv, fo, w, *a, **k: binding(P, cv, fo, w).solve(P, *a, **k),
        "EnhanceBrush": lambda P, cv, fo, w, *a, **k: tqlbo.EnhanceBrush(P, cv, fo, *a, **k),
        "EnhanceBrush.dab": lambda P, cv, fo, w, *a, **k: brush(P, cv, fo).dab(P, P[0], 0.5, *a, **k),
        "EnhanceBrush.apply": lambda P, cv, fo, w, *a, **k: brush(P, cv, fo).apply(P, P[0], 0.5, *a, **k),
        "EnhanceBrush.stroke_dab": lambda P, cv, fo, w, *a, **k: _stroke(brush(P, cv, fo), P).stroke_dab(P[0], 0.5, *a, **k),
        "skin_weights": lambda P, cv, fo, w, *a, **k: tqlbo.skin_weights(P, cv, fo, *bones, *a, **k),
    }


def _stroke(b, P):
    b.begin_stroke(P)
    return b


ENTRY_POINTS = _entry_points()


def test_every_entry_point_with_options_is_in_the_option_table():
    assert set(tqlbo._native._OPTIONS) == set(ENTRY_POINTS)


@pytest.mark.parametrize("name", sorted(ENTRY_POINTS))
def test_defaults_run_and_options_are_keyword_only(mesh, weights, name):
    call = ENTRY_POINTS[name]
    call(*mesh, weights)  # the defaults work
    options = tqlbo._native._OPTIONS[name]
    first, default = next(iter(options.items()))
    with pytest.raises(TypeError, match="positional"):
        call(*mesh, weights, default)
    call(*mesh, weights, **{first: default})  # the same value by keyword is fine


@pytest.mark.parametrize("name", sorted(ENTRY_POINTS))
def test_unknown_keywords_are_type_errors_listing_the_options(mesh, weights, name):
    options = tqlbo._native._OPTIONS[name]
    with pytest.raises(TypeError, match="unexpected keyword argument 'lamda'") as e:
        ENTRY_POINTS[name](*mesh, weights, lamda=1.0)
    assert all(o in str(e.value) for o in options)


# --- one rule for bad parameter values (issue 15 item 5) -------------------------------------

# (entry point, parameter, kind) for every numeric, flag and choice option of every tool.
PARAMETERS = [
    ("smooth", "iterations", "count"),
    ("Smoother.smooth", "iterations", "count"),
    ("skeleton", "max_iterations", "count"),
    ("SkeletonContraction", "max_iterations", "count"),
    ("DeformBinding.solve", "iterations", "count"),
    ("skin_weights", "max_influences", "count"),
    ("skin_weights", "heat", "number"),
    ("skin_weights", "visibility", "flag"),
    ("skin_weights", "laplacian", "choice"),
    ("smooth", "lambda_factor", "number"),
    ("Smoother.smooth", "lambda_border", "number"),
    ("skeleton", "sl", "number"),
    ("DeformBinding", "laplacian_weight", "number"),
    ("EnhanceBrush.dab", "strength", "number"),
    ("EnhanceBrush.stroke_dab", "strength", "number"),
    ("smooth", "use_x", "flag"),
    ("Smoother.smooth", "use_volume_preserve", "flag"),
    ("skeleton", "refine", "flag"),
    ("DeformBinding", "accelerate", "flag"),
    ("laplacian", "normalized", "flag"),
    ("smooth", "solver", "choice"),
    ("laplacian", "kind", "choice"),
    ("DeformBinding", "rotation", "choice"),
    ("EnhanceBrush.apply", "falloff", "choice"),
    ("EnhanceBrush", "laplacian", "choice"),
]

BAD = {
    "count": [(-1, ValueError), (2**64, ValueError), (2.7, ValueError), (float("nan"), ValueError),
              (None, TypeError), ("3", TypeError), (True, TypeError)],
    "number": [(None, TypeError), ("1.0", TypeError), ([1.0], TypeError), (10**400, ValueError)],
    "flag": [(None, TypeError), (2, TypeError), (0.0, TypeError), ("yes", TypeError)],
    "choice": [(None, TypeError), (5, TypeError), ("no such thing", ValueError)],
}
GOOD = {"count": [3.0, np.int64(2), 1], "number": [np.float32(2.0), 2, np.int64(2)],
        "flag": [np.bool_(True), 1, 0, False], "choice": []}


@pytest.mark.parametrize("name,param,kind", PARAMETERS)
def test_bad_values_raise_type_or_value_errors_naming_the_parameter(mesh, weights, name, param, kind):
    for value, exc in BAD[kind]:
        with pytest.raises(exc) as e:
            ENTRY_POINTS[name](*mesh, weights, **{param: value})
        assert not isinstance(e.value, OverflowError), (value, e.value)
        assert param.lower() in str(e.value).lower(), (value, str(e.value))
        if exc is ValueError:
            assert isinstance(e.value, tqlbo.ParameterError), (value, type(e.value))
    for value in GOOD[kind]:
        ENTRY_POINTS[name](*mesh, weights, **{param: value})


def test_positional_numbers_follow_the_same_rule(mesh, weights):
    P, cv, fo = mesh
    b = tqlbo.DeformBinding(P, cv, fo, weights)
    for value, exc in BAD["count"]:
        with pytest.raises(exc, match="n_vertices"):
            b.check_topology(value, cv, fo)
    brush = tqlbo.EnhanceBrush(P, cv, fo)
    for value, exc in BAD["number"]:
        with pytest.raises(exc, match="radius"):
            brush.dab(P, P[0], value)
    with pytest.raises(TypeError, match="volume_reference"):
        tqlbo.smooth(P, cv, fo, volume_reference=5.0)
    with pytest.raises(TypeError, match="wl0"):
        tqlbo.skeleton(P, cv, fo, wl0="big")


def test_whole_floats_are_counts_not_truncated(mesh):
    P, cv, fo = mesh
    a = tqlbo.smooth(P, cv, fo, lambda_factor=0.5, iterations=3)
    np.testing.assert_array_equal(tqlbo.smooth(P, cv, fo, lambda_factor=0.5, iterations=3.0), a)
    np.testing.assert_array_equal(tqlbo.smooth(P, cv, fo, lambda_factor=0.5, iterations=np.int32(3)), a)


# --- exceptions ---------------------------------------------------------------------------------

def test_exception_hierarchy():
    assert issubclass(tqlbo.Error, Exception) and not issubclass(tqlbo.Error, (ValueError, RuntimeError))
    for cls, builtin in [(tqlbo.MeshError, ValueError), (tqlbo.ParameterError, ValueError), (tqlbo.SolverError, RuntimeError),
                         (tqlbo.Cancelled, RuntimeError), (tqlbo.InternalError, RuntimeError)]:
        assert issubclass(cls, tqlbo.Error) and issubclass(cls, builtin), cls
        assert cls.__module__ == "tqlbo" and getattr(tqlbo, cls.__name__) is cls
        assert cls.__doc__
        e = pickle.loads(pickle.dumps(cls("a message")))
        assert type(e) is cls and str(e) == "a message"
    assert not issubclass(tqlbo.MeshError, tqlbo.ParameterError)


def test_each_kind_of_failure_raises_its_class(mesh, weights):
    P, cv, fo = mesh
    bad = P.copy()
    bad[2] = np.inf
    with pytest.raises(tqlbo.MeshError, match="vertex 2"):
        tqlbo.smooth(bad, cv, fo)
    with pytest.raises(tqlbo.ParameterError, match="lambda_factor"):
        tqlbo.smooth(P, cv, fo, lambda_factor=1e9)
    with pytest.raises(tqlbo.ParameterError, match="no anchors"):
        tqlbo.DeformBinding(P, cv, fo, np.zeros(len(P)))
    with pytest.raises(tqlbo.Cancelled):
        tqlbo.smooth(P, cv, fo, iterations=2, progress=lambda info: False)
    with pytest.raises(tqlbo.InternalError, match="deliberate test panic"):
        tqlbo._native._panic_for_test()
    # Everything above is a tqlbo.Error.
    for call in (lambda: tqlbo.smooth(bad, cv, fo), lambda: tqlbo.laplacian(P, cv, fo, kind="x")):
        with pytest.raises(tqlbo.Error):
            call()


def test_bad_arrays_name_the_array(mesh, weights):
    P, cv, fo = mesh
    with pytest.raises(tqlbo.MeshError, match="positions must be a numeric"):
        tqlbo.smooth(P.astype(bool), cv, fo)
    with pytest.raises(tqlbo.MeshError, match="corner_verts must hold integers"):
        tqlbo.laplacian(P, cv.astype(float), fo)
    with pytest.raises(tqlbo.MeshError, match="face_offsets has values outside the int32 range"):
        tqlbo.laplacian(P, cv, fo.astype(np.int64) + 2**40)
    with pytest.raises(tqlbo.ParameterError, match=r"weights has 3 entries, expected \d+"):
        tqlbo.smooth(P, cv, fo, weights=[1.0, 0.0, 1.0])
    with pytest.raises(tqlbo.ParameterError, match="weights must be 1-D"):
        tqlbo.smooth(P, cv, fo, weights=np.ones((len(P), 2)))
    with pytest.raises(tqlbo.ParameterError, match="weights must be a numeric array"):
        tqlbo.smooth(P, cv, fo, weights=["a"] * len(P))
    with pytest.raises(tqlbo.ParameterError, match="center must have shape"):
        tqlbo.EnhanceBrush(P, cv, fo).dab(P, [1.0, 2.0], 0.5)


def test_rotations_of_non_finite_positions_raise_mesh_error(mesh, weights):
    """Issue 15 item 6: they returned identities."""
    P, cv, fo = mesh
    b = tqlbo.DeformBinding(P, cv, fo, weights)
    with pytest.raises(tqlbo.MeshError, match="vertex 0 has a non-finite coordinate"):
        b.rotations(np.full_like(P, np.nan))
    Q = P.copy()
    Q[7, 1] = -np.inf
    with pytest.raises(tqlbo.MeshError, match="vertex 7"):
        b.rotations(Q)
    with pytest.raises(tqlbo.MeshError, match="positions given for a mesh"):
        b.rotations(P[:-1])


# --- the type stubs ---------------------------------------------------------------------------

def _stub_keywords():
    """{qualname: {keyword-only name: default or REQUIRED}} from the stub (overloads merged)."""
    required = object()
    tree = ast.parse(STUB.read_text())
    out = {}

    def add(qual, fn):
        a = fn.args
        kw = out.setdefault(qual, {})
        for arg, default in zip(a.kwonlyargs, a.kw_defaults):
            value = required if default is None else ast.literal_eval(default)
            if kw.get(arg.arg, required) is required:
                kw[arg.arg] = value
        assert a.kwarg is None, f"{qual}: the stub spells out every keyword instead of **{a.kwarg.arg}"

    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            add(node.name, node)
        elif isinstance(node, ast.ClassDef):
            for item in node.body:
                if isinstance(item, ast.FunctionDef):
                    add(node.name if item.name == "__new__" else f"{node.name}.{item.name}", item)
    return out, required


def test_stub_keywords_and_defaults_are_the_native_options():
    """stubtest cannot see through ``**options``: every keyword the stub declares, and its default,
    must be an option of the native callable (or one of its explicit keywords)."""
    stub, required = _stub_keywords()
    for qual, options in tqlbo._native._OPTIONS.items():
        obj = tqlbo._native
        for part in qual.split("."):
            obj = getattr(obj, part)
        params = inspect.signature(obj).parameters.values()
        assert any(p.kind is p.VAR_KEYWORD for p in params), qual
        explicit = {p.name: p.default for p in params if p.kind is p.KEYWORD_ONLY}
        assert not set(explicit) & set(options), qual
        expected = {**explicit, **options}
        got = {k: v for k, v in stub[qual].items() if v is not required or k not in expected}
        assert set(stub[qual]) == set(expected), (qual, set(stub[qual]) ^ set(expected))
        for k, v in got.items():
            assert v == expected[k] and type(v) is type(expected[k]), (qual, k, v, expected[k])


def test_stubtest_finds_the_stub_in_agreement_with_the_module(tmp_path):
    assert STUB.is_file(), "the wheel must ship tqlbo/_native.pyi"
    env = dict(os.environ, MYPY_CACHE_DIR=str(Path(sys.prefix) / ".mypy_cache"))
    r = subprocess.run([sys.executable, "-m", "mypy.stubtest", "tqlbo._native"], check=False, cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and "Success: no issues found in 1 module" in r.stdout, r.stdout + r.stderr


def test_the_stub_types_a_typical_script(tmp_path):
    """mypy reads the stub for the package: a correct script passes, a positional option and a
    misspelt keyword fail."""
    good = tmp_path / "good.py"
    good.write_text(
        "import numpy as np\nimport tqlbo\n"
        "P = np.zeros((3, 3)); cv = np.arange(3, dtype=np.int32); fo = np.array([0, 3], dtype=np.int32)\n"
        "x: np.ndarray = tqlbo.smooth(P, cv, fo, lambda_factor=-1.0, iterations=2)\n"
        "y, report = tqlbo.smooth(P, cv, fo, return_report=True)\n"
        "s = tqlbo.skeleton(P, cv, fo, progress=lambda info: info['fraction'] < 1)\n"
        "n: int = s.cycles\n"
        "idx, new = tqlbo.EnhanceBrush(P, cv, fo).dab(P, P[0], 0.1, strength=-5.0)\n"
        "try:\n    tqlbo.DeformBinding(P, cv, fo, np.ones(3)).solve(P, iterations=1)\n"
        "except tqlbo.Error as e:\n    print(e)\n")
    bad = tmp_path / "bad.py"
    bad.write_text(
        "import numpy as np\nimport tqlbo\nP = np.zeros((3, 3))\n"
        "tqlbo.smooth(P, P, P, 0.5)\n"
        "tqlbo.smooth(P, P, P, lamda_factor=0.5)\n")
    env = dict(os.environ, MYPY_CACHE_DIR=str(Path(sys.prefix) / ".mypy_cache"))
    run = [sys.executable, "-m", "mypy", "--no-error-summary", "--python-version", "3.11"]
    r = subprocess.run([*run, str(good)], check=False, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    r = subprocess.run([*run, str(bad)], check=False, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 1 and r.stdout.count("error:") >= 2, r.stdout + r.stderr
    assert "lamda_factor" in r.stdout
