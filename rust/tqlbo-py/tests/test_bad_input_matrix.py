# SPDX-License-Identifier: GPL-3.0-or-later
"""The bad-input matrix of issue 15: every public entry point of the Python API × every kind of
bad input, one table.

For each case the test asserts the exception type, that the message names the culprit (the
array or parameter; a regular expression per case), and that no input array was changed (each
is copied before the call and compared bit for bit after, NaNs included).

Entry points (``tqlbo.__all__`` and ``_native.pyi``): ``laplacian``, ``smooth``, ``Smoother``
and ``Smoother.smooth``, ``skeleton``, ``SkeletonContraction`` (+ ``step``), ``DeformBinding``
(+ ``solve``, ``rotations``, ``check_topology``), ``EnhanceBrush`` (+ ``dab``, ``apply``,
``begin_stroke`` / ``stroke_dab``), ``skin_weights``, and the batch entry point ``tqlbo.batch.run_batch``.
``test_every_entry_point_is_in_the_matrix`` fails when a public callable is added without a row
here.

The bad inputs:

* malformed arrays — wrong shape, wrong dtype, empty, out-of-range and negative indices, indices
  beyond int32, broken face offsets; non-contiguous arrays are *accepted* and give the
  contiguous answer;
* coordinates — NaN, ±inf, beyond the supported range (1e80), a mesh too small for it (1e-80);
* a face above the corner limit;
* parameters — every keyword option of every tool from ``_native._OPTIONS``, by the type of its
  default: None, a string, NaN, ±huge, negative, fractional and overflowing counts, a bool
  where a count is due, non-flags, unknown choices;
* callbacks — not callable, raising, returning non-bools (continue), returning ``False``
  (cancel), taking the wrong arguments;
* shared objects — one ``Smoother`` / ``EnhanceBrush`` / ``SkeletonContraction`` given bad input
  from several threads at once (each thread gets its own error), and re-entered from its own
  progress callback.

Numerics of the limits are in ``test_bad_input.py`` and ``rust/tqlbo/tests/bad_input.rs``.
"""
import math
import re
import threading

import numpy as np
import pytest
import tqlbo
from shapes import cube_sphere, flat

V0, CV0, FO0 = cube_sphere(3, "mixed", seed=5)
N0 = len(V0)
W0 = (V0[:, 2] > 0.6).astype(float)  # deform anchors: the top cap
BH0 = np.array([[0.0, 0.0, -0.6], [0.0, 0.0, 0.0]])  # two bones along z (skin_weights)
BT0 = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.6]])
LIMIT = 2048  # tqlbo::operators::pattern::MAX_COMPLETE_CORNERS

# Per entry point: which of the mesh arrays it takes (others are built from the good mesh).
MESH = ("positions", "corner_verts", "face_offsets")


def _good():
    return {"positions": V0.copy(), "corner_verts": CV0.copy(), "face_offsets": FO0.copy()}


def _binding():
    return tqlbo.DeformBinding(V0, CV0, FO0, W0)


def _targets(b):
    return V0[b.anchors] + [0.0, 0.0, 0.2]


def _dab_sphere(P):
    """A dab sphere around vertex 7 holding every vertex of ``P`` (the brush checks the
    coordinates of the vertices inside its sphere: each dab costs its region, not the mesh)."""
    P = np.asarray(P)
    if P.dtype.kind not in "fiu" or P.ndim != 2 or P.shape[1:] != (3,) or len(P) <= 7:
        return V0[7], 3.0
    P = P.astype(float)
    c = P[7] if np.isfinite(P[7]).all() else V0[7]
    finite = P[np.isfinite(P).all(axis=1)]
    return c, 3.0 * max(np.abs(finite - c).max(initial=0.0), 1e-300)


def _dab(method):
    def call(a, **kw):
        c, r = _dab_sphere(a["positions"])
        return getattr(tqlbo.EnhanceBrush(V0, CV0, FO0), method)(a["positions"], c, r, **kw)

    return call


def _stroke(a, **kw):
    br = tqlbo.EnhanceBrush(V0, CV0, FO0)
    br.begin_stroke(a["positions"])
    try:
        return br.stroke_dab(*_dab_sphere(a["positions"]), **kw)
    finally:
        br.end_stroke()


def _contraction_step(a, **kw):
    c = tqlbo.SkeletonContraction(a["positions"], a["corner_verts"], a["face_offsets"], **kw)
    c.step()
    return c


# name → (the mesh arrays it takes, call(arrays, **keywords), the options table key or None)
ENTRY = {
    "laplacian": (MESH, lambda a, **kw: tqlbo.laplacian(a["positions"], a["corner_verts"], a["face_offsets"], **kw), "laplacian"),
    "smooth": (MESH, lambda a, **kw: tqlbo.smooth(a["positions"], a["corner_verts"], a["face_offsets"], **kw), "smooth"),
    "Smoother": (MESH, lambda a, **kw: tqlbo.Smoother(a["positions"], a["corner_verts"], a["face_offsets"], **kw), "Smoother"),
    "Smoother.smooth": (("positions",), lambda a, **kw: tqlbo.Smoother(V0, CV0, FO0).smooth(a["positions"], **kw),
                        "Smoother.smooth"),
    "Smoother.prepare_family": (("positions",), lambda a, **kw: tqlbo.Smoother(V0, CV0, FO0).prepare_family(
        a["positions"], [-5.0, -40.0], **kw), "Smoother.smooth"),
    "skeleton": (MESH, lambda a, **kw: tqlbo.skeleton(a["positions"], a["corner_verts"], a["face_offsets"], **kw), "skeleton"),
    "SkeletonContraction": (MESH, _contraction_step, "SkeletonContraction"),
    "DeformBinding": (MESH, lambda a, **kw: tqlbo.DeformBinding(a["positions"], a["corner_verts"], a["face_offsets"],
                                                                a.get("anchor_weights", W0), **kw), "DeformBinding"),
    "DeformBinding.solve": ((), lambda a, **kw: (lambda b: b.solve(_targets(b), **kw))(_binding()), "DeformBinding.solve"),
    "DeformBinding.rotations": (("positions",), lambda a, **kw: _binding().rotations(a["positions"], **kw), None),
    "DeformBinding.check_topology": (("corner_verts", "face_offsets"),
                                     lambda a, **kw: _binding().check_topology(N0, a["corner_verts"], a["face_offsets"], **kw), None),
    "EnhanceBrush": (MESH, lambda a, **kw: tqlbo.EnhanceBrush(a["positions"], a["corner_verts"], a["face_offsets"], **kw),
                     "EnhanceBrush"),
    "EnhanceBrush.dab": (("positions",), _dab("dab"), "EnhanceBrush.dab"),
    "EnhanceBrush.apply": (("positions",), _dab("apply"), "EnhanceBrush.dab"),
    "EnhanceBrush.stroke_dab": (("positions",), _stroke, "EnhanceBrush.dab"),
    "skin_weights": (MESH, lambda a, **kw: tqlbo.skin_weights(a["positions"], a["corner_verts"], a["face_offsets"], BH0, BT0, **kw),
                     "skin_weights"),
}

# The options tables' keys as the module names them, for the entry points above.
OPTIONS = tqlbo._native._OPTIONS


def _same(before, after):
    """Bit-identical arrays (NaNs compare equal)."""
    return before.dtype == after.dtype and before.shape == after.shape and before.tobytes() == after.tobytes()


def check(entry, arrays, keywords, exc, match):
    """Calls ``entry`` with ``arrays`` (replacing the good mesh's) and ``keywords``; asserts the
    exception and its message, and that no array given was changed."""
    _, call, _ = ENTRY[entry]
    a = _good()
    a.update(arrays)
    copies = {k: np.array(v, copy=True) for k, v in a.items() if isinstance(v, np.ndarray)}
    kept = {k: v for k, v in a.items() if isinstance(v, np.ndarray)}
    with pytest.raises(exc) as info:
        call(a, **keywords)
    msg = str(info.value)
    assert match is None or re.search(match, msg), f"{entry}: {type(info.value).__name__}({msg!r}) does not name {match!r}"
    for k, v in kept.items():
        assert _same(copies[k], v), f"{entry} changed its input {k}"
    return info.value


def test_every_entry_point_is_in_the_matrix():
    def is_exception(x):
        return isinstance(x, type) and issubclass(x, BaseException)

    public = {n for n in tqlbo.__all__ if callable(getattr(tqlbo, n)) and not is_exception(getattr(tqlbo, n))}
    assert {"smooth", "Smoother", "DeformBinding"} <= public
    covered = {e.split(".")[0] for e in ENTRY} | {"Skeleton"}  # Skeleton: a result, made by skeleton()/finish()
    assert public <= covered, f"public callables without a row in the matrix: {sorted(public - covered)}"
    methods = {
        "Smoother": {"smooth", "prepare_family", "clear_family"},  # clear_family takes no input
        "DeformBinding": {"solve", "rotations", "check_topology"},
        "EnhanceBrush": {"dab", "apply", "begin_stroke", "stroke_dab", "end_stroke"},
        "SkeletonContraction": {"step", "progress", "positions", "finish"},
    }
    for cls, known in methods.items():
        have = {m for m in dir(getattr(tqlbo, cls)) if not m.startswith("_") and callable(getattr(getattr(tqlbo, cls), m))}
        assert have <= known, f"{cls} has methods the matrix does not know: {sorted(have - known)}"
    assert set(OPTIONS) >= {v[2] for v in ENTRY.values() if v[2]}


# -- malformed arrays ----------------------------------------------------------------------

def _ngon_mesh(n):
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return flat(np.column_stack([np.cos(t), np.sin(t), np.zeros(n)]), [list(range(n))])


_big_cv = CV0.astype(np.int64)
_big_cv[4] = 2**40
_nan = V0.copy()
_nan[7, 1] = np.nan
_inf = V0.copy()
_inf[3, 0] = -np.inf
_fo_start = FO0.copy()
_fo_start[0] = 1
_fo_end = FO0.copy()
_fo_end[-1] += 1
_fo_dec = FO0.copy()
_fo_dec[2], _fo_dec[3] = _fo_dec[3], _fo_dec[2]
_cv_neg = CV0.copy()
_cv_neg[5] = -1
_cv_oob = CV0.copy()
_cv_oob[5] = N0
_cv_rep = CV0.copy()
_cv_rep[1] = _cv_rep[0]  # face 0 uses its first vertex twice

# (array, bad value, exception, message pattern)
ARRAY_CASES = [
    ("positions", V0[:, :2].copy(), tqlbo.MeshError, r"positions must have shape \(N, 3\), got \(\d+, 2\)"),
    ("positions", V0.ravel().copy(), tqlbo.MeshError, r"positions must have shape \(N, 3\)"),
    ("positions", V0[None].copy(), tqlbo.MeshError, r"positions must have shape \(N, 3\)"),
    ("positions", V0.astype(str), tqlbo.MeshError, r"positions must be a numeric"),
    ("positions", V0.astype(complex), (tqlbo.MeshError, TypeError), r"positions"),
    ("positions", V0.astype(object), (tqlbo.MeshError,), r"positions"),
    ("positions", np.zeros((0, 3)), tqlbo.MeshError, r"positions|vertices|0 positions"),
    ("positions", V0[:-1].copy(), tqlbo.MeshError, r"vertex|positions|vertices"),
    ("positions", _nan, tqlbo.MeshError, r"vertex 7 has a non-finite coordinate"),
    ("positions", _inf, tqlbo.MeshError, r"vertex 3 has a non-finite coordinate"),
    ("positions", V0 * 1e80, tqlbo.MeshError, r"out of the supported range"),
    ("positions", V0 * 1e-80, tqlbo.MeshError, r"too small for the supported range"),
    ("corner_verts", CV0.astype(float) + 0.5, tqlbo.MeshError, r"corner_verts must hold integers"),
    ("corner_verts", CV0.reshape(-1, 1).copy(), tqlbo.MeshError, r"corner_verts must be 1-D"),
    ("corner_verts", _big_cv, tqlbo.MeshError, r"corner_verts has values outside the int32 range"),
    ("corner_verts", _cv_neg, tqlbo.MeshError, r"uses vertex -1"),
    ("corner_verts", _cv_oob, tqlbo.MeshError, rf"uses vertex {N0} but the mesh has {N0} vertices"),
    ("corner_verts", _cv_rep, tqlbo.MeshError, r"face 0 uses vertex \d+ more than once"),
    ("corner_verts", np.zeros(0, np.int32), tqlbo.MeshError, r"face_offsets ends at \d+ but there are 0 corners"),
    ("face_offsets", np.zeros(0, np.int32), tqlbo.MeshError, r"face_offsets is empty"),
    ("face_offsets", _fo_start, tqlbo.MeshError, r"face_offsets must start at 0"),
    ("face_offsets", _fo_end, tqlbo.MeshError, r"face_offsets ends at"),
    ("face_offsets", _fo_dec, tqlbo.MeshError, r"face_offsets decreases at face 2 \(12 then 8\)"),
    ("face_offsets", FO0.astype(float), tqlbo.MeshError, r"face_offsets must hold integers"),
    ("face_offsets", "0 3 6", tqlbo.MeshError, r"face_offsets"),
]


def _array_cases():
    for entry, (takes, _, _) in ENTRY.items():
        for k, (name, *_) in enumerate(ARRAY_CASES):
            if name not in takes:
                continue
            yield pytest.param(entry, name, k, id=f"{entry}-{name}-{k}")


@pytest.mark.parametrize("entry, name, k", list(_array_cases()))
def test_malformed_arrays_raise_naming_the_array(entry, name, k):
    _, value, exc, match = ARRAY_CASES[k]
    check(entry, {name: value}, {}, exc, match)


@pytest.mark.parametrize("entry", [e for e, v in ENTRY.items() if "face_offsets" in v[0] and "positions" in v[0]])
def test_a_face_above_the_corner_limit_is_named(entry):
    V, cv, fo = _ngon_mesh(LIMIT + 1)
    w = np.zeros(len(V))
    w[:10] = 1.0
    arrays = {"positions": V, "corner_verts": cv, "face_offsets": fo, "anchor_weights": w}
    check(entry, arrays, {}, tqlbo.MeshError, rf"face 0 has {LIMIT + 1} corners")


@pytest.mark.parametrize("entry", [e for e, v in ENTRY.items() if "positions" in v[0]])
def test_non_contiguous_and_float32_positions_are_accepted_and_give_the_same_answer(entry):
    _, call, _ = ENTRY[entry]
    want = call(_good())
    wide = np.zeros((N0, 6))
    wide[:, ::2] = V0
    strided = wide[:, ::2]
    assert not strided.flags.c_contiguous
    for p in (strided, np.asfortranarray(V0)):
        a = _good()
        a["positions"] = p
        before = p.copy()
        got = call(a)
        assert _same(before, p)
        for g, w in zip(_outputs(got), _outputs(want), strict=True):
            np.testing.assert_array_equal(g, w)


def _outputs(r):
    """The arrays a call returned, whatever its kind of result."""
    if isinstance(r, np.ndarray):
        return [r]
    if isinstance(r, tuple):
        return [x for x in r if isinstance(x, np.ndarray)]
    if isinstance(r, tqlbo.Skeleton):
        return [r.nodes, r.edges]
    if isinstance(r, tqlbo.SkeletonContraction):
        return [r.positions()]
    return []  # objects (Smoother, EnhanceBrush, DeformBinding): constructed is the answer


# -- parameters ----------------------------------------------------------------------------

def _bad_values(name, default):
    """(value, exception, why) for an option whose default is ``default``."""
    if isinstance(default, bool):
        return [("yes", TypeError, "str"), (2, TypeError, "2"), (None, TypeError, "None"), (0.5, TypeError, "0.5")]
    if isinstance(default, int):
        return [(-1, tqlbo.ParameterError, "negative"), (2.7, tqlbo.ParameterError, "fractional"),
                (2**64, tqlbo.ParameterError, "2**64"), (None, TypeError, "None"), (True, TypeError, "bool"),
                (float("nan"), tqlbo.ParameterError, "nan"), ("3", TypeError, "str")]
    if isinstance(default, float):
        return [(None, TypeError, "None"), ("1.0", TypeError, "str"), (float("nan"), tqlbo.ParameterError, "nan"),
                (1e300, tqlbo.ParameterError, "huge"), (-1e300, tqlbo.ParameterError, "-huge"),
                (10**400, tqlbo.ParameterError, "int beyond float"), ([1.0], TypeError, "list")]
    if isinstance(default, str):
        return [(5, TypeError, "int"), ("bogus", tqlbo.ParameterError, "unknown"), (None, TypeError, "None")]
    if default is None:  # optional number (wl0) or tuple (volume_reference)
        return [("x", TypeError, "str")]
    raise AssertionError(f"no bad values for {name}={default!r}")


def _param_cases():
    for entry, (_, _, table) in ENTRY.items():
        if table is None:
            continue
        for opt, default in OPTIONS[table].items():
            for k, (*_, why) in enumerate(_bad_values(opt, default)):
                yield pytest.param(entry, opt, k, id=f"{entry}-{opt}-{why}")


@pytest.mark.parametrize("entry, opt, k", list(_param_cases()))
def test_every_option_rejects_bad_values_by_name(entry, opt, k):
    table = ENTRY[entry][2]
    value, exc, _ = _bad_values(opt, OPTIONS[table][opt])[k]
    check(entry, {}, {opt: value}, exc, rf"(?i)\b{opt}\b")


@pytest.mark.parametrize("entry", [e for e, v in ENTRY.items() if v[2] or e.startswith("DeformBinding.")])
def test_unknown_keyword_is_a_type_error_naming_it(entry):
    check(entry, {}, {"lamda_factor": 1.0}, TypeError, r"lamda_factor")


# -- per-tool inputs that are not options ---------------------------------------------------

# The module's arrays the calls below pass in (compared bit for bit after each call).
GLOBALS = [V0, CV0, FO0, W0, BH0, BT0]

def _brush(method, positions=None, center=None, radius=0.8):
    br = tqlbo.EnhanceBrush(V0, CV0, FO0)
    p = V0 if positions is None else positions
    c = V0[0] if center is None else center
    return getattr(br, method)(p, c, radius)


def _solve(**kw):
    b = _binding()
    return b.solve(kw.pop("targets", _targets(b)), **kw)


_nan_pose = np.full_like(V0, np.nan)
_P = tqlbo.ParameterError

TOOL_INPUT_CASES = [
    # (label, call, exception, pattern)
    ("smooth weights short", lambda: tqlbo.smooth(V0, CV0, FO0, weights=W0[:-1]), _P, rf"weights has {N0 - 1} entries, expected {N0}"),
    ("smooth weights 2-D", lambda: tqlbo.smooth(V0, CV0, FO0, weights=np.ones((N0, 1))), _P, r"weights must be 1-D"),
    ("smooth weights NaN", lambda: tqlbo.smooth(V0, CV0, FO0, weights=np.full(N0, np.nan)), _P, r"weight of vertex 0 is NaN"),
    ("smooth weights str", lambda: tqlbo.smooth(V0, CV0, FO0, weights="abc"), _P, r"weights must be a numeric array"),
    ("Smoother.smooth other mesh", lambda: tqlbo.Smoother(V0, CV0, FO0).smooth(V0[:5]), tqlbo.MeshError,
     rf"5 positions given for a mesh of {N0} vertices"),
    ("volume_reference shape", lambda: tqlbo.smooth(V0, CV0, FO0, volume_reference=(1.0, 2.0)), TypeError,
     r"volume_reference must be a \(centroid, volume\) pair"),
    ("volume_reference NaN", lambda: tqlbo.smooth(V0, CV0, FO0, volume_reference=((0.0, 0.0, 0.0), math.nan)), _P,
     r"volume_reference must be a finite"),
    ("deform weights short", lambda: tqlbo.DeformBinding(V0, CV0, FO0, W0[:-1]), _P, rf"anchor_weights has {N0 - 1} entries"),
    ("deform weights NaN", lambda: tqlbo.DeformBinding(V0, CV0, FO0, np.where(W0 > 0, np.nan, 0.0)), _P,
     r"anchor weight of vertex \d+ is not finite"),
    ("deform no anchors", lambda: tqlbo.DeformBinding(V0, CV0, FO0, np.zeros(N0)), _P, r"no anchors"),
    ("deform weights negative", lambda: tqlbo.DeformBinding(V0, CV0, FO0, -W0), _P, r"no anchors: .*anchor weight above 0"),
    ("solve targets shape", lambda: _solve(targets=np.zeros((3, 3))), _P, r"3 anchor positions given for \d+ anchors"),
    ("solve targets NaN", lambda: _solve(targets=np.full((int(W0.sum()), 3), np.nan)), _P, r"anchor positions: vertex 0 has a non-finite"),
    ("solve targets 1e80", lambda: _solve(targets=V0[W0 > 0] * 1e80), _P, r"anchor positions: .*out of the supported range"),
    ("solve guess shape", lambda: _solve(guess=V0[:4]), _P, rf"guess has 4 positions for a mesh of {N0} vertices"),
    ("solve initial shape", lambda: _solve(initial=V0[:4]), _P, rf"initial has 4 positions for a mesh of {N0} vertices"),
    ("solve initial NaN", lambda: _solve(initial=_nan_pose), _P, r"initial: vertex 0 has a non-finite coordinate"),
    ("solve initial and guess", lambda: _solve(initial=V0, guess=V0), _P, r"initial= or its former name guess="),
    ("rotations NaN", lambda: _binding().rotations(_nan_pose), tqlbo.MeshError, r"vertex 0 has a non-finite"),
    ("rotations short", lambda: _binding().rotations(V0[:3]), tqlbo.MeshError, r"3 positions given"),
    ("check_topology n_vertices=-1", lambda: _binding().check_topology(-1, CV0, FO0), _P, r"n_vertices must be ≥ 0"),
    ("check_topology n_vertices=None", lambda: _binding().check_topology(None, CV0, FO0), TypeError, r"n_vertices must be a whole number"),
    ("check_topology n_vertices=2.5", lambda: _binding().check_topology(2.5, CV0, FO0), _P, r"n_vertices must be a whole number"),
    ("check_topology n_vertices=2**64", lambda: _binding().check_topology(2**64, CV0, FO0), _P, r"n_vertices = \d+ \(int\) is too large"),
    ("check_topology n_vertices huge", lambda: _binding().check_topology(2**40, CV0, FO0), tqlbo.MeshError,
     r"1099511627776 vertices is more than this build supports"),
    ("check_topology changed", lambda: _binding().check_topology(N0 + 1, CV0, FO0), tqlbo.MeshError, rf"vertices {N0} → {N0 + 1}"),
    ("dab radius NaN", lambda: _brush("dab", radius=math.nan), _P, r"radius must be positive and finite, got NaN"),
    ("dab radius negative", lambda: _brush("dab", radius=-1.0), _P, r"radius must be positive"),
    ("dab radius None", lambda: _brush("dab", radius=None), TypeError, r"radius must be a number"),
    ("dab radius inf", lambda: _brush("dab", radius=math.inf), _P, r"radius must be positive and finite, got inf"),
    ("dab center shape", lambda: _brush("dab", center=np.zeros(2)), _P, r"center must have shape \(3,\) or \(m, 3\)"),
    ("dab center NaN", lambda: _brush("dab", center=np.full(3, np.nan)), _P, r"center .*must be finite"),
    ("dab center str", lambda: _brush("dab", center="abc"), _P, r"center must be a numeric array"),
    ("apply center inf", lambda: _brush("apply", center=np.array([np.inf, 0, 0])), _P, r"center .*must be finite"),
    ("dab other mesh", lambda: _brush("dab", positions=V0[:5]), tqlbo.MeshError, r"5 positions given for a brush"),
    ("stroke_dab outside a stroke", lambda: tqlbo.EnhanceBrush(V0, CV0, FO0).stroke_dab(V0[0], 0.8), _P,
     r"stroke_dab needs a stroke: call begin_stroke"),
    ("begin_stroke NaN", lambda: tqlbo.EnhanceBrush(V0, CV0, FO0).begin_stroke(_nan), tqlbo.MeshError, r"vertex 7 has a non-finite"),
    ("skin_weights no bones", lambda: tqlbo.skin_weights(V0, CV0, FO0, np.zeros((0, 3)), np.zeros((0, 3))), _P,
     r"no bones to weight"),
    ("skin_weights tails short", lambda: tqlbo.skin_weights(V0, CV0, FO0, BH0, BT0[:1]), _P, r"2 bone heads but 1 bone tails"),
    ("skin_weights heads shape", lambda: tqlbo.skin_weights(V0, CV0, FO0, BH0[:, :2], BT0), _P,
     r"bone_heads must have shape \(m, 3\), got \(2, 2\)"),
    ("skin_weights tails 1-D", lambda: tqlbo.skin_weights(V0, CV0, FO0, BH0, BT0[0]), _P, r"bone_tails must have shape \(m, 3\)"),
    ("skin_weights heads str", lambda: tqlbo.skin_weights(V0, CV0, FO0, "abc", BT0), _P, r"bone_heads must be a numeric array"),
    ("skin_weights heads NaN", lambda: tqlbo.skin_weights(V0, CV0, FO0, np.where(BH0 == 0, np.nan, BH0), BT0), _P,
     r"bone 0 has a non-finite"),
    ("skin_weights tails inf", lambda: tqlbo.skin_weights(V0, CV0, FO0, BH0, BT0 + [0, np.inf, 0]), _P, r"bone 0 has a non-finite"),
    ("brush polygon operator", lambda: tqlbo.EnhanceBrush(V0, CV0, FO0, laplacian="polygon"), _P, r"not \"polygon\""),
]


@pytest.mark.parametrize("label, call, exc, match", TOOL_INPUT_CASES, ids=[c[0] for c in TOOL_INPUT_CASES])
def test_tool_inputs_raise_naming_the_culprit(label, call, exc, match):
    before = [a.copy() for a in GLOBALS]
    with pytest.raises(exc) as info:
        call()
    assert re.search(match, str(info.value)), f"{label}: {type(info.value).__name__}({info.value!s}) does not name {match!r}"
    assert all(_same(b, a) for b, a in zip(before, GLOBALS, strict=True)), f"{label} changed an input"


# -- callbacks -----------------------------------------------------------------------------

PROGRESS = {
    "smooth": lambda p: tqlbo.smooth(V0, CV0, FO0, lambda_factor=0.5, iterations=3, progress=p),
    "Smoother.smooth": lambda p: tqlbo.Smoother(V0, CV0, FO0).smooth(V0, lambda_factor=0.5, iterations=3, progress=p),
    "skeleton": lambda p: tqlbo.skeleton(V0, CV0, FO0, max_iterations=3, progress=p),
    "skin_weights": lambda p: tqlbo.skin_weights(V0, CV0, FO0, BH0, BT0, progress=p),
}


class Boom(Exception):
    pass


def _raise(info):
    raise Boom("from the callback")


CALLBACKS = [
    # (label, callback, exception or None (= the call completes), pattern)
    ("not callable", 5, TypeError, r"progress"),
    ("a string", "report", TypeError, r"progress"),
    ("raises", _raise, Boom, r"from the callback"),
    ("returns False", lambda info: False, tqlbo.Cancelled, r"cancelled"),
    ("returns numpy False", lambda info: np.False_, tqlbo.Cancelled, r"cancelled"),
    ("takes no argument", lambda: None, TypeError, r"argument|positional"),
    ("returns None", lambda info: None, None, None),
    ("returns a string", lambda info: "stop", None, None),
    ("returns 0", lambda info: 0, None, None),
    ("returns an object whose bool raises", lambda info: np.array([1, 2]), None, None),
]


@pytest.mark.parametrize("tool", list(PROGRESS))
@pytest.mark.parametrize("label, cb, exc, match", CALLBACKS, ids=[c[0] for c in CALLBACKS])
def test_misbehaving_progress_callbacks(tool, label, cb, exc, match):
    V = V0.copy()  # every call below passes V0
    if exc is None:
        out = PROGRESS[tool](cb)
        for o in _outputs(out):
            assert np.isfinite(o).all()
    else:
        with pytest.raises(exc) as info:
            PROGRESS[tool](cb)
        assert re.search(match, str(info.value)), str(info.value)
    assert _same(V, V0)


def test_progress_is_checked_before_any_work_even_with_nothing_to_do():
    with pytest.raises(TypeError, match="progress"):
        tqlbo.smooth(V0, CV0, FO0, iterations=0, progress=5)
    with pytest.raises(TypeError, match="progress"):
        tqlbo.Smoother(V0, CV0, FO0).smooth(V0, iterations=0, progress=5)


# -- shared objects from threads -----------------------------------------------------------

def _in_threads(work, n=4):
    barrier = threading.Barrier(n)
    out = [None] * n

    def main(k):
        barrier.wait()
        try:
            out[k] = ("ok", work(k))
        except BaseException as e:  # every outcome is recorded
            out[k] = ("err", e)

    threads = [threading.Thread(target=main, args=(k,)) for k in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return out


SHARED = {
    "Smoother": lambda: tqlbo.Smoother(V0, CV0, FO0),
    "EnhanceBrush": lambda: tqlbo.EnhanceBrush(V0, CV0, FO0),
    "DeformBinding": _binding,
}


def _shared_call(name, obj, k):
    """Thread k's call on the shared object: even threads give bad input, odd ones good."""
    bad = k % 2 == 0
    if name == "Smoother":
        return obj.smooth(_nan if bad else V0, lambda_factor=0.5, iterations=2)
    if name == "EnhanceBrush":
        return obj.dab(_nan if bad else V0, V0[7], 3.0)
    return obj.solve(_targets(obj) * (np.nan if bad else 1.0))


@pytest.mark.parametrize("name", list(SHARED))
def test_a_shared_object_given_bad_input_from_threads_fails_each_bad_call_by_name(name):
    obj = SHARED[name]()
    alone = _shared_call(name, SHARED[name](), 1)
    for _ in range(2):
        got = _in_threads(lambda k: _shared_call(name, obj, k))
        for k, (kind, value) in enumerate(got):
            if k % 2 == 0:
                assert kind == "err" and isinstance(value, tqlbo.Error), f"thread {k}: {kind} {value!r}"
                assert "non-finite" in str(value) or "NaN" in str(value) or "nan" in str(value), str(value)
            else:
                assert kind == "ok", f"thread {k}: {value!r}"
                for g, w in zip(_outputs(value), _outputs(alone), strict=True):
                    np.testing.assert_array_equal(g, w)
    # The object still works afterwards.
    for g, w in zip(_outputs(_shared_call(name, obj, 1)), _outputs(alone), strict=True):
        np.testing.assert_array_equal(g, w)


def test_a_shared_contraction_stepped_from_threads_matches_one_thread():
    one = tqlbo.SkeletonContraction(V0, CV0, FO0, max_iterations=4)
    for _ in range(4):
        one.step()
    shared = tqlbo.SkeletonContraction(V0, CV0, FO0, max_iterations=4)
    got = _in_threads(lambda k: shared.step())
    assert all(kind == "ok" for kind, _ in got), got
    np.testing.assert_array_equal(shared.positions(), one.positions())


@pytest.mark.parametrize("name", ["Smoother"])
def test_re_entering_a_shared_object_from_its_callback_says_what_to_do(name):
    s = tqlbo.Smoother(V0, CV0, FO0)

    def again(info):
        s.smooth(V0, lambda_factor=0.5)

    with pytest.raises(RuntimeError, match="busy in this thread"):
        s.smooth(V0, lambda_factor=0.5, iterations=2, progress=again)
    # Still usable.
    assert np.isfinite(s.smooth(V0, lambda_factor=0.5)).all()


# -- batch ---------------------------------------------------------------------------------

def test_batch_entry_point_names_bad_tools_and_parameters(tmp_path):
    from tqlbo.batch import TOOLS, run_batch

    src = tmp_path / "in.obj"
    src.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(ValueError, match="unknown tool 'smoothe'"):
        run_batch("smoothe", [src], tmp_path / "out")
    with pytest.raises(ValueError, match="smooth has no parameter lamda_factor"):
        run_batch("smooth", [src], tmp_path / "out", {"lamda_factor": 1.0})
    assert "smooth" in TOOLS
    # A bad value is that input's error row, naming the parameter; the batch itself completes.
    r = run_batch("smooth", [src], tmp_path / "out", {"iterations": -1}, workers=1)
    assert r.exit_code == 1
    (rec,) = r.records
    assert rec["status"] == "error" and "iterations" in rec["message"], rec
    # A broken mesh file is named too.
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n")
    r = run_batch("smooth", [bad], tmp_path / "out2", workers=1)
    (rec,) = r.records
    assert rec["status"] == "error" and ("non-finite" in rec["message"] or "nan" in rec["message"].lower()), rec
    assert src.read_text() == "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
