# SPDX-License-Identifier: GPL-3.0-or-later
"""Per-job functions for the batch tests, importable by spawned worker processes."""

import os

from tqlbo.batch.jobs import run_job


def crash_on_named_input(job):
    """Kill the worker process (as a segfault or the OOM killer would) for inputs named crash*."""
    if os.path.basename(job["input"]).startswith("crash"):
        os._exit(3)
    return run_job(job)
