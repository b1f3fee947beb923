# SPDX-License-Identifier: GPL-3.0-or-later
"""tqlbo batch on a Dask cluster (a LocalCluster of 2 worker processes on 127.0.0.1): the same
files as the local run, a worker killed mid-run, an unreachable scheduler.

Run once per CI run (in the numpy 1.26 suite): they start processes and take ~20 s."""

import os
import shutil
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import tqlbo
from tqlbo.batch import io as bio
from tqlbo.batch import run_batch
from tqlbo.cli import main

pytestmark = pytest.mark.skipif(int(np.__version__.split(".")[0]) >= 2,
                                reason="Dask tests run once, in the numpy 1.26 suite")
distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def cluster():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as c, Client(c) as client:
        yield c, client


def _rows(out):
    import json

    return {Path(r["input"]).name: r for r in json.loads((Path(out) / "tqlbo-report.json").read_text())["rows"]}


def test_cluster_results_equal_the_local_run_file_by_file(models_dir, tmp_path, cluster):
    c, _ = cluster
    names = ["penguin_control_mesh.obj", "spot_quadrangulated.obj", "mixed_faring_hybrid_open.obj", "cactus.obj"]
    ins = [models_dir / n for n in names]
    args = ["--lambda_factor", "0.4", "--iterations", "2", "-q"]
    assert main(["batch", "smooth", *map(str, ins), "--out", str(tmp_path / "local"), "--workers", "1", *args]) == 0
    assert main(["batch", "smooth", *map(str, ins), "--out", str(tmp_path / "dask"),
                 "--scheduler", c.scheduler_address, "--threads", "1", *args]) == 0
    rows = _rows(tmp_path / "dask")
    assert {r["status"] for r in rows.values()} == {"ok"}
    workers = {r["worker"] for r in rows.values()}
    assert all(w.split(":")[1] != str(os.getpid()) for w in workers)  # ran on the cluster
    assert {r["threads"] for r in rows.values()} == {"1"}  # --threads
    for n in names:
        a = bio.read_mesh(tmp_path / "local" / n.replace(".obj", ".smooth.obj"))
        b = bio.read_mesh(tmp_path / "dask" / n.replace(".obj", ".smooth.obj"))
        assert np.abs(a.positions - b.positions).max() <= 1e-12
        assert np.array_equal(a.corner_verts, b.corner_verts) and np.array_equal(a.face_offsets, b.face_offsets)
        assert np.abs(a.positions - bio.read_mesh(models_dir / n).positions).max() > 1e-4


def test_killing_a_worker_mid_run_still_gives_one_complete_output_per_input(models_dir, tmp_path, cluster):
    _, client = cluster
    d = tmp_path / "in"
    d.mkdir()
    n = 8
    for i in range(n):
        shutil.copy(models_dir / "camel.obj", d / f"c{i}.obj")
    out = tmp_path / "o"
    result = {}

    def go():
        result["r"] = run_batch("smooth", [d], out, {"iterations": 2}, client=client)

    t = threading.Thread(target=go)
    t.start()
    deadline = time.time() + 120
    while time.time() < deadline and not list(out.glob("*.tqlbo.json")):
        time.sleep(0.05)
    pids = client.run(os.getpid)
    victim = next(iter(pids.values()))
    os.kill(victim, signal.SIGKILL)  # the nanny restarts it; its task is re-run elsewhere
    t.join(300)
    assert not t.is_alive()
    rows = result["r"].records
    # "skipped": a task that had written its output when its worker died is re-run and finds
    # its recorded output complete.
    assert len(rows) == n and {r["status"] for r in rows} <= {"ok", "skipped"}, [r["message"] for r in rows]
    assert sorted(p.name for p in out.glob("*.smooth.obj")) == [f"c{i}.smooth.obj" for i in range(n)]
    assert not [p for p in out.iterdir() if bio.TMP_MARK in p.name]
    mesh = bio.read_mesh(models_dir / "camel.obj")
    want = tqlbo.smooth(mesh.positions, mesh.corner_verts, mesh.face_offsets, iterations=2)
    for p in out.glob("*.smooth.obj"):
        assert np.abs(bio.read_mesh(p).positions - want).max() <= 1e-12


def test_unreachable_scheduler_names_the_address(models_dir, tmp_path, capsys):
    t0 = time.time()
    code = main(["batch", "smooth", str(models_dir / "cactus.obj"), "--out", str(tmp_path), "--scheduler",
                 "tcp://127.0.0.1:9", "--connect-timeout", "2"])
    assert code == 1
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in capsys.readouterr().err
    assert time.time() - t0 < 30
    assert not list(tmp_path.glob("*.smooth.obj"))
    row = _rows(tmp_path)["cactus.obj"]  # the report says which inputs did not run, and why
    assert row["status"] == "error" and "tcp://127.0.0.1:9" in row["message"]
