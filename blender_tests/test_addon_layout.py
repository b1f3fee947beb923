# SPDX-License-Identifier: GPL-3.0-or-later
"""The add-on's structure and its compatibility surface.

* Data flows one way inside the add-on: ``core/`` imports only ``core/``; the data stored in
  .blend files (``properties.py``, ``deform/props.py``) and the panels (``ui/``) import ``core/``
  (and ``ui/``; the Deform panel also reads ``deform/``'s live session), never an operator or a
  tool module.
* Scripts and saved .blend files address operators and stored properties by name: every
  operator idname, property, type, default, range and enum identifier in
  ``rna_snapshot.json`` must still be there, unchanged (new ones may be added). After a
  deliberate change, rewrite the snapshot with ``TQ_UPDATE_RNA_SNAPSHOT=1``.
* Shared enum items are one definition: every ``laplacian`` property offers the same items.
"""

import ast
import json
import os

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
SNAPSHOT = os.path.join(HERE, "rna_snapshot.json")

# Which parts of the add-on a module may import (relative imports, by first path component).
ALLOWED = {
    "core": {"core"},
    "ui": {"core", "ui", "deform"},  # the Deform panel shows the live session's state (deform/ holds no operators)
    "properties": {"core"},
    "deform/props": {"core"},
    "preferences": {"core"},
}


def _addon_root(addon_module):
    return os.path.dirname(os.path.dirname(addon_module("core").__file__))


def _relative_imports(path, package_parts):
    """First components (under the add-on) of every relative import in ``path``."""
    tree = ast.parse(open(path, encoding="utf-8").read(), path)
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level > 0:
            base = package_parts[: len(package_parts) - (node.level - 1)]
            parts = base + (node.module.split(".") if node.module else [])
            if parts:
                found.add(parts[0])
            else:  # ``from . import x`` at the top of the add-on
                found.update(alias.name for alias in node.names)
    return found


def test_data_and_ui_modules_do_not_import_operators(addon_module):
    root = _addon_root(addon_module)
    checked = 0
    for dirpath, _, files in os.walk(root):
        for name in files:
            if not name.endswith(".py"):
                continue
            rel = os.path.relpath(os.path.join(dirpath, name), root)[:-3].replace(os.sep, "/")
            rule = next((allowed for prefix, allowed in ALLOWED.items() if rel == prefix or rel.startswith(prefix + "/")),
                        None)
            if rule is None:
                continue
            package = rel.split("/")[:-1]
            imported = _relative_imports(os.path.join(dirpath, name), package)
            assert imported <= rule, f"{rel}.py imports {sorted(imported - rule)} (allowed: {sorted(rule)})"
            checked += 1
    assert checked >= 12


def _rna_surface(bpy):
    """``{struct: {property: spec}}`` of every TQ operator and stored PropertyGroup."""

    def spec(p):
        out = {"type": p.type, "skip_save": p.is_skip_save, "hidden": p.is_hidden, "animatable": p.is_animatable}
        if p.type in ("INT", "FLOAT", "BOOLEAN"):
            out["default"] = list(p.default_array) if p.is_array else p.default
        if p.type in ("INT", "FLOAT"):
            out.update(hard=[p.hard_min, p.hard_max], soft=[p.soft_min, p.soft_max], subtype=p.subtype)
        if p.type == "FLOAT":
            out.update(unit=p.unit, array=p.array_length)
        if p.type in ("ENUM", "STRING"):
            out["default"] = p.default
        if p.type == "ENUM":
            out["items"] = [i.identifier for i in p.enum_items]
        if p.type in ("POINTER", "COLLECTION"):
            out["fixed_type"] = p.fixed_type.identifier
        return out

    def props(rna):
        return {p.identifier: spec(p) for p in rna.properties if p.identifier != "rna_type"}

    surface = {}
    for module in ("object", "sculpt"):
        for name in dir(getattr(bpy.ops, module)):
            if name.startswith("tq_"):
                surface[f"{module}.{name}"] = props(getattr(getattr(bpy.ops, module), name).get_rna_type())
    obj = bpy.types.Object.bl_rna.properties
    stack, deform = obj["tq_smooth_stack"].fixed_type, obj["tq_deform"].fixed_type
    for rna in (stack, stack.properties["modifiers"].fixed_type, deform, deform.properties["handles"].fixed_type):
        surface[rna.identifier] = props(rna)
    return surface


def test_operators_and_stored_properties_keep_names_types_and_defaults(bpy):
    surface = json.loads(json.dumps(_rna_surface(bpy)))  # tuples -> lists, floats as stored
    if os.environ.get("TQ_UPDATE_RNA_SNAPSHOT"):
        with open(SNAPSHOT, "w", encoding="utf-8") as fh:
            structs = [
                f"  {json.dumps(struct)}: {{\n" + ",\n".join(
                    f"    {json.dumps(name)}: {json.dumps(props[name], sort_keys=True)}" for name in sorted(props)) + "\n  }"
                for struct, props in sorted(surface.items())
            ]
            fh.write("{\n" + ",\n".join(structs) + "\n}\n")
        pytest.skip("snapshot rewritten")
    with open(SNAPSHOT, encoding="utf-8") as fh:
        saved = json.load(fh)
    assert len(saved) >= 20
    for struct, props in saved.items():
        assert struct in surface, f"{struct} is gone"
        for name, expected in props.items():
            assert name in surface[struct], f"{struct}.{name} is gone"
            assert surface[struct][name] == expected, f"{struct}.{name} changed"


def test_every_laplacian_property_offers_the_same_items(bpy, tqlbo):
    seen = []
    for struct, props in _rna_surface(bpy).items():
        if "laplacian" in props:
            seen.append(struct)
            assert props["laplacian"]["items"] == list(tqlbo.KINDS), struct
    assert len(seen) >= 8, seen
    # One definition: the same descriptions everywhere.
    descriptions = {
        tuple(i.description for i in p.enum_items)
        for p in (bpy.ops.object.tq_smooth.get_rna_type().properties["laplacian"],
                  bpy.ops.object.tq_skeleton.get_rna_type().properties["laplacian"],
                  bpy.ops.object.tq_deform_bind.get_rna_type().properties["laplacian"],
                  bpy.types.Object.bl_rna.properties["tq_deform"].fixed_type.properties["laplacian"])
    }
    assert len(descriptions) == 1
