# SPDX-License-Identifier: GPL-3.0-or-later
"""Every Laplacian kind on every model: the add-on's Check Mesh operator as a user runs it, and
the assembly time and invariants of each kind (``out/operators.md``, ``out/operators.json``)."""

import json
import os

from .tables import markdown, yes


def section_operators(job, repeats=3):
    """Assemble every operator kind on every model and check its invariants (table + JSON)."""
    mesh_io, diagnose = job.addon("core.mesh_io"), job.addon("core.diagnose")
    kinds = list(job.tqlbo.KINDS)
    rows = []
    for name in job.model_files:
        obj = job.load_model(name)
        # The add-on's own operator, as a user would run it.
        try:
            op_status = sorted(job.bpy.ops.object.tq_check_mesh())[0]
        except RuntimeError as ex:  # the operator reported an error
            op_status = f"error: {ex}".strip()
        positions, corner_verts, face_offsets = mesh_io.read_mesh(obj.data)
        runs = [diagnose.assess(job.tqlbo, positions, corner_verts, face_offsets) for _ in range(repeats)]
        results = runs[0]
        best_ms = {r.kind: min(run[i].seconds for run in runs) * 1e3 for i, r in enumerate(results)}
        tris, quads, ngons = mesh_io.count_faces_by_size(face_offsets)
        rows.append(
            {
                "model": name,
                "vertices": len(positions),
                "triangles": tris,
                "quads": quads,
                "ngons": ngons,
                "operator": op_status,
                "kinds": {
                    r.kind: {
                        "ms": best_ms[r.kind],
                        "nnz": r.nnz,
                        "finite": r.finite,
                        "symmetric": r.symmetric,
                        "asymmetry": r.asymmetry,
                        "rows_sum_to_zero": r.rows_sum_to_zero,
                        "row_sum_error": r.row_sum_error,
                        "mass_sum": r.mass_sum,
                        "area": r.area,
                        "mass_is_area": r.mass_is_area,
                        "area_rel_error": r.area_rel_error,
                        "ok": r.ok,
                    }
                    for r in results
                },
            }
        )

    head = ["model", "vertices", "triangles", "quads", "n-gons"] + [f"{k} ms" for k in kinds] + ["checks"]
    table = [head]
    for row in rows:
        failed = [k for k in kinds if not row["kinds"][k]["ok"]]
        if row["operator"] != "FINISHED":
            failed.append(f"Check Mesh {row['operator']}")
        table.append(
            [row["model"], row["vertices"], row["triangles"], row["quads"], row["ngons"]]
            + [f"{row['kinds'][k]['ms']:.2f}" for k in kinds]
            + ["ok" if not failed else "FAILED " + ", ".join(failed)]
        )
    checks = [["model", "kind", "finite", "symmetric (max rel. asymmetry)", "rows sum to 0 (max rel)",
               f"mass = area (rel err, ≤ {diagnose.AREA_RTOL:g})"]]
    for row in rows:
        for k in kinds:
            r = row["kinds"][k]
            checks.append([
                row["model"], k, yes(r["finite"]),
                f"{yes(r['symmetric'])} ({r['asymmetry']:.1e})",
                f"{yes(r['rows_sum_to_zero'])} ({r['row_sum_error']:.1e})",
                "n/a" if r["mass_is_area"] is None else f"{yes(r['mass_is_area'])} ({r['area_rel_error']:.1e})",
            ])

    print("\n## Operators: assembly time (best of %d) and checks\n" % repeats)
    print(markdown(table))
    print()
    print(markdown(checks))
    md = os.path.join(job.out_dir, "operators.md")
    with open(md, "w", encoding="utf-8") as fh:
        fh.write(f"# Operators (tqlbo {job.tqlbo.__version__}, Blender {job.bpy.app.version_string})\n\n")
        fh.write(markdown(table) + "\n\n" + markdown(checks) + "\n")
    js = os.path.join(job.out_dir, "operators.json")
    with open(js, "w", encoding="utf-8") as fh:
        json.dump(rows, fh, indent=1)
    job.manifest["operators_ok"] = all(r["kinds"][k]["ok"] for r in rows for k in kinds) and all(
        r["operator"] == "FINISHED" for r in rows
    )
    return [md, js]
