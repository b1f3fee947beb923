# SPDX-License-Identifier: GPL-3.0-or-later
"""The third-party notice of the tqlbo wheel: every crate compiled into it, its licence and text.

    python scripts/notices.py            # regenerate rust/tqlbo-py/THIRD_PARTY_LICENSES.md
    python scripts/notices.py --check    # fail if a crate in the binary is missing from it

**Generated, then checked in.** The notice is made by `cargo-about
<https://github.com/EmbarkStudios/cargo-about>`_ (``cargo install --locked cargo-about --features cli``, pinned
to :data:`CARGO_ABOUT` below) from ``Cargo.lock`` and the crates' own licence files, with
``scripts/notices/about.toml`` (accepted licences) and ``--frozen`` (offline: the texts come
from the crates' own files, or SPDX's canonical text when a crate ships none) and ``about.hbs`` (the Markdown
layout). cargo-about takes minutes to compile, so CI does not install it: the generated file is
committed, and ``--check`` (no tool needed, seconds) runs in every ``scripts/test``: it asks
``cargo tree -e normal,no-proc-macro`` — exactly the crates linked into ``_native.abi3.so`` for
Linux x86-64 (proc-macros and build scripts run at compile time and are not in the binary) — and
fails when one of them, at its locked version, is not in the notice's table. After ``cargo
update`` or a new dependency, run this script without ``--check`` and commit the result.

faer ships ports of LAPACK, SuiteSparse (AMD, COLAMD) and Eigen with their notices as
``COPYING.*`` files, which cargo-about does not pick up (they are not the crate's licence): they
are appended verbatim (:func:`_bundled_notices`).

``scripts/build`` copies the notice (and LICENSE) to the top of the extension zip; the wheel
carries it in ``.dist-info/licenses/`` (pyproject.toml's ``license-files``).
"""

import glob
import json
import os
import re
import shutil
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
MANIFEST = os.path.join(ROOT, "rust", "tqlbo-py", "Cargo.toml")
NOTICE = os.path.join(ROOT, "rust", "tqlbo-py", "THIRD_PARTY_LICENSES.md")
TARGET = "x86_64-unknown-linux-gnu"
#: The cargo-about release the checked-in notice was made with.
CARGO_ABOUT = "0.9.3"
#: Crates that carry notices of code ported into them, beyond their own licence.
BUNDLED_NOTICES = {"faer": "COPYING.*"}


def binary_crates():
    """``{(name, version)}`` of every crate linked into the native module (our own included)."""
    out = subprocess.run(
        ["cargo", "tree", "--locked", "-q", "-e", "normal,no-proc-macro", "-p", "tqlbo-py",
         "--target", TARGET, "--prefix", "none", "--manifest-path", MANIFEST],
        check=True, stdout=subprocess.PIPE, text=True,
    ).stdout
    crates = set()
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[1].startswith("v"):
            crates.add((parts[0], parts[1][1:]))
    return crates


def notice_crates(text):
    """``{(name, version)}`` in the notice's crate table."""
    return set(re.findall(r"(?m)^\| ([A-Za-z0-9_.-]+) \| ([0-9][^ |]*) \| [^|]+ \|$", text))


def check():
    with open(NOTICE, encoding="utf-8") as fh:
        text = fh.read()
    listed = notice_crates(text)
    needed = binary_crates()
    missing = sorted(needed - listed)
    if missing:
        raise SystemExit(
            f"{os.path.relpath(NOTICE, ROOT)} lacks {len(missing)} crate(s) compiled into the wheel: "
            + ", ".join(f"{n} {v}" for n, v in missing)
            + "\nregenerate it: cargo install --locked cargo-about --features cli --version " + CARGO_ABOUT
            + " && python scripts/notices.py"
        )
    for name in BUNDLED_NOTICES:
        if any(n == name for n, _ in needed) and f"## Notices bundled in {name} " not in text:
            raise SystemExit(f"{os.path.relpath(NOTICE, ROOT)} lacks the notices bundled in {name}")
    print(f"{os.path.relpath(NOTICE, ROOT)}: all {len(needed)} crates in the binary are listed ({len(listed)} in the notice)")


def _package_dirs():
    meta = json.loads(subprocess.run(
        ["cargo", "metadata", "--locked", "--format-version", "1", "--manifest-path", MANIFEST],
        check=True, stdout=subprocess.PIPE, text=True,
    ).stdout)
    return {(p["name"], p["version"]): os.path.dirname(p["manifest_path"]) for p in meta["packages"]}


def _bundled_notices():
    dirs = _package_dirs()
    parts = []
    for (name, version) in sorted(binary_crates()):
        pattern = BUNDLED_NOTICES.get(name)
        if not pattern:
            continue
        files = sorted(glob.glob(os.path.join(dirs[(name, version)], pattern)))
        if not files:
            raise SystemExit(f"{name} {version}: no {pattern} files (the notice expects them)")
        parts.append(f"## Notices bundled in {name} {version}\n\n"
                     f"{name} contains code ported from other projects; their notices, as {name} ships them:\n")
        for path in files:
            with open(path, encoding="utf-8") as fh:
                body = fh.read().strip("\n")
            parts.append(f"### {os.path.basename(path)}\n\n```text\n{body}\n```\n")
    return "\n".join(parts)


def generate():
    if shutil.which("cargo-about") is None:
        raise SystemExit(f"cargo-about is not installed: cargo install --locked cargo-about --features cli --version {CARGO_ABOUT}")
    version = subprocess.run(["cargo", "about", "--version"], check=True, stdout=subprocess.PIPE, text=True).stdout.split()[-1]
    if version != CARGO_ABOUT:
        print(f"warning: cargo-about {version}, the notice was made with {CARGO_ABOUT}", file=sys.stderr)
    text = subprocess.run(
        ["cargo", "about", "generate", "--frozen", "--config", os.path.join(HERE, "notices", "about.toml"),
         "--manifest-path", MANIFEST, os.path.join(HERE, "notices", "about.hbs")],
        check=True, stdout=subprocess.PIPE, text=True,
    ).stdout
    # Handlebars leaves the lines of {{#each}} blocks blank; keep the Markdown tables whole.
    text = re.sub(r"\n{3,}", "\n\n", text.replace("|\n\n|", "|\n|")).strip("\n") + "\n"
    text = text + "\n" + _bundled_notices()
    with open(NOTICE, "w", encoding="utf-8") as fh:
        fh.write(text)
    print(f"wrote {os.path.relpath(NOTICE, ROOT)}")
    check()


if __name__ == "__main__":
    args = sys.argv[1:]
    if args == ["--check"]:
        check()
    elif not args:
        generate()
    else:
        raise SystemExit(__doc__)
