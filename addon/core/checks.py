# SPDX-License-Identifier: GPL-3.0-or-later
"""Pre-flight checks shared by every operator.

Each ``*_problem`` function returns a message for the report area, or ``None`` when all is well;
operators run them in ``execute`` and cancel on the first message. ``poll_*`` functions wrap the
cheap ones for ``poll`` (setting ``poll_message_set``, like ``node_wrangler/utils/nodes.py``).
They look at counts and types; coordinates are checked by ``tqlbo`` itself (``tqlbo.MeshError``,
naming the vertex), except where an operator must refuse *before* it changes anything that
``tqlbo`` is only called after (the TQ stack creates its shape keys first):
``coordinates_problem`` is that check, with tqlbo's rules (finite, magnitude ≤ 1e60).
"""

import numpy as np

# tqlbo::mesh::MAX_COORDINATE: the largest coordinate magnitude the core accepts.
MAX_COORDINATE = 1e60


def active_object_problem(context):
    """The active object is missing or is not a mesh."""
    obj = context.active_object
    if obj is None:
        return "No active object: select a mesh object"
    if obj.type != 'MESH':
        return f"Active object '{obj.name}' is a {obj.type.lower()}, not a mesh"
    return None


def mode_problem(context, modes=('OBJECT', 'EDIT')):
    """The active object is in a mode the operator does not work in."""
    obj = context.active_object
    if obj is not None and obj.mode not in modes:
        return f"Not available in {obj.mode.replace('_', ' ').title()} Mode"
    return None


def mesh_problem(mesh):
    """The mesh has nothing a Laplacian can be built on (no vertices, or no faces)."""
    if len(mesh.vertices) == 0:
        return f"Mesh '{mesh.name}' is empty"
    if len(mesh.polygons) == 0:
        loose = f"{len(mesh.edges)} loose edges" if len(mesh.edges) else f"{len(mesh.vertices)} loose vertices"
        return f"Mesh '{mesh.name}' has no faces (only {loose})"
    return None


def mesh_and_native(operator, obj):
    """For an operator's ``execute``: ``(mesh, tqlbo)`` — ``obj``'s mesh (synced from Edit Mode)
    and the native library — or ``None`` after reporting why not (nothing to work on, or the
    library is missing); the operator then returns ``{'CANCELLED'}``."""
    from . import mesh_io, native

    mesh = mesh_io.mesh_for_reading(obj)
    if (message := mesh_problem(mesh)) is not None:
        operator.report({'ERROR'}, message)
        return None
    tqlbo = native.load_or_report(operator)
    return None if tqlbo is None else (mesh, tqlbo)


def coordinates_problem(name, positions):
    """A vertex of ``positions`` ((N, 3), e.g. the base shape of mesh ``name``) is NaN, infinite or
    beyond ``MAX_COORDINATE``; the message names the first one."""
    positions = np.asarray(positions)
    if positions.size and -MAX_COORDINATE <= positions.min() and positions.max() <= MAX_COORDINATE:
        return None  # two reductions (NaN fails both comparisons): 8x faster than the search below
    bad = ~(np.abs(positions) <= MAX_COORDINATE).all(axis=1)
    if not bad.any():
        return None
    v = int(np.flatnonzero(bad)[0])
    p = positions[v]
    what = "a non-finite coordinate" if not np.isfinite(p).all() else "a coordinate out of the supported range (|x| ≤ 1e60)"
    return f"Mesh '{name}': vertex {v} has {what} ({p[0]:g}, {p[1]:g}, {p[2]:g}); fix or delete it first"


def first_problem(*messages):
    """The first message that is not ``None`` (checks are evaluated by the caller)."""
    return next((m for m in messages if m is not None), None)


def poll_active_mesh(cls, context, modes=('OBJECT', 'EDIT')):
    """``poll`` helper: an active mesh object in one of ``modes``; otherwise says why."""
    from . import native  # a broken install greys out every tool with the reason (cached, cheap)

    message = first_problem(active_object_problem(context), mode_problem(context, modes), native.problem())
    if message is not None:
        cls.poll_message_set(message)
        return False
    return True
