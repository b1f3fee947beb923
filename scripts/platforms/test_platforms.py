# SPDX-License-Identifier: GPL-3.0-or-later
"""The wheels and zips of ``scripts/build --platforms all``, checked on this Linux machine.

Run by ``scripts/test --platforms`` after the build (``TQ_DIST`` names the build's dist/ folder).
What can be proven here without Windows or a Mac (docs/platforms.md has the table of what only
real runners prove): each foreign binary is parsed with ``lief`` (PE and Mach-O; no header parsing
of our own) and must be

* of the wheel tag's format and CPU, a library whose one exported entry point is
  ``PyInit__native``;
* Windows: importing ``python3.dll`` — the stable ABI's, not ``python3XY.dll`` — and Windows'
  own DLLs only (nothing from mingw: no libgcc, no winpthread);
* macOS: linking only the system's libraries under /usr/lib, with Python's symbols left undefined
  for the interpreter to provide (no libpython), a minimum macOS of at most 11.0, and on arm64 an
  ad-hoc code signature (Apple Silicon refuses unsigned code);

and every wheel must say in its WHEEL file the tag its name says, and carry the same Python
package files and licence notices as the Linux wheel. The extension zips: one listing every
wheel, and one per platform whose generated manifest names that platform and its wheel alone.
"""

import glob
import os
import re
import struct
import subprocess
import sys
import tomllib
import zipfile

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DIST = os.environ.get("TQ_DIST") or os.path.join(ROOT, "dist")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import compare_runs  # noqa: E402

#: Blender platform → the wheel's platform tag (scripts/_cross.sh builds these).
TAGS = {
    "linux-x64": "manylinux_2_28_x86_64",
    "windows-x64": "win_amd64",
    "windows-arm64": "win_arm64",
    "macos-arm64": "macosx_11_0_arm64",
    "macos-x64": "macosx_11_0_x86_64",
}
FOREIGN = [p for p in TAGS if p != "linux-x64"]
NATIVE = {"linux-x64": "tqlbo/_native.abi3.so", "windows-x64": "tqlbo/_native.pyd", "windows-arm64": "tqlbo/_native.pyd",
          "macos-arm64": "tqlbo/_native.abi3.so", "macos-x64": "tqlbo/_native.abi3.so"}
#: The DLLs every Windows installation has (the API sets included), the only ones the module may
#: import besides python3.dll.
WINDOWS_SYSTEM_DLLS = {"kernel32.dll", "ntdll.dll", "msvcrt.dll", "userenv.dll", "ws2_32.dll",
                       "bcryptprimitives.dll", "advapi32.dll", "bcrypt.dll"}
MACOS_MIN = (11, 0)


def _wheels():
    found = {}
    for path in glob.glob(os.path.join(DIST, "wheels", "tqlbo-*.whl")):
        tag = os.path.basename(path)[: -len(".whl")].split("-")[-1]
        platform = next((p for p, t in TAGS.items() if t == tag), None)
        assert platform is not None, f"a wheel of no known platform: {path}"
        assert platform not in found, f"two wheels for {platform}"
        found[platform] = path
    return found


@pytest.fixture(scope="module")
def wheels():
    found = _wheels()
    missing = sorted(set(TAGS) - set(found))
    assert not missing, f"no wheel in {DIST}/wheels for {missing}: run scripts/build --platforms all"
    return found


def _read(wheel, name):
    with zipfile.ZipFile(wheel) as zf:
        return zf.read(name)


@pytest.fixture(scope="module")
def binaries(wheels, tmp_path_factory):
    """Each wheel's native module, written out for lief."""
    folder = tmp_path_factory.mktemp("binaries")
    out = {}
    for platform, wheel in wheels.items():
        path = folder / f"{platform}-{os.path.basename(NATIVE[platform])}"
        path.write_bytes(_read(wheel, NATIVE[platform]))
        out[platform] = str(path)
    return out


@pytest.fixture(scope="module", autouse=True)
def _quiet_lief():
    """lief logs what it skips while parsing (on the Mach-O files, a harmless "Can't read value
    at offset"); the checks below say what matters."""
    import lief

    lief.logging.disable()
    yield
    lief.logging.enable()


def _pe(path):
    import lief

    binary = lief.PE.parse(path)
    assert binary is not None, f"lief cannot read {path} as PE"
    return binary


_PARSED = {}


def _macho(path):
    """The one architecture of a thin Mach-O file. The FatBinary lief returns owns it: it is kept
    (a Binary whose FatBinary was collected crashes the interpreter)."""
    import lief

    if path not in _PARSED:
        fat = lief.MachO.parse(path)
        assert fat is not None and fat.size == 1, f"{path}: not a thin Mach-O file"
        _PARSED[path] = fat
    return _PARSED[path].at(0)


# --- the binaries --------------------------------------------------------------------------------


def test_every_platform_was_built(wheels):
    assert sorted(wheels) == sorted(TAGS)


WINDOWS = ["windows-x64", "windows-arm64"]


@pytest.mark.parametrize("platform", WINDOWS)
def test_windows_binary_is_a_dll_for_its_cpu(binaries, platform):
    import lief

    pe = _pe(binaries[platform])
    want = {"windows-x64": lief.PE.Header.MACHINE_TYPES.AMD64, "windows-arm64": lief.PE.Header.MACHINE_TYPES.ARM64}
    assert pe.header.machine == want[platform]
    assert pe.header.has_characteristic(lief.PE.Header.CHARACTERISTICS.DLL)


@pytest.mark.parametrize("platform", WINDOWS)
def test_windows_exports_only_the_module_entry_point(binaries, platform):
    pe = _pe(binaries[platform])
    assert [f.name for f in pe.exported_functions] == ["PyInit__native"]


@pytest.mark.parametrize("platform", WINDOWS)
def test_windows_imports_python3_dll_and_system_dlls_only(binaries, platform):
    """x64 (mingw-w64) links the C runtime msvcrt.dll, ARM64 (LLVM mingw) the Universal CRT through
    its api-ms-win-crt-* sets: both ship with Windows (the UCRT since Windows 10, the first on ARM)."""
    pe = _pe(binaries[platform])
    imports = {lib.name.lower() for lib in pe.imports}
    assert "python3.dll" in imports, imports
    assert not [n for n in imports if re.fullmatch(r"python3\d+\.dll", n)], imports
    foreign = {n for n in imports - {"python3.dll"} if n not in WINDOWS_SYSTEM_DLLS and not n.startswith("api-ms-win-")}
    assert not foreign, f"imports beyond Windows' own DLLs: {sorted(foreign)}"
    # The Python symbols come from python3.dll (the stable ABI), by name.
    (python,) = [lib for lib in pe.imports if lib.name.lower() == "python3.dll"]
    names = {e.name for e in python.entries}
    assert {"PyModule_Create2", "PyErr_SetString"} & names, sorted(names)[:10]


@pytest.mark.parametrize("platform", ["macos-arm64", "macos-x64"])
def test_macos_binary_format_and_cpu(binaries, platform):
    import lief

    macho = _macho(binaries[platform])
    want = {"macos-arm64": lief.MachO.Header.CPU_TYPE.ARM64, "macos-x64": lief.MachO.Header.CPU_TYPE.X86_64}
    assert macho.header.cpu_type == want[platform]
    assert macho.header.file_type in (lief.MachO.Header.FILE_TYPE.DYLIB, lief.MachO.Header.FILE_TYPE.BUNDLE)


#: What else a Mach-O file made here exports, none of it Rust code (the Rust code's symbols are
#: compiled hidden: scripts/_cross.sh), because zig's Mach-O linker ignores rustc's
#: `-exported_symbols_list` (ld64, on a Mac, would hide them all): zig's runtime (compiler-rt's OS
#: version checks, libc++abi's operator new / delete), the two symbols the linker defines in every
#: dylib, and on x86-64 the assembly kernels of faer's `private-gemm-x86` (`.globl gemm_v0_*` in
#: its global_asm, which no compiler flag hides). Under two-level namespaces they cannot clash
#: with another image's symbols.
OTHER_MACHO_EXPORTS = re.compile(r"___isOSVersionAtLeast|___isPlatformVersionAtLeast|__mh_dylib_header|___dso_handle"
                                 r"|__Z(nw|na|dl|da)[A-Za-z0-9_]*|gemm_v0_[A-Za-z0-9_]+")


@pytest.mark.parametrize("platform", ["macos-arm64", "macos-x64"])
def test_macos_exports_only_the_module_entry_point(binaries, platform):
    """``_PyInit__native`` is the one entry point; no Rust symbol is exported (before
    ``-Zdefault-visibility=hidden`` there were 4131 exports), only the toolchain's (above)."""
    exported = sorted(s.name for s in _macho(binaries[platform]).exported_symbols)
    assert [n for n in exported if "PyInit" in n] == ["_PyInit__native"]
    others = [n for n in exported if n != "_PyInit__native" and not OTHER_MACHO_EXPORTS.fullmatch(n)]
    assert not others, f"{len(others)} more exports, first {others[:5]}"
    assert not [n for n in exported if n.startswith(("__R", "__ZN"))], "Rust symbols are exported"


@pytest.mark.parametrize("platform", ["macos-arm64", "macos-x64"])
def test_macos_links_system_libraries_only_and_no_libpython(binaries, platform):
    import lief

    macho = _macho(binaries[platform])
    # The libraries it loads (not its own install name, LC_ID_DYLIB, which lief lists with them).
    libraries = [lib.name for lib in macho.libraries if lib.command != lief.MachO.LoadCommand.TYPE.ID_DYLIB]
    assert "/usr/lib/libSystem.B.dylib" in libraries, libraries
    assert all(name.startswith("/usr/lib/") for name in libraries), libraries
    assert not [n for n in libraries if "python" in n.lower()], libraries


@pytest.mark.parametrize("platform", ["macos-arm64", "macos-x64"])
def test_macos_leaves_python_symbols_for_dynamic_lookup(binaries, platform):
    """``-undefined dynamic_lookup``: the Python API is undefined and bound to no library (the
    interpreter that loads the module provides it), so one wheel fits every CPython >= 3.11."""
    macho = _macho(binaries[platform])
    python = [s for s in macho.imported_symbols if s.name.startswith("_Py")]
    assert len(python) > 20, [s.name for s in python]
    bound = [s.name for s in python if s.has_binding_info and s.binding_info.has_library]
    assert not bound, f"Python symbols bound to a library: {bound[:5]}"


@pytest.mark.parametrize("platform", ["macos-arm64", "macos-x64"])
def test_macos_minimum_version(binaries, platform):
    macho = _macho(binaries[platform])
    if macho.has_build_version:
        minos = tuple(macho.build_version.minos)
    else:
        minos = tuple(macho.version_min.version)
    assert minos[:2] <= MACOS_MIN, minos


def _code_directory_flags(blob):
    """The flags of the CodeDirectory in a code-signature SuperBlob (big-endian; Apple's
    cs_blobs.h). lief gives the signature's bytes but does not decode them."""
    magic, _length, count = struct.unpack_from(">III", blob, 0)
    assert magic == 0xFADE0CC0, hex(magic)  # CSMAGIC_EMBEDDED_SIGNATURE
    for i in range(count):
        slot, offset = struct.unpack_from(">II", blob, 12 + 8 * i)
        if slot == 0:  # CSSLOT_CODEDIRECTORY
            cd_magic, _cd_length, _version, flags = struct.unpack_from(">IIII", blob, offset)
            assert cd_magic == 0xFADE0C02, hex(cd_magic)
            return flags
    raise AssertionError("no CodeDirectory in the signature")


def test_macos_arm64_is_ad_hoc_signed(binaries):
    macho = _macho(binaries["macos-arm64"])
    assert macho.has_code_signature
    flags = _code_directory_flags(bytes(macho.code_signature.content))
    assert flags & 0x2, f"CodeDirectory flags {flags:#x}: not ad hoc (CS_ADHOC)"


# --- the wheels ----------------------------------------------------------------------------------


@pytest.mark.parametrize("platform", list(TAGS))
def test_wheel_file_says_its_tag(wheels, platform):
    wheel = wheels[platform]
    name = os.path.basename(wheel)
    version = name.split("-")[1]
    text = _read(wheel, f"tqlbo-{version}.dist-info/WHEEL").decode("utf-8")
    tags = re.findall(r"(?m)^Tag: (\S+)$", text)
    assert tags == [f"cp311-abi3-{TAGS[platform]}"], tags
    assert "Root-Is-Purelib: false" in text


@pytest.mark.parametrize("platform", FOREIGN)
def test_wheel_holds_the_linux_wheels_package_and_notices(wheels, platform):
    """Every file but the native module and the per-wheel metadata (WHEEL, RECORD, and the SBOM of
    the crates compiled for that target) is the same, byte for byte, as in the Linux wheel: the
    Python package, the stubs, the licences."""
    linux, other = wheels["linux-x64"], wheels[platform]
    skip = re.compile(r"(tqlbo/_native\.(abi3\.so|pyd)|.*\.dist-info/(WHEEL|RECORD|sboms/.*))$")
    with zipfile.ZipFile(linux) as a, zipfile.ZipFile(other) as b:
        names_a = sorted(n for n in a.namelist() if not skip.fullmatch(n))
        names_b = sorted(n for n in b.namelist() if not skip.fullmatch(n))
        assert names_a == names_b
        assert any(n.endswith("dist-info/licenses/THIRD_PARTY_LICENSES.md") for n in names_b)
        assert any(n.endswith("dist-info/licenses/LICENSE") for n in names_b)
        different = [n for n in names_a if a.read(n) != b.read(n)]
        assert not different, different
        assert NATIVE[platform] in b.namelist()


# --- the extension zips --------------------------------------------------------------------------


def _zip_manifest(path):
    with zipfile.ZipFile(path) as zf:
        return tomllib.loads(zf.read("blender_manifest.toml").decode("utf-8")), zf.namelist()


def _all_zip():
    zips = glob.glob(os.path.join(DIST, "tq_laplacian-*.zip"))
    assert len(zips) == 1, zips
    return zips[0]


def test_one_zip_lists_every_wheel(wheels):
    manifest, names = _zip_manifest(_all_zip())
    assert manifest["platforms"] == list(TAGS)
    assert manifest["wheels"] == [f"./wheels/{os.path.basename(wheels[p])}" for p in TAGS]
    assert sorted(n for n in names if n.endswith(".whl")) == sorted(f"wheels/{os.path.basename(w)}" for w in wheels.values())


@pytest.mark.parametrize("platform", list(TAGS))
def test_per_platform_zip_has_its_wheel_alone(wheels, platform):
    base = os.path.basename(_all_zip())[: -len(".zip")]
    path = os.path.join(DIST, "platforms", f"{base}-{platform.replace('-', '_')}.zip")
    manifest, names = _zip_manifest(path)
    wheel = f"./wheels/{os.path.basename(wheels[platform])}"
    assert [n for n in names if n.endswith(".whl")] == [wheel.removeprefix("./")]
    assert manifest["build"]["generated"] == {"platforms": [platform], "wheels": [wheel]}


def _blender_ext():
    """Blender's extension tool, as the bpy wheel in this venv ships it (bpy is not imported)."""
    import sysconfig

    hits = sorted(glob.glob(os.path.join(sysconfig.get_paths()["platlib"], "bpy", "*", "scripts", "addons_core",
                                         "bl_pkg", "cli", "blender_ext.py")))
    assert hits, "no blender_ext.py in the bpy wheel"
    return hits[-1]


def test_blender_validates_every_zip():
    zips = [_all_zip(), *sorted(glob.glob(os.path.join(DIST, "platforms", "*.zip")))]
    assert len(zips) == 1 + len(TAGS)
    cli = _blender_ext()
    for path in zips:
        r = subprocess.run([sys.executable, cli, "validate", path], capture_output=True, text=True, check=False,
                           timeout=300)
        assert r.returncode == 0, f"{path}: {r.stdout}{r.stderr}"


# --- the comparison of the Linux and Windows runs ------------------------------------------------


def test_compare_runs_sees_a_difference(tmp_path):
    """scripts/platforms/compare_runs.py, which judges the Wine run, fails when a number moves."""
    text = ("platform linux-x86_64\nthreads 2\nsimd baseline\nvertices 2\ndiagonal 2e0\npanic caught\n"
            "smooth 0 1e0 0e0 0e0\nsmooth 1 0e0 1e0 0e0\n")
    a, b, c = tmp_path / "a.txt", tmp_path / "b.txt", tmp_path / "c.txt"
    a.write_text(text)
    b.write_text(text.replace("smooth 1 0e0 1e0", "smooth 1 0e0 1.00000001e0"))
    c.write_text(text.replace("smooth 1 0e0 1e0", "smooth 1 0e0 1.000000000001e0"))
    assert compare_runs.main([str(a), str(a)]) == 0
    assert compare_runs.main([str(a), str(c)]) == 0  # 5e-13 of the diagonal
    assert compare_runs.main([str(a), str(b)]) == 1  # 5e-9 of the diagonal
    d = tmp_path / "d.txt"
    d.write_text(text.replace("panic caught\n", ""))
    assert compare_runs.main([str(a), str(d)]) == 1
