# SPDX-License-Identifier: GPL-3.0-or-later
"""The batch report (CSV and JSON, one row per input) and the progress display.

Columns: ``input, tool, status, message, output, vertices, faces, seconds, parameters,
tqlbo_version, worker`` (``parameters`` is a JSON object in the CSV; the JSON report also lists
every file written under ``outputs`` and the worker's ``threads``, its RAYON_NUM_THREADS).
``status`` is one of ``ok``, ``skipped`` (a matching output was already there), ``failed``
(``check`` found a broken invariant), ``error`` (the input could not be processed; ``message``
says why, naming the file) or ``interrupted``.

Progress: a tqdm bar (count, throughput, ETA) on stderr only when stderr is a terminal and
not ``--quiet``; in a pipe or a log, one line per input that did not succeed and a summary.
"""

from __future__ import annotations

import csv
import io as _io
import json
import sys

from .io import atomic_path

COLUMNS = ("input", "tool", "status", "message", "output", "vertices", "faces", "seconds", "parameters",
           "tqlbo_version", "worker")
OK = ("ok", "skipped")


def write_reports(records, stem):
    """``stem.csv`` and ``stem.json`` (atomically). Returns the two paths."""
    from pathlib import Path

    stem = Path(stem)
    csv_path, json_path = stem.with_name(stem.name + ".csv"), stem.with_name(stem.name + ".json")
    buf = _io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in records:
        w.writerow({**r, "parameters": json.dumps(r.get("parameters", {}), sort_keys=True)})
    with atomic_path(csv_path) as tmp:
        tmp.write_text(buf.getvalue(), encoding="utf-8")
    with atomic_path(json_path) as tmp:
        tmp.write_text(json.dumps({"rows": records}, indent=1) + "\n", encoding="utf-8")
    return csv_path, json_path


def summary(records):
    counts = {}
    for r in records:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    return ", ".join(f"{n} {s}" for s, n in sorted(counts.items()))


class Progress:
    """A tqdm bar when ``bar``; otherwise prints problem rows (unless quiet) as they arrive."""

    def __init__(self, total, *, bar, quiet, verbose=False, stream=None):
        self.stream = stream or sys.stderr
        self.quiet, self.verbose = quiet, verbose
        self.bar = None
        if bar and not quiet:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="mesh", file=self.stream, dynamic_ncols=True)

    def update(self, rec):
        line = f"{rec['status']:>11}  {rec['input']}" + (f"  ({rec['message']})" if rec["message"] else "")
        show = self.verbose or (rec["status"] not in OK and not self.quiet)
        if self.bar is not None:
            if show:
                self.bar.write(line, file=self.stream)
            self.bar.update(1)
        elif show:
            print(line, file=self.stream, flush=True)

    def close(self):
        if self.bar is not None:
            self.bar.close()
