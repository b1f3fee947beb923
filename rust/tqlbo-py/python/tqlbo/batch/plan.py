# SPDX-License-Identifier: GPL-3.0-or-later
"""From the command line's INPUT... to a list of jobs: inputs expanded, output paths planned.

* a file is taken as it is (its format from the extension);
* a folder is walked recursively for files of the supported formats (``.blend`` with
  ``--blend``); outputs mirror its subfolders under ``--out``; files a previous run wrote
  (listed in a ``*.tqlbo.json`` sidecar) and temporary files are left out, so ``--out`` may be
  the input folder;
* anything else is a glob pattern (``**`` recursive), matched against files.

Output names: ``<stem>.<tool>.<ext>`` for smooth/enhance (``ext`` the input's or ``--format``),
a folder ``<stem>.family/`` of members ``lambda=<λ>.<ext>``, ``<stem>.skeleton.json`` + ``.obj``,
``<stem>.check.json``; ``<stem>.<tool>.blend`` for .blend files. An input never is its own output:
the tool's suffix is always added, and a planned output that would be an input is refused.
"""

from __future__ import annotations

import glob
import json
from dataclasses import dataclass, field
from pathlib import Path

from .io import FORMATS, TMP_MARK
from .jobs import SIDECAR


@dataclass
class Plan:
    jobs: list = field(default_factory=list)  # job dicts, in input order
    errors: list = field(default_factory=list)  # (input, message) for inputs that cannot run


def _outputs_recorded_in(folder):
    seen = set()
    for side in Path(folder).rglob("*" + SIDECAR):
        try:
            meta = json.loads(side.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        for p in meta.get("outputs", []):
            seen.add(Path(p).resolve())
        seen.add(Path(str(side)[: -len(SIDECAR)]).resolve())  # the primary output (a family's folder)
    return seen


def _wanted(path, blend):
    name = path.name
    if TMP_MARK in name or name.endswith(SIDECAR):
        return False
    ext = path.suffix.lower().lstrip(".")
    return ext == "blend" if blend else ext in FORMATS


def expand_inputs(inputs, blend=False):
    """``[(path, relative_output_dir)]`` in the order given, and ``[(input, message)]``."""
    found, errors = [], []
    for raw in inputs:
        try:
            _expand_one(str(raw), blend, found, errors)
        except OSError as ex:
            errors.append((str(raw), f"{raw}: {ex.strerror or ex}"))
    return found, errors


def _expand_one(raw, blend, found, errors):
    p = Path(raw)
    if p.is_dir():
        done = _outputs_recorded_in(p)
        hits = sorted(q for q in p.rglob("*") if q.is_file() and _wanted(q, blend)
                      and q.resolve() not in done and not done.intersection(q.resolve().parents))
        if not hits:
            errors.append((str(p), f"{p}: folder holds no {'.blend' if blend else '/'.join(FORMATS)} files"))
        found.extend((q, q.parent.relative_to(p)) for q in hits)
    elif p.is_file():
        found.append((p, Path()))
    elif glob.has_magic(raw):
        hits = sorted(Path(h) for h in glob.glob(raw, recursive=True))
        hits = [h for h in hits if h.is_file() and _wanted(h, blend)]
        if not hits:
            errors.append((raw, f"{raw}: no file matches this pattern"))
        found.extend((h, Path()) for h in hits)
    else:
        errors.append((raw, f"{raw}: no such file or folder"))


def output_path(out, rel, src, tool, fmt=None, blend=False):
    stem = src.stem
    base = Path(out) / rel
    if blend:
        return base / (f"{stem}.check.json" if tool == "check" else f"{stem}.{tool}.blend")
    ext = (fmt or src.suffix.lstrip(".")).lower()
    return {
        "family": base / f"{stem}.family",
        "skeleton": base / f"{stem}.skeleton.json",
        "check": base / f"{stem}.check.json",
    }.get(tool, base / f"{stem}.{tool}.{ext}")


def plan_jobs(inputs, out, tool, params, *, fmt=None, force=False, threads=None, blend=False, objects=None,
              vertex_group=None, base_mesh=False):
    found, errors = expand_inputs(inputs, blend=blend)
    plan = Plan(errors=list(errors))
    inputs_resolved = {p.resolve() for p, _ in found}
    taken = {}
    for src, rel in found:
        dst = output_path(out, rel, src, tool, fmt=fmt, blend=blend)
        key = dst.resolve()
        if key in inputs_resolved:
            plan.errors.append((str(src), f"{src}: its output {dst} would overwrite an input"))
            continue
        if key in taken:
            plan.errors.append((str(src), f"{src}: output {dst} is already the output of {taken[key]}"))
            continue
        if tool == "skeleton" and dst.with_suffix(".obj").resolve() in inputs_resolved:
            plan.errors.append((str(src), f"{src}: its output {dst.with_suffix('.obj')} would overwrite an input"))
            continue
        taken[key] = src
        job = {"input": str(src), "output": str(dst), "tool": tool, "params": dict(params), "force": bool(force),
               "threads": threads}
        if tool == "family" and fmt:
            job["member_format"] = "x." + fmt
        if blend:
            job["blend"] = True
            job["objects"] = objects or "*"
            job["vertex_group"] = vertex_group or None
            job["base_mesh"] = bool(base_mesh)
        plan.jobs.append(job)
    return plan
