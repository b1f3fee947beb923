# SPDX-License-Identifier: GPL-3.0-or-later
"""TQ Laplacian — Laplacian mesh processing for triangle, quad and n-gon meshes.

The add-on is split by role:

* ``core/``      — no Blender UI: mesh <-> numpy (``mesh_io``), the native library and the
                   exceptions it raises (``native``), the enum items and parameter schemas
                   every part shares (``schema``), pre-flight checks (``checks``), operator
                   diagnostics (``diagnose``), the stepwise-task contract (``task``), the one
                   cache of native objects (``cache``), the tools' workers (``smoothing``,
                   ``stack``, ``skeleton``, ``weights``).
* ``operators/`` — one module per tool, each with its ``Operator`` classes; ``modal`` runs any
                   task modally (Smooth, Enhance, Family, Skeleton).
* ``deform/``    — Laplacian Deform's live session: the bind's stored data (``props``) and the
                   handlers that re-solve when anchors or handles move.
* ``tools/``     — interactive tools (the Enhance sculpt brush: WorkSpaceTool, modal, dab operator).
* ``ui/``        — menus and panels that expose the operators (the TQ modifier stack panel), and
                   the drawing they share with the operators' redo panels (``layout``).
* ``properties`` — data stored in the .blend: the TQ modifier stack's parameters, and the
                   handlers that re-evaluate it.
* ``preferences`` — the add-on preferences (``bl_idname = __package__``).

This file only registers the parts, in the order of ``_parts`` (unregistering in reverse).
A new tool adds its module to ``_parts`` — before ``menus`` — and an entry in ``ui/menus.py``.
"""

from . import preferences, properties
from .core import cache
from .deform import handlers as deform_handlers
from .deform import props as deform_props
from .operators import check, deform, family, skeleton, smooth, weights
from .operators import stack as stack_operators
from .tools import brush_ops, brush_tool
from .ui import deform as deform_ui
from .ui import menus, stack_panel

# Classes a menu draws must exist before the menu is appended, so the UI comes last.
_parts = (
    cache,  # first: its load_post handler clears the kept native objects before the others run
    preferences,
    check,
    skeleton,
    weights,
    brush_ops,
    brush_tool,
    smooth,
    family,
    properties,  # the TQ modifier stack's data (and its handlers)
    stack_operators,
    stack_panel,
    deform_props,
    deform,
    deform_ui,
    deform_handlers,
    menus,
)


def register():
    for part in _parts:
        part.register()


def unregister():
    for part in reversed(_parts):
        part.unregister()
