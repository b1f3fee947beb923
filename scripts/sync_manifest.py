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

#: Wheel platform tags → Blender's platform names (what blender_ext.py's
#: ``blender_platforms_from_wheel_platform`` maps them to, for the tags this project builds).
BLENDER_PLATFORMS = (
    (r"manylinux_\d+_\d+_x86_64|manylinux\d*_x86_64|linux_x86_64", "linux-x64"),
    (r"manylinux_\d+_\d+_aarch64|manylinux\d*_aarch64|linux_aarch64", "linux-arm64"),
    (r"win_amd64", "windows-x64"),
    (r"win_arm64", "windows-arm64"),
    (r"macosx_\d+_\d+_x86_64", "macos-x64"),
    (r"macosx_\d+_\d+_arm64", "macos-arm64"),
)


def blender_platform(wheel):
    """Blender's name for the platform of a wheel file name (``win_amd64`` → ``windows-x64``)."""
    tag = wheel[: -len(".whl")].split("-")[-1]
    for pattern, name in BLENDER_PLATFORMS:
        if re.fullmatch(pattern, tag):
            return name
    raise SystemExit(f"{wheel}: no Blender platform for the wheel tag {tag!r}")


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
    platforms = [blender_platform(w) for w in wheels]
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
