# SPDX-License-Identifier: GPL-3.0-or-later
"""Skeleton extraction: tqlbo vs skeletor vs pygel3d, speed and quality, in one run.

    .venv/bin/pip install skeletor pygel3d scikit-image trimesh    # peers, benchmark only
    .venv/bin/python scripts/bench_skeleton.py [--timeout 120] [--sizes 10k,50k,200k] [--out out]
    .venv/bin/python scripts/bench_skeleton.py --study               # W_D and surgery-cost studies

* Speed: a parametric torus (R = 1, r = 0.3) of ~10k, 50k and 200k triangles. Ours is the whole
  pipeline (contraction, surgery, refinement); skeletor is ``skeletor.pre.contract`` (its
  defaults) plus ``by_edge_collapse`` or ``by_vertex_clusters``; pygel3d is
  ``graph.MSLS_skeleton`` of the mesh graph. Every run is a separate process killed after
  ``--timeout`` seconds, reported as "> T s".
* Quality (the acceptance tests T1–T3 of the skeleton issue), the same metrics for all three:
  T1 torus 10k — cycles, leaves, junctions, deviation from the core circle (median / max, % of
  r); T2 marching-cubes capsule (axis z ∈ [−1, 1], r = 0.25) — path?, radial deviation, end
  heights; T3 marching-cubes stick figure (5 limbs, r = 0.12) — leaves after pruning twigs
  shorter than r, leaf-to-limb-end distance, limb coverage.

Writes ``<out>/bench_skeleton.md`` and ``.json`` and prints the tables.
"""

import argparse
import json
import multiprocessing as mp
import os
import sys
import time

import benchrecord
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

# --- shapes -----------------------------------------------------------------------------------


def torus_grid(nu, nv, R=1.0, r=0.3):
    u = np.arange(nu) / nu * 2 * np.pi
    v = np.arange(nv) / nv * 2 * np.pi
    U, V = np.meshgrid(u, v, indexing="ij")
    P = np.stack([(R + r * np.cos(V)) * np.cos(U), (R + r * np.cos(V)) * np.sin(U), r * np.sin(V)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = i * nv + j, ((i + 1) % nu) * nv + j
    c, d = ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return P, F.astype(np.int64)


TORUS_SIZES = {"10k": (128, 40), "50k": (288, 88), "200k": (576, 176)}


def seg_dist(p, a, b):
    ab = b - a
    t = np.clip(((p - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


CAPSULE_R = 0.25
STICK_R = 0.12
HUB = np.zeros(3)
LIMB_ENDS = np.array([[0.0, 0.0, 1.0], [-0.9, 0.0, 0.35], [0.9, 0.0, 0.35], [-0.45, 0.0, -1.0], [0.45, 0.0, -1.0]])


def marching(f, lo, hi, h):
    from skimage.measure import marching_cubes

    axes = [np.arange(lo[k], hi[k] + h, h) for k in range(3)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    vol = f(np.stack([X, Y, Z], -1))
    V, F, _, _ = marching_cubes(vol, 0.0, spacing=(h, h, h))
    V = V + np.asarray(lo)
    # marching_cubes orients faces by the gradient (inwards for f < 0 inside): flip to outward.
    return V.astype(np.float64), F[:, ::-1].astype(np.int64).copy()


def capsule(h=0.02):
    return marching(lambda p: seg_dist(p, np.array([0, 0, -1.0]), np.array([0, 0, 1.0])) - CAPSULE_R,
                    [-0.4, -0.4, -1.4], [0.4, 0.4, 1.4], h)


def stick_figure(h=0.018):
    def f(p):
        return np.min([seg_dist(p, HUB, e) - STICK_R for e in LIMB_ENDS], axis=0)

    return marching(f, [-1.15, -0.25, -1.25], [1.15, 0.25, 1.25], h)


# --- the three tools, each run in its own process ---------------------------------------------


def run_tqlbo(V, F):
    import tqlbo

    fo = np.arange(0, 3 * len(F) + 1, 3, dtype=np.int32)
    t = time.perf_counter()
    s = tqlbo.skeleton(V, F.astype(np.int32).ravel(), fo)
    return time.perf_counter() - t, s.nodes, s.edges, {"iterations": s.components[0]["iterations"]}


def run_skeletor(V, F, method):
    import logging

    import skeletor as sk
    import trimesh

    logging.getLogger("skeletor").setLevel(logging.ERROR)
    mesh = trimesh.Trimesh(V, F, process=False)
    t = time.perf_counter()
    cont = sk.pre.contract(mesh, progress=False)
    t_contract = time.perf_counter() - t
    if method == "edge_collapse":
        skel = sk.skeletonize.by_edge_collapse(cont, progress=False)
    else:
        # Sampling distance: a third of the typical tube radius of our shapes.
        skel = sk.skeletonize.by_vertex_clusters(cont, sampling_dist=0.05, progress=False)
    total = time.perf_counter() - t
    edges = np.asarray(skel.edges, dtype=np.int64)
    return total, np.asarray(skel.vertices, dtype=np.float64), edges, {"contract_s": t_contract}


def run_pygel(V, F):
    from pygel3d import graph, hmesh

    t = time.perf_counter()
    m = hmesh.Manifold.from_triangles(V, F)
    g = graph.from_mesh(m)
    s = graph.MSLS_skeleton(g)
    total = time.perf_counter() - t
    pos = np.asarray(s.positions())
    nodes = list(s.nodes())
    index = {n: k for k, n in enumerate(nodes)}
    edges = sorted({(min(index[a], index[b]), max(index[a], index[b])) for a in nodes for b in s.neighbors(a) if b in index and a != b})
    return total, pos[nodes], np.array(edges, dtype=np.int64).reshape(-1, 2), {}


TOOLS = {
    "tqlbo": run_tqlbo,
    "skeletor (edge collapse)": lambda V, F: run_skeletor(V, F, "edge_collapse"),
    "skeletor (vertex clusters)": lambda V, F: run_skeletor(V, F, "vertex_clusters"),
    "pygel3d MSLS": run_pygel,
}


def _worker(tool, V, F, queue):
    try:
        queue.put(("ok", TOOLS[tool](V, F)))
    except BaseException as ex:  # report, never hang the parent
        queue.put(("error", f"{type(ex).__name__}: {ex}"))


def timed(tool, V, F, timeout):
    """(status, seconds, nodes, edges, extra): status 'ok', 'timeout' or an error message."""
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=_worker, args=(tool, V, F, q))
    start = time.perf_counter()
    p.start()
    try:
        status, payload = q.get(timeout=timeout)
    except Exception:
        p.kill()
        p.join()
        return "timeout", time.perf_counter() - start, None, None, {}
    p.join()
    if status != "ok":
        return payload, time.perf_counter() - start, None, None, {}
    seconds, nodes, edges, extra = payload
    return "ok", seconds, nodes, edges, extra


# --- graph metrics ------------------------------------------------------------------------------


def graph_stats(nodes, edges):
    k = len(nodes)
    deg = np.bincount(edges.ravel(), minlength=k) if len(edges) else np.zeros(k, int)
    parent = list(range(k))

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    comps = k
    for a, b in edges:
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[ra] = rb
            comps -= 1
    used = deg > 0
    return {
        "nodes": int(k),
        "edges": len(edges),
        "leaves": int((deg == 1).sum()),
        "junctions": int((deg >= 3).sum()),
        "components": int(comps - (~used).sum()) if k else 0,
        "cycles": int(len(edges) + comps - k),
    }


def prune_twigs(nodes, edges, length):
    """Remove leaf branches (leaf up to a junction) shorter than ``length``, repeatedly."""
    edges = [tuple(e) for e in edges]
    while True:
        adj = {}
        for a, b in edges:
            adj.setdefault(a, set()).add(b)
            adj.setdefault(b, set()).add(a)
        removed = False
        for leaf in [n for n, s in adj.items() if len(s) == 1]:
            path, prev, cur, total = [leaf], leaf, next(iter(adj[leaf])), 0.0
            total += np.linalg.norm(nodes[leaf] - nodes[cur])
            while len(adj[cur]) == 2:
                path.append(cur)
                nxt = next(n for n in adj[cur] if n != prev)
                total += np.linalg.norm(nodes[cur] - nodes[nxt])
                prev, cur = cur, nxt
                if cur == leaf:
                    break
            if len(adj[cur]) >= 3 and total < length:
                drop = set(path)
                edges = [e for e in edges if e[0] not in drop and e[1] not in drop]
                removed = True
                break
        if not removed:
            return np.array(edges, dtype=np.int64).reshape(-1, 2)


def torus_quality(nodes, edges, r=0.3):
    s = graph_stats(nodes, edges)
    dev = np.hypot(np.hypot(nodes[:, 0], nodes[:, 1]) - 1.0, nodes[:, 2]) / r
    s.update(median=float(np.median(dev)), max=float(dev.max()))
    return s


def capsule_quality(nodes, edges):
    s = graph_stats(nodes, edges)
    dev = np.hypot(nodes[:, 0], nodes[:, 1]) / CAPSULE_R
    deg = np.bincount(edges.ravel(), minlength=len(nodes))
    ends = np.abs(nodes[deg == 1, 2])
    s.update(median=float(np.median(dev)), max=float(dev.max()),
             ends=[float(e) for e in sorted(ends)] if len(ends) <= 4 else f"{len(ends)} ends")
    return s


def stick_quality(nodes, edges):
    raw = graph_stats(nodes, edges)
    pe = prune_twigs(nodes, edges, STICK_R)
    s = graph_stats(nodes, pe)
    s["raw_leaves"] = raw["leaves"]
    deg = np.bincount(pe.ravel(), minlength=len(nodes))
    leaves = nodes[deg == 1]
    a, b = nodes[pe[:, 0]], nodes[pe[:, 1]]
    cover, ends = [], []
    for e in LIMB_ENDS:
        t = np.linspace(0.0, 1.0, 201)[:, None]
        pts = HUB + t * (e - HUB)
        d = np.min([seg_dist(pts, a[k], b[k]) for k in range(len(pe))], axis=0) if len(pe) else np.full(len(pts), np.inf)
        cover.append(float(np.mean(d <= STICK_R)))
        ends.append(float(np.min(np.linalg.norm(leaves - e, axis=1))) if len(leaves) else float("inf"))
    s.update(cover_min=min(cover), end_max=max(ends))
    return s


# --- tables ---------------------------------------------------------------------------------------


def markdown(rows):
    cells = [[str(c) for c in r] for r in rows]
    w = [max(len(r[i]) for r in cells) for i in range(len(cells[0]))]
    line = lambda r: "| " + " | ".join(c.ljust(x) for c, x in zip(r, w)) + " |"  # noqa: E731
    return "\n".join([line(cells[0]), "|" + "|".join("-" * (x + 2) for x in w) + "|"] + [line(r) for r in cells[1:]])


def fmt_time(status, seconds, timeout):
    if status == "ok":
        return f"{seconds:.2f} s"
    if status == "timeout":
        return f"> {timeout:.0f} s"
    return f"failed ({status[:60]})"


def speed(sizes, timeout, tools):
    rows = [["faces"] + tools]
    data = {}
    for size in sizes:
        V, F = torus_grid(*TORUS_SIZES[size])
        row = [f"{len(F)}"]
        for tool in tools:
            status, sec, _nodes, _edges, extra = timed(tool, V, F, timeout)
            data[(size, tool)] = {"status": status, "seconds": sec, **extra}
            cell = fmt_time(status, sec, timeout)
            if "contract_s" in extra:
                cell += f" (contract {extra['contract_s']:.1f} s)"
            row.append(cell)
            print(f"  speed {size} {tool}: {cell}", flush=True)
        rows.append(row)
    return rows, data


def quality(timeout, tools):
    shapes = {
        "T1 torus": (torus_grid(*TORUS_SIZES["10k"]), torus_quality),
        "T2 capsule": (capsule(), capsule_quality),
        "T3 stick figure": (stick_figure(), stick_quality),
    }
    out = {}
    for name, ((V, F), measure) in shapes.items():
        print(f"  {name}: {len(F)} faces", flush=True)
        for tool in tools:
            status, sec, nodes, edges, _ = timed(tool, V, F, timeout)
            out[(name, tool)] = {"status": status, "seconds": sec, "faces": len(F),
                                 **(measure(nodes, edges) if status == "ok" else {})}
            print(f"    {tool}: {fmt_time(status, sec, timeout)} {out[(name, tool)]}", flush=True)
    pct = lambda x: f"{100 * x:.1f}%"  # noqa: E731
    t1 = [["T1 torus (10k)", "time", "cycles", "leaves", "junctions", "median dev (r)", "max dev (r)"]]
    t2 = [["T2 capsule", "time", "path?", "junctions", "median radial (r)", "max radial (r)", "end |z|"]]
    t3 = [["T3 stick figure", "time", "leaves raw", "leaves pruned", "cycles", "min limb cover", "max leaf-to-end"]]
    for tool in tools:
        for table, key in ((t1, "T1 torus"), (t2, "T2 capsule"), (t3, "T3 stick figure")):
            q = out[(key, tool)]
            if q["status"] != "ok":
                table.append([tool, fmt_time(q["status"], q["seconds"], timeout)] + ["–"] * (len(table[0]) - 2))
                continue
            tm = f"{q['seconds']:.2f} s"
            if key == "T1 torus":
                table.append([tool, tm, q["cycles"], q["leaves"], q["junctions"], pct(q["median"]), pct(q["max"])])
            elif key == "T2 capsule":
                path = "yes" if (q["leaves"], q["junctions"], q["cycles"], q["components"]) == (2, 0, 0, 1) else "no"
                ends = ", ".join(f"{e:.2f}" for e in q["ends"]) if isinstance(q["ends"], list) else q["ends"]
                table.append([tool, tm, path, q["junctions"], pct(q["median"]), pct(q["max"]), ends])
            else:
                table.append([tool, tm, q["raw_leaves"], q["leaves"], q["cycles"], pct(q["cover_min"]), f"{q['end_max']:.3f}"])
    return [t1, t2, t3], out


# --- studies: W_D (eq. 6-3) and the surgery cost weights -------------------------------------------


def study():
    import tqlbo

    shapes = {
        "torus 10k": (torus_grid(*TORUS_SIZES["10k"]), torus_quality),
        "MC torus": (marching(lambda p: np.hypot(np.hypot(p[..., 0], p[..., 1]) - 1.0, p[..., 2]) - 0.3,
                              [-1.4, -1.4, -0.4], [1.4, 1.4, 0.4], 0.03), torus_quality),
        "capsule": (capsule(), capsule_quality),
        "stick figure": (stick_figure(), stick_quality),
    }
    rows = [["shape", "wd", "refine", "iterations", "time", "leaves", "junctions", "cycles", "median dev (r)", "max dev (r)"]]
    for name, ((V, F), measure) in shapes.items():
        fo = np.arange(0, 3 * len(F) + 1, 3, dtype=np.int32)
        cv = F.astype(np.int32).ravel()
        for wd in (0.0, 0.5, 2.0):
            for refine in (False, True):
                t = time.perf_counter()
                s = tqlbo.skeleton(V, cv, fo, wd=wd, refine=refine, prune=refine)
                sec = time.perf_counter() - t
                q = measure(s.nodes, s.edges)
                med = q.get("median", float("nan"))
                mx = q.get("max", float("nan"))
                rows.append([name, wd, refine, s.components[0]["iterations"], f"{sec:.2f} s", q["leaves"], q["junctions"],
                             q["cycles"], f"{100 * med:.2f}%" if med == med else "–", f"{100 * mx:.2f}%" if mx == mx else "–"])
                print("  ", rows[-1], flush=True)
    # Surgery weights: the synthetic shapes plus the real models; node spacing regularity
    # (coefficient of variation of the edge lengths) matters for the bones built on it.
    sys.path.insert(0, os.path.join(ROOT, "rust", "tqlbo-py", "tests"))
    from shapes import load_obj

    meshes = {name: (V, F.astype(np.int32).ravel(), np.arange(0, 3 * len(F) + 1, 3, dtype=np.int32), measure)
              for name, ((V, F), measure) in shapes.items()}
    models = os.path.join(ROOT, "..", "shared", "models")
    for m in ("camel.obj", "hand_lowres_open.obj", "spot_quadrangulated.obj", "cactus.obj"):
        (P, cv, fo), _ = load_obj(os.path.join(models, m))
        meshes[m] = (P, cv, fo, None)
    cost = [["shape", "w_a / w_b", "nodes", "ends", "junctions", "cycles", "edge length CV", "max/median edge",
             "median dev (r)", "max dev (r)", "extra"]]
    for name, (V, cv, fo, measure) in meshes.items():
        for wa, wb in ((1.0, 0.1), (0.1, 1.0), (1.0, 1.0)):
            s = tqlbo.skeleton(V, cv, fo, shape_weight=wa, sampling_weight=wb)
            q = measure(s.nodes, s.edges) if measure else graph_stats(s.nodes, s.edges)
            L = np.linalg.norm(s.nodes[s.edges[:, 0]] - s.nodes[s.edges[:, 1]], axis=1)
            extra = f"cover {100 * q['cover_min']:.0f}%, end {q['end_max']:.3f}" if "cover_min" in q else ""
            med, mx = q.get("median", float("nan")), q.get("max", float("nan"))
            cost.append([name, f"{wa} / {wb}", q["nodes"], q["leaves"], q["junctions"], q["cycles"],
                         f"{L.std() / L.mean():.2f}", f"{L.max() / np.median(L):.1f}",
                         f"{100 * med:.2f}%" if med == med else "–", f"{100 * mx:.2f}%" if mx == mx else "–", extra])
            print("  ", cost[-1], flush=True)
    return rows, cost


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds per peer run (default 120)")
    ap.add_argument("--sizes", default="10k,50k,200k")
    ap.add_argument("--out", default=os.path.join(ROOT, "out"))
    ap.add_argument("--no-quality", action="store_true")
    ap.add_argument("--study", action="store_true", help="only the W_D and cost-weight studies (ours)")
    benchrecord.add_argument(ap)
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    import tqlbo

    header = f"tqlbo {tqlbo.__version__}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at start"
    if args.study:
        wd, cost = study()
        text = f"# Skeleton studies ({header})\n\n## W_D (eq. 6-3)\n\n{markdown(wd)}\n\n## Surgery cost weights\n\n{markdown(cost)}\n"
        path = os.path.join(args.out, "bench_skeleton_study.md")
    else:
        tools = list(TOOLS)
        sizes = [s for s in args.sizes.split(",") if s]
        print("speed:", flush=True)
        speed_rows, speed_data = speed(sizes, args.timeout, tools)
        text = f"# Skeleton extraction benchmark ({header})\n\n## Whole pipeline, torus\n\n{markdown(speed_rows)}\n"
        result = {"speed": {f"{k[0]} {k[1]}": v for k, v in speed_data.items()}}
        if not args.no_quality:
            print("quality:", flush=True)
            tables, q = quality(args.timeout, tools)
            text += "\n## Quality (acceptance tests T1–T3)\n\n" + "\n\n".join(markdown(t) for t in tables) + "\n"
            result["quality"] = {f"{k[0]} / {k[1]}": v for k, v in q.items()}
        with open(os.path.join(args.out, "bench_skeleton.json"), "w") as fh:
            json.dump(result, fh, indent=1, default=str)
        benchrecord.write(args.record, "skeleton", [benchrecord.table(
            # A peer that failed (not installed, timed out) has a status, not a time to compare.
            "speed", [{"size": size, "tool": tool, **v, "seconds": v["seconds"] if v["status"] == "ok" else None}
                      for (size, tool), v in speed_data.items()], key=["size", "tool"])],
            sizes=sizes, quality=not args.no_quality)
        path = os.path.join(args.out, "bench_skeleton.md")
    text += f"\nLoad average at the end: {os.getloadavg()[0]:.1f}\n"
    with open(path, "w") as fh:
        fh.write(text)
    print("\n" + text)
    print(f"written {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
