# SPDX-License-Identifier: GPL-3.0-or-later
"""Point addon/blender_manifest.toml at the tqlbo wheels that were just built.

    python scripts/sync_manifest.py MANIFEST WHEEL [WHEEL ...]

Rewrites the manifest's ``version`` (to the wheels' version: the project has one version, the
Cargo workspace's), ``platforms`` (Blender's name of each wheel's platform tag, in the order
given) and ``wheels`` lines in place, leaving comments and layout alone, and only touches the
file when something changed. Fails when the lines are not where expected, when the wheels
disagree on the version, or when two wheels are for one platform.
"""

import os
import re
import sys
import tomllib


def blender_ext():
    """Blender's extension tool (``blender_ext.py``) from the bpy wheel of this Python, as a module:
    its ``blender_platforms_from_wheel_platform`` is the mapping the extension builder itself uses."""
    import glob
    import importlib.util
    import sysconfig

    hits = sorted(glob.glob(os.path.join(sysconfig.get_paths()["platlib"], "bpy", "*", "scripts", "addons_core",
                                         "bl_pkg", "cli", "blender_ext.py")))
    if not hits:
        raise SystemExit(f"no blender_ext.py in {sys.executable}'s bpy wheel")
    spec = importlib.util.spec_from_file_location("tq_blender_ext", hits[-1])
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def blender_platform(wheel, ext):
    """Blender's name for the platform of a wheel file name (``win_amd64`` → ``windows-x64``)."""
    tag = wheel[: -len(".whl")].split("-")[-1]
    names = ext.blender_platforms_from_wheel_platform(tag)
    if len(names) != 1:
        raise SystemExit(f"{wheel}: the wheel tag {tag!r} is for {names}, not one platform")
    return names[0]


def wheel_version(wheel):
    parts = wheel[: -len(".whl")].split("-")
    if not wheel.endswith(".whl") or len(parts) < 5:
        raise SystemExit(f"not a wheel file name: {wheel}")
    version = parts[1]
    if not re.fullmatch(r"\d+\.\d+\.\d+", version):
        raise SystemExit(f"wheel version {version!r} is not MAJOR.MINOR.PATCH, which Blender's manifest needs")
    return version


def toml_list(items):
    return "[" + ", ".join(f'"{item}"' for item in items) + "]"


def sync(manifest_path, *wheel_paths):
    wheels = [os.path.basename(w) for w in wheel_paths]
    if not wheels:
        raise SystemExit("no wheel given")
    versions = sorted({wheel_version(w) for w in wheels})
    if len(versions) != 1:
        raise SystemExit(f"the wheels disagree on the version: {', '.join(versions)}")
    (version,) = versions
    ext = blender_ext()
    platforms = [blender_platform(w, ext) for w in wheels]
    if len(set(platforms)) != len(platforms):
        raise SystemExit(f"two wheels for one platform: {', '.join(wheels)}")
    listed = [f"./wheels/{w}" for w in wheels]

    with open(manifest_path, encoding="utf-8") as fh:
        text = fh.read()
    new = text
    for key, value in (("version", f'"{version}"'), ("platforms", toml_list(platforms)), ("wheels", toml_list(listed))):
        # One line, or a list spread over several lines up to its closing bracket.
        new, count = re.subn(rf"(?ms)^{key} = (\[[^\]]*\]|[^\n]*)$", lambda _m, k=key, v=value: f"{k} = {v}", new)
        if count != 1:
            raise SystemExit(f"{manifest_path}: expected one top-level line `{key} = ...`, found {count}")

    data = tomllib.loads(new)
    assert data["version"] == version and data["wheels"] == listed and data["platforms"] == platforms, data
    if new != text:
        with open(manifest_path, "w", encoding="utf-8") as fh:
            fh.write(new)
        print(f"{manifest_path}: version {version}, platforms {platforms}, wheels {wheels}")
    return version


if __name__ == "__main__":
    if len(sys.argv) < 3:
        raise SystemExit(__doc__)
    sync(sys.argv[1], *sys.argv[2:])
