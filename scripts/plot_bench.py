#!/usr/bin/env python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Plots of the benchmark record (docs/performance.md): ours beside the peer by size, and where
the time goes.

    .venv/bin/python scripts/plot_bench.py [RECORD.json ...] [--out docs/images]

Reads records of ``scripts/bench`` (``bench/<machine>-<date>-<commit>.json``) — by default the
newest one in ``bench/`` that has each table — and writes three PNGs:

* ``bench_smooth.png`` — ``smooth / smooth``: our ``object.tq_smooth`` (first call, and again on
  the kept topology) and Blender's LAPLACIANSMOOTH against the vertex count, log–log, with the
  ratio to the first call at every size both ran (above its point), the line "Blender ÷ 150" (issue 23's goal) and the 0.8 s goal at
  1.4M vertices;
* ``bench_arap.png`` — ``deform / arap``: one ARAP iteration, ours and libigl's ``arap_solve``
  (wall time), with the ratio and the line "libigl ÷ 10";
* ``bench_phases.png`` — the same records' breakdown: the smoothing operator at the size
  nearest 90k (Blender read, topology set-up, the core's phases, write-back, report) and one
  ARAP iteration at the size nearest 50k (positions, covariances, polar decompositions,
  right-hand side, triangular solves), each bar's Blender I/O floor hatched.

Each plot names its record, commit and load average: the figures are one run's, on the machine
that made them (see docs/performance.md on noise).
"""

import argparse
import glob
import json
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

SMOOTH_GOAL = 150.0  # issue 23: ≥ 150× Blender's LAPLACIANSMOOTH at ~90k
SMOOTH_BIG_GOAL = (1_400_000, 0.8)  # ≤ 0.8 s at 1.4M vertices
ARAP_GOAL = 10.0  # ≥ 10× libigl per iteration at ~50k


def load(paths):
    """(path, record) of each file: a record of ``scripts/bench``, or one benchmark's own
    ``--record`` output (taken as a record of that benchmark alone, dated by the file's time)."""
    import datetime

    out = []
    for p in paths:
        with open(p, encoding="utf-8") as fh:
            doc = json.load(fh)
        if "benchmarks" not in doc and "bench" in doc:
            created = datetime.datetime.fromtimestamp(os.path.getmtime(p), datetime.UTC).isoformat()
            doc = {"created": created, "commit": "?", "mode": "one benchmark", "benchmarks": {doc["bench"]: doc}}
        out.append((p, doc))
    return out


def find_table(records, bench, name):
    """(path, record, rows) of the newest record (by creation time) with the table, or None."""
    best = None
    for path, rec in records:
        b = rec.get("benchmarks", {}).get(bench)
        if not b:
            continue
        for t in b.get("tables", []):
            if t.get("name") == name and t.get("rows"):
                if best is None or rec.get("created", "") > best[1].get("created", ""):
                    best = (path, rec, t["rows"])
    return best


def caption(path, rec, bench):
    load = rec["benchmarks"][bench].get("load") or [float("nan")]
    return (f"{os.path.basename(path)} (commit {rec.get('commit', '?')}{'-dirty' if rec.get('dirty') else ''}, "
            f"{rec.get('mode', '?')} run, load {load[0]:.1f} when it finished)")


def wall(v):
    """A wall time from a figure that is either a number or a (wall, CPU) pair."""
    return float(v[0]) if isinstance(v, (list, tuple)) else float(v)


def _finish(plt, fig, ax, xlabel, ylabel, title, text, path):
    """Labels, grid, legend and the record's caption of a size plot; written to ``path``."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.text(0.01, 0.01, text, fontsize=7, color="0.4")
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    fig.savefig(path)
    plt.close(fig)


def plot_smooth(plt, found, out):
    path, rec, rows = found
    rows = sorted(rows, key=lambda r: r["vertices"])
    n = [r["vertices"] for r in rows]
    fig, ax = plt.subplots(figsize=(7.5, 4.8), dpi=110)
    ax.loglog(n, [r["ours_s"] for r in rows], "o-", color="C0", label="ours: object.tq_smooth (first call)")
    ax.loglog(n, [r["ours_again_s"] for r in rows], "o--", color="C0", alpha=0.6, label="ours: again (kept topology)")
    b = [(r["vertices"], r["blender_s"]) for r in rows if r.get("blender_s") is not None]
    if b:
        ax.loglog(*zip(*b), "s-", color="C3", label="Blender LAPLACIANSMOOTH")
        ax.loglog([x for x, _ in b], [t / SMOOTH_GOAL for _, t in b], ":", color="C3",
                  label=f"Blender ÷ {SMOOTH_GOAL:g} (goal)")
        for r in rows:
            if r.get("blender_s") is not None:
                ax.annotate(f"{r['blender_s'] / r['ours_s']:.0f}×", (r["vertices"], r["ours_s"]),
                            textcoords="offset points", xytext=(-30, 8), fontsize=9, color="C0")
    ax.plot([SMOOTH_BIG_GOAL[0]], [SMOOTH_BIG_GOAL[1]], "v", color="k", label="goal at 1.4M: ≤ 0.8 s")
    _finish(plt, fig, ax, "vertices (the sword and its Catmull-Clark levels)", "seconds (wall)",
            "Laplacian smoothing, λ = 1, one iteration", caption(path, rec, "smooth"),
            os.path.join(out, "bench_smooth.png"))


def plot_arap(plt, found, out):
    path, rec, rows = found
    rows = sorted(rows, key=lambda r: r["vertices"])
    n = [r["vertices"] for r in rows]
    ours = [1e3 * wall(r["ours_iter"]) for r in rows]
    igl = [1e3 * wall(r["igl_iter"]) for r in rows]
    fig, ax = plt.subplots(figsize=(7.5, 4.8), dpi=110)
    ax.loglog(n, ours, "o-", color="C0", label="ours (DeformBinding, energy='arap')")
    ax.loglog(n, igl, "s-", color="C2", label="libigl arap_solve")
    ax.loglog(n, [t / ARAP_GOAL for t in igl], ":", color="C2", label=f"libigl ÷ {ARAP_GOAL:g} (goal)")
    for x, o, i in zip(n, ours, igl):
        ax.annotate(f"{i / o:.1f}×", (x, o), textcoords="offset points", xytext=(-30, 8), fontsize=9, color="C0")
    _finish(plt, fig, ax, "vertices (camel, spot Loop ×2, sword Loop ×1)", "ms per iteration (wall)",
            "One ARAP local/global iteration (spokes and rims)", caption(path, rec, "deform"),
            os.path.join(out, "bench_arap.png"))


def nearest(rows, n):
    return min(rows, key=lambda r: abs(r["vertices"] - n))


SMOOTH_PHASES = [  # (label, key in phases, Blender's floor?)
    ("Blender read", "read", True), ("topology set-up", "setup", False), ("start", "core_start", False),
    ("assembly", "core_assembly", False), ("systems", "core_systems", False), ("solve (CG)", "core_solve", False),
    ("step + volume", "core_step", False), ("write-back", "write", True), ("report", "report", False)]
ARAP_PHASES = [("positions", "positions"), ("covariances", "covariances"), ("polar", "polar"),
               ("right-hand side", "rhs"), ("solve", "solve")]


def plot_phases(plt, smooth, arap, out):
    fig, axes = plt.subplots(2, 1, figsize=(8, 4.2), dpi=110)
    if smooth:
        rows = smooth[2]
        r = nearest(rows, 90_000)
        p = r["phases"]
        left, ax = 0.0, axes[0]
        for k, (label, key, floor) in enumerate(SMOOTH_PHASES):
            ms = 1e3 * float(p.get(key, 0.0))
            ax.barh(0, ms, left=left, color=f"C{k % 10}", hatch="//" if floor else None, edgecolor="k",
                    linewidth=0.3, label=f"{label} {ms:.1f}")
            left += ms
        ax.set_yticks([])
        ax.set_title(f"smoothing operator at {r['vertices']:,} vertices: ms by phase (hatched: Blender's I/O floor)",
                     fontsize=9)
        ax.legend(fontsize=7, ncol=5, loc="upper center", bbox_to_anchor=(0.5, -0.25), frameon=False)
    if arap:
        rows = arap[2]
        r = nearest(rows, 50_000)
        p = r.get("phases_ms") or {}
        left, ax = 0.0, axes[1]
        for k, (label, key) in enumerate(ARAP_PHASES):
            ms = float(p.get(key, 0.0))
            ax.barh(0, ms, left=left, color=f"C{k % 10}", edgecolor="k", linewidth=0.3, label=f"{label} {ms:.2f}")
            left += ms
        ax.set_yticks([])
        ax.set_title(f"one ARAP iteration at {r['vertices']:,} vertices: ms by phase "
                     f"(libigl: {1e3 * wall(r['igl_iter']):.1f} ms)", fontsize=9)
        ax.legend(fontsize=7, ncol=5, loc="upper center", bbox_to_anchor=(0.5, -0.25), frameon=False)
    for found, ax in ((smooth, axes[0]), (arap, axes[1])):
        if not found:
            ax.axis("off")
    srcs = {os.path.basename(x[0]) for x in (smooth, arap) if x}
    fig.text(0.01, 0.01, "records: " + ", ".join(sorted(srcs)), fontsize=7, color="0.4")
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    fig.savefig(os.path.join(out, "bench_phases.png"))
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("records", nargs="*", help="record files (default: every bench/*.json)")
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "images"))
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    records = load(args.records or sorted(glob.glob(os.path.join(ROOT, "bench", "*.json"))))
    os.makedirs(args.out, exist_ok=True)
    smooth = find_table(records, "smooth", "smooth")
    arap = find_table(records, "deform", "arap")
    written = []
    if smooth:
        plot_smooth(plt, smooth, args.out)
        written.append("bench_smooth.png")
    if arap:
        plot_arap(plt, arap, args.out)
        written.append("bench_arap.png")
    if smooth or arap:
        plot_phases(plt, smooth, arap, args.out)
        written.append("bench_phases.png")
    if not written:
        print("no record has the smooth or deform/arap tables", file=sys.stderr)
        return 1
    for w in written:
        print(os.path.join(args.out, w))
    return 0


if __name__ == "__main__":
    sys.exit(main())
