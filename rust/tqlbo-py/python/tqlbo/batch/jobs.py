# SPDX-License-Identifier: GPL-3.0-or-later
"""The per-input job: one pure function, :func:`run_job`, path + parameters in, record out.

The same function runs in the local process pool and on Dask workers (``Client.map``), so it
takes and returns plain picklable dicts, imports nothing heavy at module level, never raises
for a bad input (the error becomes the record's ``status``/``message``) and writes only
through :func:`tqlbo.batch.io.atomic_path`. A job dict holds:

``input``, ``output`` (the primary output path), ``tool``, ``params`` (the tool's keyword
arguments, API names), ``force`` (redo even when a matching output is recorded),
``threads`` (RAYON_NUM_THREADS for a fresh worker) and ``blend``/``objects``/``vertex_group``/
``base_mesh`` for .blend files.

Resume: beside each primary output a sidecar ``<output>.tqlbo.json`` records the tool, its
parameters, the input's SHA-256 and the files written; it is written last (atomically), so an
output with a matching sidecar is complete and is skipped unless ``force``.
"""

from __future__ import annotations

import hashlib
import os
import socket
import time
from pathlib import Path

#: Tool name → its parameters: name → (type, default[, choices]). Names are the Python API's.
_SMOOTH = {
    "lambda_factor": (float, 0.01),
    "lambda_border": (float, 0.01),
    "iterations": (int, 1),
    "use_volume_preserve": (bool, True),
    "use_normalized": (bool, True),
    "use_x": (bool, True),
    "use_y": (bool, True),
    "use_z": (bool, True),
    "laplacian": (str, "tqlbo", ("tqlbo", "cotan", "uniform", "polygon")),
    "update_curvature": (bool, True),
    "solver": (str, "auto", ("auto", "cholesky", "cg")),
    "mass": (str, "voronoi", ("voronoi", "ring", "barycentric")),
}
TOOLS = {
    # tqlbo.smooth with its own defaults.
    "smooth": dict(_SMOOTH),
    # tqlbo.smooth with the Enhance defaults of the add-on (λ = -30, thesis Fig. 3-8; border fixed).
    "enhance": {**_SMOOTH, "lambda_factor": (float, -30.0), "lambda_border": (float, 0.0)},
    # One tqlbo.Smoother, one output mesh per λ in linspace(lambda_start, lambda_end, steps + 1).
    "family": {**{k: v for k, v in _SMOOTH.items() if k != "lambda_factor"}, "lambda_border": (float, 0.0),
               "lambda_start": (float, 0.0), "lambda_end": (float, -240.0), "steps": (int, 48)},
    # tqlbo.skeleton's keyword arguments.
    "skeleton": {
        "laplacian": (str, "tqlbo", ("tqlbo", "cotan", "uniform", "polygon")),
        "wl0": (float, None), "sl": (float, 2.0), "wh0": (float, 1.0), "wl_max": (float, 2048.0),
        "wh_max": (float, 10000.0), "wd": (float, 0.0), "volume_ratio": (float, 1e-5),
        "max_iterations": (int, 30), "row_cap": (float, 1e3), "shape_weight": (float, 0.1),
        "sampling_weight": (float, 1.0), "refine": (bool, True), "prune": (bool, True),
    },
    # tqlbo.laplacian of every kind + the invariants every kind must satisfy.
    "check": {},
}
SIDECAR = ".tqlbo.json"


def defaults(tool):
    return {k: spec[1] for k, spec in TOOLS[tool].items()}


def sha256_of(path, block=1 << 20):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(block):
            h.update(chunk)
    return h.hexdigest()


def sidecar_of(output):
    return Path(str(output) + SIDECAR)


def _version():
    import tqlbo

    return tqlbo.__version__


def _record(job, **kw):
    rec = {
        "input": str(job["input"]), "tool": job["tool"], "status": "error", "message": "",
        "output": str(job["output"]), "outputs": [], "vertices": None, "faces": None, "seconds": 0.0,
        "parameters": dict(job["params"]), "tqlbo_version": None,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
        "threads": os.environ.get("RAYON_NUM_THREADS"),  # the solver threads this worker was given
    }
    rec.update(kw)
    return rec


def _recorded(job, digest):
    """The sidecar's record when it matches this job exactly (tool, parameters, input bytes)."""
    import json

    side = sidecar_of(job["output"])
    try:
        meta = json.loads(side.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if (meta.get("tool") != job["tool"] or meta.get("parameters") != _jsonable_params(job["params"])
            or meta.get("input_sha256") != digest or meta.get("objects") != job.get("objects")
            or meta.get("vertex_group") != job.get("vertex_group")
            or meta.get("base_mesh", False) != job.get("base_mesh", False)):
        return None
    if not all(Path(p).exists() for p in meta.get("outputs", [])):
        return None
    return meta


def _jsonable_params(params):
    import json

    return json.loads(json.dumps(params))


def run_job(job: dict) -> dict:
    """Run one input. Never raises for a bad input or a failed tool: the record says it.
    (KeyboardInterrupt and SystemExit propagate; temporary files are removed on the way.)"""
    threads = job.get("threads")
    if threads:
        # Read by rayon when its global pool starts (first parallel call in this process);
        # a no-op in a process that already ran tqlbo.
        os.environ.setdefault("RAYON_NUM_THREADS", str(int(threads)))
    t0 = time.perf_counter()
    try:
        import tqlbo

        from .io import readable

        digest = sha256_of(readable(job["input"]))  # missing, locked, unreadable: a row naming it
        if not job.get("force") and (meta := _recorded(job, digest)) is not None:
            if job.get("run") is not None and meta.get("run") == job["run"]:
                # Made earlier in this same run by a worker whose record was lost when another
                # worker died and took the pool down (the runner redoes such jobs one by one).
                return _record(job, status="ok", message="done in this run (record recovered after a worker died)",
                               outputs=meta["outputs"], vertices=meta.get("vertices"), faces=meta.get("faces"),
                               seconds=meta.get("seconds", 0.0), tqlbo_version=meta.get("tqlbo_version"))
            return _record(job, status="skipped", message="up to date (recorded parameters match; --force redoes)",
                           outputs=meta["outputs"], vertices=meta.get("vertices"), faces=meta.get("faces"),
                           tqlbo_version=meta.get("tqlbo_version"))
        if job.get("blend"):
            from .blend import run_blend

            out = run_blend(job)
        else:
            out = _run_mesh(job)
        seconds = time.perf_counter() - t0
        from .io import write_json

        write_json(sidecar_of(job["output"]), {
            "tool": job["tool"], "parameters": _jsonable_params(job["params"]), "objects": job.get("objects"),
            "vertex_group": job.get("vertex_group"), "base_mesh": job.get("base_mesh", False),
            "input": str(job["input"]), "input_sha256": digest, "outputs": out["outputs"],
            "vertices": out["vertices"], "faces": out["faces"], "tqlbo_version": tqlbo.__version__,
            "seconds": seconds, "run": job.get("run"),
        })
        return _record(job, status=out.get("status", "ok"), message=out.get("message", ""), outputs=out["outputs"],
                       vertices=out["vertices"], faces=out["faces"], seconds=seconds, tqlbo_version=tqlbo.__version__)
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception as ex:  # one broken input must not stop the batch
        from .io import MeshFileError

        msg = str(ex) if isinstance(ex, MeshFileError) else f"{job['input']}: {type(ex).__name__}: {ex}"
        if isinstance(ex, OSError) and ex.filename:
            msg = f"{ex.filename}: {ex.strerror or ex}"
        try:
            version = _version()
        except Exception:
            version = None
        return _record(job, message=msg, seconds=time.perf_counter() - t0, tqlbo_version=version)


def _run_mesh(job):
    import tqlbo

    from .io import read_mesh
    from .tools import TOOL_RUNNERS, native_errors

    mesh = read_mesh(job["input"])
    try:
        return {**TOOL_RUNNERS[job["tool"]](tqlbo, mesh, job), "vertices": mesh.n_vertices, "faces": mesh.n_faces}
    except native_errors(tqlbo) as ex:
        raise type(ex)(f"{job['input']}: {ex}") from None
