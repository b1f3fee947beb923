# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender (the ``bpy`` module) with an isolated user folder and the extension zip installed.

Used by the tests (``conftest.py``) and the demo (``scripts/main_job.py``)::

    from blender_env import start_blender
    env = start_blender(zip_path)        # before anything imports bpy
    bpy, tqlbo, addon = env.bpy, env.tqlbo, env.addon

What it does, in order:

1. Points ``BLENDER_USER_RESOURCES`` — and, so that a caller's environment cannot redirect part
   of it, ``BLENDER_USER_CONFIG``/``_SCRIPTS``/``_EXTENSIONS``/``_DATAFILES`` — at one fresh
   folder. Blender reads these once, when ``bpy`` is first imported, so this must come first.
   Nothing of the user's own Blender set-up (preferences, add-ons, startup file) is seen, and
   nothing is written outside the folder.
2. Imports ``bpy``. The factory preferences already hold the local repository ``user_default``
   (``<folder>/extensions/user_default``); installing from a file needs neither online access
   nor a remote repository.
3. Installs the zip exactly as a user would ("Install from Disk"):
   ``bpy.ops.extensions.package_install_files(filepath=ZIP, repo="user_default",
   enable_on_install=True)``. Blender unpacks the bundled wheel (no pip) into
   ``<folder>/extensions/.local/lib/python3.11/site-packages`` and enables the add-on as
   ``bl_ext.user_default.tq_laplacian``.
4. Puts that site-packages folder ahead of the interpreter's own, as Blender itself does at
   start-up (``addon_utils._initialize_extensions_site_packages``). When the folder is created
   during the session — a first install — Blender only *appends* it to ``sys.path``, so a
   ``tqlbo`` installed in the venv (the binding tests install one) would shadow the copy the
   extension shipped. ``check_shipped_tqlbo`` then proves the imported ``tqlbo`` is the shipped one.

Scene resets between tests must use ``bpy.ops.wm.read_homefile(use_empty=True)``:
``read_factory_settings`` also resets the preferences and so disables the extension.

Leaving: :func:`shutdown` disables the extension (its ``unregister`` removes every class,
handler and timer) and reports whether the interpreter's own exit is safe. It is not, in the
``bpy`` *module* before 5.0, whenever a ``PropertyGroup`` with an ``update=`` callback was ever
registered — ten lines of plain ``bpy`` reproduce it, no add-on needed::

    class G(bpy.types.PropertyGroup):
        b: bpy.props.BoolProperty(update=lambda self, context: None)
    bpy.utils.register_class(G)
    # bpy 4.5.15: the process hangs at exit (unless G is unregistered first)
    bpy.utils.unregister_class(G)
    # bpy 4.2.23: it still segfaults at exit
    # bpy 5.0.1: exits cleanly either way

The Blender *application* (``blender -b``) is unaffected. Callers that must exit with a status
(pytest, the demo) end with :func:`exit_process` on those versions.
"""

import contextlib
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass

import numpy as np

ADDON_ID = "tq_laplacian"
REPO = "user_default"
ADDON_MODULE = f"bl_ext.{REPO}.{ADDON_ID}"

_USER_VARS = ("CONFIG", "SCRIPTS", "EXTENSIONS", "DATAFILES")


class BlenderEnvError(RuntimeError):
    pass


@dataclass
class BlenderEnv:
    user_dir: str  # the isolated Blender user folder
    zip_path: str
    site_packages: str  # where Blender unpacked the bundled wheels
    bpy: object
    addon: object  # the add-on package, bl_ext.user_default.tq_laplacian
    tqlbo: object  # the native library as the extension shipped it


def isolate_user_folder(user_dir=None):
    """Point Blender's user folders at ``user_dir`` (default: a new temp folder). Before ``import bpy``."""
    if "bpy" in sys.modules:
        raise BlenderEnvError("bpy is already imported: the Blender user folder can no longer be redirected")
    user_dir = os.path.abspath(user_dir or tempfile.mkdtemp(prefix="tq-blender-user-"))
    os.makedirs(user_dir, exist_ok=True)
    os.environ["BLENDER_USER_RESOURCES"] = user_dir
    for var in _USER_VARS:
        os.environ[f"BLENDER_USER_{var}"] = os.path.join(user_dir, var.lower())
    return user_dir


def install_extension(bpy, zip_path):
    """Install and enable the extension zip in the ``user_default`` repository; return its module."""
    import addon_utils

    zip_path = os.path.abspath(zip_path)
    if not os.path.isfile(zip_path):
        raise BlenderEnvError(f"extension zip not found: {zip_path}")
    result = bpy.ops.extensions.package_install_files(filepath=zip_path, repo=REPO, enable_on_install=True)
    if result != {'FINISHED'}:
        raise BlenderEnvError(f"installing {zip_path} returned {result}")
    loaded_default, loaded_state = addon_utils.check(ADDON_MODULE)
    if not (loaded_default and loaded_state) or ADDON_MODULE not in bpy.context.preferences.addons:
        raise BlenderEnvError(
            f"{ADDON_MODULE} is not enabled after installing {zip_path} "
            f"(addon_utils.check -> {(loaded_default, loaded_state)}); see Blender's output above"
        )
    return sys.modules[ADDON_MODULE]


def extension_site_packages(bpy):
    """The folder Blender unpacks extensions' wheels into (for this Python version)."""
    return os.path.join(
        bpy.utils.user_resource('EXTENSIONS'),
        ".local",
        "lib",
        "python{}.{}".format(*sys.version_info[:2]),
        "site-packages",
    )


def prefer_extension_site_packages(site_packages):
    """Move ``site_packages`` ahead of the interpreter's site-packages in ``sys.path``."""
    import site

    if not os.path.isdir(site_packages):
        raise BlenderEnvError(f"{site_packages} does not exist: the extension's wheels were not unpacked")
    builtin = set(site.getsitepackages())
    while site_packages in sys.path:
        sys.path.remove(site_packages)
    index = next((i for i, p in enumerate(sys.path) if p in builtin), len(sys.path))
    sys.path.insert(index, site_packages)


def check_shipped_tqlbo(site_packages):
    """Import ``tqlbo`` and make sure it is the copy unpacked from the extension's wheel."""
    if "tqlbo" in sys.modules:
        mod = sys.modules["tqlbo"]
    else:
        import tqlbo as mod
    where = os.path.realpath(mod.__file__)
    if not where.startswith(os.path.realpath(site_packages) + os.sep):
        raise BlenderEnvError(f"tqlbo was imported from {where}, not from the extension's {site_packages}")
    return mod


def read_positions(mesh, dtype=np.float64):
    """(N, 3) vertex coordinates of a mesh in ``dtype`` (exact copies of the stored float32)."""
    buf = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", buf)
    return buf.reshape(-1, 3).astype(dtype, copy=False)


def write_positions(mesh, p):
    """Store (N, 3) coordinates (as float32) and tag the mesh for an update."""
    mesh.vertices.foreach_set("co", np.ascontiguousarray(p, dtype=np.float32).reshape(-1))
    mesh.update()


def read_topology(mesh):
    """``(corner_verts, face_offsets)`` int32 arrays in Blender's layout (offsets: faces + 1)."""
    cv = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", cv)
    fo = np.empty(len(mesh.polygons) + 1, dtype=np.int32)
    mesh.polygons.foreach_get("loop_start", fo[:-1])
    fo[-1] = len(mesh.loops)
    return cv, fo


def import_obj(path):
    """Import an OBJ file with Blender's importer (n-gons kept); return the new object, made active."""
    import bpy

    before = set(bpy.data.objects)
    if bpy.ops.wm.obj_import(filepath=path) != {'FINISHED'}:
        raise BlenderEnvError(f"OBJ import of {path} failed")
    new = [ob for ob in bpy.data.objects if ob not in before]
    if len(new) != 1:
        raise BlenderEnvError(f"importing {path} made {len(new)} objects, expected 1")
    obj = new[0]
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    return obj


def select_only(objs, active):
    """Select exactly ``objs`` (deselecting the rest of the view layer) and make ``active`` active
    — the context Ctrl+P and the parenting operators read."""
    import bpy

    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    for o in objs:
        o.select_set(True)
    bpy.context.view_layer.objects.active = active


def start_blender(zip_path, user_dir=None):
    """Isolate, import bpy, install + enable the zip, import the shipped tqlbo. Once per process."""
    user_dir = isolate_user_folder(user_dir)
    import bpy

    if os.path.realpath(bpy.utils.resource_path('USER')) != os.path.realpath(user_dir):
        raise BlenderEnvError(f"Blender's user folder is {bpy.utils.resource_path('USER')}, not {user_dir}")
    addon = install_extension(bpy, zip_path)
    site_packages = extension_site_packages(bpy)
    prefer_extension_site_packages(site_packages)
    tqlbo = check_shipped_tqlbo(site_packages)
    return BlenderEnv(user_dir, os.path.abspath(zip_path), site_packages, bpy, addon, tqlbo)


@contextlib.contextmanager
def bench_blender(root, zip_arg, out):
    """The benchmark scripts' Blender: ``out`` created, the extension zip (``zip_arg``, or the
    newest in ``root``'s dist/) installed and enabled in a temporary user folder, removed on the
    way out. Yields the :class:`BlenderEnv`."""
    zip_path = extension_zip(root, zip_arg)
    os.makedirs(out, exist_ok=True)
    user_dir = tempfile.mkdtemp(prefix="tq-bench-user-")
    try:
        yield start_blender(zip_path, user_dir)
    finally:
        shutil.rmtree(user_dir, ignore_errors=True)


def extension_zip(root, explicit=None):
    """``explicit``, or the newest ``dist/tq_laplacian-*.zip`` under ``root``; SystemExit
    naming what to do when there is none (for the benchmark scripts)."""
    import glob

    if explicit:
        return explicit
    zips = glob.glob(os.path.join(root, "dist", "tq_laplacian-*.zip"))
    if not zips:
        raise SystemExit("no extension zip: run scripts/build or pass --zip")
    return max(zips, key=os.path.getmtime)


def init_gpu(bpy, folder):
    """Headless Blender refuses the GPU module until a render has made a GPU context: render a
    tiny Workbench frame (into ``folder``) first. Returns the ``gpu`` module, or None when there
    is none even then."""
    scene = bpy.context.scene
    if scene.camera is None:
        cam = bpy.data.objects.new("GPU init camera", bpy.data.cameras.new("GPU init camera"))
        scene.collection.objects.link(cam)
        scene.camera = cam
    scene.render.engine = 'BLENDER_WORKBENCH'
    scene.render.resolution_x = scene.render.resolution_y = 8
    scene.render.filepath = os.path.join(str(folder), "gpu_init.png")
    bpy.ops.render.render(write_still=True)
    try:
        import gpu

        gpu.shader.from_builtin('UNIFORM_COLOR')
        return gpu
    except SystemError:
        return None


def shutdown(bpy):
    """Disable the extension (unregistering all it registered). Returns True when the interpreter
    may then exit normally, False when this ``bpy`` module crashes or hangs in its own exit (see
    the module docstring) and the caller should use :func:`exit_process`."""
    import addon_utils

    if ADDON_MODULE in bpy.context.preferences.addons:
        addon_utils.disable(ADDON_MODULE, default_set=True)
    return bpy.app.version >= (5, 0, 0)


def exit_process(status):
    """Flush and leave now, skipping the interpreter's exit handlers (bpy < 5.0's exit bug)."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(int(status))
