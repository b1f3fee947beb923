#!/usr/bin/env python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: operator assembly, tqlbo vs libigl, in one process.

For each mesh, times `tqlbo.laplacian` (stiffness and lumped mass in one call, COO arrays out)
for the kinds tqlbo / cotan / polygon against libigl's `igl.cotmatrix` + `igl.massmatrix`
(Voronoi) on the same triangles, best of several runs, and prints a table with the ratio.
Meshes: the camel (../shared/models) refined by Loop subdivision (libigl's `loop`) to ~78k,
~312k and ~1.25M faces, and a quad torus for the polygon kinds.

Usage:  .venv/bin/python scripts/bench_operators.py [--repeat 3] [--max-faces 2000000]
"""
import argparse
import os
import sys
import time
from pathlib import Path

import benchrecord
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT.parent / "shared" / "models"


def load_obj(path):
    pos, polys = [], []
    for line in open(path):
        t = line.split()
        if t and t[0] == "v":
            pos.append([float(x) for x in t[1:4]])
        elif t and t[0] == "f":
            polys.append([int(s.split("/")[0]) - 1 for s in t[1:]])
    return np.array(pos), polys


def best(f, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return min(times)


def torus_quads(nu, nv):
    u, v = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    th, ph = 2 * np.pi * u / nu, 2 * np.pi * v / nv
    V = np.stack([(1 + 0.3 * np.cos(ph)) * np.cos(th), (1 + 0.3 * np.cos(ph)) * np.sin(th), 0.3 * np.sin(ph)], -1).reshape(-1, 3)
    def idx(a, b):
        return (a % nu) * nv + (b % nv)
    F = np.stack([idx(u, v), idx(u + 1, v), idx(u + 1, v + 1), idx(u, v + 1)], -1).reshape(-1, 4)
    return V, F


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[1])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--max-faces", type=int, default=2_000_000)
    benchrecord.add_argument(ap)
    args = ap.parse_args()

    import igl
    import tqlbo

    threads = os.cpu_count()
    print(f"# Operator assembly, best of {args.repeat} (wall seconds), {threads} cores, tqlbo {tqlbo.__version__}, "
          "libigl (igl.cotmatrix + igl.massmatrix VORONOI)")
    V, polys = load_obj(MODELS / "camel.obj")
    F = np.array(polys, dtype=np.int64)
    meshes = []
    for level in (1, 2, 3):
        Vl, Fl = igl.loop(V, F, level)
        if len(Fl) <= args.max_faces:
            meshes.append((f"camel, Loop ×{level}", np.ascontiguousarray(Vl), np.ascontiguousarray(Fl)))

    header = "| mesh | faces | vertices | libigl | tqlbo | ratio | cotan | ratio | polygon | ratio |"
    print(header)
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    tri_rows, quad_rows = [], []
    for name, Vm, Fm in meshes:
        cv = Fm.astype(np.int32).ravel()
        fo = (np.arange(len(Fm) + 1) * 3).astype(np.int32)

        def igl_run():
            igl.cotmatrix(Vm, Fm)
            igl.massmatrix(Vm, Fm, igl.MASSMATRIX_TYPE_VORONOI)

        t_igl = best(igl_run, args.repeat)
        row = [name, f"{len(Fm):,}", f"{len(Vm):,}", f"{t_igl:.3f}"]
        rec = {"mesh": name, "faces": len(Fm), "vertices": len(Vm), "libigl_s": t_igl}
        for kind in ("tqlbo", "cotan", "polygon"):
            t = best(lambda: tqlbo.laplacian(Vm, cv, fo, kind=kind, mass="voronoi"), args.repeat)
            row += [f"{t:.3f}", f"{t / t_igl:.2f}"]
            rec.update({f"{kind}_s": t, f"{kind}_ratio": t / t_igl})
        print("| " + " | ".join(row) + " |")
        tri_rows.append(rec)

    print()
    print("# Quad meshes (no libigl equivalent except the polygon Laplacian, shown for reference)")
    print("| mesh | faces | vertices | libigl polygon cotmatrix | tqlbo | polygon |")
    print("|---|---:|---:|---:|---:|---:|")
    for nu, nv in ((350, 300), (1100, 950)):
        Vq, Fq = torus_quads(nu, nv)
        if len(Fq) > args.max_faces:
            continue
        cv = Fq.astype(np.int32).ravel()
        fo = (np.arange(len(Fq) + 1) * 4).astype(np.int32)
        I64 = cv.astype(np.int64)
        C64 = fo.astype(np.int64)
        t_igl = best(lambda: igl.cotmatrix(Vq, I64, C64), args.repeat)
        t_tq = best(lambda: tqlbo.laplacian(Vq, cv, fo, kind="tqlbo", mass="voronoi"), args.repeat)
        t_po = best(lambda: tqlbo.laplacian(Vq, cv, fo, kind="polygon", mass="voronoi"), args.repeat)
        print(f"| quad torus | {len(Fq):,} | {len(Vq):,} | {t_igl:.3f} | {t_tq:.3f} | {t_po:.3f} |")
        quad_rows.append({"mesh": "quad torus", "faces": len(Fq), "vertices": len(Vq), "libigl_polygon_s": t_igl,
                          "tqlbo_s": t_tq, "polygon_s": t_po})
    benchrecord.write(args.record, "operators", [benchrecord.table("triangles", tri_rows, key=["mesh"]),
                                                 benchrecord.table("quads", quad_rows, key=["faces"])],
                      repeat=args.repeat, threads=threads)
    return 0


if __name__ == "__main__":
    sys.exit(main())
