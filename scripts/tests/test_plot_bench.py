# SPDX-License-Identifier: GPL-3.0-or-later
"""scripts/plot_bench.py: which record each plot takes, and that the PNGs are written (a PNG
header and a size), from hand-made records — no benchmark runs here."""

import json
import sys
from pathlib import Path

SCRIPTS = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(SCRIPTS))

import plot_bench  # noqa: E402


def rec(created, smooth_rows=None, arap_rows=None):
    benches = {}
    if smooth_rows is not None:
        benches["smooth"] = {"bench": "smooth", "load": [1.0, 1.0, 1.0],
                             "tables": [{"name": "smooth", "key": ["mesh"], "rows": smooth_rows}]}
    if arap_rows is not None:
        benches["deform"] = {"bench": "deform", "load": [1.0, 1.0, 1.0],
                             "tables": [{"name": "arap", "key": ["mesh"], "rows": arap_rows}]}
    return {"created": created, "commit": "abc1234", "mode": "full", "benchmarks": benches}


def smooth_row(n, ours, blender=None):
    phases = {"read": 0.001, "setup": 0.02, "core_start": 0.001, "core_assembly": 0.006, "core_systems": 0.004,
              "core_solve": 0.02, "core_step": 0.002, "write": 0.001, "report": 0.001}
    row = {"mesh": f"m{n}", "vertices": n, "ours_s": ours, "ours_again_s": ours * 0.8, "phases": phases}
    if blender is not None:
        row["blender_s"] = blender
    return row


def arap_row(n, ours, igl):
    return {"mesh": f"a{n}", "vertices": n, "ours_iter": [ours, 2 * ours], "igl_iter": [igl, igl],
            "phases_ms": {"positions": 0.2, "covariances": 1.0, "polar": 1.5, "rhs": 1.0, "solve": 4.0}}


def test_the_newest_record_with_the_table_is_used():
    old = ("old.json", rec("2026-12-21T10:00:00+00:00", smooth_rows=[smooth_row(100, 1.0)]))
    new = ("new.json", rec("2026-12-21T12:00:00+00:00", smooth_rows=[smooth_row(100, 2.0)]))
    other = ("other.json", rec("2026-12-21T13:00:00+00:00", arap_rows=[arap_row(50_000, 0.005, 0.05)]))
    path, _, rows = plot_bench.find_table([old, new, other], "smooth", "smooth")
    assert path == "new.json" and rows[0]["ours_s"] == 2.0
    assert plot_bench.find_table([old, new], "deform", "arap") is None
    assert plot_bench.find_table([old, other], "deform", "arap")[0] == "other.json"


def test_the_pngs_are_written(tmp_path):
    r = rec("2026-12-21T12:00:00+00:00",
            smooth_rows=[smooth_row(22_000, 0.02, 1.0), smooth_row(90_000, 0.05, 6.0), smooth_row(1_400_000, 1.2)],
            arap_rows=[arap_row(10_000, 0.002, 0.012), arap_row(47_000, 0.007, 0.065)])
    f = tmp_path / "r.json"
    f.write_text(json.dumps(r), encoding="utf-8")
    assert plot_bench.main([str(f), "--out", str(tmp_path / "img")]) == 0
    for name in ("bench_smooth.png", "bench_arap.png", "bench_phases.png"):
        data = (tmp_path / "img" / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, name


def test_no_table_is_an_error(tmp_path):
    f = tmp_path / "r.json"
    f.write_text(json.dumps(rec("2026-12-21T12:00:00+00:00")), encoding="utf-8")
    assert plot_bench.main([str(f), "--out", str(tmp_path)]) == 1
