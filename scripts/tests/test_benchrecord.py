# SPDX-License-Identifier: GPL-3.0-or-later
"""The benchmark record's logic (scripts/benchrecord.py): which figures are reported as moved,
against which earlier record, and the runner end to end with a stand-in benchmark. No real
benchmark runs here (they are timed; the tests are not)."""

import json
import re
import sys
import textwrap
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(SCRIPTS))

import benchrecord as br  # noqa: E402


def record(machine="host-cpu-2c", created="2026-12-21T10:00:00+00:00", mode="quick", seconds=1.0, ratio=50.0,
           mesh="sword", extra=None, path="r.json"):
    row = {"mesh": mesh, "vertices": 22293, "ours_s": seconds, "phases": {"solve": seconds / 2}, "speedup": ratio,
           "solver": "cholesky", "ok": True}
    row.update(extra or {})
    return {"format": br.FORMAT, "machine": machine, "created": created, "mode": mode, "_path": path,
            "benchmarks": {"smooth": {"bench": "smooth", "tables": [br.table("smooth", [row], key=["mesh"])]}}}


def moved_figures(records, current):
    return {(m["bench"], m["table"], m["figure"]) for m in br.compare(records, current)}


def test_thirty_percent_slower_is_reported_ten_percent_is_not():
    prev = record(seconds=1.0, path="prev.json")
    slower = record(created="2026-12-21T11:00:00+00:00", seconds=1.3)
    moved = br.compare([prev], slower)
    assert {m["figure"] for m in moved} == {"ours_s", "phases.solve"}
    m = next(m for m in moved if m["figure"] == "ours_s")
    assert m["old"] == 1.0 and m["new"] == 1.3 and m["change"] == pytest.approx(0.3)
    assert m["row"] == {"mesh": "sword"} and m["against"] == "prev.json"
    assert br.compare([prev], record(created="2026-12-21T11:00:00+00:00", seconds=1.1)) == []
    # Faster counts as moving too; the threshold is strict and relative.
    assert moved_figures([prev], record(created="2026-12-21T11:00:00+00:00", seconds=0.7)) == {
        ("smooth", "smooth", "ours_s"), ("smooth", "smooth", "phases.solve")}
    assert br.compare([prev], record(created="2026-12-21T11:00:00+00:00", seconds=1.19)) == []
    assert br.compare([prev], record(created="2026-12-21T11:00:00+00:00", seconds=1.21)) != []


def test_other_machines_other_modes_and_later_records_are_ignored():
    cur = record(created="2026-12-21T11:00:00+00:00", seconds=1.0)
    others = [record(machine="other-cpu-8c", created="2026-12-21T10:30:00+00:00", seconds=2.0),
              record(mode="full", created="2026-12-21T10:40:00+00:00", seconds=2.0),
              record(created="2026-12-21T12:00:00+00:00", seconds=2.0)]  # after the current one
    assert br.compare(others, cur) == []
    # With a record of this machine among them, that one (and only that one) is the reference.
    same = record(created="2026-12-21T09:00:00+00:00", seconds=1.5, path="same.json")
    moved = br.compare([*others, same], cur)
    assert {m["against"] for m in moved} == {"same.json"} and {m["figure"] for m in moved} == {"ours_s", "phases.solve"}


def test_the_newest_earlier_record_with_the_table_is_the_reference():
    old = record(created="2026-12-20T10:00:00+00:00", seconds=2.0, path="old.json")
    newer = record(created="2026-12-21T09:00:00+00:00", seconds=1.05, path="newer.json")
    cur = record(created="2026-12-21T11:00:00+00:00", seconds=1.0)
    assert br.compare([old, newer], cur) == []  # against newer (5 %), not old (50 %)
    # A newer record without this benchmark (a run of other benchmarks) does not hide the older one.
    unrelated = {**newer, "benchmarks": {"brush": {"bench": "brush", "tables": []}}, "_path": "unrelated.json"}
    assert {m["against"] for m in br.compare([old, unrelated], cur)} == {"old.json"}


def test_rows_are_matched_by_key_and_only_numbers_are_figures():
    prev = record(mesh="sword", seconds=1.0)
    cur = record(created="2026-12-21T11:00:00+00:00", mesh="sword + CC×1", seconds=9.0)
    assert br.compare([prev], cur) == []  # another row: nothing to compare with
    # Strings and bools never count; a figure that was 0 and is not any more is reported.
    prev = record(extra={"solver": "pcg", "ok": False, "iterations": 0})
    cur = record(created="2026-12-21T11:00:00+00:00", extra={"solver": "cholesky", "ok": True, "iterations": 4})
    assert moved_figures([prev], cur) == {("smooth", "smooth", "iterations")}
    assert br.flatten({"a": {"b": 1, "c": [2, 3.5, "x"]}, "d": "s", "e": None, "f": float("nan"), "g": [[1, 2], 9]}) == {
        "a.b": 1.0, "a.c[0]": 2.0, "a.c[1]": 3.5, "g[1]": 9.0}
    with pytest.raises(ValueError, match="key"):
        br.table("t", [{"mesh": "a"}, {"vertices": 3}], key=["mesh"])


def test_machine_id_is_stable_and_names_host_cpu_and_cores():
    a = br.machine_id("Build-7", "AMD EPYC 7B13 64-Core Processor", 2)
    assert a == br.machine_id("Build-7", "AMD EPYC 7B13 64-Core Processor", 2) == "build-7-amd-epyc-7b13-64-core-processor-2c"
    assert a != br.machine_id("Build-7", "AMD EPYC 7B13 64-Core Processor", 4)
    assert re.fullmatch(r"[a-z0-9-]+", br.machine_id())
    import datetime

    when = datetime.datetime(2026, 12, 21, 22, 5, 9, tzinfo=datetime.UTC)
    assert br.record_name("m", when, "796da55") == "m-20261221T220509Z-796da55.json"


FAKE = textwrap.dedent('''\
    import argparse, os, sys
    sys.path.insert(0, {scripts!r})
    import benchrecord
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=1000)
    benchrecord.add_argument(ap)
    args = ap.parse_args()
    seconds = float(os.environ["FAKE_SECONDS"])
    benchrecord.write(args.record, "fake", [benchrecord.table("t", [{{"size": args.size, "seconds": seconds}}], key=["size"])])
''')


def test_the_runner_writes_records_and_reports_what_moved(tmp_path, monkeypatch, capsys):
    script = tmp_path / "bench_fake.py"
    script.write_text(FAKE.format(scripts=str(SCRIPTS)))
    monkeypatch.setattr(br, "ROOT", tmp_path.parent)
    monkeypatch.setattr(br, "BENCHMARKS", {"fake": (str(script), ["--size", "10"])})
    times = iter(["2026-12-21T10:00:00", "2026-12-21T11:00:00", "2026-12-21T12:00:00"])

    class Clock(br.datetime.datetime):
        @classmethod
        def now(cls, tz=None):
            return br.datetime.datetime.fromisoformat(next(times)).replace(tzinfo=tz)

    monkeypatch.setattr(br.datetime, "datetime", Clock)
    bench_dir = tmp_path / "records"
    # An older record of another machine with a wildly different figure: ignored.
    bench_dir.mkdir()
    foreign = {"format": br.FORMAT, "machine": "elsewhere", "created": "2026-12-21T09:00:00+00:00", "mode": "quick",
               "benchmarks": {"fake": {"tables": [br.table("t", [{"size": 10, "seconds": 100.0}], key=["size"])]}}}
    (bench_dir / "elsewhere-20261221T090000Z-abc.json").write_text(json.dumps(foreign))

    def run(seconds):
        monkeypatch.setenv("FAKE_SECONDS", str(seconds))
        assert br.main(["--quick", "--bench-dir", str(bench_dir), "fake"]) == 0
        return capsys.readouterr().out

    out = run(1.0)
    assert "No figure moved" in out
    mine = sorted(p.name for p in bench_dir.glob(f"{br.machine_id()}-*.json"))
    assert len(mine) == 1 and mine[0].startswith(f"{br.machine_id()}-20261221T100000Z-")
    rec = json.loads((bench_dir / mine[0]).read_text())
    assert rec["mode"] == "quick" and rec["benchmarks"]["fake"]["tables"][0]["rows"] == [{"size": 10, "seconds": 1.0}]
    out = run(1.1)  # +10 %: quiet
    assert "No figure moved" in out
    out = run(1.45)  # +32 % against the 1.1 of the previous run (not the 1.0 before it, nor 100 elsewhere)
    assert "1 figure(s) moved" in out and "fake/t [size=10] seconds: 1.1 -> 1.45 (+32%" in out
    assert len(list(bench_dir.glob(f"{br.machine_id()}-*.json"))) == 3


def test_an_unknown_name_is_refused_and_a_failing_benchmark_fails_the_run(tmp_path, monkeypatch, capsys):
    with pytest.raises(SystemExit):
        br.main(["nosuch"])
    broken = tmp_path / "bench_broken.py"
    broken.write_text("raise SystemExit(3)\n")
    monkeypatch.setattr(br, "ROOT", tmp_path.parent)
    monkeypatch.setattr(br, "BENCHMARKS", {"broken": (str(broken), [])})
    assert br.main(["--bench-dir", str(tmp_path / "rec")]) == 1
    (rec,) = (tmp_path / "rec").glob("*.json")
    assert json.loads(rec.read_text())["failed"] == {"broken": "exit code 3"}


def test_every_benchmark_script_is_run_and_writes_a_record():
    scripts = {p.name for p in SCRIPTS.glob("bench_*.py")}
    assert scripts == {s for s, _ in br.BENCHMARKS.values()}, "a bench_*.py is missing from benchrecord.BENCHMARKS"
    for name in scripts:
        src = (SCRIPTS / name).read_text()
        assert "benchrecord.add_argument(" in src and "benchrecord.write(" in src, name


def test_a_record_shows_as_markdown_tables():
    rec = record(seconds=0.25)
    rec.update(commit="796da55", dirty=False, load_start=[3.5, 3, 3], load_end=[4.25, 4, 4], _path="bench/x.json")
    rec["benchmarks"]["smooth"].update(load=[4.0, 4, 4], seconds=12.0)
    text = br.markdown(rec)
    assert "load average 3.5 at the start, 4.2 at the end" in text
    assert "| mesh | vertices | ours_s | speedup | solver | ok | phases.solve |" in text
    assert "| sword | 22293 | 0.25 | 50 | cholesky | True | 0.125 |" in text


def test_wide_tables_show_transposed_and_empty_ones_say_so():
    wide = {f"f{i}": float(i) for i in range(20)}
    rec = record(extra=wide)
    rec.update(commit="c", load_start=[1, 1, 1], load_end=[1, 1, 1])
    rec["benchmarks"]["smooth"].update(load=[1, 1, 1], seconds=1)
    rec["benchmarks"]["smooth"]["tables"].append(br.table("empty", [], key=["k"]))
    text = br.markdown(rec)
    assert "| column | sword |" in text and "| f19 | 19 |" in text and "| ours_s | 1 |" in text
    assert "**smooth / empty**" in text and "(no rows)" in text
