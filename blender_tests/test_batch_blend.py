# SPDX-License-Identifier: GPL-3.0-or-later
"""``tqlbo batch … --blend``: .blend files opened by the bpy module in worker processes, the
matching mesh objects processed, the result saved to --out; the input file never written."""

import hashlib
import json
import os
import shutil

import numpy as np
import pytest
from support import import_obj


def _sha(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def _arrays(mesh):
    n, c, f = len(mesh.vertices), len(mesh.loops), len(mesh.polygons)
    pos = np.empty(n * 3, np.float32)
    mesh.vertices.foreach_get("co", pos)
    cv = np.empty(c, np.int32)
    mesh.loops.foreach_get("vertex_index", cv)
    fo = np.empty(f + 1, np.int32)
    mesh.polygons.foreach_get("loop_start", fo[:-1])
    fo[-1] = c
    return pos.reshape(-1, 3).astype(np.float64), cv, fo


@pytest.fixture
def blend_file(bpy, tmp_path):
    """A .blend with two mesh objects: 'Penguin' (tri/quad/n-gon) and 'Keep' (spot)."""
    a = import_obj("penguin_control_mesh.obj")
    a.name = "Penguin"
    b = import_obj("spot_control_mesh.obj")
    b.name = "Keep"
    path = tmp_path / "scene.blend"
    bpy.data.libraries.write(str(path), {a, b}, fake_user=True)
    yield path, {o.name: _arrays(o.data) for o in (a, b)}
    for o in (a, b):
        mesh = o.data
        bpy.data.objects.remove(o)
        bpy.data.meshes.remove(mesh)


def _load(bpy, path):
    with bpy.data.libraries.load(str(path), link=False) as (src, dst):
        names = list(src.objects)
        dst.objects = list(names)
    return dict(zip(names, dst.objects, strict=True))  # the session may hold the same names already


def test_blend_smooth_matching_objects_only(bpy, tqlbo, blend_file, tmp_path):
    from tqlbo.batch import run_batch

    path, before = blend_file
    digest = _sha(path)
    out = tmp_path / "out"
    res = run_batch("smooth", [path], out, {"lambda_factor": 0.5, "iterations": 2}, blend=True, objects="Peng*",
                    workers=2)
    assert res.exit_code == 0, [r["message"] for r in res.records]
    row = res.records[0]
    assert row["status"] == "ok" and row["vertices"] == 201 and row["faces"] == 221
    assert _sha(path) == digest  # the input is never written
    result = out / "scene.smooth.blend"
    assert result.is_file() and not [p for p in os.listdir(out) if ".tqlbo-tmp-" in p]
    objs = _load(bpy, result)
    try:
        p, cv, fo = before["Penguin"]
        got, gcv, gfo = _arrays(objs["Penguin"].data)
        want = tqlbo.smooth(p, cv, fo, lambda_factor=0.5, iterations=2)
        assert np.abs(got - want).max() <= 1e-6 * np.abs(want).max()  # Blender stores float32
        assert np.abs(got - p).max() > 1e-3
        assert np.array_equal(gcv, cv) and np.array_equal(gfo, fo)  # quads and n-gons kept
        kept = _arrays(objs["Keep"].data)[0]
        assert np.array_equal(kept, before["Keep"][0])  # not matched: untouched
    finally:
        for o in objs.values():
            mesh = o.data
            bpy.data.objects.remove(o)
            bpy.data.meshes.remove(mesh)
    # Resume: a second run finds the recorded output.
    again = run_batch("smooth", [path], out, {"lambda_factor": 0.5, "iterations": 2}, blend=True, objects="Peng*",
                      workers=2)
    assert again.records[0]["status"] == "skipped"


def test_blend_check_and_bad_files(bpy, blend_file, tmp_path):
    from tqlbo.batch import run_batch

    path, _ = blend_file
    bad = tmp_path / "broken.blend"
    bad.write_bytes(b"BLENDER-v500 but not really" * 10)
    res = run_batch("check", [path, bad], tmp_path / "o", {}, blend=True, workers=2)
    rows = {os.path.basename(r["input"]): r for r in res.records}
    assert rows["scene.blend"]["status"] == "ok"
    data = json.loads((tmp_path / "o" / "scene.check.json").read_text())
    assert sorted(m["objects"][0] for m in data["meshes"].values()) == ["Keep", "Penguin"]
    assert all(m["ok"] for m in data["meshes"].values())
    assert rows["broken.blend"]["status"] == "error" and "broken.blend" in rows["broken.blend"]["message"]
    assert res.exit_code == 1
    none = run_batch("smooth", [path], tmp_path / "o2", {}, blend=True, objects="Nothing*", workers=2)
    assert none.records[0]["status"] == "error" and "no mesh object matches 'Nothing*'" in none.records[0]["message"]


def test_blend_family_writes_shape_keys(bpy, tqlbo, blend_file, tmp_path):
    from tqlbo.batch import run_batch

    path, before = blend_file
    res = run_batch("family", [path], tmp_path / "o", {"lambda_start": -5.0, "lambda_end": -15.0, "steps": 2},
                    blend=True, objects="Penguin", workers=2)
    assert res.exit_code == 0, [r["message"] for r in res.records]
    objs = _load(bpy, tmp_path / "o" / "scene.family.blend")
    try:
        keys = objs["Penguin"].data.shape_keys.key_blocks
        assert [k.name for k in keys] == ["Basis", "TQ λ=-5.0", "TQ λ=-10.0", "TQ λ=-15.0"]
        p, cv, fo = before["Penguin"]
        basis = np.empty(len(p) * 3, np.float32)
        keys["Basis"].data.foreach_get("co", basis)
        assert np.array_equal(basis.reshape(-1, 3).astype(np.float64), p)  # the base shape is kept
        for lam in (-5.0, -10.0, -15.0):
            k = keys[f"TQ λ={lam:.1f}"]
            assert k.value == 0.0 and k.relative_key.name == "Basis"
            co = np.empty(len(p) * 3, np.float32)
            k.data.foreach_get("co", co)
            want = tqlbo.smooth(p, cv, fo, lambda_factor=lam, lambda_border=0.0)
            assert np.abs(co.reshape(-1, 3) - want).max() <= 1e-6 * np.abs(want).max()
        assert objs["Keep"].data.shape_keys is None
    finally:
        for o in objs.values():
            mesh = o.data
            bpy.data.objects.remove(o)
            bpy.data.meshes.remove(mesh)


def test_blend_vertex_group_weights(bpy, tqlbo, tmp_path):
    from tqlbo.batch import run_batch
    from tqlbo.cli import main

    obj = import_obj("penguin_control_mesh.obj")
    obj.name = "Weighted"
    n = len(obj.data.vertices)
    half = list(range(0, n, 2))
    group = obj.vertex_groups.new(name="Soft")
    group.add(half, 0.75, "REPLACE")
    p, cv, fo = _arrays(obj.data)
    path = tmp_path / "w.blend"
    bpy.data.libraries.write(str(path), {obj}, fake_user=True)
    mesh = obj.data
    bpy.data.objects.remove(obj)
    bpy.data.meshes.remove(mesh)
    for spec, weight_in, weight_out in (("Soft", 0.75, 0.0), ("!Soft", 0.25, 1.0)):
        out = tmp_path / spec.strip("!")
        res = run_batch("smooth", [path], out, {"lambda_factor": 0.5}, blend=True, vertex_group=spec, workers=2)
        assert res.exit_code == 0, [r["message"] for r in res.records]
        objs = _load(bpy, out / "w.smooth.blend")
        try:
            got = _arrays(objs["Weighted"].data)[0]
        finally:
            m = objs["Weighted"].data
            bpy.data.objects.remove(objs["Weighted"])
            bpy.data.meshes.remove(m)
        w = np.full(n, weight_out)
        w[half] = weight_in
        want = tqlbo.smooth(p, cv, fo, lambda_factor=0.5, weights=w)
        assert np.abs(got - want).max() <= 1e-6 * np.abs(want).max()
        pinned = w == 0.0
        if pinned.any():
            assert np.array_equal(got[pinned], p[pinned])  # weight 0 pins exactly
    bad = run_batch("smooth", [path], tmp_path / "bad", {}, blend=True, vertex_group="Nope", workers=2)
    msg = bad.records[0]["message"]
    assert bad.exit_code == 1 and "w.blend" in msg and "no vertex group 'Nope'" in msg and "Weighted" in msg
    with pytest.raises(SystemExit) as ex:
        raise SystemExit(main(["batch", "smooth", str(path), "--out", str(tmp_path / "x"), "--vertex_group", "Soft"]))
    assert ex.value.code == 2


# --- .blend files with TQ stacks (issue 21) -------------------------------------------------------


@pytest.fixture
def stacked_file(bpy, tqlbo, tmp_path):
    """A saved scene: 'Stacked' = a noisy cube with Subdivision → TQ Enhance (λ −20), and 'Plain'.
    Yields (path, the stacked object's evaluated positions, its base arrays)."""
    from smooth_support import noisy_quad_cube
    from stack_support import build_chain, evaluated

    obj = noisy_quad_cube(4, noise=0.02, name="Stacked")
    build_chain(bpy, obj, [('SUBSURF', 1), ('TQ', -20.0)])
    plain = noisy_quad_cube(3, noise=0.01, name="Plain")
    plain.location.x = 3.0
    shown = evaluated(bpy, obj)
    base = _arrays(obj.data)
    path = tmp_path / "stacked.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    yield path, shown, base


def _open(bpy, path):
    bpy.ops.wm.open_mainfile(filepath=str(path))
    return bpy.data.objects


def test_blend_smooths_each_object_as_evaluated_and_never_the_helpers(bpy, tqlbo, stacked_file, tmp_path):
    """The default: the stacked object's evaluated mesh (the add-on's own evaluation, in the
    batch's worker) is smoothed and written with the modifiers removed, so the output shows the
    batch's result; no helper is an input under any filter."""
    from stack_support import tq_data_counts

    path, shown, _base = stacked_file
    from tqlbo.batch import run_batch

    for pattern in ("*", "TQ*", "*Stacked*"):
        out = tmp_path / f"out{len(pattern)}"
        res = run_batch("smooth", [path], out, {"lambda_factor": 0.5}, blend=True, objects=pattern, workers=1)
        rec = res.records[0]
        if pattern == "TQ*":
            assert rec["status"] == "error" and "no mesh object matches 'TQ*'" in rec["message"], rec
            continue
        assert res.exit_code == 0, rec["message"]
        assert "evaluated meshes" in rec["message"] and "Helper" not in rec["message"], rec["message"]
        objs = _open(bpy, out / "stacked.smooth.blend")
        obj = objs["Stacked"]
        assert len(obj.modifiers) == 0 and not obj.tq_smooth_stack.modifiers
        assert tq_data_counts(bpy) == (0, 0, [])
        got, cv, fo = _arrays(obj.data)
        assert got.shape == shown.shape, "the subdivided, enhanced mesh is what was smoothed"
        want = tqlbo.smooth(shown.astype(np.float64), cv, fo, lambda_factor=0.5)
        assert np.abs(got - want).max() <= 1e-5 * np.abs(want).max()
        assert np.abs(want - shown).max() > 1e-3 * np.abs(shown).max(), "the batch's smoothing is visible"


def test_blend_base_mesh_keeps_the_stack_on_the_new_base(bpy, tqlbo, stacked_file, tmp_path):
    from stack_support import assert_shows_its_chain
    from tqlbo.batch import run_batch

    path, _shown, (p, cv, fo) = stacked_file
    out = tmp_path / "base"
    res = run_batch("smooth", [path], out, {"lambda_factor": 0.5}, blend=True, objects="Stacked", base_mesh=True,
                    workers=1)
    assert res.exit_code == 0, res.records[0]["message"]
    assert "base meshes" in res.records[0]["message"]
    objs = _open(bpy, out / "stacked.smooth.blend")
    obj = objs["Stacked"]
    got = _arrays(obj.data)[0]
    want = tqlbo.smooth(p, cv, fo, lambda_factor=0.5)
    assert np.abs(got - want).max() <= 1e-6 * np.abs(want).max()
    assert [m.type for m in obj.modifiers] == ['SUBSURF', 'NODES'] and len(obj.tq_smooth_stack.modifiers) == 1
    assert_shows_its_chain(bpy, tqlbo, obj, "the stack on the batch's new base mesh")


_LOCK_HOOK = """\
import builtins
import os

_open, _locked = builtins.open, os.environ["TQ_TEST_LOCKED"]


def _guarded(file, *args, **kwargs):
    if isinstance(file, (str, os.PathLike)) and os.fspath(file) == _locked:
        raise PermissionError(13, "The process cannot access the file because it is being used by another process",
                              _locked)
    return _open(file, *args, **kwargs)


builtins.open = _guarded
"""


def test_blend_missing_and_unreadable_inputs_are_error_rows(bpy, tqlbo, stacked_file, tmp_path):
    """A missing input, a locked one and a file Blender cannot open: each its own error row, exit status 1, no
    traceback, and --out is created with the report in it (the CLI, in a fresh process)."""
    import subprocess
    import sys

    path, _shown, _base = stacked_file
    bad = tmp_path / "broken.blend"
    bad.write_bytes(b"not a blend file" * 64)
    missing = tmp_path / "missing.blend"
    locked = tmp_path / "locked.blend"
    shutil.copy(path, locked)
    # Root reads every file, so another program's lock (Windows' sharing violation) is simulated
    # in the CLI's process: its open() of that one file raises the PermissionError Windows gives.
    hook = tmp_path / "hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(_LOCK_HOOK)
    out = tmp_path / "never_made"
    env = dict(os.environ, TQ_TEST_LOCKED=str(locked),
               PYTHONPATH=os.pathsep.join([str(hook), os.path.dirname(os.path.dirname(tqlbo.__file__))]))
    run = subprocess.run([sys.executable, "-m", "tqlbo.cli", "batch", "smooth", str(missing), str(bad), str(locked),
                          str(path), "--blend", "--out", str(out), "--workers", "1"], capture_output=True, text=True,
                         env=env, timeout=600, check=False)
    assert run.returncode == 1, run.stderr
    assert "Traceback" not in run.stderr, run.stderr
    rows = {os.path.basename(r["input"]): r for r in json.loads((out / "tqlbo-report.json").read_text())["rows"]}
    assert rows["missing.blend"]["status"] == "error" and "missing.blend" in rows["missing.blend"]["message"]
    assert rows["broken.blend"]["status"] == "error" and "broken.blend" in rows["broken.blend"]["message"]
    assert rows["locked.blend"]["status"] == "error", rows["locked.blend"]
    assert "locked.blend" in rows["locked.blend"]["message"], rows["locked.blend"]
    assert "locked by another program" in rows["locked.blend"]["message"], rows["locked.blend"]
    assert rows["stacked.blend"]["status"] == "ok", rows["stacked.blend"]["message"]
    # Only missing inputs: still a report in the created --out.
    alone = tmp_path / "alone"
    run = subprocess.run([sys.executable, "-m", "tqlbo.cli", "batch", "smooth", str(missing), "--blend", "--out",
                          str(alone)], capture_output=True, text=True, env=env, timeout=600, check=False)
    assert run.returncode == 1 and "Traceback" not in run.stderr, run.stderr
    assert (alone / "tqlbo-report.csv").is_file()


def test_blend_stacks_are_evaluated_by_the_add_on_in_the_worker(bpy, tqlbo, addon_module, tmp_path):
    """A file whose saved helper is stale (λ changed after the last evaluation, as a script
    might leave it): the batch's result follows λ as it is now — the add-on evaluated the stack
    in the worker — not the saved result."""
    from smooth_support import noisy_quad_cube
    from stack_support import build_chain, hand_chain
    from tqlbo.batch import run_batch

    state = addon_module("core.stack").state
    obj = noisy_quad_cube(4, noise=0.02, name="Stacked")
    build_chain(bpy, obj, [('SUBSURF', 1), ('TQ', -20.0)])
    bpy.context.evaluated_depsgraph_get()
    state.busy[0] = True  # λ changes without the stack evaluating: the saved helper is stale
    try:
        obj.tq_smooth_stack.modifiers[0].lambda_factor = -40.0
        path = tmp_path / "stale.blend"
        bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    finally:
        state.busy[0] = False
    now = hand_chain(bpy, tqlbo, obj.data, [('SUBSURF', 1), ('TQ', -40.0)])
    saved = hand_chain(bpy, tqlbo, obj.data, [('SUBSURF', 1), ('TQ', -20.0)])
    res = run_batch("smooth", [path], tmp_path / "o", {"lambda_factor": 0.5}, blend=True, workers=1)
    assert res.exit_code == 0, res.records[0]["message"]
    got, cv, fo = _arrays(_open(bpy, tmp_path / "o" / "stale.smooth.blend")["Stacked"].data)
    want = tqlbo.smooth(now.astype(np.float64), cv, fo, lambda_factor=0.5)
    stale = tqlbo.smooth(saved.astype(np.float64), cv, fo, lambda_factor=0.5)
    assert np.abs(got - want).max() <= 1e-5 * np.abs(want).max()
    assert np.abs(stale - want).max() > 1e-3 * np.abs(want).max(), "the two cases can be told apart"
