# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests that run inside real Blender (the ``bpy`` module) against the shipped extension zip.

The zip is ``$TQ_EXTENSION_ZIP`` when set (``scripts/test`` sets it), otherwise ``scripts/build``
is run to make ``dist/tq_laplacian-*.zip``. It is installed once per session into an isolated
Blender user folder (see ``blender_env.py``); tests reach the add-on's modules through the
installed package ``bl_ext.user_default.tq_laplacian``, never through the source tree.
"""

import importlib
import os
import shutil
import subprocess
import sys
import tempfile

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import blender_env  # noqa: E402
from support import MODEL_FILES, MODELS_DIR, ROOT  # noqa: E402

# Redirect Blender's user folders now, before any test module can import bpy.
_OWN_USER_DIR = "TQ_BLENDER_USER_DIR" not in os.environ
USER_DIR = blender_env.isolate_user_folder(
    os.environ.get("TQ_BLENDER_USER_DIR") or tempfile.mkdtemp(prefix="tq-blender-user-")
)


# --- Blender session -------------------------------------------------------------------------

# False once the session has used a bpy module whose own exit crashes (see blender_env).
_EXIT_IS_SAFE = True
_EXIT_STATUS = 0


def _extension_zip():
    zip_path = os.environ.get("TQ_EXTENSION_ZIP")
    if zip_path:
        return zip_path
    build = subprocess.run(
        ["bash", os.path.join(ROOT, "scripts", "build")], stdout=subprocess.PIPE, text=True, check=False
    )
    if build.returncode != 0:
        pytest.exit(f"scripts/build failed (exit {build.returncode}); set TQ_EXTENSION_ZIP to use a built zip", 3)
    return build.stdout.strip().splitlines()[-1]


@pytest.fixture(scope="session")
def blender():
    """The isolated Blender with the extension zip installed and enabled (a BlenderEnv)."""
    try:
        env = blender_env.start_blender(_extension_zip(), USER_DIR)
    except blender_env.BlenderEnvError as ex:
        pytest.exit(f"could not install the extension: {ex}", 3)
    yield env
    # Unregistering must work (an add-on that cannot be disabled is a bug) and leaves nothing
    # behind: every TQ class, handler and timer is gone.
    global _EXIT_IS_SAFE
    _EXIT_IS_SAFE = blender_env.shutdown(env.bpy)
    leftovers = _registered_leftovers(env.bpy)
    assert not leftovers, f"still registered after disabling the extension: {leftovers}"


def _registered_leftovers(bpy):
    handlers = [
        f"{name}:{fn.__module__}.{fn.__name__}"
        for name in dir(bpy.app.handlers)
        if not name.startswith("_") and isinstance(getattr(bpy.app.handlers, name), list)
        for fn in getattr(bpy.app.handlers, name)
        if getattr(fn, "__module__", "").startswith(blender_env.ADDON_MODULE)
    ]
    classes = [name for name in dir(bpy.types) if name.startswith(("TQ", "OBJECT_OT_tq", "SCULPT_OT_tq", "DATA_PT_tq"))]
    props = [name for name in ("tq_smooth_stack", "tq_deform") if hasattr(bpy.types.Object, name)]
    return handlers + classes + props


@pytest.fixture(scope="session")
def bpy(blender):
    return blender.bpy


@pytest.fixture(scope="session")
def tqlbo(blender):
    return blender.tqlbo


@pytest.fixture(scope="session")
def addon_module(blender):
    """``addon_module("core.mesh_io")`` -> that module of the *installed* add-on."""

    def get(name):
        return importlib.import_module(f"{blender_env.ADDON_MODULE}.{name}")

    return get


@pytest.fixture(autouse=True)
def empty_scene(bpy):
    """Every test starts from an empty file. ``read_homefile`` keeps the preferences, so the
    extension stays enabled (``read_factory_settings`` would disable it)."""
    bpy.ops.wm.read_homefile(use_empty=True)
    assert blender_env.ADDON_MODULE in bpy.context.preferences.addons, "the extension got disabled"


@pytest.fixture
def run_op(capfd):
    """``run_op(op, **props) -> (result, reports)``: call an operator, capturing what it reported.

    In background mode Blender prints reports to stdout ("Info: ...", "Warning: ...") and a
    ``bpy.ops`` call raises ``RuntimeError("Error: ...")`` when the operator reports an error.
    """

    def run(op, **props):
        capfd.readouterr()
        result = op(**props)
        reports = [
            line for line in capfd.readouterr().out.splitlines() if line.startswith(("Info:", "Warning:", "Error:"))
        ]
        return result, reports

    return run


def pytest_report_header(config):
    return [f"blender user folder: {USER_DIR}", f"models: {MODELS_DIR} ({len(MODEL_FILES)} files)"]


def pytest_sessionfinish(session, exitstatus):
    global _EXIT_STATUS
    _EXIT_STATUS = exitstatus


def pytest_unconfigure(config):
    if _OWN_USER_DIR:
        shutil.rmtree(USER_DIR, ignore_errors=True)
    if not _EXIT_IS_SAFE:
        blender_env.exit_process(_EXIT_STATUS)
