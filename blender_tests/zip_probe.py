# SPDX-License-Identifier: GPL-3.0-or-later
"""Install an extension zip into a fresh Blender and report, as JSON on the last line of stdout,
what the user would see: whether Blender installed and enabled it, and the add-on's diagnosis of
the native library. A separate process (``test_native_load.py`` runs it), so that the test
session's own Blender, with ``tqlbo`` imported, is not involved.

    python zip_probe.py ZIP USER_DIR

``tqlbo`` is importable only from Blender's extension site-packages (a copy installed in the
venv, as the binding tests leave, is hidden), as on a user's machine.
"""

import importlib.machinery
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import blender_env


def main(zip_path, user_dir):
    blender_env.isolate_user_folder(user_dir)
    import bpy

    bpy.app.debug_python = True  # Blender prints "Skipping wheel for other system" only then
    site = os.path.realpath(blender_env.extension_site_packages(bpy))

    class OnlyTheExtensionsTqlbo:
        @staticmethod
        def find_spec(name, path=None, target=None):
            if name != "tqlbo":
                return None
            spec = importlib.machinery.PathFinder.find_spec(name, path)
            if spec is None or not os.path.realpath(spec.origin).startswith(site + os.sep):
                raise ModuleNotFoundError("No module named 'tqlbo'", name="tqlbo")
            return spec

    sys.meta_path.insert(0, OnlyTheExtensionsTqlbo)
    report = {"installed": False, "enabled": False}
    try:
        result = bpy.ops.extensions.package_install_files(filepath=os.path.abspath(zip_path),
                                                          repo=blender_env.REPO, enable_on_install=True)
        report["installed"] = result == {'FINISHED'}
    except RuntimeError as ex:  # Blender's refusal, as an operator error
        report["refused"] = str(ex)
    addon = sys.modules.get(blender_env.ADDON_MODULE)
    if addon is not None and blender_env.ADDON_MODULE in bpy.context.preferences.addons:
        report["enabled"] = True
        native = sys.modules[blender_env.ADDON_MODULE + ".core.native"]
        report["problem"] = native.problem()
        diagnosis = native.diagnosis()
        report["cause"] = diagnosis.cause if diagnosis else None
        report["poll"] = bpy.ops.object.tq_check_mesh.poll()
    print(json.dumps(report))
    sys.stdout.flush()
    os._exit(0)  # bpy's own exit may hang in some versions (blender_env.exit_process)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
