# SPDX-License-Identifier: GPL-3.0-or-later
"""Where the jobs run: a local process pool (default) or a Dask distributed cluster.

Both call the same pure :func:`tqlbo.batch.jobs.run_job` and yield its records as they
complete (``concurrent.futures.as_completed`` / ``distributed.as_completed``).

Local pool: ``workers == 1`` runs the jobs in this process, one after the other; otherwise
``workers`` spawned processes (spawn, not fork: a forked rayon pool would be
broken), each with ``RAYON_NUM_THREADS = max(1, cores // workers)`` in its environment from the
start, so workers × threads never exceeds the cores. Workers ignore SIGINT; on Ctrl-C the
parent cancels what has not started, terminates the workers, removes their temporary files
and reports the unfinished inputs as ``interrupted``. A worker that dies (segfault, OOM kill)
turns the inputs it held into error rows; the others go on in a fresh pool (one by one; an input
whose output that run had already completed before the pool broke reports ``ok``: the sidecar
records the run's token).

Dask: ``Client(address)``; jobs are submitted with ``pure=False`` and keys naming the input.
When a worker dies the scheduler re-runs its tasks elsewhere (``allowed-failures``, default 3,
then the row is an error); since outputs are renamed into place only when complete, every
input ends with exactly one complete output. Temporary files left by killed workers in the
output folders are swept at the end (the folders must be shared by the workers, as for any
Dask file output).
"""

from __future__ import annotations

import os
import signal
import sys
import uuid
from pathlib import Path

from .jobs import run_job


def cpu_count():
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def threads_per_worker(workers, cores=None):
    return max(1, (cores or cpu_count()) // max(1, workers))


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class SchedulerError(RuntimeError):
    """The Dask scheduler cannot be reached (the message names the address)."""


def run_local(jobs, workers, fn=run_job):
    """Yield records as jobs complete, ``workers`` processes (``fn``: the per-job function, a
    module-level callable; :func:`run_job` except in tests)."""
    import concurrent.futures as cf
    import multiprocessing as mp
    from concurrent.futures.process import BrokenProcessPool

    if workers == 1:
        # In this process, one input after the other (also what works inside the Blender
        # application, whose sys.executable cannot start worker processes of tqlbo).
        for job in jobs:
            yield fn(job)
        return
    threads = threads_per_worker(workers)
    saved = os.environ.get("RAYON_NUM_THREADS")
    os.environ["RAYON_NUM_THREADS"] = str(threads)  # inherited by the spawned workers
    # A token naming this run: a job redone after a pool break that finds its output already
    # made by this run (its worker finished, but the record died with the pool) reports "ok".
    run = uuid.uuid4().hex
    jobs = [{**j, "run": j.get("run") or run} for j in jobs]
    pool = cf.ProcessPoolExecutor(max_workers=max(1, min(workers, len(jobs))), mp_context=mp.get_context("spawn"),
                                  initializer=_ignore_sigint)
    lost = []
    try:
        # Largest inputs first (longest-processing-time order): a big mesh started last would
        # leave the other workers idle while it finishes. Records still come as jobs complete.
        futures = {pool.submit(fn, {**j, "threads": threads}): j for j in sorted(jobs, key=_input_size, reverse=True)}
        for fut in cf.as_completed(futures):
            try:
                yield fut.result()
            except BrokenProcessPool:
                lost.append(futures[fut])
        # A dead worker breaks the whole pool: every unfinished job fails the same way. Run
        # each alone to tell the input that kills its worker from those that were waiting —
        # after the broken pool's workers are gone and the temporary files of the outputs they
        # were writing are removed (a worker killed mid-write leaves one).
        if lost:
            _terminate(pool)
            from .io import sweep_temporaries

            for job in lost:
                sweep_temporaries([Path(job["output"]).parent], stem=Path(job["output"]).stem)
        for job in lost:
            yield _run_isolated(job, threads, fn)
    except BaseException:
        _terminate(pool)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        if saved is None:
            os.environ.pop("RAYON_NUM_THREADS", None)
        else:
            os.environ["RAYON_NUM_THREADS"] = saved


def _input_size(job):
    try:
        return os.path.getsize(job["input"])
    except OSError:
        return 0  # unreadable: its error row comes when it runs


def _run_isolated(job, threads, fn):
    import concurrent.futures as cf
    import multiprocessing as mp
    from concurrent.futures.process import BrokenProcessPool

    from .jobs import _record

    with cf.ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"), initializer=_ignore_sigint) as pool:
        try:
            return pool.submit(fn, {**job, "threads": threads}).result()
        except BrokenProcessPool:
            return _record(job, message=f"{job['input']}: the worker process died while processing this input "
                                        "(crash or out of memory)")


def _terminate(pool):
    # Python 3.14 has ProcessPoolExecutor.terminate_workers(); before it, the processes are
    # only reachable through this attribute.
    for p in list(getattr(pool, "_processes", {}).values()):
        try:
            p.terminate()
        except Exception:
            pass
    for p in list(getattr(pool, "_processes", {}).values()):
        p.join(5)


def connect(address, timeout=10):
    """A ``distributed.Client`` on ``address`` or :class:`SchedulerError` naming it."""
    try:
        from distributed import Client
    except ImportError:
        raise SchedulerError("--scheduler needs dask.distributed: pip install 'tqlbo[batch]'") from None
    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as ex:
        raise SchedulerError(f"cannot reach the Dask scheduler at {address}: {ex}") from None


def run_dask(jobs, client, threads=None):
    """Yield records as jobs complete on the cluster behind ``client``."""
    from distributed import as_completed

    from .jobs import _record

    run = uuid.uuid4().hex  # as in run_local: a task re-run after its worker died reports "ok"
    jobs = [{**j, "run": j.get("run") or run, **({"threads": threads} if threads else {})} for j in jobs]
    keys = [f"tqlbo-{j['tool']}-{i}-{Path(j['input']).name}" for i, j in enumerate(jobs)]
    futures = client.map(run_job, jobs, key=keys, pure=False)
    by_key = dict(zip(keys, jobs, strict=True))
    try:
        for fut in as_completed(futures):
            try:
                yield fut.result()
            except Exception as ex:  # KilledWorker after allowed-failures, ...
                job = by_key[fut.key]
                yield _record(job, message=f"{job['input']}: {type(ex).__name__}: {ex}")
    except BaseException:
        client.cancel(futures)
        raise


def is_tty(stream=None):
    stream = stream or sys.stderr
    return hasattr(stream, "isatty") and stream.isatty()
