# SPDX-License-Identifier: GPL-3.0-or-later
"""tqlbo batch on mesh files: formats (polygons kept), every tool against the Python API,
resume, --force, inputs never touched, bad inputs, usage errors, Ctrl-C, the report."""

import csv
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import tqlbo
import tqlbo.batch
from shapes import cube_sphere, load_obj
from tqlbo.batch import io as bio
from tqlbo.batch import run_batch
from tqlbo.batch.report import Progress
from tqlbo.batch.runner import threads_per_worker
from tqlbo.cli import main

MIXED = ["penguin_control_mesh.obj", "spot_control_mesh.obj", "mixed_faring_hybrid_open.obj"]


def manifest(models_dir):
    rows = list(csv.DictReader(open(models_dir / "MANIFEST.tsv"), delimiter="\t"))
    return {r["file"]: r for r in rows}


def sha(p):
    return hashlib.sha256(Path(p).read_bytes()).hexdigest()


def report(out):
    return {Path(r["input"]).name: r for r in json.loads((Path(out) / "tqlbo-report.json").read_text())["rows"]}


def cli(*args):
    return main(["batch", *map(str, args)])


# --- formats --------------------------------------------------------------------------------


@pytest.mark.parametrize("model", sorted(p.name for p in Path(__file__).resolve().parents[4].joinpath(
    "shared", "models").glob("*.obj")))
def test_obj_reader_keeps_every_face_as_in_the_file(models_dir, model):
    mesh = bio.read_mesh(models_dir / model)
    (p, cv, fo), _ = load_obj(models_dir / model)
    m = manifest(models_dir)[model]
    assert mesh.n_vertices == int(m["vertices"]) and mesh.n_faces == int(m["faces"])
    sizes = mesh.face_sizes
    assert [(sizes == 3).sum(), (sizes == 4).sum(), (sizes > 4).sum()] == [int(m["triangles"]), int(m["quads"]),
                                                                             int(m["ngons"])]
    assert np.array_equal(mesh.positions, p) and np.array_equal(mesh.corner_verts, cv)
    assert np.array_equal(mesh.face_offsets, fo)


@pytest.mark.parametrize("fmt", ["obj", "ply", "off"])
@pytest.mark.parametrize("model", MIXED)
def test_polygon_round_trip_is_exact(models_dir, tmp_path, fmt, model):
    mesh = bio.read_mesh(models_dir / model)
    assert mesh.face_sizes.max() >= 4
    path = tmp_path / f"m.{fmt}"
    assert bio.write_mesh(path, mesh) == []
    back = bio.read_mesh(path)
    assert np.array_equal(back.positions, mesh.positions)  # bit-exact (repr / float64 binary)
    assert np.array_equal(back.corner_verts, mesh.corner_verts)
    assert np.array_equal(back.face_offsets, mesh.face_offsets)
    assert not list(tmp_path.glob(".*"))  # no temporary left


def test_quad_mesh_stays_a_quad_mesh(tmp_path):
    mesh = bio.Mesh(*cube_sphere(6))
    for fmt in ("obj", "ply", "off"):
        bio.write_mesh(tmp_path / f"q.{fmt}", mesh)
        back = bio.read_mesh(tmp_path / f"q.{fmt}")
        assert back.n_faces == 6 * 36 and set(back.face_sizes.tolist()) == {4}


def test_stl_round_trip_welds_and_fans(models_dir, tmp_path):
    tri = bio.read_mesh(models_dir / "cactus.obj")
    bio.write_mesh(tmp_path / "t.stl", tri)
    back = bio.read_mesh(tmp_path / "t.stl")
    # Welded back to the same vertices (float32 storage), same triangles.
    assert back.n_vertices == tri.n_vertices and back.n_faces == tri.n_faces
    assert np.array_equal(back.corner_verts, tri.corner_verts)
    assert np.abs(back.positions - tri.positions).max() <= 1e-6 * np.abs(tri.positions).max()
    poly = bio.read_mesh(models_dir / "penguin_control_mesh.obj")
    notes = bio.write_mesh(tmp_path / "p.stl", poly)
    assert notes and "fans" in notes[0]
    fanned = bio.read_mesh(tmp_path / "p.stl")
    assert fanned.n_faces == int((poly.face_sizes - 2).sum())


def test_ascii_stl_and_off_variants(tmp_path):
    (tmp_path / "a.stl").write_text("solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
                                    "vertex 0 1 0\nendloop\nendfacet\nfacet normal 0 0 1\nouter loop\n"
                                    "vertex 1 0 0\nvertex 1 1 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid x\n")
    m = bio.read_mesh(tmp_path / "a.stl")
    assert m.n_vertices == 4 and m.corner_verts.tolist() == [0, 1, 2, 1, 3, 2]
    (tmp_path / "b.off").write_text("OFF # comment\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3 255 0 0\n")
    m = bio.read_mesh(tmp_path / "b.off")
    assert m.face_sizes.tolist() == [4] and m.positions[2].tolist() == [1, 1, 0]


def test_obj_negative_indices_slashes_and_other_records(tmp_path):
    (tmp_path / "n.obj").write_text("o a\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n"
                                    "usemtl m\ns off\nf -4/1/1 -3/1/1 -2/1/1 -1/1/1\nl 1 3\n")
    m = bio.read_mesh(tmp_path / "n.obj")
    assert m.corner_verts.tolist() == [0, 1, 2, 3] and m.face_offsets.tolist() == [0, 4]
    # Vertex colours (6 numbers) and i//n corners; a triangle then a quad.
    (tmp_path / "c.obj").write_text("v 0 0 0 1 0 0\nv 1 0 0 1 0 0\nv 1 1 0 1 0 0\nv 0 1 0 1 0 0\nv 2 0 0 1 0 0\n"
                                    "f 1//1 2//1 4//1\nf 2//1 5//1 3//1 4//1\n")
    m = bio.read_mesh(tmp_path / "c.obj")
    assert m.positions[4].tolist() == [2, 0, 0] and m.corner_verts.tolist() == [0, 1, 3, 1, 4, 2, 3]
    assert m.face_offsets.tolist() == [0, 3, 7]


# --- tools against the API ------------------------------------------------------------------


def test_smooth_equals_the_api_and_keeps_faces(models_dir, tmp_path):
    ins = [models_dir / m for m in MIXED[:2]]
    code = cli("smooth", *ins, "--out", tmp_path, "--workers", 1, "--lambda_factor", 0.3, "--iterations", 2,
               "--no-use_volume_preserve", "--laplacian", "tqlbo", "--quiet")
    assert code == 0
    for src in ins:
        mesh = bio.read_mesh(src)
        want = tqlbo.smooth(mesh.positions, mesh.corner_verts, mesh.face_offsets, lambda_factor=0.3, iterations=2,
                            use_volume_preserve=False)
        got = bio.read_mesh(tmp_path / f"{src.stem}.smooth.obj")
        assert np.abs(got.positions - want).max() <= 1e-12
        assert np.abs(got.positions - mesh.positions).max() > 1e-3  # it did move
        assert np.array_equal(got.face_offsets, mesh.face_offsets)
        assert np.array_equal(got.corner_verts, mesh.corner_verts)
    rows = report(tmp_path)
    r = rows[ins[0].name]
    assert r["status"] == "ok" and r["vertices"] == 201 and r["faces"] == 221
    assert r["parameters"]["lambda_factor"] == 0.3 and r["parameters"]["use_volume_preserve"] is False
    assert r["tqlbo_version"] == tqlbo.__version__ and r["seconds"] > 0


def test_enhance_and_format_option(models_dir, tmp_path):
    src = models_dir / "penguin_control_mesh.obj"
    assert cli("enhance", src, "--out", tmp_path, "--workers", 1, "--format", "ply", "-q") == 0
    mesh = bio.read_mesh(src)
    want = tqlbo.smooth(mesh.positions, mesh.corner_verts, mesh.face_offsets, lambda_factor=-30.0, lambda_border=0.0)
    got = bio.read_mesh(tmp_path / "penguin_control_mesh.enhance.ply")
    assert np.abs(got.positions - want).max() <= 1e-12
    assert np.array_equal(got.face_offsets, mesh.face_offsets)


def test_family_members_equal_smoother_results(models_dir, tmp_path):
    src = models_dir / "spot_control_mesh.obj"
    assert cli("family", src, "--out", tmp_path, "--workers", 1, "--lambda_start", -10, "--lambda_end", -30,
               "--steps", 2, "-q") == 0
    mesh = bio.read_mesh(src)
    folder = tmp_path / "spot_control_mesh.family"
    assert sorted(p.name for p in folder.iterdir()) == ["lambda=-10.0.obj", "lambda=-20.0.obj", "lambda=-30.0.obj"]
    for lam in (-10.0, -20.0, -30.0):
        want = tqlbo.smooth(mesh.positions, mesh.corner_verts, mesh.face_offsets, lambda_factor=lam, lambda_border=0.0)
        got = bio.read_mesh(folder / f"lambda={lam:.1f}.obj")
        assert np.abs(got.positions - want).max() <= 1e-12
        assert np.array_equal(got.face_offsets, mesh.face_offsets)


def test_skeleton_graph_and_polyline(models_dir, tmp_path):
    src = models_dir / "cactus.obj"
    assert cli("skeleton", src, "--out", tmp_path, "--workers", 1, "--max_iterations", 20, "-q") == 0
    mesh = bio.read_mesh(src)
    sk = tqlbo.skeleton(mesh.positions, mesh.corner_verts, mesh.face_offsets, max_iterations=20)
    g = json.loads((tmp_path / "cactus.skeleton.json").read_text())
    assert g["format"] == "tqlbo-skeleton" and g["version"] == 1
    assert np.abs(np.array(g["nodes"]) - sk.nodes).max() <= 1e-12
    assert np.array_equal(g["edges"], sk.edges) and np.array_equal(g["vertex_node"], sk.vertex_node)
    assert len(g["vertex_node"]) == mesh.n_vertices and len(g["nodes"]) >= 2
    lines = (tmp_path / "cactus.skeleton.obj").read_text().splitlines()
    assert sum(ln.startswith("v ") for ln in lines) == len(sk.nodes)
    ls = [tuple(int(x) - 1 for x in ln.split()[1:]) for ln in lines if ln.startswith("l ")]
    assert ls == [tuple(e) for e in sk.edges.tolist()]


def test_check_counts_faces_and_passes(models_dir, tmp_path):
    assert cli("check", models_dir / "mixed_faring_hybrid_open.obj", "--out", tmp_path, "--workers", 1, "-q") == 0
    res = json.loads((tmp_path / "mixed_faring_hybrid_open.check.json").read_text())
    m = manifest(models_dir)["mixed_faring_hybrid_open.obj"]
    assert (res["triangles"], res["quads"], res["ngons"]) == (int(m["triangles"]), int(m["quads"]), int(m["ngons"]))
    assert res["ok"] and set(res["kinds"]) == set(tqlbo.KINDS)
    assert all(k["row_sum_error"] <= 1e-10 and k["asymmetry"] <= 1e-12 for k in res["kinds"].values())


# --- resume, force, inputs untouched ---------------------------------------------------------


def test_resume_skips_matching_outputs_force_and_new_parameters_redo(models_dir, tmp_path):
    src = models_dir / "penguin_control_mesh.obj"
    out = tmp_path / "o"
    assert cli("smooth", src, "--out", out, "--workers", 1, "-q") == 0
    dst = out / "penguin_control_mesh.smooth.obj"
    first = dst.stat().st_mtime_ns
    time.sleep(0.01)
    assert cli("smooth", src, "--out", out, "--workers", 1, "-q") == 0
    assert report(out)[src.name]["status"] == "skipped" and dst.stat().st_mtime_ns == first
    assert cli("smooth", src, "--out", out, "--workers", 1, "--force", "-q") == 0
    assert report(out)[src.name]["status"] == "ok" and dst.stat().st_mtime_ns > first
    second = dst.stat().st_mtime_ns
    assert cli("smooth", src, "--out", out, "--workers", 1, "--lambda_factor", 0.2, "-q") == 0
    assert report(out)[src.name]["status"] == "ok" and dst.stat().st_mtime_ns > second
    mesh = bio.read_mesh(src)
    want = tqlbo.smooth(mesh.positions, mesh.corner_verts, mesh.face_offsets, lambda_factor=0.2)
    assert np.abs(bio.read_mesh(dst).positions - want).max() <= 1e-12
    # An output whose sidecar is missing (killed between the two renames) is redone.
    (out / "penguin_control_mesh.smooth.obj.tqlbo.json").unlink()
    assert cli("smooth", src, "--out", out, "--workers", 1, "--lambda_factor", 0.2, "-q") == 0
    assert report(out)[src.name]["status"] == "ok"


def test_out_may_be_the_input_folder_inputs_never_modified(models_dir, tmp_path):
    d = tmp_path / "lib"
    (d / "sub").mkdir(parents=True)
    shutil.copy(models_dir / "penguin_control_mesh.obj", d)
    shutil.copy(models_dir / "spot_control_mesh.obj", d / "sub")
    before = {p: sha(p) for p in d.rglob("*.obj")}
    assert cli("smooth", d, "--out", d, "--workers", 1, "-q") == 0
    assert (d / "sub" / "spot_control_mesh.smooth.obj").is_file()  # subfolders mirrored
    assert {p: sha(p) for p in before} == before
    # A second run does not take the outputs for inputs.
    assert cli("smooth", d, "--out", d, "--workers", 1, "-q") == 0
    assert sorted(report(d)) == ["penguin_control_mesh.obj", "spot_control_mesh.obj"]
    assert all(r["status"] == "skipped" for r in report(d).values())
    assert {p: sha(p) for p in before} == before


def test_globs_and_workers(models_dir, tmp_path):
    d = tmp_path / "in"
    d.mkdir()
    for m in MIXED:
        shutil.copy(models_dir / m, d)
    assert cli("smooth", str(d / "*_control_mesh.obj"), "--out", tmp_path / "o", "--workers", 2, "-q") == 0
    rows = report(tmp_path / "o")
    assert sorted(rows) == ["penguin_control_mesh.obj", "spot_control_mesh.obj"]
    for name, r in rows.items():
        mesh = bio.read_mesh(d / name)
        want = tqlbo.smooth(mesh.positions, mesh.corner_verts, mesh.face_offsets)
        assert np.abs(bio.read_mesh(r["output"]).positions - want).max() <= 1e-12
    # Worker processes, not this one, each given cores // workers solver threads.
    assert all(r["worker"].split(":")[1] != str(os.getpid()) for r in rows.values())
    assert {r["threads"] for r in rows.values()} == {str(threads_per_worker(2))}
    assert threads_per_worker(2, cores=2) == 1 and threads_per_worker(3, cores=8) == 2
    assert threads_per_worker(4, cores=2) == 1


# --- bad input ------------------------------------------------------------------------------


def test_bad_inputs_become_error_rows_the_others_go_on(models_dir, tmp_path):
    d = tmp_path / "in"
    d.mkdir()
    shutil.copy(models_dir / "penguin_control_mesh.obj", d / "good.obj")
    (d / "notmesh.obj").write_text("this is a shopping list\nmilk\n")
    (d / "binary.ply").write_bytes(bytes(range(256)) * 4)
    (d / "empty.off").write_text("OFF\n0 0 0\n")
    (d / "nan.obj").write_text("v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n")
    (d / "range.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n")
    missing = tmp_path / "no_such_folder"
    out = tmp_path / "o"
    assert cli("smooth", d, missing, "--out", out, "--workers", 2, "-q") == 1
    rows = report(out)
    assert rows["good.obj"]["status"] == "ok"
    expect = {
        "notmesh.obj": "not an OBJ mesh", "binary.ply": "not a PLY mesh", "empty.off": "empty mesh",
        "nan.obj": "vertex 1 has non-finite coordinates", "range.obj": "face 0 refers to vertex 6",
        "no_such_folder": "no such file or folder",
    }
    for name, text in expect.items():
        assert rows[name]["status"] == "error", name
        assert text in rows[name]["message"] and name in rows[name]["message"], rows[name]["message"]
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith("tqlbo-report")) == [
        "good.smooth.obj", "good.smooth.obj.tqlbo.json"]
    # The CSV says the same.
    csv_rows = list(csv.DictReader(open(out / "tqlbo-report.csv")))
    assert {Path(r["input"]).name: r["status"] for r in csv_rows} == {k: v["status"] for k, v in rows.items()}


def test_locked_and_unreadable_inputs_are_error_rows(models_dir, tmp_path, monkeypatch):
    """A file another program holds locked (Windows' sharing violation, PermissionError) and a
    file without read permission: each its own row naming it, the others go on."""
    d = tmp_path / "in"
    d.mkdir()
    for name in ("good.obj", "locked.obj", "noperm.obj"):
        shutil.copy(models_dir / "penguin_control_mesh.obj", d / name)
    locked, noperm = str(d / "locked.obj"), str(d / "noperm.obj")
    real_open = open

    def guarded(file, *args, **kwargs):
        name = os.fspath(file) if isinstance(file, (str, os.PathLike)) else None
        if name == locked:
            raise PermissionError(13, "The process cannot access the file because it is being used by another process",
                                  name)
        if name == noperm:
            raise PermissionError(13, "Permission denied", name)
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr("builtins.open", guarded)  # root reads any file: the OS's refusal, simulated
    out = tmp_path / "o"
    assert cli("smooth", d / "good.obj", locked, noperm, "--out", out, "--workers", 1, "-q") == 1
    rows = report(out)
    assert rows["good.obj"]["status"] == "ok"
    expect = {"locked.obj": "locked by another program", "noperm.obj": "Permission denied"}
    for name, text in expect.items():
        assert rows[name]["status"] == "error", name
        assert text in rows[name]["message"] and name in rows[name]["message"], rows[name]["message"]


def test_a_dying_worker_costs_only_its_own_input(models_dir, tmp_path):
    from batch_helpers import crash_on_named_input
    from tqlbo.batch.plan import plan_jobs
    from tqlbo.batch.runner import run_local

    d = tmp_path / "in"
    d.mkdir()
    for name in ("a.obj", "crash.obj", "b.obj", "c.obj"):
        shutil.copy(models_dir / "penguin_control_mesh.obj", d / name)
    plan = plan_jobs([d], tmp_path / "o", "smooth", tqlbo.batch.defaults("smooth"))
    (tmp_path / "o").mkdir()
    rows = {Path(r["input"]).name: r for r in run_local(plan.jobs, 2, fn=crash_on_named_input)}
    assert sorted(rows) == ["a.obj", "b.obj", "c.obj", "crash.obj"]
    assert rows["crash.obj"]["status"] == "error" and "worker process died" in rows["crash.obj"]["message"]
    assert "crash.obj" in rows["crash.obj"]["message"]
    assert all(rows[n]["status"] == "ok" for n in ("a.obj", "b.obj", "c.obj"))
    assert sorted(p.name for p in (tmp_path / "o").glob("*.obj")) == ["a.smooth.obj", "b.smooth.obj", "c.smooth.obj"]


def test_a_pool_break_removes_the_temporaries_of_the_outputs_its_killed_workers_were_writing(tmp_path):
    # The other worker is killed mid-write when the pool breaks; before its job is redone alone,
    # the temporary files of that job's output and sidecar go, and nothing else does.
    from tqlbo.batch.io import TMP_MARK, sweep_temporaries

    names = [f".b.smooth{TMP_MARK}0123abcd.obj", f".b.smooth.obj.tqlbo{TMP_MARK}4567.json",
             f".a.smooth{TMP_MARK}89ab.obj", "a.smooth.obj", "b.smooth.obj"]
    for n in names:
        (tmp_path / n).write_text("x")
    sweep_temporaries([tmp_path], stem="b.smooth")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names[2:])


def test_a_job_redone_after_a_pool_break_reports_its_own_runs_output_as_ok(models_dir, tmp_path):
    # The race the test above can hit: a worker finishes an input (output and sidecar in place)
    # but its record dies with the pool another worker broke; the runner redoes the job alone.
    # That redo must say "ok" (made by this run), while a later run says "skipped".
    from tqlbo.batch.jobs import run_job
    from tqlbo.batch.plan import plan_jobs

    d = tmp_path / "in"
    d.mkdir()
    shutil.copy(models_dir / "penguin_control_mesh.obj", d / "a.obj")
    (tmp_path / "o").mkdir()
    (job,) = plan_jobs([d], tmp_path / "o", "smooth", tqlbo.batch.defaults("smooth")).jobs
    first = run_job({**job, "run": "run-1"})
    assert first["status"] == "ok"
    redo = run_job({**job, "run": "run-1"})
    assert redo["status"] == "ok" and "this run" in redo["message"]
    assert redo["outputs"] == first["outputs"] and redo["vertices"] == first["vertices"]
    assert run_job({**job, "run": "run-2"})["status"] == "skipped"
    assert run_job(job)["status"] == "skipped"


def test_solver_errors_name_the_file(models_dir, tmp_path):
    src = models_dir / "penguin_control_mesh.obj"
    assert cli("smooth", src, "--out", tmp_path, "--workers", 1, "--lambda_factor", 1e9, "-q") == 1
    r = report(tmp_path)[src.name]
    assert r["status"] == "error" and str(src) in r["message"] and "lambda_factor" in r["message"]


def test_unwritable_output_folder(models_dir, tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert cli("smooth", models_dir / "cactus.obj", "--out", blocker / "out", "--workers", 1) == 1
    assert f"cannot create the output folder {blocker / 'out'}" in capsys.readouterr().err


@pytest.mark.skipif(not shutil.which("setpriv"), reason="needs setpriv to drop root")
def test_output_folder_without_write_permission(models_dir):
    import tempfile

    drop = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"] if os.geteuid() == 0 else []
    if drop:  # root ignores permission bits: run as nobody, if nobody can run this interpreter here
        probe = subprocess.run([*drop, sys.executable, "-c", "import tqlbo.cli"], check=False, capture_output=True)
        if probe.returncode != 0:
            pytest.skip(f"user nobody cannot import tqlbo from {sys.executable}")
    base = Path(tempfile.mkdtemp(prefix="tqlbo-ro-", dir="/tmp"))  # pytest's tmp_path is private to root
    try:
        base.chmod(0o755)
        ro = base / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        src = base / "in.obj"
        shutil.copy(models_dir / "cactus.obj", src)
        src.chmod(0o644)
        cmd = [*drop, sys.executable, "-m", "tqlbo.cli", "batch", "smooth", str(src), "--out", str(ro), "--workers", "1"]
        p = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=120)
        assert p.returncode == 1, p.stderr
        assert f"cannot write to the output folder {ro}" in p.stderr
        assert list(ro.iterdir()) == []
    finally:
        shutil.rmtree(base, ignore_errors=True)


def test_usage_errors_exit_2(models_dir, tmp_path, capsys):
    src = models_dir / "cactus.obj"
    for args in (["smooth", src], ["smooth", src, "--out", tmp_path, "--bogus"],
                 ["smooth", src, "--out", tmp_path, "--laplacian", "nope"],
                 ["smooth", src, "--out", tmp_path, "--workers", 0],
                 ["smooth", src, "--out", tmp_path, "--iterations", "two"],
                 ["skeleton", src, "--out", tmp_path, "--blend"],
                 ["nosuchtool", src, "--out", tmp_path]):
        with pytest.raises(SystemExit) as ex:
            code = cli(*args)
            raise SystemExit(code)
        assert ex.value.code == 2, args
    assert not list(tmp_path.iterdir())
    with pytest.raises(SystemExit) as ex:
        main(["batch", "smooth", "--help"])
    assert ex.value.code == 0
    assert "--lambda_factor" in capsys.readouterr().out


def test_report_option_verbose_and_console_script(models_dir, tmp_path, capsys):
    src = models_dir / "cactus.obj"
    stem = tmp_path / "reports" / "run1"
    stem.parent.mkdir()
    assert cli("smooth", src, "--out", tmp_path / "o", "--workers", 1, "--report", stem, "-v") == 0
    err = capsys.readouterr().err
    assert f"ok  {src}" in err and "1 ok" in err
    rows = list(csv.DictReader(open(str(stem) + ".csv")))
    assert len(rows) == 1 and rows[0]["status"] == "ok" and rows[0]["vertices"] == "620"
    assert json.loads(rows[0]["parameters"])["lambda_factor"] == 0.01
    assert json.loads(Path(str(stem) + ".json").read_text())["rows"][0]["faces"] == 1236
    assert not (tmp_path / "o" / "tqlbo-report.csv").exists()
    script = Path(sys.executable).parent / "tqlbo"  # [project.scripts] tqlbo = "tqlbo.cli:main"
    assert script.is_file(), "the wheel installs the tqlbo console script"
    p = subprocess.run([str(script), "--version"], check=False, capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and p.stdout.strip() == tqlbo.__version__


def test_api_rejects_unknown_parameters(tmp_path):
    with pytest.raises(ValueError, match="smooth has no parameter steps"):
        run_batch("smooth", [], tmp_path, {"steps": 3})


# --- progress and Ctrl-C --------------------------------------------------------------------


def test_quiet_prints_nothing_and_progress_bar(models_dir, tmp_path, capsys):
    assert cli("smooth", models_dir / "cactus.obj", "--out", tmp_path, "--workers", 1, "--quiet") == 0
    assert capsys.readouterr().err == ""
    assert cli("smooth", models_dir / "cactus.obj", "--out", tmp_path, "--workers", 1) == 0
    assert "1 skipped" in capsys.readouterr().err
    import io

    buf = io.StringIO()
    pr = Progress(3, bar=True, quiet=False, stream=buf)
    for i in range(3):
        pr.update({"status": "ok" if i else "error", "input": f"m{i}", "message": "boom" if not i else ""})
    pr.close()
    text = buf.getvalue()
    assert "3/3" in text and "mesh/s" in text and "boom" in text


def test_ctrl_c_keeps_completed_outputs_and_leaves_no_partial_files(models_dir, tmp_path):
    d = tmp_path / "in"
    d.mkdir()
    for i in range(12):
        shutil.copy(models_dir / "camel.obj", d / f"m{i:02d}.obj")
    out = tmp_path / "o"
    # `python -m tqlbo.cli` with SIGINT's Python handler restored first (a test run started in the
    # background by a non-interactive shell inherits SIGINT ignored; see test_progress.CHILD).
    start = ("import runpy, signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
             "runpy.run_module('tqlbo.cli', run_name='__main__', alter_sys=True)")
    p = subprocess.Popen([sys.executable, "-c", start, "batch", "smooth", str(d), "--out", str(out),
                          "--workers", "2", "--iterations", "2"], stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and not list(out.glob("*.tqlbo.json")):
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGINT)  # like Ctrl-C in a terminal: the whole process group
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    rows = report(out)
    done = [r for r in rows.values() if r["status"] == "ok"]
    assert 1 <= len(done) < 12 and any(r["status"] == "interrupted" for r in rows.values())
    assert not [q for q in out.iterdir() if bio.TMP_MARK in q.name]
    mesh = bio.read_mesh(models_dir / "camel.obj")
    want = tqlbo.smooth(mesh.positions, mesh.corner_verts, mesh.face_offsets, iterations=2)
    outputs = sorted(out.glob("*.smooth.obj"))
    assert len(outputs) >= len(done)
    for q in outputs:  # every file under a real name is complete
        assert np.abs(bio.read_mesh(q).positions - want).max() <= 1e-12
