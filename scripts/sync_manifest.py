# SPDX-License-Identifier: GPL-3.0-or-later
"""Point addon/blender_manifest.toml at the tqlbo wheel that was just built.

    python scripts/sync_manifest.py MANIFEST WHEEL

Rewrites the manifest's ``version`` (to the wheel's version: the project has one version, the
Cargo workspace's) and ``wheels`` lines in place, leaving comments and layout alone, and only
touches the file when something changed. Fails when the lines are not where expected.
"""

import os
import re
import sys
import tomllib


def sync(manifest_path, wheel_path):
    wheel = os.path.basename(wheel_path)
    parts = wheel[: -len(".whl")].split("-")
    if not wheel.endswith(".whl") or len(parts) < 5:
        raise SystemExit(f"not a wheel file name: {wheel}")
    version = parts[1]
    if not re.fullmatch(r"\d+\.\d+\.\d+", version):
        raise SystemExit(f"wheel version {version!r} is not MAJOR.MINOR.PATCH, which Blender's manifest needs")

    with open(manifest_path, encoding="utf-8") as fh:
        text = fh.read()
    new = text
    for key, value in (("version", f'"{version}"'), ("wheels", f'["./wheels/{wheel}"]')):
        new, count = re.subn(rf"(?m)^{key} = .*$", f"{key} = {value}", new)
        if count != 1:
            raise SystemExit(f"{manifest_path}: expected one top-level line `{key} = ...`, found {count}")

    data = tomllib.loads(new)
    assert data["version"] == version and data["wheels"] == [f"./wheels/{wheel}"], data
    if new != text:
        with open(manifest_path, "w", encoding="utf-8") as fh:
            fh.write(new)
        print(f"{manifest_path}: version {version}, wheels [{wheel}]")
    return version


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    sync(sys.argv[1], sys.argv[2])
