# SPDX-License-Identifier: GPL-3.0-or-later
"""The shipped zip installs into the isolated user folder, enables, and brings its own tqlbo."""

import os
import tomllib
import zipfile

import blender_env
import pytest
from support import ROOT


def _zip_manifest(zip_path):
    with zipfile.ZipFile(zip_path) as zf:
        return tomllib.loads(zf.read("blender_manifest.toml").decode("utf-8"))


#: Blender's platform name of each wheel tag the project builds (scripts/_cross.sh).
PLATFORM_OF_TAG = {
    "manylinux_2_28_x86_64": "linux-x64",
    "win_amd64": "windows-x64",
    "win_arm64": "windows-arm64",
    "macosx_11_0_arm64": "macos-arm64",
    "macosx_11_0_x86_64": "macos-x64",
}


def _tag(wheel):
    return os.path.basename(wheel)[: -len(".whl")].split("-")[-1]


def _linux_wheel(zip_path):
    """The zip's wheel for this machine (Linux x86-64): the one these tests load. The zip of
    ``scripts/build`` has only it; that of ``scripts/build --platforms all`` has every platform's."""
    (wheel,) = [w for w in _zip_manifest(zip_path)["wheels"] if _tag(w) == "manylinux_2_28_x86_64"]
    return wheel.removeprefix("./")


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
    # The manifest lists exactly the wheels that are in the zip, one per platform it names, each of
    # tqlbo's version.
    wheels = installed["wheels"]
    assert all(os.path.basename(w).startswith(f"tqlbo-{tqlbo.__version__}-cp311-abi3-") for w in wheels), wheels
    assert [PLATFORM_OF_TAG[_tag(w)] for w in wheels] == installed["platforms"]
    with zipfile.ZipFile(blender.zip_path) as zf:
        assert sorted(n for n in zf.namelist() if n.endswith(".whl")) == sorted(w.removeprefix("./") for w in wheels)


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


# --- licences, manifest fit (issue 13) ------------------------------------------------------------

NOTICE = "THIRD_PARTY_LICENSES.md"


def test_zip_carries_the_licences(blender):
    """The GPL and the third-party notice sit at the top of the zip, and inside the wheel."""
    with open(os.path.join(ROOT, "rust", "tqlbo-py", NOTICE), encoding="utf-8") as fh:
        notice = fh.read()
    with open(os.path.join(ROOT, "LICENSE"), encoding="utf-8") as fh:
        gpl = fh.read()
    with zipfile.ZipFile(blender.zip_path) as zf:
        assert zf.read(NOTICE).decode("utf-8") == notice
        assert zf.read("LICENSE").decode("utf-8") == gpl
        for wheel in [n for n in zf.namelist() if n.endswith(".whl")]:  # every platform's
            with zf.open(wheel) as wf, zipfile.ZipFile(wf) as whl:
                names = whl.namelist()
                (licensed,) = [n for n in names if n.endswith(f".dist-info/licenses/{NOTICE}")]
                assert whl.read(licensed).decode("utf-8") == notice, wheel
                assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names), wheel
    installed = os.path.dirname(blender.addon.__file__)
    assert os.path.isfile(os.path.join(installed, NOTICE))
    for crate in ("faer", "rayon", "pyo3", "numpy"):
        assert f"\n| {crate} | " in notice, f"{crate} is not in the notice"


def test_wheel_is_manylinux_2_28(blender):
    assert _linux_wheel(blender.zip_path).endswith("-cp311-abi3-manylinux_2_28_x86_64.whl")


def test_wheel_asks_for_no_glibc_newer_than_2_28(blender):
    """The tag is not just a name: the module's symbol versions (the ``GLIBC_2.X`` strings the
    dynamic loader checks, in ``.dynstr``) go no higher than 2.28 — what ``auditwheel show`` in
    scripts/build reads too. A plain ``maturin build`` on this machine asks for GLIBC_2.34."""
    import re

    with zipfile.ZipFile(blender.zip_path) as zf:
        with zf.open(_linux_wheel(blender.zip_path)) as wf, zipfile.ZipFile(wf) as whl:
            names = whl.namelist()
            (so,) = [n for n in names if n.startswith("tqlbo/_native") and n.endswith(".so")]
            binary = whl.read(so)
    assert binary[:4] == b"\x7fELF"
    versions = {tuple(int(x) for x in m.split(b".")) for m in re.findall(rb"GLIBC_(2\.\d+(?:\.\d+)?)\x00", binary)}
    assert (2, 2, 5) in versions, sorted(versions)  # found at all: x86-64's base version
    assert max(versions) <= (2, 28), sorted(versions)
    # PEP 561: the stubs and the marker that makes type checkers read them.
    assert {"tqlbo/py.typed", "tqlbo/_native.pyi"} <= set(names)


def _blender_tags(bpy):
    """Blender's list of add-on tags (the ones extensions.blender.org accepts)."""
    import pytest

    try:
        from _bpy_internal.extensions import tags
    except ImportError:  # older bpy keep no list of their own
        pytest.skip(f"bpy {bpy.app.version_string} has no _bpy_internal.extensions.tags")
    return tags.addons


def test_manifest_fits_the_platform(bpy, blender):
    """What extensions.blender.org's review looks at: tags, tagline, no invented contacts."""
    import importlib.util

    manifest = _zip_manifest(blender.zip_path)
    assert set(manifest["tags"]) <= _blender_tags(bpy), set(manifest["tags"]) - _blender_tags(bpy)
    assert {"Mesh", "Modeling", "Sculpt", "Rigging"} <= set(manifest["tags"])
    # Blender's own validation rules for the tagline (blender_ext.py, strict mode).
    cli = glob_cli(bpy)
    spec = importlib.util.spec_from_file_location("tq_blender_ext", cli)
    ext = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ext)
    assert ext.pkg_manifest_validate_field_tagline(manifest["tagline"], True) is None
    assert ext.pkg_manifest_validate_field_copyright(manifest["copyright"], True) is None
    assert "website" not in manifest and "permissions" not in manifest
    assert "<" not in manifest["maintainer"] and "@" not in manifest["maintainer"]
    # The platforms are those of the wheels (scripts/sync_manifest.py), Linux x86-64 always.
    assert manifest["platforms"] == [PLATFORM_OF_TAG[_tag(w)] for w in manifest["wheels"]]
    assert manifest["platforms"][0] == "linux-x64"
    assert manifest["copyright"][0].endswith(" TQ Laplacian developers")
    assert any("faer" in c for c in manifest["copyright"]) and any("pyo3" in c for c in manifest["copyright"])


def glob_cli(bpy):
    """Blender's extension command-line tool, as this bpy ships it."""
    cli = os.path.join(bpy.utils.system_resource('SCRIPTS'), "addons_core", "bl_pkg", "cli", "blender_ext.py")
    assert os.path.isfile(cli), cli
    return cli


def test_blender_ext_validate_passes(bpy, blender, tmp_path):
    """``blender_ext.py validate`` of the bpy running the tests (5.0, and 4.2 / 4.5 under
    ``scripts/test --all-bpy``) accepts the shipped zip; the same zip with a tagline that breaks
    Blender's rules is refused, so the verdict is really read."""
    import subprocess
    import sys

    def validate(path):
        r = subprocess.run([sys.executable, glob_cli(bpy), "validate", str(path)], capture_output=True, text=True,
                           timeout=300, check=False)
        return r.returncode, r.stdout + r.stderr

    rc, out = validate(blender.zip_path)
    assert rc == 0 and "Success parsing TOML" in out and "ERROR" not in out, out

    broken = tmp_path / "broken.zip"
    with zipfile.ZipFile(blender.zip_path) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "blender_manifest.toml":
                text = data.decode("utf-8")
                tagline = _zip_manifest(blender.zip_path)["tagline"]
                data = text.replace(f'tagline = "{tagline}"', 'tagline = "Ends with a full stop."').encode("utf-8")
                assert data != text.encode("utf-8")
            dst.writestr(item, data)
    rc, out = validate(broken)
    assert rc != 0 and "ERROR" in out, out
    assert "tagline" in out, out


# --- every platform's wheel, as Blender picks it (issue 20) -----------------------------------------

#: ``sysconfig.get_platform()`` on each platform Blender ships on (what Blender's installer compares
#: the wheel tags with), for the platforms the project builds.
SYSCONFIG_PLATFORM = {
    "linux-x64": "linux-x86_64",
    "windows-x64": "win-amd64",
    "windows-arm64": "win-arm64",
    "macos-arm64": "macosx-11.0-arm64",
    "macos-x64": "macosx-10.13-x86_64",
}


@pytest.mark.parametrize("platform", sorted(SYSCONFIG_PLATFORM))
def test_blender_installs_one_wheel_per_platform(blender, monkeypatch, platform):
    """Blender's own wheel filter (bl_pkg's ``_extensions_wheel_filter_for_this_system``, which the
    installer runs with ``sysconfig.get_platform()``) picks exactly the wheel of each platform the
    zip names, and none for the others — so one zip with every wheel installs everywhere."""
    import sysconfig

    from bl_pkg import bl_extension_ops

    manifest = _zip_manifest(blender.zip_path)
    monkeypatch.setattr(sysconfig, "get_platform", lambda: SYSCONFIG_PLATFORM[platform])
    picked = bl_extension_ops._extensions_wheel_filter_for_this_system(manifest["wheels"])
    if platform in manifest["platforms"]:
        assert [PLATFORM_OF_TAG[_tag(w)] for w in picked] == [platform], picked
    else:
        assert picked == [], picked
