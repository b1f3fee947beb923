# SPDX-License-Identifier: GPL-3.0-or-later
"""Compare two outputs of the core's platform check (rust/tqlbo/examples/platform_check.rs).

    python scripts/platforms/compare_runs.py LINUX.txt WINDOWS.txt [--tolerance 1e-9]

Each run prints the facts of its platform (``platform``, ``threads``, ``simd``: shown, not
compared), ``panic caught`` (required in both), the counts (``vertices``, ``skeleton_edges``:
equal), and ``name i x y z`` rows: the operator applied to the positions, the mass, a smoothing,
a deform pose and the skeleton's nodes. Every row must be in both, and every number must agree
within ``tolerance`` times the model's bounding-box diagonal (the mass, an area, within
``tolerance`` times the diagonal squared). Prints a table of the largest difference per
quantity; exits 1 when anything disagrees.
"""

import argparse
import sys
from collections import defaultdict

FACTS = ("platform", "threads", "simd")
COUNTS = ("vertices", "skeleton_edges")


def read(path):
    facts, rows, flags = {}, {}, set()
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            parts = line.split()
            if not parts:
                continue
            if parts == ["panic", "caught"]:
                flags.add("panic caught")
            elif len(parts) == 2:
                facts[parts[0]] = parts[1]
            elif len(parts) == 5:
                rows[(parts[0], int(parts[1]))] = tuple(float(x) for x in parts[2:])
            else:
                raise SystemExit(f"{path}: cannot read {line!r}")
    return facts, rows, flags


def compare(a_path, b_path, tolerance):
    (fa, ra, ga), (fb, rb, gb) = read(a_path), read(b_path)
    problems = []
    for flag in ("panic caught",):
        for path, got in ((a_path, ga), (b_path, gb)):
            if flag not in got:
                problems.append(f"{path}: no '{flag}' line")
    for key in COUNTS:
        if fa.get(key) != fb.get(key):
            problems.append(f"{key}: {fa.get(key)} vs {fb.get(key)}")
    diagonal = float(fa["diagonal"])
    if set(ra) != set(rb):
        only = sorted(set(ra) ^ set(rb))[:5]
        problems.append(f"rows in one run only (first: {only})")
    worst = defaultdict(float)
    for key in sorted(set(ra) & set(rb)):
        scale = diagonal * diagonal if key[0] == "mass" else diagonal
        diff = max(abs(x - y) for x, y in zip(ra[key], rb[key])) / scale
        worst[key[0]] = max(worst[key[0]], diff)
    print(f"| quantity | rows | largest difference / diagonal (tolerance {tolerance:g}) |")
    print("|---|---|---|")
    for name, diff in worst.items():
        rows = sum(1 for k in ra if k[0] == name)
        print(f"| {name} | {rows} | {diff:.3e} |")
        if not diff <= tolerance:
            problems.append(f"{name}: differs by {diff:.3e} of the diagonal")
    for key in FACTS:
        print(f"{key}: {fa.get(key)} | {fb.get(key)}")
    return problems


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a")
    parser.add_argument("b")
    parser.add_argument("--tolerance", type=float, default=1e-9)
    args = parser.parse_args(argv)
    problems = compare(args.a, args.b, args.tolerance)
    for p in problems:
        print(f"DIFFERENT: {p}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
