# SPDX-License-Identifier: GPL-3.0-or-later
"""A damaged or unsupported install: the add-on names the cause and what to do (core/native.py).

The failures are simulated: :func:`native.diagnose` is pure Python and takes the host's facts and
the install's state as arguments; inside Blender the import itself is made to fail (monkeypatched)
and every operator's ``poll`` and the preferences panel must then give the diagnosis.
"""

import os
import re
import shutil
import sys
import tomllib

import blender_env
import pytest
from support import ROOT, new_mesh_object


@pytest.fixture()
def native(addon_module):
    return addon_module("core.native")


def _shipped_wheel():
    """The manifest's wheel for this machine (Linux x86-64; the zip may list other platforms' too)."""
    with open(os.path.join(ROOT, "addon", "blender_manifest.toml"), "rb") as fh:
        (wheel,) = [w for w in tomllib.load(fh)["wheels"] if w.endswith("_x86_64.whl") and "linux" in w]
    return wheel


def _host(native, system="linux", machine="x86_64", libc="glibc 2.36", python=(3, 11)):
    return native.Host(system, machine, libc, python)


def _diagnose(native, error=None, addon_dir=None, find_spec=lambda name: object(), wheels=None, **host):
    error = error or ImportError("simulated")
    return native.diagnose(error, _host(native, **host), addon_dir=addon_dir or native.ADDON_DIR,
                           find_spec=find_spec, wheels=wheels)


# --- the wheel's tag ------------------------------------------------------------------------------


def test_shipped_wheel_needs_glibc_2_28_at_most(native):
    """The wheel the extension ships runs on Blender's own Linux floor (glibc 2.28)."""
    needs = native.wheel_needs(_shipped_wheel())
    assert (needs.system, needs.arch, needs.python) == ("linux", "x86_64", (3, 11))
    assert needs.glibc is not None and needs.glibc <= (2, 28)


@pytest.mark.parametrize(
    "name, expected",
    [
        ("tqlbo-0.1.0-cp311-abi3-manylinux_2_28_x86_64.whl", ("linux", "x86_64", (2, 28), (3, 11))),
        ("tqlbo-0.1.0-cp311-abi3-manylinux2014_aarch64.whl", ("linux", "aarch64", (2, 17), (3, 11))),
        ("tqlbo-0.1.0-cp311-abi3-win_amd64.whl", ("win32", "x86_64", None, (3, 11))),
        ("tqlbo-0.1.0-cp312-abi3-macosx_11_0_arm64.whl", ("darwin", "aarch64", None, (3, 12))),
    ],
)
def test_wheel_needs_parses_tags(native, name, expected):
    n = native.wheel_needs(name)
    assert (n.system, n.arch, n.glibc, n.python) == expected


def test_this_host_satisfies_the_wheel(native):
    """The host facts are read the way diagnose() reads them, and this machine passes."""
    host = native.host()
    assert host.system == "linux" and host.machine == "x86_64"
    assert host.libc.startswith("glibc ")
    need = native.wheel_needs(_shipped_wheel())
    assert native._version(host.libc) >= need.glibc
    assert host.python >= need.python


# --- each cause, simulated ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "system, machine, here, zip_name",
    [("win32", "AMD64", "Windows x86-64", "windows-x64 (tq_laplacian-<version>-windows_x64.zip)"),
     ("win32", "ARM64", "Windows ARM64", "windows-arm64 (tq_laplacian-<version>-windows_arm64.zip)"),
     ("darwin", "arm64", "macOS ARM64", "macos-arm64 (tq_laplacian-<version>-macos_arm64.zip)"),
     ("linux", "aarch64", "Linux ARM64", None)],
)
def test_unsupported_platform(native, system, machine, here, zip_name):
    """A zip for Linux only (the default build, or the linux_x64 one of the per-platform zips) on
    another machine: the remedy names the zip for that machine where the project builds one."""
    linux_only = ["./wheels/tqlbo-0.1.0-cp311-abi3-manylinux_2_28_x86_64.whl"]
    d = _diagnose(native, system=system, machine=machine, libc="", wheels=linux_only)
    assert d.cause == f"TQ Laplacian's native library is built for Linux x86-64 only; this Blender runs on {here}"
    if zip_name:
        assert d.remedy == (f"install the extension zip for {zip_name} or the one for all platforms "
                            "(tq_laplacian-<version>.zip)")
    else:
        assert "supported platform" in d.remedy


ALL_WHEELS = [f"./wheels/tqlbo-0.1.0-cp311-abi3-{tag}.whl"
              for tag in ("manylinux_2_28_x86_64", "win_amd64", "win_arm64", "macosx_11_0_arm64", "macosx_11_0_x86_64")]


def test_windows_x64_zip_on_windows_on_arm(native):
    """The windows_x64 zip on a Windows ARM64 Blender (4.4+): Blender skips the win_amd64 wheel
    (its tag is not win_arm64); the cause is the CPU and the remedy the ARM64 zip."""
    d = _diagnose(native, system="win32", machine="ARM64", libc="",
                  wheels=["./wheels/tqlbo-0.1.0-cp311-abi3-win_amd64.whl"])
    assert d.cause == "TQ Laplacian's native library is built for Windows x86-64 only; this Blender runs on Windows ARM64"
    assert d.remedy.startswith("install the extension zip for windows-arm64 (tq_laplacian-<version>-windows_arm64.zip)")


def test_apple_silicon_zip_on_an_intel_mac(native):
    """The macos_arm64 zip on an Intel Mac (or an Intel Blender under Rosetta): Blender skips the
    wheel ("Skipping wheel for other system") and the import fails; the cause is the CPU."""
    d = _diagnose(native, system="darwin", machine="x86_64", libc="",
                  wheels=["./wheels/tqlbo-0.1.0-cp311-abi3-macosx_11_0_arm64.whl"])
    assert d.cause == "TQ Laplacian's native library is built for macOS ARM64 only; this Blender runs on macOS x86-64"
    assert d.remedy.startswith("install the extension zip for macos-x64 (tq_laplacian-<version>-macos_x64.zip)")
    assert "Rosetta" in d.remedy


#: The Windows and macOS loaders' own words (what their ImportError says), with the host, the
#: cause expected (its start) and what the remedy must name.
LOADER_WORDS = {
    # An arm64 library copied by hand onto an Intel Mac: dyld names both CPUs.
    "apple_silicon_binary_on_an_intel_mac": (
        "dlopen(/Users/a/Library/Application Support/Blender/4.2/extensions/.local/lib/python3.11/site-packages/"
        "tqlbo/_native.abi3.so, 0x0002): tried: '...' (mach-o file, but is an incompatible architecture (have "
        "'arm64', need 'x86_64'))",
        ("darwin", "x86_64"),
        "macOS refused TQ Laplacian's native library: it is built for arm64, this Blender runs on x86_64",
        ("macos-x64", "Rosetta")),
    "windows_binary_for_another_cpu": (
        "DLL load failed while importing _native: %1 is not a valid Win32 application.",
        ("win32", "AMD64"),
        "Windows refused TQ Laplacian's native library as built for another CPU than this Windows x86-64 "
        '("not a valid Win32 application")',
        ("install the extension zip for windows-x64",)),
    # python3.dll missing next to Blender, or a system DLL: Windows says only "DLL load failed".
    "windows_dll_load_failed": (
        "DLL load failed while importing _native: The specified module could not be found.",
        ("win32", "AMD64"),
        "Windows could not load TQ Laplacian's native library (\"DLL load failed\"): a DLL it needs is missing "
        "(python3.dll",
        ("python3.dll", "quarantine")),
    "windows_blocked_by_an_antivirus": (
        "DLL load failed while importing _native: An Application Control policy has blocked this file.",
        ("win32", "AMD64"),
        "Windows blocked TQ Laplacian's native library (_native.pyd)",
        ("antivirus",)),
    # A zip unpacked by Archive Utility from a download keeps Gatekeeper's quarantine attribute.
    "macos_quarantine": (
        "dlopen(.../tqlbo/_native.abi3.so, 0x0002): tried: '.../_native.abi3.so' (code signature in <1F2E> "
        "'.../_native.abi3.so' not valid for use in process: library load disallowed by system policy)",
        ("darwin", "arm64"),
        "macOS (Gatekeeper) refused TQ Laplacian's native library: the downloaded zip left the quarantine "
        "attribute on it",
        ("xattr -dr com.apple.quarantine",)),
}


@pytest.mark.parametrize("case", sorted(LOADER_WORDS))
def test_the_loaders_own_words_name_the_cause(native, case):
    text, (system, machine), cause, remedy_words = LOADER_WORDS[case]
    d = _diagnose(native, ImportError(text), system=system, machine=machine, libc="", wheels=ALL_WHEELS)
    assert d.cause.startswith(cause), d.cause
    for word in remedy_words:
        assert word in d.remedy, (word, d.remedy)
    assert text in d.detail


def test_loader_words_of_one_system_are_not_read_on_another(native):
    """A Linux error that happens to say "policy" is not a Windows or macOS diagnosis."""
    d = _diagnose(native, ImportError("DLL load failed: blocked by policy"), wheels=ALL_WHEELS)
    assert d.cause == "the native library 'tqlbo' could not be loaded (ImportError: DLL load failed: blocked by policy)"


def test_split_platform_manifest_names_its_own_wheel(native, tmp_path):
    """A per-platform zip's manifest keeps every wheel at the top and its own in [build.generated]."""
    listed = ", ".join(f'"{w}"' for w in ALL_WHEELS)
    (tmp_path / "blender_manifest.toml").write_text(
        f'schema_version = "1.0.0"\nwheels = [{listed}]\n\n[build.generated]\nplatforms = ["windows-x64"]\n'
        f'wheels = ["{ALL_WHEELS[1]}"]\n', encoding="utf-8")
    assert native.manifest_wheels(str(tmp_path)) == [ALL_WHEELS[1]]
    d = _diagnose(native, addon_dir=str(tmp_path), wheels=None, system="win32", machine="AMD64", libc="")
    assert d.cause == ("the extension is incomplete: tqlbo-0.1.0-cp311-abi3-win_amd64.whl is missing from "
                       f"{tmp_path}")


def test_python_too_old(native):
    d = _diagnose(native, python=(3, 10))
    assert d.cause == "TQ Laplacian's native library needs Python 3.11 or newer; this Blender runs Python 3.10"
    assert "Blender 4.2 or newer" in d.remedy


@pytest.mark.parametrize("libc", ["glibc 2.17", "glibc 2.27"])
def test_glibc_too_old(native, libc):
    error = ImportError("/lib64/libc.so.6: version `GLIBC_2.28' not found (required by _native.abi3.so)")
    d = _diagnose(native, error, libc=libc)
    version = libc.split()[1]
    assert d.cause == (f"this system's glibc {version} is too old: TQ Laplacian's native library needs "
                       "glibc 2.28 or newer")
    assert "glibc 2.28 or newer" in d.remedy and "Rocky" in d.remedy
    assert "GLIBC_2.28' not found" in d.detail


def test_glibc_too_old_seen_only_in_the_error(native):
    """No readable glibc version, but the loader said which symbol version is missing."""
    error = ImportError("version `GLIBC_2.28' not found (required by .../tqlbo/_native.abi3.so)")
    d = _diagnose(native, error, libc="glibc")
    assert d.cause == "this system's glibc is too old: TQ Laplacian's native library needs the GLIBC_2.28 symbols"


def test_not_glibc(native):
    d = _diagnose(native, libc="musl 1.2.4")
    assert d.cause == "TQ Laplacian's native library needs glibc 2.28 or newer; this system's C library is musl 1.2.4"


def test_glibc_at_the_floor_is_not_blamed(native):
    d = _diagnose(native, ImportError("boom"), libc="glibc 2.28")
    assert d.cause == "the native library 'tqlbo' could not be loaded (ImportError: boom)"


def test_wheel_missing_from_the_extension_folder(native, tmp_path):
    shutil.copy(os.path.join(native.ADDON_DIR, "blender_manifest.toml"), tmp_path)
    d = _diagnose(native, addon_dir=str(tmp_path))
    wheel = os.path.basename(_shipped_wheel())
    assert d.cause == f"the extension is incomplete: {wheel} is missing from {tmp_path}"
    assert "Install from Disk" in d.remedy


def test_manifest_without_wheels(native, tmp_path):
    d = _diagnose(native, addon_dir=str(tmp_path))
    assert d.cause == f"the extension is incomplete: its manifest in {tmp_path} lists no wheel"


def test_not_unpacked_into_site_packages(native):
    d = _diagnose(native, ImportError("No module named 'tqlbo'"), find_spec=lambda name: None)
    assert d.cause.startswith("the native library 'tqlbo' is not installed in Blender's extension site-packages")
    assert d.remedy.startswith("disable and re-enable the extension")


def test_other_import_errors_are_quoted(native):
    d = _diagnose(native, ImportError("numpy.core.multiarray failed to import"))
    assert d.cause == "the native library 'tqlbo' could not be loaded (ImportError: numpy.core.multiarray failed to import)"


def test_installed_extension_is_complete(native):
    """The real install: the shipped wheel is where the manifest says (diagnose() relies on it)."""
    wheels = native.manifest_wheels()
    assert _shipped_wheel() in wheels
    for wheel in wheels:
        assert os.path.isfile(os.path.join(native.ADDON_DIR, wheel)), wheel


# --- inside Blender: operators and preferences ------------------------------------------------------


@pytest.fixture()
def broken(native, monkeypatch):
    """Make ``import tqlbo`` fail as on a glibc 2.17 system, with a fresh load state."""

    def fail():
        raise ImportError("/lib64/libc.so.6: version `GLIBC_2.28' not found (required by _native.abi3.so)")

    for name in ("_module", "_error", "_diagnosis"):
        monkeypatch.setattr(native, name, None)
    monkeypatch.setattr(native, "_import_tqlbo", fail)
    monkeypatch.setattr(native, "host", lambda: _host(native, libc="glibc 2.17"))
    yield native
    native.reset()  # the next load() imports the real tqlbo again (cached in sys.modules)


def _snapshot_operators():
    import json

    with open(os.path.join(os.path.dirname(__file__), "rna_snapshot.json"), encoding="utf-8") as fh:
        return sorted(k for k in json.load(fh) if "." in k)


# Operators whose poll does not ask for the native library, with the reason.
NATIVE_FREE = {
    # 'INTERNAL': records the cursor for the brush circle and passes the event on; no mesh, no tqlbo.
    "sculpt.tq_enhance_hover",
}
# Operators whose poll needs a 3D Viewport (none exists headless): their poll is called on the
# class with the context's area stood in for, after every other condition is met.
NEEDS_VIEWPORT = {"sculpt.tq_enhance_stroke"}


def _armature_active(bpy, mesh):
    """Ctrl+P's context for Parent with TQ Weights: the mesh selected, an armature active."""
    rig = bpy.data.objects.new("rig", bpy.data.armatures.new("rig"))
    bpy.context.collection.objects.link(rig)
    mesh.select_set(True)
    rig.select_set(True)
    bpy.context.view_layer.objects.active = rig


# Operators that need more than an active mesh before they ask for the library.
CONTEXTS = {"object.tq_parent_weights": _armature_active}


def test_the_poll_list_is_every_operator(bpy):
    """The poll test below takes its operators from rna_snapshot.json (which test_addon_layout keeps
    equal to what is registered): a new operator is in it unless listed as not needing tqlbo."""
    ops = set(_snapshot_operators())
    registered = {f"{mod}.{name}" for mod in ("object", "sculpt", "mesh", "wm", "view3d")
                  for name in dir(getattr(bpy.ops, mod)) if name.startswith("tq_")}
    assert registered == ops, registered ^ ops
    assert NATIVE_FREE | NEEDS_VIEWPORT <= ops


@pytest.mark.parametrize("idname", [op for op in _snapshot_operators() if op not in NATIVE_FREE])
def test_every_operator_poll_says_what_is_wrong(bpy, broken, idname):
    """With a mesh active in the operator's mode (what poll checks before the library; the
    operators of ``CONTEXTS`` get their own context), poll fails and its message is the
    diagnosis: the greyed-out button's tooltip says why."""
    mesh = new_mesh_object("quad", [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], [], [(0, 1, 2, 3)])
    if idname in CONTEXTS:
        CONTEXTS[idname](bpy, mesh)
    sculpt = idname.startswith("sculpt.")
    if sculpt:
        bpy.ops.object.mode_set(mode='SCULPT')
    expected = r"this system's glibc 2\.17 is too old.*glibc 2\.28 or newer"
    module, name = idname.split(".")
    try:
        if idname in NEEDS_VIEWPORT:
            cls = getattr(bpy.types, f"{module.upper()}_OT_{name}")
            messages = []
            with pytest.MonkeyPatch.context() as mp:
                mp.setattr(cls, "poll_message_set", classmethod(lambda c, text: messages.append(text)), raising=False)
                assert not cls.poll(_ViewportContext(bpy.context))
            assert len(messages) == 1 and re.search(expected, messages[0]), messages
        else:
            op = getattr(getattr(bpy.ops, module), name)
            assert not op.poll()
            with pytest.raises(RuntimeError, match=expected):
                op()
    finally:
        if sculpt:
            bpy.ops.object.mode_set(mode='OBJECT')


class _ViewportContext:
    """``bpy.context`` as a 3D Viewport's operator sees it (only ``area`` differs)."""

    def __init__(self, context):
        self._context = context
        self.area = type("Area", (), {"type": 'VIEW_3D'})()

    def __getattr__(self, name):
        return getattr(self._context, name)


def test_load_is_tried_once_and_reports(broken):
    calls = []
    real = broken._import_tqlbo
    broken._import_tqlbo = lambda: (calls.append(1), real())[1]
    for _ in range(3):
        with pytest.raises(broken.NativeUnavailable) as info:
            broken.load()
    assert len(calls) == 1
    assert str(info.value) == (
        "TQ Laplacian: this system's glibc 2.17 is too old: TQ Laplacian's native library needs glibc 2.28 or "
        "newer. To fix: run Blender on a Linux with glibc 2.28 or newer (e.g. RHEL/Rocky/Alma 8, Debian 10, "
        "Ubuntu 20.04 or later)")
    assert broken.problem() == str(info.value) == broken.status()
    assert not broken.available()


class _Layout:
    """Records what a panel's draw() puts on it."""

    def __init__(self, labels):
        self.labels = labels

    def label(self, text="", icon='NONE'):
        self.labels.append((text, icon))

    def box(self):
        return self


def _draw_preferences(bpy):
    prefs = bpy.context.preferences.addons[blender_env.ADDON_MODULE].preferences
    labels = []
    fake = type("FakePrefs", (), {"layout": _Layout(labels)})()
    type(prefs).draw(fake, bpy.context)
    return labels


def test_preferences_show_the_problem(bpy, broken):
    labels = _draw_preferences(bpy)
    text = " ".join(t for t, _ in labels)
    assert labels[0] == ("The native library could not be loaded", 'ERROR')
    assert "Cause: this system's glibc 2.17 is too old" in text
    assert "To fix: run Blender on a Linux with glibc 2.28 or newer" in text
    assert "GLIBC_2.28' not found" in text
    assert all(len(t) <= 90 for t, _ in labels)


def test_preferences_show_the_version_when_all_is_well(bpy, tqlbo):
    assert _draw_preferences(bpy) == [(f"Native library tqlbo {tqlbo.__version__}", 'INFO')]


def _wheel_missing(native, monkeypatch, tmp_path):
    """The extension folder has its manifest but not the wheel it lists (a partial copy)."""
    import functools

    shutil.copy(os.path.join(native.ADDON_DIR, "blender_manifest.toml"), tmp_path)
    monkeypatch.setattr(native, "diagnose", functools.partial(native.diagnose, addon_dir=str(tmp_path)))
    wheel = os.path.basename(_shipped_wheel())
    return ImportError("No module named 'tqlbo'"), f"the extension is incomplete: {wheel} is missing from {tmp_path}"


def _wrong_python(native, monkeypatch, tmp_path):
    """A Blender whose Python is older than the wheel's abi3 floor."""
    monkeypatch.setattr(native, "host", lambda: _host(native, python=(3, 10)))
    return (ImportError("_native.abi3.so: undefined symbol: PyType_GetModuleByDef"),
            "TQ Laplacian's native library needs Python 3.11 or newer; this Blender runs Python 3.10")


def _not_unpacked(native, monkeypatch, tmp_path):
    """The wheel is there but Blender did not unpack it into its extensions' site-packages."""
    import functools

    monkeypatch.setattr(native, "diagnose", functools.partial(native.diagnose, find_spec=lambda name: None))
    return ImportError("No module named 'tqlbo'"), "the native library 'tqlbo' is not installed in Blender's extension"


@pytest.mark.parametrize("make", [_wheel_missing, _wrong_python, _not_unpacked], ids=lambda f: f.__name__[1:])
def test_a_partial_install_is_named_in_the_panel_the_polls_and_the_reports(bpy, native, monkeypatch, tmp_path, make):
    """Each kind of damaged install, as Blender meets it: the preferences panel, a tool's poll
    (the greyed-out button's tooltip) and the report of an operator run anyway name the cause."""
    error, cause = make(native, monkeypatch, tmp_path)

    def fail():
        raise error

    for name in ("_module", "_error", "_diagnosis"):
        monkeypatch.setattr(native, name, None)
    monkeypatch.setattr(native, "_import_tqlbo", fail)
    try:
        labels = " ".join(t for t, _ in _draw_preferences(bpy))
        assert labels.startswith("The native library could not be loaded")
        assert f"Cause: {cause}"[:80] in labels, labels
        assert str(error) in labels
        new_mesh_object("quad", [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], [], [(0, 1, 2, 3)])
        for op in (bpy.ops.object.tq_smooth, bpy.ops.object.tq_check_mesh, bpy.ops.object.tq_deform_bind):
            assert not op.poll()
            with pytest.raises(RuntimeError, match=re.escape(cause)):
                op()
    finally:
        native.reset()


def test_registration_never_imports_tqlbo(bpy, native, monkeypatch):
    """With ``import tqlbo`` failing, disabling and enabling the extension raises nothing."""
    import addon_utils

    monkeypatch.setitem(sys.modules, "tqlbo", None)  # `import tqlbo` raises ImportError
    for name in ("_module", "_error", "_diagnosis"):
        monkeypatch.setattr(native, name, None)

    def _raise(ex):
        raise ex

    try:
        addon_utils.disable(blender_env.ADDON_MODULE, default_set=True, handle_error=_raise)
        addon_utils.enable(blender_env.ADDON_MODULE, default_set=True, handle_error=_raise)
        assert addon_utils.check(blender_env.ADDON_MODULE) == (True, True)
        assert hasattr(bpy.types, "OBJECT_OT_tq_smooth")
        now = sys.modules[f"{blender_env.ADDON_MODULE}.core.native"]
        assert now._module is None and now._error is None  # nothing tried to load tqlbo
        assert "not installed in Blender's extension site-packages" in now.problem()
    finally:
        monkeypatch.undo()
        sys.modules[f"{blender_env.ADDON_MODULE}.core.native"].reset()


# --- a zip that brings no wheel for this machine (issue 20) --------------------------------------


def _repack(blender, tmp_path, name, platforms, wheels):
    """The shipped zip with another manifest ``platforms`` and with ``wheels``: {file name in the
    zip: bytes} in place of its own wheels."""
    import zipfile

    src = blender.zip_path
    out = tmp_path / name
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        text = zin.read("blender_manifest.toml").decode("utf-8")
        text = re.sub(r"(?m)^platforms = .*$", "platforms = [" + ", ".join(f'"{p}"' for p in platforms) + "]", text)
        text = re.sub(r"(?m)^wheels = .*$", "wheels = [" + ", ".join(f'"./wheels/{w}"' for w in wheels) + "]", text)
        for item in zin.infolist():
            if item.filename == "blender_manifest.toml":
                zout.writestr(item, text)
            elif not item.filename.endswith(".whl"):
                zout.writestr(item, zin.read(item))
        for wheel, data in wheels.items():
            if data is not None:
                zout.writestr(f"wheels/{wheel}", data)
    return str(out)


def _probe(zip_path, tmp_path):
    import json
    import subprocess

    r = subprocess.run([sys.executable, os.path.join(os.path.dirname(__file__), "zip_probe.py"), zip_path,
                        str(tmp_path / "user")], capture_output=True, text=True, timeout=300, check=False)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Traceback" not in r.stdout + r.stderr, r.stdout + r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1]), r.stdout + r.stderr


def _linux_wheel_bytes(blender):
    import zipfile

    with zipfile.ZipFile(blender.zip_path) as zf:
        (name,) = [n for n in zf.namelist() if n.endswith(".whl") and "manylinux" in n]
        return zf.read(name)


def test_a_zip_with_another_platforms_wheel(blender, tmp_path):
    """A zip whose only wheel is for Windows, installed on Linux: Blender's own handling skips the
    wheel, the add-on still registers and names the cause; its tools are greyed out."""
    windows = "tqlbo-0.1.0-cp311-abi3-win_amd64.whl"
    zip_path = _repack(blender, tmp_path, "windows_only.zip", ["linux-x64", "windows-x64"],
                       {windows: _linux_wheel_bytes(blender)})
    report, output = _probe(zip_path, tmp_path)
    assert report["installed"] and report["enabled"], report
    assert "Skipping wheel for other system" in output and windows in output, output
    assert report["cause"] == ("TQ Laplacian's native library is built for Windows x86-64 only; this Blender "
                               "runs on Linux x86-64")
    assert "tq_laplacian-<version>-linux_x64.zip" in report["problem"]
    assert report["poll"] is False


def test_a_zip_for_another_platform_only(blender, tmp_path):
    """The per-platform zip of Windows on Linux: Blender refuses it by its manifest's platforms
    (its own message), without a traceback; nothing is installed or registered."""
    windows = "tqlbo-0.1.0-cp311-abi3-win_amd64.whl"
    zip_path = _repack(blender, tmp_path, "windows.zip", ["windows-x64"], {windows: _linux_wheel_bytes(blender)})
    report, output = _probe(zip_path, tmp_path)
    assert "This platform (linux-x64) isn't one of (windows-x64)" in output, output
    assert not report["enabled"], report
    assert not os.path.exists(tmp_path / "user" / "extensions" / blender_env.REPO / blender_env.ADDON_ID)


def test_a_zip_missing_its_wheel(blender, tmp_path):
    """The manifest lists this machine's wheel but the zip lacks the file: Blender installs and
    enables it without the library (measured on bpy 5.0.1); the add-on names the missing file."""
    wheel = os.path.basename(_shipped_wheel())
    zip_path = _repack(blender, tmp_path, "no_wheel.zip", ["linux-x64"], {wheel: None})
    report, _ = _probe(zip_path, tmp_path)
    assert report["installed"] and report["enabled"], report
    folder = tmp_path / "user" / "extensions" / blender_env.REPO / blender_env.ADDON_ID
    assert report["cause"] == f"the extension is incomplete: {wheel} is missing from {folder}"
    assert report["poll"] is False
