# SPDX-License-Identifier: GPL-3.0-or-later
"""Batch processing of mesh files and .blend files: ``tqlbo batch`` (see docs/batch.md).

One concept per module, data flowing one way:

* :mod:`.io`     — mesh files (OBJ, PLY, OFF, STL) in and out with quads and n-gons kept;
                   skeleton graph and polyline writers; atomic writes;
* :mod:`.plan`   — INPUT... (files, folders, globs) → jobs with planned output paths;
* :mod:`.jobs`   — :func:`run_job`, the pure per-input function (path + parameters in, record out);
* :mod:`.blend`  — the same tools on the mesh objects of .blend files (the ``bpy`` module);
* :mod:`.runner` — where jobs run: a local process pool or a Dask cluster;
* :mod:`.report` — CSV / JSON report and the progress bar.

:func:`run_batch` ties them together; the command line (:mod:`tqlbo.cli`) is a thin parser
over it.
"""

from __future__ import annotations

from pathlib import Path

from .jobs import TOOLS, defaults, run_job
from .plan import plan_jobs

__all__ = ["TOOLS", "BatchResult", "defaults", "plan_jobs", "run_batch", "run_job"]


class BatchResult:
    def __init__(self, records, report_paths, interrupted=False):
        self.records = records
        self.report_paths = report_paths
        self.interrupted = interrupted

    @property
    def exit_code(self):
        if self.interrupted:
            return 130
        return 0 if all(r["status"] in ("ok", "skipped") for r in self.records) else 1


def run_batch(tool, inputs, out, params=None, *, workers=None, scheduler=None, client=None, fmt=None, force=False,
              blend=False, objects=None, vertex_group=None, base_mesh=False, report=None, threads=None,
              progress=None, connect_timeout=10.0):
    """Run ``tool`` on every input; returns a :class:`BatchResult` (records in input order).

    ``vertex_group`` (with ``blend``): per-vertex weights from this vertex group of each object
    (``!NAME`` inverts them, Blender's *invert vertex group*). ``base_mesh`` (with ``blend``):
    process each mesh's own data and keep the modifiers, instead of each object as Blender
    evaluates it (TQ stacks included; see :mod:`.blend`).
    ``params`` are the tool's keyword arguments (see :data:`TOOLS`), missing ones defaulted.
    ``workers``: local processes (default: the cores); ``scheduler``: a Dask address (or pass a
    connected ``client``). ``report``: the report's path stem (default ``OUT/tqlbo-report``).
    ``progress``: a :class:`tqlbo.batch.report.Progress` (default: none).
    Raises :class:`tqlbo.batch.runner.SchedulerError` when the scheduler cannot be reached.
    """
    from . import runner
    from .io import sweep_temporaries
    from .jobs import _record

    if tool not in TOOLS:
        raise ValueError(f"unknown tool {tool!r} (one of {', '.join(TOOLS)})")
    full = defaults(tool)
    unknown = set(params or {}) - set(full)
    if unknown:
        raise ValueError(f"{tool} has no parameter {', '.join(sorted(unknown))}")
    full.update(params or {})
    out = Path(out)
    plan = plan_jobs(inputs, out, tool, full, fmt=fmt, force=force, threads=threads, blend=blend, objects=objects,
                     vertex_group=vertex_group, base_mesh=base_mesh)
    records = {j["input"]: None for j in plan.jobs}
    errors = [_record({"input": i, "output": "", "tool": tool, "params": full}, message=m) for i, m in plan.errors]
    # The output folders, created up front: an unwritable one fails every job with its name.
    # ``out`` and the report's folder too, so a run whose every input is missing still reports.
    folders = {str(Path(j["output"]).parent) for j in plan.jobs} | {str(out)}
    if report:
        folders.add(str(Path(report).parent))
    for d in sorted(folders):
        try:
            Path(d).mkdir(parents=True, exist_ok=True)
        except OSError as ex:
            raise OutputFolderError(f"cannot create the output folder {d}: {ex.strerror or ex}") from None
        _probe_writable(d)
    own_client = None
    interrupted = False
    if plan.jobs and scheduler is not None and client is None:
        try:
            client = own_client = runner.connect(scheduler, timeout=connect_timeout)
        except runner.SchedulerError as ex:
            # Nothing ran: every input is an error row saying why, and the report is written.
            from .report import write_reports

            rows = errors + [_record(j, message=f"not run: {ex}") for j in plan.jobs]
            ex.report_paths = write_reports(rows, Path(report) if report else out / "tqlbo-report")
            ex.records = rows
            raise
    try:
        if plan.jobs:
            stream = (runner.run_dask(plan.jobs, client, threads=threads) if client is not None
                      else runner.run_local(plan.jobs, workers or runner.cpu_count()))
            for rec in stream:
                records[rec["input"]] = rec
                if progress is not None:
                    progress.update(rec)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if own_client is not None:
            own_client.close()
        sweep_temporaries(folders)
        if progress is not None:
            progress.close()
    rows = errors + [r if r is not None else _record(j, status="interrupted", message="not run: interrupted")
                     for j, r in zip(plan.jobs, records.values(), strict=True)]
    # Rows in plan order (the command line's inputs; folders walked in sorted order).
    from .report import write_reports

    paths = write_reports(rows, Path(report) if report else out / "tqlbo-report")
    return BatchResult(rows, paths, interrupted)


class OutputFolderError(OSError):
    """The output folder cannot be created or written (the message names it)."""


def _probe_writable(folder):
    import os
    import uuid

    from .io import TMP_MARK

    probe = Path(folder) / f".probe{TMP_MARK}{uuid.uuid4().hex[:8]}"
    try:
        probe.write_bytes(b"")
        os.unlink(probe)
    except OSError as ex:
        raise OutputFolderError(f"cannot write to the output folder {folder}: {ex.strerror or ex}") from None
