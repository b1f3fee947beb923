# SPDX-License-Identifier: GPL-3.0-or-later
"""Checks on an installed ``tqlbo`` (``scripts/test --packaging`` runs it in the fresh venv).

    python scripts/check_package.py rust/tqlbo-py/README.md

* the package metadata is the PEP 621 / PEP 639 set pyproject.toml declares (SPDX licence
  expression, licence files, readme, classifiers, no URLs: the project has none that are real);
* the licence files (the GPL and the third-party notice) are in the installed ``.dist-info``;
* ``py.typed`` and the ``_native.pyi`` stubs are installed (PEP 561);
* the README's Python example runs as it is, against the installed package.
"""

import importlib.metadata as md
import os
import re
import sys


def main(readme_path):
    import tqlbo

    source = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "rust", "tqlbo-py")
    assert not os.path.realpath(tqlbo.__file__).startswith(source + os.sep), f"tqlbo imported from the source tree: {tqlbo.__file__}"

    meta = md.metadata("tqlbo")
    assert meta["Name"] == "tqlbo" and meta["Version"] == tqlbo.__version__, (meta["Name"], meta["Version"])
    assert meta["License-Expression"] == "GPL-3.0-or-later", meta["License-Expression"]
    assert sorted(meta.get_all("License-File") or []) == ["LICENSE", "THIRD_PARTY_LICENSES.md"], meta.get_all("License-File")
    assert meta["Requires-Python"] == ">=3.11", meta["Requires-Python"]
    assert meta["Description-Content-Type"].startswith("text/markdown"), meta["Description-Content-Type"]
    assert "tqlbo.laplacian" in meta.get_payload(), "the long description is not the README"
    assert not meta.get_all("Project-URL") and not meta["Home-page"], "no URLs: none is real yet"
    classifiers = meta.get_all("Classifier")
    assert "Programming Language :: Rust" in classifiers and "Typing :: Typed" in classifiers, classifiers
    assert not any(c.startswith("License ::") for c in classifiers), "PEP 639: the SPDX expression replaces licence classifiers"
    assert any(r.startswith("numpy") for r in md.requires("tqlbo")), md.requires("tqlbo")

    dist = md.distribution("tqlbo")
    files = {str(f) for f in dist.files}
    for name in ("LICENSE", "THIRD_PARTY_LICENSES.md"):
        hits = [f for f in files if f.endswith(f".dist-info/licenses/{name}")]
        assert hits, f"{name} is not in the installed .dist-info/licenses/"
    # PEP 561: the stubs of the compiled module and the marker that tells type checkers to read them.
    for name in ("tqlbo/py.typed", "tqlbo/_native.pyi"):
        assert name in files, f"{name} is not installed"
        assert os.path.isfile(os.path.join(os.path.dirname(tqlbo.__file__), os.path.basename(name))), name
    notice = dist.read_text("licenses/THIRD_PARTY_LICENSES.md") or ""
    assert "faer" in notice and "pyo3" in notice, "the notice in the wheel is not the third-party notice"

    with open(readme_path, encoding="utf-8") as fh:
        blocks = re.findall(r"```python\n(.*?)```", fh.read(), re.S)
    assert blocks, f"no python example in {readme_path}"
    for code in blocks:
        exec(compile(code, readme_path, "exec"), {"__name__": "__readme__"})
    print(f"tqlbo {tqlbo.__version__}: metadata, licence files and {len(blocks)} README example(s) OK")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit(__doc__)
    main(sys.argv[1])
