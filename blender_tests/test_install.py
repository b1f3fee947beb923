# SPDX-License-Identifier: GPL-3.0-or-later
"""The shipped zip installs into the isolated user folder, enables, and brings its own tqlbo."""

import os
import tomllib
import zipfile

import blender_env
from support import ROOT


def _zip_manifest(zip_path):
    with zipfile.ZipFile(zip_path) as zf:
        return tomllib.loads(zf.read("blender_manifest.toml").decode("utf-8"))


def test_installed_in_isolated_user_folder(blender, bpy):
    expected = os.path.join(blender.user_dir, "extensions", blender_env.REPO, blender_env.ADDON_ID)
    assert os.path.realpath(os.path.dirname(blender.addon.__file__)) == os.path.realpath(expected)
    assert os.path.realpath(bpy.utils.user_resource('EXTENSIONS')).startswith(os.path.realpath(blender.user_dir))


def test_enabled(bpy):
    import addon_utils

    assert addon_utils.check(blender_env.ADDON_MODULE) == (True, True)
    assert blender_env.ADDON_MODULE in bpy.context.preferences.addons
    prefs = bpy.context.preferences.addons[blender_env.ADDON_MODULE].preferences
    assert prefs is not None and type(prefs).bl_idname == blender_env.ADDON_MODULE


def test_tqlbo_is_the_shipped_wheel(blender, tqlbo):
    assert os.path.realpath(tqlbo.__file__).startswith(os.path.realpath(blender.site_packages) + os.sep)
    assert tqlbo.KINDS == ("tqlbo", "cotan", "uniform", "polygon")
    assert issubclass(tqlbo.MeshError, ValueError)


def test_versions_match_manifest(blender, tqlbo):
    installed_dir = os.path.dirname(blender.addon.__file__)
    with open(os.path.join(installed_dir, "blender_manifest.toml"), "rb") as fh:
        installed = tomllib.load(fh)
    shipped = _zip_manifest(blender.zip_path)
    assert installed["version"] == shipped["version"] == tqlbo.__version__
    assert installed["id"] == blender_env.ADDON_ID
    # The manifest lists exactly the wheel that is in the zip, and that wheel is tqlbo's version.
    (wheel,) = installed["wheels"]
    assert os.path.basename(wheel).startswith(f"tqlbo-{tqlbo.__version__}-")
    with zipfile.ZipFile(blender.zip_path) as zf:
        assert [n for n in zf.namelist() if n.endswith(".whl")] == [wheel.removeprefix("./")]


def test_source_manifest_matches_the_zip(blender):
    """scripts/build syncs the source manifest to the wheel it builds (a stale zip fails here)."""
    with open(os.path.join(ROOT, "addon", "blender_manifest.toml"), "rb") as fh:
        source = tomllib.load(fh)
    assert source == _zip_manifest(blender.zip_path)


def test_operator_and_menus_registered(bpy, blender):
    assert hasattr(bpy.types, "OBJECT_OT_tq_check_mesh")
    assert bpy.ops.object.tq_check_mesh.get_rna_type().name == "TQ Laplacian: Check Mesh"
    assert hasattr(bpy.types, "VIEW3D_MT_tq_laplacian")
    menu_func = blender.addon.ui.menus.menu_func
    for parent in ("VIEW3D_MT_object", "VIEW3D_MT_edit_mesh"):
        assert menu_func in getattr(bpy.types, parent)._dyn_ui_initialize(), f"no TQ Laplacian entry in {parent}"


def test_disable_unregisters_everything_and_enable_restores(bpy, blender):
    """unregister() must remove what register() added, in reverse order, without errors."""
    import addon_utils

    parents = [getattr(bpy.types, p) for p in ("VIEW3D_MT_object", "VIEW3D_MT_edit_mesh")]
    menu_func = blender.addon.ui.menus.menu_func
    addon_utils.disable(blender_env.ADDON_MODULE, default_set=True, handle_error=_raise)
    try:
        assert not hasattr(bpy.types, "OBJECT_OT_tq_check_mesh")
        assert not hasattr(bpy.types, "VIEW3D_MT_tq_laplacian")
        for parent in parents:
            assert menu_func not in parent._dyn_ui_initialize()
    finally:
        addon_utils.enable(blender_env.ADDON_MODULE, default_set=True, handle_error=_raise)
    assert hasattr(bpy.types, "OBJECT_OT_tq_check_mesh")
    assert addon_utils.check(blender_env.ADDON_MODULE) == (True, True)


def _raise(ex):
    raise ex
