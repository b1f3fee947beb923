# SPDX-License-Identifier: GPL-3.0-or-later
"""The benchmark record: tables every ``bench_*.py`` writes, records ``scripts/bench`` keeps,
and the comparison with the previous record of the same machine.

A benchmark hands its tables to :func:`write` (``--record FILE``, added by
:func:`add_argument`); without ``--record`` nothing is written. A *table* is a name, the names
of its key columns (what identifies a row: the mesh, its size, the configuration) and its rows
(dicts). Every other numeric value of a row is a *figure* (seconds, ratios, iteration counts,
errors); nested dicts are flattened with dots (``ours.seconds``), lists of numbers get an index
(``seconds[2]``).

``scripts/bench`` (:func:`main`) runs the benchmarks, one process each, merges their files
into ``bench/<machine>-<date>-<commit>.json`` and compares every table with the newest earlier
record of the *same machine* and the *same mode* (``--quick`` or full) that has that table:
rows are matched by their key, and every figure that moved by more than the threshold (20 %)
is printed. Records of other machines are never compared.

The machine id (:func:`machine_id`) is the host name, the CPU model (``/proc/cpuinfo``'s
``model name``) and the core count (``os.cpu_count()``), lower-cased, every run of other
characters than letters and digits turned into one ``-``: the same machine gives the same id
in every run, another CPU or another core count gives another.
"""

import argparse
import datetime
import json
import math
import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH_DIR = ROOT / "bench"
THRESHOLD = 0.20
MAX_COLUMNS = 14  # wider tables are shown transposed by markdown()
FORMAT = 1

# Each benchmark: its script, and the arguments of `--quick` (small sizes, few repeats; the whole
# set in 1–1.5 min on two shared cores). The full run passes no arguments (each script's defaults).
BENCHMARKS = {
    "operators": ("bench_operators.py", ["--repeat", "1", "--max-faces", "110000"]),
    "smooth": ("bench_smooth.py", ["--levels", "0", "1", "--repeat", "1", "--skip-blender-above", "30000"]),
    "family": ("bench_family.py", ["--levels", "0", "--frames", "8"]),
    "stack": ("bench_stack.py", ["--frames", "6", "--blender-frames", "1"]),
    "stack_lambda": ("bench_stack_lambda.py", ["--quick", "--changes", "3"]),
    "deform": ("bench_deform.py", ["--repeats", "1", "--sizes", "camel", "--blender-max-vertices", "30000"]),
    "skeleton": ("bench_skeleton.py", ["--sizes", "10k", "--no-quality", "--timeout", "60"]),
    "brush": ("bench_brush.py", ["--quick"]),
    "batch": ("bench_batch.py", ["--generated", "6", "--iterations", "1"]),
    "weights": ("bench_weights.py", ["--models", "cactus.obj,hand_lowres_open.obj", "--no-big", "--no-failures"]),
}


# -- the benchmarks' side ---------------------------------------------------------------------


def add_argument(parser):
    """Adds ``--record FILE`` (where :func:`write` puts the tables) to a benchmark's parser."""
    parser.add_argument("--record", metavar="FILE", help="also write the tables as JSON for scripts/bench")


def table(name, rows, key):
    """A table of a benchmark: ``rows`` (dicts), identified by the columns ``key``."""
    key = list(key)
    for row in rows:
        missing = [k for k in key if k not in row]
        if missing:
            raise ValueError(f"table {name!r}: a row lacks its key column(s) {missing}: {row}")
    return {"name": name, "key": key, "rows": [dict(r) for r in rows]}


def write(path, bench, tables, **facts):
    """Writes ``tables`` of the benchmark ``bench`` to ``path`` (nothing when ``path`` is None).
    ``facts`` (the load average, the parameters) are kept beside the tables."""
    if not path:
        return
    doc = {"bench": bench, "tables": list(tables), "facts": facts, "load": os.getloadavg()}
    Path(path).write_text(json.dumps(doc, indent=1, default=str), encoding="utf-8")


# -- records ----------------------------------------------------------------------------------


def cpu_model():
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace").splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine()


def slug(text):
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def machine_id(hostname=None, cpu=None, cores=None):
    """Host name + CPU model + core count, as one file-name-safe id (see the module doc)."""
    hostname = socket.gethostname() if hostname is None else hostname
    cpu = cpu_model() if cpu is None else cpu
    cores = os.cpu_count() if cores is None else cores
    return slug(f"{hostname} {cpu} {cores}c")


def record_name(machine, created, commit):
    """``<machine>-<date>-<commit>.json``; the date is UTC to the second, so that two runs of a day
    (or a --quick and a full run) get two files."""
    return f"{machine}-{created.strftime('%Y%m%dT%H%M%SZ')}-{commit}.json"


def flatten(row, prefix=""):
    """The figures of a row: numeric values (not bools), dicts flattened with dots, lists with an
    index; anything else (names, strings) is dropped."""
    out = {}
    for k, v in row.items():
        name = f"{prefix}{k}"
        if isinstance(v, bool) or v is None:
            continue
        if isinstance(v, (int, float)):
            if math.isfinite(v):
                out[name] = float(v)
        elif isinstance(v, dict):
            out.update(flatten(v, name + "."))
        elif isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                if isinstance(x, dict):
                    out.update(flatten(x, f"{name}[{i}]."))
                elif isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x):
                    out[f"{name}[{i}]"] = float(x)
    return out


def row_key(tab, row):
    return tuple(str(row[k]) for k in tab["key"])


def load_records(bench_dir):
    """Every record in ``bench_dir`` (unreadable files are skipped with a warning)."""
    records = []
    for path in sorted(Path(bench_dir).glob("*.json")):
        try:
            rec = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as e:
            print(f"bench: skipping {path.name}: {e}", file=sys.stderr)
            continue
        if isinstance(rec, dict) and rec.get("format") == FORMAT and "machine" in rec and "benchmarks" in rec:
            rec["_path"] = str(path)
            records.append(rec)
    return records


def previous_tables(records, current):
    """For each (benchmark, table) of ``current``: the table of the newest record before it of the
    same machine and the same mode that has that table, with the record it came from."""
    same = [r for r in records
            if r["machine"] == current["machine"] and r.get("mode") == current.get("mode")
            and r["created"] < current["created"]]
    same.sort(key=lambda r: r["created"], reverse=True)
    found = {}
    for bench, doc in current["benchmarks"].items():
        for tab in doc.get("tables", []):
            for rec in same:
                old = rec["benchmarks"].get(bench)
                hit = next((t for t in (old or {}).get("tables", []) if t["name"] == tab["name"]), None)
                if hit is not None:
                    found[(bench, tab["name"])] = (hit, rec)
                    break
    return found


def compare(records, current, threshold=THRESHOLD):
    """Every figure of ``current`` that moved by more than ``threshold`` (relative) from the previous
    record of its table (:func:`previous_tables`): a list of dicts (bench, table, row, figure, old,
    new, change, against)."""
    moved = []
    for (bench, name), (old_tab, rec) in previous_tables(records, current).items():
        new_tab = next(t for t in current["benchmarks"][bench]["tables"] if t["name"] == name)
        old_rows = {row_key(old_tab, r): flatten(r) for r in old_tab["rows"]}
        for row in new_tab["rows"]:
            key = row_key(new_tab, row)
            if key not in old_rows:
                continue
            old_fig = old_rows[key]
            for fig, new in flatten(row).items():
                if fig in new_tab["key"] or fig not in old_fig:
                    continue
                old = old_fig[fig]
                if old == new:
                    continue
                change = math.inf if old == 0 else (new - old) / abs(old)
                if abs(change) > threshold:
                    moved.append({"bench": bench, "table": name, "row": dict(zip(new_tab["key"], key)), "figure": fig,
                                  "old": old, "new": new, "change": change, "against": os.path.basename(rec["_path"])})
    return moved


def format_moved(moved, threshold=THRESHOLD):
    if not moved:
        return f"No figure moved by more than {threshold:.0%} against the previous record of this machine."
    lines = [f"{len(moved)} figure(s) moved by more than {threshold:.0%}:"]
    for m in moved:
        row = ", ".join(f"{k}={v}" for k, v in m["row"].items())
        ch = "new (was 0)" if math.isinf(m["change"]) else f"{m['change']:+.0%}"
        lines.append(f"  {m['bench']}/{m['table']} [{row}] {m['figure']}: {m['old']:.4g} -> {m['new']:.4g} ({ch};"
                     f" against {m['against']})")
    return "\n".join(lines)


def markdown(rec):
    """Every table of a record as Markdown (figures to 4 significant digits), for docs/performance.md."""
    out = [f"Record {os.path.basename(rec.get('_path', ''))}: {rec['machine']}, commit {rec['commit']}"
           f"{' (uncommitted changes)' if rec.get('dirty') else ''}, {rec['created']}, mode {rec['mode']}, load average "
           f"{rec['load_start'][0]:.1f} at the start, {rec['load_end'][0]:.1f} at the end."]
    for bench, doc in rec["benchmarks"].items():
        for tab in doc.get("tables", []):
            cols = list(tab["key"])
            for row in tab["rows"]:
                for k, v in row.items():
                    if k not in cols and not isinstance(v, (dict, list)):
                        cols.append(k)
                for k in flatten(row):
                    if k not in cols:
                        cols.append(k)
            out += ["", f"**{bench} / {tab['name']}** (load average {doc['load'][0]:.1f} when it finished;"
                        f" the benchmark took {doc.get('seconds', 0):.0f} s)", ""]
            cells = [{**flatten(row), **{k: v for k, v in row.items() if not isinstance(v, (dict, list))}} for row in tab["rows"]]
            if not cells:
                out.append("(no rows)")
            elif len(cols) <= MAX_COLUMNS:
                out += ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
                out += ["| " + " | ".join(_fmt(c.get(col)) for col in cols) + " |" for c in cells]
            else:  # too wide to read: one line per column, one column per row
                out += ["| " + " | ".join(["column"] + [" ".join(_fmt(c[k]) for k in tab["key"]) for c in cells]) + " |",
                        "|" + "---|" * (len(cells) + 1)]
                out += ["| " + " | ".join([col] + [_fmt(c.get(col)) for c in cells]) + " |" for col in cols if col not in tab["key"]]
    return "\n".join(out)


def _fmt(v):
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:.0f}" if v.is_integer() and abs(v) < 1e7 else f"{v:.4g}"
    return str(v)


# -- scripts/bench ----------------------------------------------------------------------------


def git(*args):
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, check=False).stdout.strip()


def run_benchmarks(names, quick, python, work):
    """Runs each benchmark in its own process with ``--record``; returns ({name: its doc},
    {name: failure})."""
    docs, failed = {}, {}
    for name in names:
        script, quick_args = BENCHMARKS[name]
        out = Path(work) / f"{name}.json"
        cmd = [python, str(ROOT / "scripts" / script), "--record", str(out), *(quick_args if quick else [])]
        print(f"bench: {name}: {' '.join(cmd[1:])}", flush=True)
        clock = time.monotonic()
        rc = subprocess.run(cmd, cwd=str(ROOT), check=False).returncode
        seconds = time.monotonic() - clock
        if rc == 0 and out.exists():
            doc = json.loads(out.read_text(encoding="utf-8"))
            doc["seconds"] = round(seconds, 1)
            docs[name] = doc
            print(f"bench: {name}: done in {seconds:.0f} s", flush=True)
        else:
            failed[name] = f"exit code {rc}" if rc else "no record written"
            print(f"bench: {name}: FAILED ({failed[name]}) after {seconds:.0f} s", flush=True)
    return docs, failed


def main(argv=None):
    ap = argparse.ArgumentParser(description="Run the benchmarks, keep a record, compare with this machine's previous one.")
    ap.add_argument("names", nargs="*", help=f"benchmarks to run (default: all of {', '.join(BENCHMARKS)})")
    ap.add_argument("--quick", action="store_true", help="small sizes and one repeat (1–1.5 min on 2 shared cores)")
    ap.add_argument("--list", action="store_true", help="list the benchmarks and their --quick arguments")
    ap.add_argument("--bench-dir", default=str(BENCH_DIR), help="where records are kept (default bench/)")
    ap.add_argument("--threshold", type=float, default=THRESHOLD, help="relative change reported (default 0.2)")
    ap.add_argument("--python", default=sys.executable)
    ap.add_argument("--show", metavar="RECORD", help="print a record's tables as Markdown and exit")
    args = ap.parse_args(argv)
    if args.show:
        rec = json.loads(Path(args.show).read_text(encoding="utf-8"))
        rec["_path"] = args.show
        print(markdown(rec))
        return 0
    if args.list:
        for name, (script, quick) in BENCHMARKS.items():
            print(f"{name:10} {script:20} --quick: {' '.join(quick)}")
        return 0
    unknown = [n for n in args.names if n not in BENCHMARKS]
    if unknown:
        ap.error(f"unknown benchmark(s) {unknown}; known: {', '.join(BENCHMARKS)}")
    names = args.names or list(BENCHMARKS)
    created = datetime.datetime.now(datetime.UTC).replace(microsecond=0)
    commit = git("rev-parse", "--short=7", "HEAD") or "unknown"
    dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    machine = machine_id()
    load_start = os.getloadavg()
    import tempfile

    with tempfile.TemporaryDirectory(prefix="tq-bench-") as work:
        docs, failed = run_benchmarks(names, args.quick, args.python, work)
    record = {"format": FORMAT, "machine": machine, "hostname": socket.gethostname(), "cpu": cpu_model(),
              "cores": os.cpu_count(), "created": created.isoformat(), "commit": commit, "dirty": dirty,
              "mode": "quick" if args.quick else "full", "load_start": load_start, "load_end": os.getloadavg(),
              "benchmarks": docs, "failed": failed}
    bench_dir = Path(args.bench_dir)
    bench_dir.mkdir(parents=True, exist_ok=True)
    earlier = load_records(bench_dir)
    path = bench_dir / record_name(machine, created, commit + ("-dirty" if dirty else ""))
    path.write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")
    record["_path"] = str(path)
    print(f"bench: record {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}"
          f" (load average {load_start[0]:.1f} at the start, {record['load_end'][0]:.1f} at the end)")
    print(format_moved(compare(earlier, record, args.threshold), args.threshold))
    if failed:
        print(f"bench: failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
