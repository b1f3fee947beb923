# SPDX-License-Identifier: GPL-3.0-or-later
"""What each batch tool does to one mesh (arrays in, outputs written): smooth / enhance, family,
skeleton, check — used by :mod:`.jobs` for mesh files and by :mod:`.blend` for the meshes of
.blend files. Imports nothing of the batch but :mod:`.io`, so the modules that use it do not
import each other (``jobs`` → ``blend`` → ``tools``, ``jobs`` → ``tools``)."""

from __future__ import annotations

import time
from pathlib import Path

#: Maximum family members (the add-on's limit).
MAX_STEPS = 1000


def native_errors(tqlbo):
    """What an input can make tqlbo raise: its own errors (``tqlbo.Error``: bad mesh, bad
    parameter value, failed solve, caught panic) and a ``TypeError`` for a parameter of the
    wrong type given on the command line — an error row for that input, not a crash."""
    return (tqlbo.Error, ValueError, TypeError)


def smooth_positions(tqlbo, positions, corner_verts, face_offsets, params):
    """``tqlbo.smooth`` with the job's parameters (keywords only)."""
    return tqlbo.smooth(positions, corner_verts, face_offsets, **params)


def _smooth(tqlbo, mesh, job):
    from .io import Mesh, write_mesh

    out = smooth_positions(tqlbo, mesh.positions, mesh.corner_verts, mesh.face_offsets, job["params"])
    notes = write_mesh(job["output"], Mesh(out, mesh.corner_verts, mesh.face_offsets))
    return {"outputs": [str(job["output"])], "message": "; ".join(notes)}


def family_lambdas(start, end, steps):
    import numpy as np

    return [float(x) for x in np.linspace(float(start), float(end), int(steps) + 1)]


def family_member_names(lambdas, ext=None, prefix="lambda="):
    """``lambda=-5.0.obj`` … (or shape-key names ``TQ λ=-5.0`` with ``ext=None, prefix="TQ λ="``,
    the add-on's) with the fewest decimals (at least one) that keep the names distinct."""
    tail = f".{ext}" if ext else ""
    for decimals in range(1, 7):
        names = [f"{prefix}{lam:.{decimals}f}{tail}" for lam in lambdas]
        if len(set(names)) == len(names):
            return names
    return [f"{prefix}{lam!r}{tail}" for lam in lambdas]


def _family(tqlbo, mesh, job):
    from .io import Mesh, atomic_path, format_of, write_mesh

    params = dict(job["params"])
    start, end, steps = params.pop("lambda_start"), params.pop("lambda_end"), int(params.pop("steps"))
    if not 1 <= steps <= MAX_STEPS:
        raise ValueError(f"steps = {steps} is outside 1 … {MAX_STEPS}")
    lambdas = family_lambdas(start, end, steps)
    ext = format_of(job.get("member_format") or job["input"])
    # One Smoother: the operator pattern and the Cholesky analysis are shared by all members.
    smoother = tqlbo.Smoother(mesh.positions, mesh.corner_verts, mesh.face_offsets, laplacian=params.pop("laplacian"))
    folder = Path(job["output"])
    names = family_member_names(lambdas, ext)
    with atomic_path(folder) as tmp:
        tmp.mkdir()
        for lam, name in zip(lambdas, names, strict=True):
            pos = smoother.smooth(mesh.positions, lambda_factor=lam, **params)
            write_mesh(tmp / name, Mesh(pos, mesh.corner_verts, mesh.face_offsets))
    return {"outputs": [str(folder / n) for n in names], "message": f"{len(lambdas)} members"}


def _skeleton(tqlbo, mesh, job):
    from .io import write_skeleton_graph, write_skeleton_polyline

    sk = tqlbo.skeleton(mesh.positions, mesh.corner_verts, mesh.face_offsets, **job["params"])
    graph = Path(job["output"])
    poly = graph.with_suffix(".obj")
    write_skeleton_graph(graph, sk, source=job["input"])
    write_skeleton_polyline(poly, sk)
    return {"outputs": [str(graph), str(poly)],
            "message": f"{len(sk.nodes)} nodes, {len(sk.edges)} edges, {sk.cycles} cycles"}


def check_mesh(tqlbo, mesh):
    """Assemble every ``tqlbo.KINDS`` operator and test what each must satisfy: finite entries,
    symmetric stiffness, rows summing to zero, positive total mass. Returns a JSON-able dict."""
    import numpy as np

    sizes = mesh.face_sizes
    n = mesh.n_vertices
    kinds = {}
    for kind in tqlbo.KINDS:
        t0 = time.perf_counter()
        rows, cols, values, mass = tqlbo.laplacian(mesh.positions, mesh.corner_verts, mesh.face_offsets, kind=kind)
        seconds = time.perf_counter() - t0
        scale = float(np.abs(values).max()) if len(values) else 0.0
        sums = np.abs(np.bincount(rows, weights=values, minlength=n))
        mags = np.bincount(rows, weights=np.abs(values), minlength=n)
        row_err = float(np.max(sums[mags > 0] / mags[mags > 0])) if (mags > 0).any() else 0.0
        key, tkey = rows.astype(np.int64) * n + cols, cols.astype(np.int64) * n + rows
        o, to = np.argsort(key), np.argsort(tkey)
        asym = (float(np.abs(values[o] - values[to]).max()) / scale if scale else 0.0) \
            if np.array_equal(key[o], tkey[to]) else float("inf")
        failures = []
        if not (np.isfinite(values).all() and np.isfinite(mass).all()):
            failures.append("non-finite entries")
        if asym > 1e-12:
            failures.append(f"not symmetric ({asym:.1e})")
        if row_err > 1e-10:
            failures.append(f"rows do not sum to 0 ({row_err:.1e})")
        if not mass.sum() > 0:
            failures.append("total mass is not positive")
        kinds[kind] = {"seconds": seconds, "nnz": len(values), "asymmetry": asym, "row_sum_error": row_err,
                       "mass_sum": float(mass.sum()), "failures": failures}
    return {"vertices": n, "faces": mesh.n_faces, "triangles": int((sizes == 3).sum()),
            "quads": int((sizes == 4).sum()), "ngons": int((sizes > 4).sum()),
            "loose_vertices": int(n - len(np.unique(mesh.corner_verts))), "kinds": kinds,
            "ok": not any(k["failures"] for k in kinds.values())}


def _check(tqlbo, mesh, job):
    from .io import write_json

    res = check_mesh(tqlbo, mesh)
    write_json(job["output"], {"input": str(job["input"]), **res})
    failed = [f"{k}: {', '.join(v['failures'])}" for k, v in res["kinds"].items() if v["failures"]]
    msg = (f"{res['triangles']} triangles, {res['quads']} quads, {res['ngons']} n-gons; "
           + ("FAILED " + "; ".join(failed) if failed else "every kind finite, symmetric, rows sum to 0"))
    return {"outputs": [str(job["output"])], "message": msg, "status": "ok" if res["ok"] else "failed"}


TOOL_RUNNERS = {"smooth": _smooth, "enhance": _smooth, "family": _family, "skeleton": _skeleton, "check": _check}
