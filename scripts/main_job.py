# SPDX-License-Identifier: GPL-3.0-or-later
"""The demo's main job: runs inside Blender (the venv's ``bpy``) with the extension installed.

    python scripts/main_job.py --zip dist/tq_laplacian-<v>.zip [--out out] [--models ../shared/models]

``scripts/demo`` builds the zip and calls this. It installs the zip into an isolated Blender
user folder (``<out>/blender-user``, see ``blender_tests/blender_env.py``), loads every model
through Blender's OBJ importer and runs the sections of ``SECTIONS`` in order. A section is a
function ``section(job) -> list of written paths``; later tools (smoothing, deform, skeleton,
renders) add one function and one entry in ``SECTIONS``.
"""

import argparse
import json
import os
import shutil
import sys
import time
from dataclasses import dataclass, field

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "blender_tests"))

import blender_env  # noqa: E402  (imports nothing of Blender)


@dataclass
class Job:
    """What every section gets: the Blender session, the add-on's modules, the models, ``out/``."""

    env: blender_env.BlenderEnv
    models_dir: str
    model_files: list
    out_dir: str
    manifest: dict = field(default_factory=dict)

    @property
    def bpy(self):
        return self.env.bpy

    @property
    def tqlbo(self):
        return self.env.tqlbo

    def addon(self, name):
        """A module of the installed add-on, e.g. ``job.addon("core.mesh_io")``."""
        import importlib

        return importlib.import_module(f"{blender_env.ADDON_MODULE}.{name}")

    def load_model(self, name):
        """Empty the scene, import one model with Blender's OBJ importer; return the active object."""
        self.bpy.ops.wm.read_homefile(use_empty=True)  # keeps the extension enabled
        return blender_env.import_obj(os.path.join(self.models_dir, name))


# --- sections ---------------------------------------------------------------------------------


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
                row["model"], k, _yes(r["finite"]),
                f"{_yes(r['symmetric'])} ({r['asymmetry']:.1e})",
                f"{_yes(r['rows_sum_to_zero'])} ({r['row_sum_error']:.1e})",
                "n/a" if r["mass_is_area"] is None else f"{_yes(r['mass_is_area'])} ({r['area_rel_error']:.1e})",
            ])

    print("\n## Operators: assembly time (best of %d) and checks\n" % repeats)
    print(_markdown(table))
    print()
    print(_markdown(checks))
    md = os.path.join(job.out_dir, "operators.md")
    with open(md, "w", encoding="utf-8") as fh:
        fh.write(f"# Operators (tqlbo {job.tqlbo.__version__}, Blender {job.bpy.app.version_string})\n\n")
        fh.write(_markdown(table) + "\n\n" + _markdown(checks) + "\n")
    js = os.path.join(job.out_dir, "operators.json")
    with open(js, "w", encoding="utf-8") as fh:
        json.dump(rows, fh, indent=1)
    job.manifest["operators_ok"] = all(r["kinds"][k]["ok"] for r in rows for k in kinds) and all(
        r["operator"] == "FINISHED" for r in rows
    )
    return [md, js]


SECTIONS = (
    section_operators,
)


# --- helpers ----------------------------------------------------------------------------------


def _yes(flag):
    return "yes" if flag else "NO"


def _markdown(table):
    cells = [[str(c) for c in row] for row in table]
    widths = [max(len(row[i]) for row in cells) for i in range(len(cells[0]))]

    def line(row):
        return "| " + " | ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) + " |"

    rule = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([line(cells[0]), rule] + [line(r) for r in cells[1:]])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--zip", required=True, help="the extension zip to install")
    parser.add_argument("--out", default=os.path.join(ROOT, "out"), help="output folder (default: out/)")
    parser.add_argument("--models", default=os.path.join(ROOT, "..", "shared", "models"), help="folder of .obj models")
    args = parser.parse_args(argv)

    out_dir = os.path.abspath(args.out)
    user_dir = os.path.join(out_dir, "blender-user")
    shutil.rmtree(user_dir, ignore_errors=True)  # a fresh Blender user folder every run
    os.makedirs(out_dir, exist_ok=True)
    models_dir = os.path.abspath(args.models)
    model_files = sorted(f for f in os.listdir(models_dir) if f.endswith(".obj"))
    if not model_files:
        raise SystemExit(f"no .obj models in {models_dir}")

    t0 = time.perf_counter()
    env = blender_env.start_blender(args.zip, user_dir)
    print(f"Blender {env.bpy.app.version_string}, extension {blender_env.ADDON_MODULE} from {env.zip_path}")
    print(f"tqlbo {env.tqlbo.__version__} from {os.path.dirname(env.tqlbo.__file__)}")
    job = Job(env=env, models_dir=models_dir, model_files=model_files, out_dir=out_dir)

    written = []
    for section in SECTIONS:
        written += section(job)

    print(f"\nDone in {time.perf_counter() - t0:.1f} s. Outputs written:")
    for path in written:
        print(f"  {path}")
    print(f"  {user_dir}  (the isolated Blender user folder with the installed extension)")
    return 0 if all(v for k, v in job.manifest.items() if k.endswith("_ok")) else 1


if __name__ == "__main__":
    sys.exit(main())
