# SPDX-License-Identifier: GPL-3.0-or-later
"""The native library ``tqlbo``, imported on first use, and why it did not load.

The extension ships ``tqlbo`` as a wheel (``wheels/`` in the extension folder, listed in
``blender_manifest.toml``) that Blender unpacks into its extensions' site-packages when the
add-on is installed or enabled. Nothing imports it at registration time, so the add-on still
registers — and can say what is wrong — when the wheel is missing or was built for another
platform or Python.

Blender's installer ignores the glibc part of a wheel's tag and an extension zip may be copied
by hand, so an install can "succeed" on a system the wheel cannot run on. When the import fails,
:func:`diagnose` names the actual cause, checked in this order (the first that applies wins):

1. another operating system or CPU than the wheels' (``platform``, ``sys.platform``), or the
   loader's own word for it: Windows' "not a valid Win32 application", macOS' "incompatible
   architecture" (an Apple Silicon wheel on an Intel Mac, or under Rosetta);
2. a Python older than the wheel's abi3 floor (``sys.version_info``);
3. Windows and macOS refusing the file: Windows' "DLL load failed" (a DLL it needs is missing, or
   an antivirus / Smart App Control blocked it); macOS' Gatekeeper, which refuses a library that
   a downloaded zip brought while it carries the quarantine attribute;
4. a C library that is not glibc, or a glibc older than the wheel's ``manylinux_2_X`` tag
   (``os.confstr('CS_GNU_LIBC_VERSION')``), or a ``GLIBC_2.X not found`` in the import error;
5. the wheel missing from the extension folder, or ``tqlbo`` missing from site-packages;
6. otherwise the import error's own text.

Each cause comes with what to do. :func:`problem` gives the one-line reason for ``poll``
messages (``checks.poll_active_mesh`` uses it, so every operator on a mesh says it), and the
preferences panel draws :func:`diagnosis` in full. The wheel's requirements are read from its
file name in the installed manifest, so they follow whatever ``scripts/build`` ships.
"""

import importlib
import os
import re
import sys
from collections import namedtuple

_module = None
_error = None       # the one-line message of the failed import (cached: one attempt per session)
_diagnosis = None   # the Diagnosis of that failure

#: Where the extension lives (the folder with ``blender_manifest.toml`` and ``wheels/``).
ADDON_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: Blender's and the wheel tags' names for the machines (what ``platform.machine()`` says).
_ARCH_NAMES = {"x86_64": "x86-64", "amd64": "x86-64", "aarch64": "ARM64", "arm64": "ARM64"}
_OS_NAMES = {"linux": "Linux", "win32": "Windows", "darwin": "macOS"}

REINSTALL = ("reinstall the extension from its zip (Edit > Preferences > Get Extensions > "
             "Install from Disk), then restart Blender")


def errors(tqlbo):
    """The exceptions ``tqlbo`` raises for bad input or a failed solve, for ``except`` clauses:
    ``tqlbo.Error`` (the base of ``MeshError``, naming the face or vertex, ``ParameterError``,
    ``SolverError``, ``Cancelled`` and ``InternalError``, a caught Rust panic) and ``ValueError``
    (the add-on's own checks of bad values). Operators report them and cancel; nothing else is
    caught (a bug must show its traceback)."""
    return (tqlbo.Error, ValueError)


class NativeUnavailable(RuntimeError):
    """``tqlbo`` cannot be imported; the message is meant for the report area."""


#: ``cause``: what is wrong, one sentence; ``remedy``: what to do; ``detail``: the raw error (or "").
Diagnosis = namedtuple("Diagnosis", "cause remedy detail")

#: What a wheel file name says it needs: ``system`` ("linux"/"win32"/"darwin" or None = any),
#: ``arch`` ("x86_64", ... or None), ``glibc`` ((2, 28) or None), ``python`` ((3, 11) or None).
WheelNeeds = namedtuple("WheelNeeds", "file system arch glibc python")

#: The facts about this Blender that :func:`diagnose` compares with the wheel.
Host = namedtuple("Host", "system machine libc python")


def wheel_needs(file_name):
    """Parse a wheel file name (``tqlbo-0.1.0-cp311-abi3-manylinux_2_28_x86_64.whl``)."""
    parts = os.path.basename(file_name)[: -len(".whl")].split("-")
    python = system = arch = glibc = None
    if len(parts) >= 5:
        if m := re.fullmatch(r"cp(\d)(\d+)", parts[-3].split(".")[0]):
            python = (int(m[1]), int(m[2]))
        plat = parts[-1].split(".")[0]
        if m := re.fullmatch(r"manylinux_(\d+)_(\d+)_(\w+)", plat):
            system, glibc, arch = "linux", (int(m[1]), int(m[2])), m[3]
        elif m := re.fullmatch(r"manylinux(1|2010|2014)_(\w+)", plat):
            system, arch = "linux", m[2]
            glibc = {"1": (2, 5), "2010": (2, 12), "2014": (2, 17)}[m[1]]
        elif m := re.fullmatch(r"linux_(\w+)", plat):
            system, arch = "linux", m[1]
        elif m := re.fullmatch(r"win_(\w+)", plat):
            system, arch = "win32", {"amd64": "x86_64", "arm64": "aarch64"}.get(m[1], m[1])
        elif m := re.fullmatch(r"macosx_\d+_\d+_(\w+)", plat):
            system, arch = "darwin", {"arm64": "aarch64"}.get(m[1], m[1])
    return WheelNeeds(os.path.basename(file_name), system, arch, glibc, python)


def manifest_wheels(addon_dir=ADDON_DIR):
    """The ``wheels`` the installed manifest lists (paths relative to ``addon_dir``), or []."""
    try:
        import tomllib

        with open(os.path.join(addon_dir, "blender_manifest.toml"), "rb") as fh:
            manifest = tomllib.load(fh)
        # A per-platform zip (`blender_ext.py build --split-platforms`) keeps the whole list at the
        # top and names the wheels it really holds in [build.generated].
        generated = manifest.get("build", {}).get("generated", {})
        wheels = generated.get("wheels", manifest.get("wheels", []))
        return [w for w in wheels if isinstance(w, str)]
    except (OSError, ValueError):
        return []


def host():
    """This Blender's operating system, CPU, C library and Python (see :class:`Host`)."""
    import platform

    libc = None
    try:
        libc = os.confstr("CS_GNU_LIBC_VERSION")  # "glibc 2.36"; None or ValueError elsewhere
    except (AttributeError, ValueError, OSError):
        pass
    if not libc and sys.platform == "linux":
        name, version = platform.libc_ver()
        libc = f"{name} {version}".strip() or "unknown"
    return Host(sys.platform, platform.machine(), libc, tuple(sys.version_info[:2]))


def _version(text):
    return tuple(int(x) for x in re.findall(r"\d+", text)[:2])


def _dotted(version):
    return ".".join(map(str, version))


def _platform_name(system, machine):
    arch = _ARCH_NAMES.get((machine or "").lower(), machine or "unknown CPU")
    return f"{_OS_NAMES.get(system, system)} {arch}"


#: Blender's platform names of the platforms the project builds (``scripts/build --platforms all``;
#: the names of the per-platform zips), by (``sys.platform``, CPU).
BUILT_PLATFORMS = {
    ("linux", "x86_64"): "linux-x64",
    ("win32", "x86_64"): "windows-x64",
    ("win32", "aarch64"): "windows-arm64",
    ("darwin", "aarch64"): "macos-arm64",
    ("darwin", "x86_64"): "macos-x64",
}


#: Added to the remedy on an Intel Mac facing an Apple Silicon build: Blender may be the Intel
#: build running under Rosetta on an Apple Silicon Mac.
ROSETTA = "; on an Apple Silicon Mac, run the Apple Silicon build of Blender rather than the Intel one under Rosetta"


def _other_zip(facts, arch):
    """What to install instead on this machine: the zip of its platform, if the project builds one."""
    blender_platform = BUILT_PLATFORMS.get((facts.system, arch))
    if blender_platform is None:
        return "use Blender on a supported platform (docs/platforms.md lists what is built)"
    suffix = blender_platform.replace("-", "_")
    return (f"install the extension zip for {blender_platform} (tq_laplacian-<version>-{suffix}.zip) "
            "or the one for all platforms (tq_laplacian-<version>.zip)")


def _wrong_cpu(facts, arch, detail):
    """The Windows and macOS loaders' words for a binary of another CPU (cause 1), or None."""
    lowered = detail.lower()
    if facts.system == "win32" and "not a valid win32 application" in lowered:
        return Diagnosis(
            f"Windows refused TQ Laplacian's native library as built for another CPU than this "
            f"{_platform_name(facts.system, facts.machine)} (\"not a valid Win32 application\")",
            _other_zip(facts, arch), detail)
    if facts.system == "darwin" and "incompatible architecture" in lowered:
        have = re.search(r"have '(\w+)', need '(\w+)'", detail)
        built, need = (have[1], have[2]) if have else ("another CPU", facts.machine)
        remedy = _other_zip(facts, arch)
        if arch == "x86_64":
            remedy += ROSETTA
        return Diagnosis(
            f"macOS refused TQ Laplacian's native library: it is built for {built}, this Blender "
            f"runs on {need}", remedy, detail)
    return None


def _refused_file(facts, detail):
    """The Windows and macOS loaders' words for a file they will not load (cause 3), or None."""
    lowered = detail.lower()
    if facts.system == "win32" and "dll load failed" in lowered:
        if any(word in lowered for word in ("access is denied", "blocked", "policy", "virus")):
            return Diagnosis(
                "Windows blocked TQ Laplacian's native library (_native.pyd): an antivirus or Smart "
                "App Control refused the unsigned DLL",
                "allow _native.pyd in the antivirus (or Windows Security > App & browser control), "
                "then restart Blender", detail)
        return Diagnosis(
            "Windows could not load TQ Laplacian's native library (\"DLL load failed\"): a DLL it "
            "needs is missing (python3.dll from Blender's folder, or a Windows system DLL), or an "
            "antivirus removed _native.pyd",
            "reinstall Blender 4.2 or newer (its folder has python3.dll), check the antivirus' "
            "quarantine, then " + REINSTALL, detail)
    if facts.system == "darwin" and any(
            phrase in lowered for phrase in ("not valid for use in process", "disallowed by system policy",
                                             "quarantine", "code signature")):
        return Diagnosis(
            "macOS (Gatekeeper) refused TQ Laplacian's native library: the downloaded zip left the "
            "quarantine attribute on it",
            "in Terminal run: xattr -dr com.apple.quarantine "
            "\"$HOME/Library/Application Support/Blender\" (or the folder named in the error), "
            "then restart Blender; or unpack the zip with a tool that does not set quarantine", detail)
    return None


def diagnose(error, host_facts=None, addon_dir=ADDON_DIR, wheels=None, find_spec=None):
    """Why ``import tqlbo`` failed with ``error`` (an exception), as a :class:`Diagnosis`.

    Pure Python and side-effect free: ``host_facts`` (a :class:`Host`, default :func:`host`),
    ``wheels`` (default: the installed manifest's) and ``find_spec`` (default
    ``importlib.util.find_spec``) can be given to simulate another machine or a damaged install.
    """
    import importlib.util

    facts = host_facts or host()
    wheels = manifest_wheels(addon_dir) if wheels is None else wheels
    find_spec = find_spec or importlib.util.find_spec
    detail = f"{type(error).__name__}: {error}" if error is not None else ""
    needs = [wheel_needs(w) for w in wheels]
    here = _platform_name(facts.system, facts.machine)

    # 1. Platform: no wheel for this operating system and CPU.
    arch = {"amd64": "x86_64", "arm64": "aarch64"}.get((facts.machine or "").lower(), (facts.machine or "").lower())
    fits = [n for n in needs if n.system in (None, facts.system) and n.arch in (None, arch)]
    if needs and not fits:
        built = ", ".join(sorted({_platform_name(n.system, n.arch) for n in needs}))
        remedy = _other_zip(facts, arch)
        if facts.system == "darwin" and arch == "x86_64" and any(n.arch == "aarch64" for n in needs):
            remedy += ROSETTA
        return Diagnosis(
            f"TQ Laplacian's native library is built for {built} only; this Blender runs on {here}",
            remedy, detail)
    candidates = fits or needs
    if (wrong := _wrong_cpu(facts, arch, detail)) is not None:
        return wrong

    # 2. Python older than the abi3 floor.
    floors = [n.python for n in candidates if n.python]
    if floors and facts.python < min(floors):
        return Diagnosis(
            f"TQ Laplacian's native library needs Python {_dotted(min(floors))} or newer; "
            f"this Blender runs Python {_dotted(facts.python)}",
            "use Blender 4.2 or newer (its Python is 3.11)",
            detail,
        )

    # 3. Windows or macOS refused the file (a missing DLL, an antivirus, Gatekeeper's quarantine).
    if (refused := _refused_file(facts, detail)) is not None:
        return refused

    # 4. The C library: glibc, at least the manylinux tag's version.
    glibcs = [n.glibc for n in candidates if n.glibc]
    if facts.system == "linux" and glibcs:
        need = min(glibcs)
        libc = (facts.libc or "").strip()
        missing = re.search(r"GLIBC_(\d+\.\d+)'? not found", str(error or ""))
        remedy = (f"run Blender on a Linux with glibc {_dotted(need)} or newer "
                  "(e.g. RHEL/Rocky/Alma 8, Debian 10, Ubuntu 20.04 or later)")
        if libc and not libc.startswith("glibc"):
            return Diagnosis(
                f"TQ Laplacian's native library needs glibc {_dotted(need)} or newer; "
                f"this system's C library is {libc}", remedy, detail)
        if libc.startswith("glibc") and _version(libc) and _version(libc) < need:
            return Diagnosis(
                f"this system's glibc {_dotted(_version(libc))} is too old: TQ Laplacian's native "
                f"library needs glibc {_dotted(need)} or newer", remedy, detail)
        if missing:
            return Diagnosis(
                f"this system's glibc is too old: TQ Laplacian's native library needs the "
                f"GLIBC_{missing[1]} symbols", remedy, detail)

    # 5. The wheel (or what Blender unpacked from it) is missing.
    # (This machine's wheel: a zip for every platform holds the others' too.)
    mine = [w for w, n in zip(wheels, needs) if n in fits] or wheels
    absent = [w for w in mine if not os.path.isfile(os.path.join(addon_dir, w))]
    if mine and len(absent) == len(mine):
        return Diagnosis(
            f"the extension is incomplete: {', '.join(os.path.basename(w) for w in absent)} "
            f"is missing from {addon_dir}", REINSTALL, detail)
    if not wheels:
        return Diagnosis(
            f"the extension is incomplete: its manifest in {addon_dir} lists no wheel", REINSTALL, detail)
    try:
        spec = find_spec("tqlbo")
    except Exception:  # ValueError/AttributeError when sys.modules holds a broken entry
        spec = None
    if spec is None:
        return Diagnosis(
            "the native library 'tqlbo' is not installed in Blender's extension site-packages "
            "(Blender unpacks it from the extension's wheel when the extension is installed or enabled)",
            "disable and re-enable the extension, or " + REINSTALL, detail)

    # 6. Anything else: the import error's own words.
    return Diagnosis(f"the native library 'tqlbo' could not be loaded ({detail})", REINSTALL, detail)


def _import_tqlbo():
    return importlib.import_module("tqlbo")


def load():
    """Return the ``tqlbo`` module, or raise :class:`NativeUnavailable` with a readable message.

    The import is tried once per session; a failure is remembered (with its diagnosis), so
    ``poll`` functions can ask on every redraw at no cost.
    """
    global _module, _error, _diagnosis
    if _module is None:
        if _error is not None:
            raise NativeUnavailable(_error)
        try:
            mod = _import_tqlbo()
        except Exception as ex:  # ImportError, OSError from the loader, errors inside tqlbo's __init__
            try:
                _diagnosis = diagnose(ex)
            except Exception as bug:  # the diagnosis must never hide the error it explains
                _diagnosis = Diagnosis(f"the native library 'tqlbo' could not be loaded ({ex})", REINSTALL,
                                       f"{type(ex).__name__}: {ex} (diagnosis failed: {bug!r})")
            _error = f"TQ Laplacian: {_diagnosis.cause}. To fix: {_diagnosis.remedy}"
            raise NativeUnavailable(_error) from ex
        _module = mod
    return _module


def load_or_report(operator):
    """``tqlbo`` for an operator's ``execute``/``invoke``, or ``None`` after reporting why it is
    missing (the operator then returns ``{'CANCELLED'}``)."""
    try:
        return load()
    except NativeUnavailable as ex:
        operator.report({'ERROR'}, str(ex))
        return None


def available():
    """True when ``tqlbo`` imports (tries once)."""
    try:
        load()
    except NativeUnavailable:
        return False
    return True


def problem():
    """``None`` when ``tqlbo`` loads, else the one-line reason (for ``poll_message_set``)."""
    try:
        load()
    except NativeUnavailable as ex:
        return str(ex)
    return None


def diagnosis():
    """The :class:`Diagnosis` of the failed import, or ``None`` when ``tqlbo`` loads."""
    return None if available() else _diagnosis


def status():
    """One line for the preferences: the library version or why it is missing."""
    if available():
        return f"Native library tqlbo {_module.__version__}"
    return _error


def reset():
    """Forget the outcome of the last import attempt (tests; after a repaired install)."""
    global _module, _error, _diagnosis
    _module = _error = _diagnosis = None
