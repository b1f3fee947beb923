# SPDX-License-Identifier: GPL-3.0-or-later
"""The demo's main job: runs inside Blender (the venv's ``bpy``) with the extension installed.

    python scripts/main_job.py --zip dist/tq_laplacian-<v>.zip [--out out] [--models ../shared/models]

``scripts/demo`` builds the zip and calls this. It installs the zip into an isolated Blender
user folder (``<out>/blender-user``, see ``blender_tests/blender_env.py``) and runs the sections
of ``SECTIONS`` in order. A section is a function ``section_x(job) -> [written paths]`` in the
module of its tool under ``scripts/demo_job/`` (which says what ``job`` offers); every section
renders through ``demo_job/render.py``. A new tool adds its module there and one entry here.
"""

import argparse
import os
import shutil
import sys
import time
from dataclasses import dataclass, field

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "blender_tests"))

import blender_env  # noqa: E402  (imports nothing of Blender)
from demo_job.brush import section_brush  # noqa: E402
from demo_job.deform import section_deform, section_deform_energies  # noqa: E402
from demo_job.operators import section_operators  # noqa: E402
from demo_job.skeleton import section_skeleton  # noqa: E402
from demo_job.smooth import (  # noqa: E402
    section_enhance_family,
    section_smooth_mixed,
    section_smooth_scan,
    section_stack,
)
from demo_job.weights import section_weights  # noqa: E402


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


SECTIONS = (
    section_operators,
    section_skeleton,
    section_weights,
    section_brush,
    section_smooth_scan,
    section_enhance_family,
    section_smooth_mixed,
    section_stack,
    section_deform,
    section_deform_energies,
)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--zip", required=True, help="the extension zip to install")
    parser.add_argument("--out", default=os.path.join(ROOT, "out"), help="output folder (default: out/)")
    parser.add_argument("--models", default=os.path.join(ROOT, "..", "shared", "models"), help="folder of .obj models")
    parser.add_argument("--sections", default="",
                        help="comma-separated section names to run (e.g. section_deform_energies; default: all)")
    args = parser.parse_args(argv)
    wanted = {n.strip() for n in args.sections.split(",") if n.strip()}
    unknown = wanted - {s.__name__ for s in SECTIONS}
    if unknown:
        parser.error(f"unknown sections {sorted(unknown)}; known: {[s.__name__ for s in SECTIONS]}")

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
        if not wanted or section.__name__ in wanted:
            written += section(job)

    print(f"\nDone in {time.perf_counter() - t0:.1f} s. Outputs written:")
    for path in written:
        print(f"  {path}")
    print(f"  {user_dir}  (the isolated Blender user folder with the installed extension)")
    status = 0 if all(v for k, v in job.manifest.items() if k.endswith("_ok")) else 1
    if not blender_env.shutdown(env.bpy):
        blender_env.exit_process(status)  # this bpy module crashes in its own exit
    return status


if __name__ == "__main__":
    sys.exit(main())
